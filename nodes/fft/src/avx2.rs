//! AVX2 + FMA kernels for the hot loops the compiler cannot vectorise well by itself (the
//! crate is built for baseline x86-64, i.e. SSE2). Each is used only where [`available`]
//! says so at run time, and each has a portable counterpart that the tests check it
//! against: the processor's general path, its scalar transpose, and the portable
//! representation.

use crate::Complex32;
use crate::representation::{ATAN_TURNS, Magnitude, Representation};
use std::arch::x86_64::*;

/// Whether this CPU has AVX2 and FMA (the result is cached by the standard library).
pub fn available() -> bool {
    std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
}

/// Doppler bins per register in [`boost_2x8`] and [`doppler_transpose`].
pub const LANES: usize = 4;
/// Range bins per block in [`doppler_transpose`], [`store_block`] and [`represent_block`].
pub const BLOCK: usize = 8;

/// Elevation × azimuth transform of one range bin of the AWR1843Boost array (GRT's
/// configuration: 2 × 8, no angle padding).
///
/// The general path gathers every (Doppler, range) cell into its own grid and hands it to
/// its own 8-point FFT, a third of the frame's work. Here the cells of one range bin are
/// transformed together, four Doppler bins per register: the channel rows out of the
/// Doppler FFT are already contiguous in Doppler, so nothing is gathered, and the elevation
/// sum and difference and both 8-point FFTs run on whole registers.
///
/// `channels[tx * 4 + rx]` holds that channel's Doppler spectrum (`n` bins, `n` a multiple
/// of [`LANES`]); `weights` are the per-channel angle-window weights (`None`: no window).
/// Writes `out`, 16 rows `stride` apart, as `[elevation bin m, azimuth bin a, Doppler bin k]`
/// in FFT order (before fftshift): `m = 0` is the sum of the two rows, `m = 1` their
/// difference, which is the 2 × 8 FFT of the virtual array as the processor places it: TX2
/// (channels 4..8) in row 0, columns 2..6; TX1 (0..4) and TX3 (8..12) in row 1.
///
/// # Safety
///
/// The CPU must support AVX2 and FMA ([`available`]).
#[target_feature(enable = "avx2,fma")]
pub unsafe fn boost_2x8(
    channels: &[&[Complex32]; 12],
    weights: Option<&[f32; 12]>,
    out: &mut [Complex32],
    n: usize,
    stride: usize,
) {
    match weights {
        Some(w) => transform::<true>(channels, &w.map(|x| _mm256_set1_ps(x)), out, n, stride),
        None => transform::<false>(channels, &[_mm256_set1_ps(1.0); 12], out, n, stride),
    }
}

/// [`boost_2x8`], one copy per windowing so the unwindowed loop carries no multiplications
/// by one.
#[inline]
#[target_feature(enable = "avx2,fma")]
fn transform<const WINDOWED: bool>(
    channels: &[&[Complex32]; 12],
    weights: &[__m256; 12],
    out: &mut [Complex32],
    n: usize,
    stride: usize,
) {
    assert!(n.is_multiple_of(LANES) && n <= stride && out.len() >= 15 * stride + n);
    assert!(channels.iter().all(|c| c.len() >= n));
    for k in (0..n).step_by(LANES) {
        let load = |c: usize| {
            // SAFETY: k + LANES <= n <= channels[c].len(), asserted above; unaligned load
            // of LANES complex values.
            let z = unsafe { _mm256_loadu_ps(channels[c][k..].as_ptr().cast()) };
            if WINDOWED {
                _mm256_mul_ps(z, weights[c])
            } else {
                z
            }
        };
        let mut store = |row: usize, z: __m256| {
            let dst = &mut out[row * stride + k..][..LANES];
            // SAFETY: `dst` holds LANES complex values; unaligned store.
            unsafe { _mm256_storeu_ps(dst.as_mut_ptr().cast(), z) };
        };
        // Row 1 (lower): TX1 (channels 0..4) at columns 0..4, TX3 (8..12) at 4..8; row 0
        // (upper): TX2 (4..8) at columns 2..6. Sum and difference are transformed one after
        // the other, reloading the channels from L1, so that each 8-point DFT keeps its
        // values in registers.
        let sum = [
            load(0),
            load(1),
            _mm256_add_ps(load(4), load(2)),
            _mm256_add_ps(load(5), load(3)),
            _mm256_add_ps(load(6), load(8)),
            _mm256_add_ps(load(7), load(9)),
            load(10),
            load(11),
        ];
        for (row, z) in dft8(sum).into_iter().enumerate() {
            store(row, z);
        }
        let diff = [
            negate(load(0)),
            negate(load(1)),
            _mm256_sub_ps(load(4), load(2)),
            _mm256_sub_ps(load(5), load(3)),
            _mm256_sub_ps(load(6), load(8)),
            _mm256_sub_ps(load(7), load(9)),
            negate(load(10)),
            negate(load(11)),
        ];
        for (row, z) in dft8(diff).into_iter().enumerate() {
            store(8 + row, z);
        }
    }
}

