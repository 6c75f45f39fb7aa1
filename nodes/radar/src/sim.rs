//! The FMCW radar simulator.
//!
//! Each scatterer contributes, at every chirp, TX slot, RX and ADC sample,
//! `a · exp(j·2π·f·τ(t))`: a beat frequency from its range, a Doppler phase across chirps
//! from its radial speed (including the TDM offset between TX slots), a phase per virtual
//! antenna from its direction, free-space loss, the antenna pattern and an incidence-
//! dependent backscatter. Thermal noise is added and the result is quantised to the
//! DCA1000's int16 I/Q.
//!
//! Synthesis is a sum of rank-one terms. Scatterers are grouped by Doppler (on a grid four
//! times finer than a Doppler bin); each group's (TX, RX, sample) pattern is one complex
//! matrix product (faer) of its scatterers' antenna phasors and tones, and one more spreads
//! the groups over the chirps.

use crate::config::{C, FmcwConfig, element_phase};
use faer::{Accum, MatMut, MatRef, Par, c32};
use gradeflow_scene::{Pose, Ray, Snapshot, Vec3};
use num_complex::Complex64;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use rand_pcg::Pcg64Mcg;
use std::f64::consts::TAU;

/// One point scatterer in the sensor frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scatterer {
    /// Range in metres.
    pub range: f64,
    /// Radial speed in m/s, positive when receding.
    pub radial_velocity: f64,
    /// Direction cosine u = sin(az)·cos(el), azimuth positive right.
    pub u: f64,
    /// Direction cosine w = sin(el), elevation positive up.
    pub w: f64,
    /// Received amplitude in ADC counts (before noise).
    pub amplitude: f64,
    /// Phase offset in radians (the patch's speckle).
    pub phase: f64,
}

/// How the scene is turned into scatterers and the scatterers into ADC counts.
#[derive(Debug, Clone)]
pub struct SimParams {
    /// Rays across the field of view in azimuth.
    pub rays_az: usize,
    /// Rays across the field of view in elevation.
    pub rays_el: usize,
    /// Half the field of view in azimuth, degrees.
    pub fov_az_deg: f64,
    /// Half the field of view in elevation, degrees.
    pub fov_el_deg: f64,
    /// ADC counts of a 1 m² normal-incidence reflector (σ = 1) at 1 m on boresight.
    pub gain: f64,
    /// Thermal noise: standard deviation per I and per Q, in ADC counts.
    pub noise: f64,
}

impl Default for SimParams {
    fn default() -> Self {
        SimParams {
            rays_az: 96,
            rays_el: 24,
            fov_az_deg: 75.0,
            fov_el_deg: 40.0,
            gain: 2000.0,
            noise: 2.0,
        }
    }
}

/// One-way amplitude pattern of the IWR1843BOOST patch antennas: broad in azimuth
/// (≈ ±50° to −3 dB two-way), narrower in elevation.
pub fn antenna_gain(u: f64, w: f64) -> f64 {
    let cos_el = (1.0 - w * w).max(0.0).sqrt();
    let cos_az = if cos_el > 0.0 {
        (1.0 - (u / cos_el).powi(2)).max(0.0).sqrt()
    } else {
        0.0
    };
    cos_az * cos_el.powi(2)
}

/// Backscatter cross-section per unit area (σ⁰) at incidence angle θ (cos θ given):
/// a rough diffuse part plus a specular lobe that only returns near normal incidence.
pub fn backscatter(diffuse: f32, specular: f32, shininess: f32, cos_inc: f64) -> f64 {
    let c = cos_inc.clamp(0.0, 1.0);
    diffuse as f64 * c * c + specular as f64 * c.powf(shininess as f64)
}

/// A point target of radar cross-section `rcs` (m²): the radar equation gives received
/// power ∝ G²·σ/R⁴, so its amplitude is ∝ G·√σ/R² with G the two-way antenna gain.
pub fn point_target(
    p: &SimParams,
    range: f64,
    u: f64,
    w: f64,
    rcs: f64,
    radial_velocity: f64,
    phase: f64,
) -> Scatterer {
    let g = antenna_gain(u, w);
    Scatterer {
        range,
        radial_velocity,
        u,
        w,
        amplitude: p.gain * g * g * rcs.max(0.0).sqrt() / (range * range),
        phase,
    }
}

