//! SSIM as Wang et al. (2004) define it and scikit-image computes it with
//! `gaussian_weights=True, sigma=1.5, use_sample_covariance=False, data_range=1`: a
//! separable 11-tap Gaussian (radius ⌊3.5σ + 0.5⌋) with half-sample symmetric ("reflect")
//! borders, population covariances, and the mean taken away from a 5-pixel border.

const SIGMA: f64 = 1.5;
const RADIUS: usize = 5;
const C1: f64 = 0.01 * 0.01;
const C2: f64 = 0.03 * 0.03;

fn kernel() -> [f64; 2 * RADIUS + 1] {
    let mut k = [0.0; 2 * RADIUS + 1];
    for (i, v) in k.iter_mut().enumerate() {
        let x = i as f64 - RADIUS as f64;
        *v = (-0.5 * x * x / (SIGMA * SIGMA)).exp();
    }
    let sum: f64 = k.iter().sum();
    k.map(|v| v / sum)
}

/// scipy.ndimage's "reflect": d c b a | a b c d | d c b a.
fn reflect(i: isize, n: usize) -> usize {
    let n = n as isize;
    let period = 2 * n;
    let m = i.rem_euclid(period);
    (if m < n { m } else { period - 1 - m }) as usize
}

/// For each position along an axis of length `n`, the reflected source of each tap.
fn taps(n: usize) -> Vec<[usize; 2 * RADIUS + 1]> {
    (0..n)
        .map(|i| std::array::from_fn(|j| reflect(i as isize + j as isize - RADIUS as isize, n)))
        .collect()
}

fn blur(src: &[f64], h: usize, w: usize, k: &[f64]) -> Vec<f64> {
    let (cols, rows) = (taps(w), taps(h));
    let mut tmp = vec![0.0; h * w];
    for (row, dst) in src.chunks_exact(w).zip(tmp.chunks_exact_mut(w)) {
        for (d, col) in dst.iter_mut().zip(&cols) {
            *d = col.iter().zip(k).map(|(&c, kv)| kv * row[c]).sum();
        }
    }
    let mut out = vec![0.0; h * w];
    for (dst, sources) in out.chunks_exact_mut(w).zip(&rows) {
        for (&sy, kv) in sources.iter().zip(k) {
            for (d, s) in dst.iter_mut().zip(&tmp[sy * w..(sy + 1) * w]) {
                *d += kv * s;
            }
        }
    }
    out
}

/// The blurred moments of a reference image (the ground truth), computed once for every
/// image compared with it.
pub struct Reference {
    h: usize,
    w: usize,
    image: Vec<f64>,
    mean: Vec<f64>,
    mean_sq: Vec<f64>,
}

impl Reference {
    /// The reference `[h, w]` image `image`, values in [0, 1].
    pub fn new(image: Vec<f64>, h: usize, w: usize) -> Reference {
        let k = kernel();
        let sq: Vec<f64> = image.iter().map(|y| y * y).collect();
        Reference {
            h,
            w,
            mean: blur(&image, h, w, &k),
            mean_sq: blur(&sq, h, w, &k),
            image,
        }
    }

    /// The reference image itself.
    pub fn image(&self) -> &[f64] {
        &self.image
    }
}

/// The per-pixel SSIM map of two `[h, w]` images with values in [0, 1].
pub fn ssim_map(a: &[f64], b: &[f64], h: usize, w: usize) -> Vec<f64> {
    ssim_map_against(a, &Reference::new(b.to_vec(), h, w))
}

/// The per-pixel SSIM map of `a` against the reference `r` (of the same size).
pub fn ssim_map_against(a: &[f64], r: &Reference) -> Vec<f64> {
    let (h, w) = (r.h, r.w);
    let k = kernel();
    let xx: Vec<f64> = a.iter().map(|x| x * x).collect();
    let xy: Vec<f64> = a.iter().zip(&r.image).map(|(x, y)| x * y).collect();
    let ux = blur(a, h, w, &k);
    let uxx = blur(&xx, h, w, &k);
    let uxy = blur(&xy, h, w, &k);
    (0..h * w)
        .map(|i| {
            let (mx, my) = (ux[i], r.mean[i]);
            let vx = uxx[i] - mx * mx;
            let vy = r.mean_sq[i] - my * my;
            let vxy = uxy[i] - mx * my;
            ((2.0 * mx * my + C1) * (2.0 * vxy + C2)) / ((mx * mx + my * my + C1) * (vx + vy + C2))
        })
        .collect()
}

/// Mean of the map over `valid` pixels at least `RADIUS` from the border (scikit-image's
/// crop); `None` when no such pixel exists.
pub fn masked_mean(map: &[f64], valid: &[bool], h: usize, w: usize) -> Option<f64> {
    let (mut sum, mut n) = (0.0, 0usize);
    for y in RADIUS..h.saturating_sub(RADIUS) {
        for x in RADIUS..w.saturating_sub(RADIUS) {
            let i = y * w + x;
            if valid[i] {
                sum += map[i];
                n += 1;
            }
        }
    }
    (n > 0).then(|| sum / n as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reflect_is_half_sample_symmetric() {
        let got: Vec<usize> = (-3..7).map(|i| reflect(i, 4)).collect();
        assert_eq!(got, [2, 1, 0, 0, 1, 2, 3, 3, 2, 1]);
    }

    #[test]
    fn identical_images_score_one() {
        let a: Vec<f64> = (0..32 * 32).map(|i| (i % 7) as f64 / 7.0).collect();
        let map = ssim_map(&a, &a, 32, 32);
        assert!(map.iter().all(|s| (s - 1.0).abs() < 1e-12));
    }
}