/// `−z`.
#[inline]
#[target_feature(enable = "avx2,fma")]
fn negate(z: __m256) -> __m256 {
    _mm256_xor_ps(z, _mm256_set1_ps(-0.0))
}

/// `(re, im) → (im, re)` in each complex value.
#[inline]
#[target_feature(enable = "avx2,fma")]
fn swap(z: __m256) -> __m256 {
    _mm256_permute_ps::<0b10_11_00_01>(z)
}

/// `z · (−j) = (im, −re)`.
#[inline]
#[target_feature(enable = "avx2,fma")]
fn minus_j(z: __m256) -> __m256 {
    let imag_sign = _mm256_setr_ps(0.0, -0.0, 0.0, -0.0, 0.0, -0.0, 0.0, -0.0);
    _mm256_xor_ps(swap(z), imag_sign)
}

/// `z · e^{−iπ/4} = (re + im, im − re) / √2`: `addsub` subtracts in the real slots and adds in
/// the imaginary ones, so `addsub(z, −swap(z))` gives `(re + im, im − re)`.
#[inline]
#[target_feature(enable = "avx2,fma")]
fn eighth(z: __m256) -> __m256 {
    let h = _mm256_set1_ps(std::f32::consts::FRAC_1_SQRT_2);
    _mm256_mul_ps(_mm256_addsub_ps(z, negate(swap(z))), h)
}

/// Forward 4-point DFT, natural order in and out.
#[inline]
#[target_feature(enable = "avx2,fma")]
fn dft4(a: [__m256; 4]) -> [__m256; 4] {
    let (t0, t1) = (_mm256_add_ps(a[0], a[2]), _mm256_sub_ps(a[0], a[2]));
    let (t2, t3) = (
        _mm256_add_ps(a[1], a[3]),
        minus_j(_mm256_sub_ps(a[1], a[3])),
    );
    [
        _mm256_add_ps(t0, t2),
        _mm256_add_ps(t1, t3),
        _mm256_sub_ps(t0, t2),
        _mm256_sub_ps(t1, t3),
    ]
}

/// Forward 8-point DFT `X[a] = Σ x[c] e^{−2πi ac/8}`: one radix-2 split into two 4-point
/// DFTs, with the twiddles `e^{−iπ/4}`, `−j` and `e^{−3iπ/4} = e^{−iπ/4} · (−j)`.
#[inline]
#[target_feature(enable = "avx2,fma")]
fn dft8(x: [__m256; 8]) -> [__m256; 8] {
    let e = dft4([x[0], x[2], x[4], x[6]]);
    let o = dft4([x[1], x[3], x[5], x[7]]);
    let o = [o[0], eighth(o[1]), minus_j(o[2]), minus_j(eighth(o[3]))];
    [
        _mm256_add_ps(e[0], o[0]),
        _mm256_add_ps(e[1], o[1]),
        _mm256_add_ps(e[2], o[2]),
        _mm256_add_ps(e[3], o[3]),
        _mm256_sub_ps(e[0], o[0]),
        _mm256_sub_ps(e[1], o[1]),
        _mm256_sub_ps(e[2], o[2]),
        _mm256_sub_ps(e[3], o[3]),
    ]
}