/// Where a world point lies as the radar sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sight {
    /// Distance from the rig, m.
    pub range: f64,
    /// Unit direction from the rig, world coordinates.
    pub dir: Vec3,
    /// Direction cosine u (as [`Scatterer::u`]).
    pub u: f64,
    /// Direction cosine w (as [`Scatterer::w`]).
    pub w: f64,
    /// Whether it lies in the ray grid's field of view, in front of the rig.
    pub in_view: bool,
}

/// How the rig at `pose` sees the world point `at`, with `p`'s field of view.
pub fn sight(pose: &Pose, at: Vec3, p: &SimParams) -> Sight {
    let d = at - pose.position;
    let range = d.length();
    let dir = d / range.max(1e-6);
    let s = pose.to_sensor(dir);
    let (az, el) = (s.x.atan2(s.y) as f64, (s.z as f64).clamp(-1.0, 1.0).asin());
    Sight {
        range: range as f64,
        dir,
        u: s.x as f64,
        w: s.z as f64,
        in_view: s.y > 0.0
            && az.abs() <= p.fov_az_deg.to_radians()
            && el.abs() <= p.fov_el_deg.to_radians(),
    }
}

/// Cheap deterministic hash → phase in [0, 2π), so a patch keeps its speckle phase.
fn hash_phase(parts: [u64; 4]) -> f64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for p in parts {
        h ^= p;
        h = h.wrapping_mul(0x0000_0100_0000_01B3).rotate_left(29);
    }
    (h >> 11) as f64 / (1u64 << 53) as f64 * TAU
}

/// A surface patch a ray of the field-of-view grid hit: its scatterer and, for the second
/// bounce ([`crate::ghosts`]), where it is and what it belongs to.
#[derive(Debug, Clone, Copy)]
pub struct Patch {
    /// The patch as the radar sees it directly.
    pub scatterer: Scatterer,
    /// Where the ray hit, world coordinates, m.
    pub at: Vec3,
    /// Index of the object hit, in the snapshot's `objects`.
    pub object: u32,
    /// The patch's radar cross-section, m² (σ⁰ times its area).
    pub rcs: f64,
}

/// Everything the radar receives from `scene`: the patches the ray grid hits
/// ([`patches`]) and their multipath ghosts ([`crate::ghosts::ghosts`]).
pub fn scatterers(scene: &Snapshot, cfg: &FmcwConfig, p: &SimParams) -> Vec<Scatterer> {
    let patches = patches(scene, cfg, p);
    let mut out: Vec<Scatterer> = patches.iter().map(|h| h.scatterer).collect();
    out.extend(crate::ghosts::ghosts(scene, &patches, cfg, p));
    out
}

/// The patches seen by the radar in `scene`: one per ray of the field-of-view grid that
/// hits a surface within the unambiguous range.
pub fn patches(scene: &Snapshot, cfg: &FmcwConfig, p: &SimParams) -> Vec<Patch> {
    let pose = scene.pose;
    let max_range = cfg.max_range() * 0.98;
    let (az_half, el_half) = (p.fov_az_deg.to_radians(), p.fov_el_deg.to_radians());
    let d_az = 2.0 * az_half / p.rays_az as f64;
    let d_el = 2.0 * el_half / p.rays_el as f64;
    let mut out = Vec::with_capacity(p.rays_az * p.rays_el);
    for i in 0..p.rays_el {
        let el = -el_half + (i as f64 + 0.5) * d_el;
        for j in 0..p.rays_az {
            let az = -az_half + (j as f64 + 0.5) * d_az;
            let (u, w) = (az.sin() * el.cos(), el.sin());
            let dir_s = Vec3::new(u as f32, (az.cos() * el.cos()) as f32, w as f32);
            let ray = Ray::new(pose.position, pose.to_world(dir_s));
            let Some(hit) = scene.cast(&ray, max_range as f32) else {
                continue;
            };
            let obj = &scene.objects[hit.object as usize];
            let range = hit.t as f64;
            let cos_inc = (-ray.dir.dot(hit.normal)) as f64;
            let m = obj.material;
            let sigma0 = backscatter(m.diffuse, m.specular, m.shininess, cos_inc);
            // A ray stands for a patch of solid angle ΔΩ: area R²·ΔΩ/cos θ, so its RCS is
            // σ⁰·R²·ΔΩ/cos θ and its amplitude ∝ √RCS / R² (power falls as R⁻⁴).
            let d_omega = d_az * d_el * el.cos();
            let rcs = sigma0 * range * range * d_omega / cos_inc.max(0.05);
            // Radial speed of the surface point relative to the moving rig.
            let rel_velocity = obj.velocity - pose.velocity;
            let at = ray.at(hit.t);
            let q = |x: f32| (x * 100.0).round() as i64 as u64;
            let phase = hash_phase([
                scene.building,
                hit.object as u64,
                q(at.x) ^ (q(at.y) << 21),
                q(at.z),
            ]);
            out.push(Patch {
                scatterer: point_target(
                    p,
                    range,
                    u,
                    w,
                    rcs,
                    rel_velocity.dot(ray.dir) as f64,
                    phase,
                ),
                at,
                object: hit.object,
                rcs,
            });
        }
    }
    out
}

