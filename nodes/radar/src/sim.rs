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
//! times finer than a Doppler bin), each group's (TX, RX, sample) pattern is accumulated,
//! and one complex matrix product (faer) spreads the groups over the chirps.

use crate::config::{C, FmcwConfig, element_phase};
use faer::{Accum, MatMut, MatRef, Par, c32};
use gradeflow_scene::{Ray, Snapshot, Vec3};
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

/// Cheap deterministic hash → phase in [0, 2π), so a patch keeps its speckle phase.
fn hash_phase(parts: [u64; 4]) -> f64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for p in parts {
        h ^= p;
        h = h.wrapping_mul(0x0000_0100_0000_01B3).rotate_left(29);
    }
    (h >> 11) as f64 / (1u64 << 53) as f64 * TAU
}

/// Scatterers seen by the radar in `scene`: one per ray of the field-of-view grid that
/// hits a surface within the unambiguous range.
pub fn scatterers(scene: &Snapshot, cfg: &FmcwConfig, p: &SimParams) -> Vec<Scatterer> {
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
            out.push(point_target(
                p,
                range,
                u,
                w,
                rcs,
                rel_velocity.dot(ray.dir) as f64,
                phase,
            ));
        }
    }
    out
}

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
        // Doppler groups: phase advance per loop quantised to 1/oversample of a bin.
        let n_groups = loops * self.oversample;
        let step = TAU / n_groups as f64;
        let mut groups: Vec<Option<Vec<c32>>> = vec![None; n_groups];
        let mut tone = vec![c32::new(0.0, 0.0); ns];
        for s in scatterers {
            if s.amplitude <= 0.0 || s.range <= 0.0 {
                continue;
            }
            // Phase per TX slot from radial motion; per loop it is `ntx` slots.
            let per_slot = TAU * 2.0 * s.radial_velocity * slot / lambda;
            let per_loop = per_slot * ntx as f64;
            let g = (per_loop / step).round().rem_euclid(n_groups as f64) as usize;
            let acc = groups[g].get_or_insert_with(|| vec![c32::new(0.0, 0.0); row]);
            // Fast time: 2π·f(t)·τ with τ = 2R/c, sampled from the ADC start.
            let tau = 2.0 * s.range / C;
            let phase0 =
                TAU * (cfg.start_hz + cfg.slope_hz_per_s * cfg.adc_start_s) * tau + s.phase;
            let dphi = TAU * cfg.beat_hz(s.range) / cfg.sample_rate;
            // A phasor recurrence in f64 instead of a sin/cos per sample (drift < 1e-12).
            let rot = Complex64::from_polar(1.0, dphi);
            let mut z = Complex64::from_polar(1.0, phase0);
            for t in tone.iter_mut() {
                *t = c32::new(z.re as f32, z.im as f32);
                z *= rot;
            }
            for tx in 0..ntx {
                for rx in 0..nrx {
                    let ph = per_slot * tx as f64 + element_phase(tx, rx, s.u, s.w);
                    let e = c32::new(
                        (s.amplitude * ph.cos()) as f32,
                        (s.amplitude * ph.sin()) as f32,
                    );
                    let dst = &mut acc[(tx * nrx + rx) * ns..][..ns];
                    for (d, t) in dst.iter_mut().zip(&tone) {
                        *d += e * t;
                    }
                }
            }
        }
        // Spread the groups over the loops: out[c, :] = Σ_g exp(j·g·step·c) · group_g.
        let used: Vec<(usize, &Vec<c32>)> = groups
            .iter()
            .enumerate()
            .filter_map(|(g, v)| v.as_ref().map(|v| (g, v)))
            .collect();
        out.fill(c32::new(0.0, 0.0));
        if !used.is_empty() {
            let k = used.len();
            let doppler: Vec<c32> = (0..loops)
                .flat_map(|c| {
                    used.iter().map(move |(g, _)| {
                        let ph = *g as f64 * step * c as f64;
                        c32::new(ph.cos() as f32, ph.sin() as f32)
                    })
                })
                .collect();
            let patterns: Vec<c32> = used.iter().flat_map(|(_, v)| v.iter().copied()).collect();
            let lhs = MatRef::from_row_major_slice(&doppler, loops, k);
            let rhs = MatRef::from_row_major_slice(&patterns, k, row);
            let dst = MatMut::from_row_major_slice_mut(out, loops, row);
            faer::linalg::matmul::matmul(
                dst,
                Accum::Replace,
                lhs,
                rhs,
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
        let r = x.round();
        if r.abs() > i16::MAX as f32 {
            report.clipped += 1;
        }
        r.clamp(i16::MIN as f32, i16::MAX as f32)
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