/// One channel of one block of range bins, `[chirp][r0 .. r0 + 8]` rows of `range_buf`
/// (`[chirps, 12, range]`), transposed into `out` = `[range in block][doppler]` with the
/// Doppler window, four chirps per register: two 128-bit loads and an insert build
/// `(z[d][r], z[d][r+1] | z[d+2][r], z[d+2][r+1])`, and 64-bit unpacks against the odd rows
/// give the columns. Padded Doppler bins are left to the caller.
///
/// # Safety
///
/// The CPU must support AVX2 and FMA ([`available`]).
#[target_feature(enable = "avx2,fma")]
pub unsafe fn doppler_transpose(
    range_buf: &[Complex32],
    channel: usize,
    r0: usize,
    range: usize,
    window: Option<&[f32]>,
    out: &mut [Complex32],
    doppler: usize,
) {
    let chirps = range_buf.len() / (12 * range);
    assert!(chirps.is_multiple_of(LANES) && chirps <= doppler && r0 + BLOCK <= range);
    assert!(out.len() >= BLOCK * doppler && window.is_none_or(|w| w.len() >= chirps));
    let row = |d: usize| &range_buf[(d * 12 + channel) * range + r0..][..BLOCK];
    for d in (0..chirps).step_by(LANES) {
        let w = window.map(|w| {
            _mm256_setr_ps(
                w[d],
                w[d],
                w[d + 1],
                w[d + 1],
                w[d + 2],
                w[d + 2],
                w[d + 3],
                w[d + 3],
            )
        });
        let rows = [row(d), row(d + 1), row(d + 2), row(d + 3)];
        for r in (0..BLOCK).step_by(2) {
            // SAFETY: each row holds BLOCK complex values and r + 2 <= BLOCK: 128-bit loads
            // of two values each.
            let (a, b) = unsafe {
                let half = |i: usize| _mm_loadu_pd(rows[i][r..].as_ptr().cast());
                (
                    _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(half(0)), half(2)),
                    _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(half(1)), half(3)),
                )
            };
            for (i, col) in [_mm256_unpacklo_pd(a, b), _mm256_unpackhi_pd(a, b)]
                .into_iter()
                .enumerate()
            {
                let col = _mm256_castpd_ps(col);
                let col = w.map_or(col, |w| _mm256_mul_ps(col, w));
                let dst = &mut out[(r + i) * doppler + d..][..LANES];
                // SAFETY: `dst` holds LANES complex values; unaligned store.
                unsafe { _mm256_storeu_ps(dst.as_mut_ptr().cast(), col) };
            }
        }
    }
}

/// The processor's store of one full block (8 range bins) of complex values:
/// `out[doppler_offsets[k] + angle_offsets[j] + r0 + ri] = buf[(ri * cells + j) * row + k]`,
/// with `cells = angle_offsets.len()`. Each output run of 8 range bins is one cache line,
/// assembled in registers by [`runs`] instead of gathered from 8 rows one value at a time.
///
/// # Safety
///
/// The CPU must support AVX2 and FMA ([`available`]).
#[target_feature(enable = "avx2,fma")]
pub unsafe fn store_block(
    buf: &[Complex32],
    out: &mut [Complex32],
    row: usize,
    doppler_offsets: &[usize],
    angle_offsets: &[usize],
    r0: usize,
) {
    for_each_run(buf, row, doppler_offsets, angle_offsets, |at, run| {
        let dst = &mut out[at + r0..][..BLOCK];
        // SAFETY: `dst` holds 8 complex values, 16 floats; two unaligned stores.
        unsafe {
            let p = dst.as_mut_ptr().cast::<f32>();
            _mm256_storeu_ps(p, run[0]);
            _mm256_storeu_ps(p.add(8), run[1]);
        }
    });
}