/// Samples of a scatterer's tone computed side by side (see [`Synthesizer::synthesize`]).
const TONE_LANES: usize = 8;

/// Synthesises one raw frame, `[chirps, tx, rx, samples]` complex, quantised to int16
/// values as the DCA1000 delivers them. `seed` fixes the thermal noise.
pub struct Synthesizer {
    cfg: FmcwConfig,
    /// Doppler grid: this many phase rates per Doppler bin.
    oversample: usize,
}

/// Samples clipped at the ADC's int16 range, counted so saturation is visible.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct FrameReport {
    /// I or Q values beyond the int16 range, clamped.
    pub clipped: u64,
}

impl Synthesizer {
    /// A synthesiser of frames of `cfg`.
    pub fn new(cfg: FmcwConfig) -> Synthesizer {
        Synthesizer { cfg, oversample: 4 }
    }

    /// The configuration it synthesises.
    pub fn config(&self) -> &FmcwConfig {
        &self.cfg
    }

    /// Write the frame for `scatterers` into `out` (length chirps·tx·rx·samples).
    pub fn synthesize(
        &self,
        scatterers: &[Scatterer],
        noise: f64,
        seed: u64,
        out: &mut [c32],
    ) -> FrameReport {
        let cfg = &self.cfg;
        let [loops, ntx, nrx, ns] = cfg.frame_shape();
        let row = ntx * nrx * ns;
        assert_eq!(out.len(), loops * row, "output buffer must hold one frame");
        let lambda = cfg.wavelength();
        let slot = cfg.slot_s();
        let channels = ntx * nrx;
        // Phase per TX slot from radial motion; per loop it is `ntx` slots.
        let per_slot = |s: &Scatterer| TAU * 2.0 * s.radial_velocity * slot / lambda;
        // Doppler groups: phase advance per loop quantised to 1/oversample of a bin.
        let n_groups = loops * self.oversample;
        let step = TAU / n_groups as f64;
        let mut by_group: Vec<(usize, &Scatterer)> = scatterers
            .iter()
            .filter(|s| s.amplitude > 0.0 && s.range > 0.0)
            .map(|s| {
                let per_loop = per_slot(s) * ntx as f64;
                let g = (per_loop / step).round().rem_euclid(n_groups as f64) as usize;
                (g, s)
            })
            .collect();
        by_group.sort_by_key(|&(g, _)| g);
        let used: Vec<usize> = {
            let mut u: Vec<usize> = by_group.iter().map(|&(g, _)| g).collect();
            u.dedup();
            u
        };
        // Each group's (channel, sample) pattern Σ e ⊗ tone, as one product per group:
        // [channels × n] · [n × samples], over its n scatterers.
        let mut patterns = vec![c32::new(0.0, 0.0); used.len() * row];
        let (mut gains, mut tones) = (Vec::new(), Vec::new());
        let mut rest = &by_group[..];
        for pattern in patterns.chunks_exact_mut(row) {
            let n = rest.partition_point(|&(g, _)| g == rest[0].0);
            let (group, after) = rest.split_at(n);
            rest = after;
            gains.clear();
            tones.clear();
            for &(_, s) in group {
                let per_slot = per_slot(s);
                for tx in 0..ntx {
                    for rx in 0..nrx {
                        let ph = per_slot * tx as f64 + element_phase(tx, rx, s.u, s.w);
                        let (sin, cos) = ph.sin_cos();
                        gains.push(c32::new(
                            (s.amplitude * cos) as f32,
                            (s.amplitude * sin) as f32,
                        ));
                    }
                }
                // Fast time: 2π·f(t)·τ with τ = 2R/c, sampled from the ADC start.
                let tau = 2.0 * s.range / C;
                let phase0 =
                    TAU * (cfg.start_hz + cfg.slope_hz_per_s * cfg.adc_start_s) * tau + s.phase;
                let dphi = TAU * cfg.beat_hz(s.range) / cfg.sample_rate;
                // A phasor recurrence in f64 instead of a sin/cos per sample (drift < 1e-12),
                // TONE_LANES samples a step so that the multiplications do not wait on
                // each other.
                let rot = Complex64::from_polar(1.0, dphi);
                let mut lanes = [Complex64::new(1.0, 0.0); TONE_LANES];
                for i in 1..TONE_LANES {
                    lanes[i] = lanes[i - 1] * rot;
                }
                let stride = lanes[TONE_LANES - 1] * rot;
                let mut z = Complex64::from_polar(1.0, phase0);
                let start = tones.len();
                tones.resize(start + ns, c32::new(0.0, 0.0));
                for block in tones[start..].chunks_mut(TONE_LANES) {
                    for (t, lane) in block.iter_mut().zip(&lanes) {
                        let v = z * lane;
                        *t = c32::new(v.re as f32, v.im as f32);
                    }
                    z *= stride;
                }
            }
            faer::linalg::matmul::matmul(
                MatMut::from_row_major_slice_mut(pattern, channels, ns),
                Accum::Replace,
                MatRef::from_row_major_slice(&gains, n, channels).transpose(),
                MatRef::from_row_major_slice(&tones, n, ns),
                c32::new(1.0, 0.0),
                Par::Seq,
            );
        }
        // Spread the groups over the loops: out[c, :] = Σ_g exp(j·g·step·c) · pattern_g.
        if used.is_empty() {
            out.fill(c32::new(0.0, 0.0));
        } else {
            let k = used.len();
            let doppler: Vec<c32> = (0..loops)
                .flat_map(|c| {
                    used.iter().map(move |&g| {
                        let ph = g as f64 * step * c as f64;
                        c32::new(ph.cos() as f32, ph.sin() as f32)
                    })
                })
                .collect();
            faer::linalg::matmul::matmul(
                MatMut::from_row_major_slice_mut(out, loops, row),
                Accum::Replace,
                MatRef::from_row_major_slice(&doppler, loops, k),
                MatRef::from_row_major_slice(&patterns, k, row),
                c32::new(1.0, 0.0),
                Par::Seq,
            );
        }
        quantize(out, noise, seed)
    }
}