/// [`store_block`] of the block's representation, computed on the runs in registers on the
/// way: the node's output is written once, a cache line at a time, with no pass over an
/// intermediate buffer.
///
/// # Safety
///
/// The CPU must support AVX2 and FMA ([`available`]).
#[target_feature(enable = "avx2,fma")]
pub unsafe fn represent_block(
    repr: &Representation,
    buf: &[Complex32],
    out: &mut [[f32; 2]],
    row: usize,
    doppler_offsets: &[usize],
    angle_offsets: &[usize],
    r0: usize,
) {
    for_each_run(buf, row, doppler_offsets, angle_offsets, |at, run| {
        let (lo, hi) = pairs8(repr, run[0], run[1]);
        let dst = &mut out[at + r0..][..BLOCK];
        // SAFETY: `dst` holds 8 pairs, 16 floats; two unaligned stores.
        unsafe {
            let p = dst.as_mut_ptr().cast::<f32>();
            _mm256_storeu_ps(p, lo);
            _mm256_storeu_ps(p.add(8), hi);
        }
    });
}

/// Calls `f(doppler_offsets[k] + angle_offsets[j], run)` for every Doppler bin `k` and angle
/// bin `j` of a full block, `run` holding range bins 0..4 and 4..8 of that bin (two
/// registers of 4 complex values). Two Doppler bins of four rows come from one transpose:
/// two 128-bit loads and an insert give `(z[r][k], z[r][k+1] | z[r+2][k], z[r+2][k+1])`, and
/// 64-bit unpacks against rows `r+1`, `r+3` give `(z[r..r+4][k])` and `(z[r..r+4][k+1])`.
#[inline]
#[target_feature(enable = "avx2,fma")]
fn for_each_run(
    buf: &[Complex32],
    row: usize,
    doppler_offsets: &[usize],
    angle_offsets: &[usize],
    mut f: impl FnMut(usize, [__m256; 2]),
) {
    let (doppler, cells) = (doppler_offsets.len(), angle_offsets.len());
    assert!(doppler.is_multiple_of(2) && doppler <= row && buf.len() >= BLOCK * cells * row);
    let load2 = |i: usize| {
        let src = &buf[i..i + 2];
        // SAFETY: two complex values, a 128-bit unaligned load.
        unsafe { _mm_loadu_pd(src.as_ptr().cast()) }
    };
    for (j, &angle) in angle_offsets.iter().enumerate() {
        for k in (0..doppler).step_by(2) {
            let quad = |r0: usize| {
                let at = |r: usize| ((r0 + r) * cells + j) * row + k;
                let a =
                    _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(load2(at(0))), load2(at(2)));
                let b =
                    _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(load2(at(1))), load2(at(3)));
                (_mm256_unpacklo_pd(a, b), _mm256_unpackhi_pd(a, b))
            };
            let ((k0_lo, k1_lo), (k0_hi, k1_hi)) = (quad(0), quad(4));
            let run = |lo: __m256d, hi: __m256d| [_mm256_castpd_ps(lo), _mm256_castpd_ps(hi)];
            f(doppler_offsets[k] + angle, run(k0_lo, k0_hi));
            f(doppler_offsets[k + 1] + angle, run(k1_lo, k1_hi));
        }
    }
}

/// `Representation::write_pairs` for lengths that are multiples of 8: the portable
/// computation on eight values per register, with FMA, about a third faster than what the
/// compiler makes of the portable loop (SSE2 only).
///
/// # Safety
///
/// The CPU must support AVX2 and FMA ([`available`]).
#[target_feature(enable = "avx2,fma")]
pub unsafe fn represent(repr: &Representation, spectrum: &[Complex32], out: &mut [[f32; 2]]) {
    assert!(spectrum.len() == out.len() && spectrum.len().is_multiple_of(8));
    for (src, dst) in spectrum.chunks_exact(8).zip(out.chunks_exact_mut(8)) {
        // SAFETY: 8 complex values are 16 floats, two unaligned loads.
        let (v0, v1) = unsafe {
            let p = src.as_ptr().cast::<f32>();
            (_mm256_loadu_ps(p), _mm256_loadu_ps(p.add(8)))
        };
        let (lo, hi) = pairs8(repr, v0, v1);
        // SAFETY: 8 pairs are 16 floats, two unaligned stores.
        unsafe {
            let p = dst.as_mut_ptr().cast::<f32>();
            _mm256_storeu_ps(p, lo);
            _mm256_storeu_ps(p.add(8), hi);
        }
    }
}