/// Add thermal noise and round to int16 I/Q, counting clipped samples.
fn quantize(out: &mut [c32], noise: f64, seed: u64) -> FrameReport {
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    let mut report = FrameReport::default();
    let sigma = noise as f32;
    let mut q = |x: f32| {
        // Half away from zero, as f32::round, without its libm call (no SSE4.1 by default):
        // the cast truncates toward zero and saturates.
        let r = (x + 0.5f32.copysign(x)) as i32;
        if r.unsigned_abs() > i16::MAX as u32 {
            report.clipped += 1;
        }
        r.clamp(i16::MIN as i32, i16::MAX as i32) as f32
    };
    for z in out.iter_mut() {
        let (nr, ni): (f32, f32) = if sigma > 0.0 {
            (
                rng.sample::<f32, _>(StandardNormal) * sigma,
                rng.sample::<f32, _>(StandardNormal) * sigma,
            )
        } else {
            (0.0, 0.0)
        };
        *z = c32::new(q(z.re + nr), q(z.im + ni));
    }
    report
}

/// The int16 words a DCA1000 would deliver for `frame`: its lanes carry, per pair of
/// complex samples, Q0 Q1 I0 I1 (the inverse of `gradeflow_fft::iq_from_iiqq`).
pub fn to_iiqq(frame: &[c32], out: &mut [i16]) {
    assert_eq!(
        out.len(),
        frame.len() * 2,
        "two int16 words per complex sample"
    );
    for (pair, words) in frame.chunks_exact(2).zip(out.chunks_exact_mut(4)) {
        words[0] = pair[0].im as i16;
        words[1] = pair[1].im as i16;
        words[2] = pair[0].re as i16;
        words[3] = pair[1].re as i16;
    }
}