/// The representation of 8 complex values (4 in each of `v0`, `v1`), as two registers of 4
/// (magnitude, phase) pairs each, in order.
#[inline]
#[target_feature(enable = "avx2,fma")]
fn pairs8(repr: &Representation, v0: __m256, v1: __m256) -> (__m256, __m256) {
    // Real and imaginary parts of values 0 1 4 5 | 2 3 6 7 (shuffles stay within 128-bit
    // halves, which is cheap; the unpacks at the end restore the order).
    let re = _mm256_shuffle_ps::<0b10_00_10_00>(v0, v1);
    let im = _mm256_shuffle_ps::<0b11_01_11_01>(v0, v1);
    let mut mag = _mm256_sqrt_ps(_mm256_fmadd_ps(re, re, _mm256_mul_ps(im, im)));
    if repr.magnitude == Magnitude::Sqrt {
        mag = _mm256_sqrt_ps(mag);
    }
    let mag = _mm256_mul_ps(mag, _mm256_set1_ps(repr.scale));
    let phase = phase_turns(re, im);
    (
        _mm256_unpacklo_ps(mag, phase),
        _mm256_unpackhi_ps(mag, phase),
    )
}

/// The portable `phase_turns`, lane by lane, with blends for its selects.
#[inline]
#[target_feature(enable = "avx2,fma")]
fn phase_turns(re: __m256, im: __m256) -> __m256 {
    let zero = _mm256_setzero_ps();
    let abs = _mm256_castsi256_ps(_mm256_set1_epi32(0x7fff_ffff));
    let (x, y) = (_mm256_and_ps(re, abs), _mm256_and_ps(im, abs));
    let (lo, hi) = (_mm256_min_ps(x, y), _mm256_max_ps(x, y));
    let t = _mm256_and_ps(_mm256_div_ps(lo, hi), _mm256_cmp_ps::<_CMP_GT_OQ>(hi, zero));
    let c = ATAN_TURNS.map(|v| _mm256_set1_ps(v));
    let s = _mm256_mul_ps(t, t);
    let s2 = _mm256_mul_ps(s, s);
    let s4 = _mm256_mul_ps(s2, s2);
    let p01 = _mm256_fmadd_ps(c[1], s, c[0]);
    let p23 = _mm256_fmadd_ps(c[3], s, c[2]);
    let p45 = _mm256_fmadd_ps(c[5], s, c[4]);
    let p67 = _mm256_fmadd_ps(c[7], s, c[6]);
    let p = _mm256_fmadd_ps(
        _mm256_fmadd_ps(p67, s2, p45),
        s4,
        _mm256_fmadd_ps(p23, s2, p01),
    );
    let mut turns = _mm256_mul_ps(p, t);
    let reflect = |turns: __m256, about: f32, mask: __m256| {
        _mm256_blendv_ps(turns, _mm256_sub_ps(_mm256_set1_ps(about), turns), mask)
    };
    turns = reflect(turns, 0.25, _mm256_cmp_ps::<_CMP_GT_OQ>(y, x));
    turns = reflect(turns, 0.5, _mm256_cmp_ps::<_CMP_LT_OQ>(re, zero));
    turns = reflect(turns, 1.0, _mm256_cmp_ps::<_CMP_LT_OQ>(im, zero));
    _mm256_andnot_ps(
        _mm256_cmp_ps::<_CMP_GE_OQ>(turns, _mm256_set1_ps(1.0)),
        turns,
    )
}
