//! Physics of the simulator, checked on synthesised frames with a direct DFT (independent
//! of the FFT node): targets peak in the expected range, Doppler and azimuth bins, targets
//! closer than the range resolution merge, and received power falls as R⁻⁴; multipath
//! ghosts appear behind walls and below the floor, clutter is fixed per building, and
//! buildings differ in gain and noise floor by what they drew.

use faer::c32;
use gradeflow_radar::clutter::{Clutter, DENSITY, RCS_DBSM, STANDOFF_M};
use gradeflow_radar::config::element_phase;
use gradeflow_radar::sim::{self, Scatterer, SimParams, Synthesizer, point_target};
use gradeflow_radar::{BuildingRadar, FmcwConfig, ghosts};
use gradeflow_scene::{Aabb, Building, Kind, Material, Object, Pose, Snapshot, Vec3};
use std::f64::consts::TAU;

const NS: usize = 256;
const LOOPS: usize = 64;

fn frame(targets: &[Scatterer]) -> Vec<c32> {
    let cfg = FmcwConfig::grt_indoor();
    let mut out = vec![c32::new(0.0, 0.0); LOOPS * 3 * 4 * NS];
    Synthesizer::new(cfg).synthesize(targets, 0.0, 1, &mut out);
    out
}

fn sample(f: &[c32], chirp: usize, tx: usize, rx: usize) -> &[c32] {
    &f[((chirp * 3 + tx) * 4 + rx) * NS..][..NS]
}

/// DFT of `x` at fractional bin `k` of an `n`-point transform.
fn dft_at(x: &[c32], k: f64, n: usize) -> (f64, f64) {
    x.iter().enumerate().fold((0.0, 0.0), |(re, im), (i, z)| {
        let ph = -TAU * k * i as f64 / n as f64;
        (
            re + z.re as f64 * ph.cos() - z.im as f64 * ph.sin(),
            im + z.re as f64 * ph.sin() + z.im as f64 * ph.cos(),
        )
    })
}

fn power(x: &[c32], k: f64, n: usize) -> f64 {
    let (re, im) = dft_at(x, k, n);
    re * re + im * im
}

fn range_spectrum(f: &[c32]) -> Vec<f64> {
    (0..NS)
        .map(|k| power(sample(f, 0, 0, 0), k as f64, NS))
        .collect()
}

fn argmax(v: &[f64]) -> usize {
    v.iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .unwrap()
        .0
}

fn target(range: f64, velocity: f64, az_deg: f64) -> Scatterer {
    let az = az_deg.to_radians();
    point_target(
        &SimParams::default(),
        range,
        az.sin(),
        0.0,
        1.0,
        velocity,
        0.3,
    )
}

#[test]
fn point_target_peaks_in_the_expected_range_bin() {
    let cfg = FmcwConfig::grt_indoor();
    for r in [1.0, 3.3, 7.77, 10.5] {
        let bin = argmax(&range_spectrum(&frame(&[target(r, 0.0, 0.0)])));
        let expected = r / cfg.range_resolution();
        assert!(
            (bin as f64 - expected).abs() <= 1.0,
            "range {r} m: bin {bin}, expected {expected:.1}"
        );
    }
}

#[test]
fn moving_target_peaks_in_the_expected_doppler_bin() {
    let cfg = FmcwConfig::grt_indoor();
    for v in [-0.9, -0.3, 0.0, 0.5, 1.1] {
        let f = frame(&[target(4.0, v, 0.0)]);
        let k = (4.0 / cfg.range_resolution()).round();
        // Range bin value per chirp, then a Doppler DFT with fftshift (bin 32 = zero speed).
        let slow: Vec<c32> = (0..LOOPS)
            .map(|c| {
                let (re, im) = dft_at(sample(&f, c, 0, 0), k, NS);
                c32::new(re as f32, im as f32)
            })
            .collect();
        let spec: Vec<f64> = (0..LOOPS)
            .map(|b| power(&slow, b as f64 - 32.0, LOOPS))
            .collect();
        let bin = argmax(&spec) as f64;
        let expected = 32.0 + v / cfg.velocity_resolution();
        assert!(
            (bin - expected).abs() <= 1.0,
            "speed {v} m/s: bin {bin}, expected {expected:.1}"
        );
    }
}

#[test]
fn static_target_peaks_in_the_expected_azimuth_bin() {
    let cfg = FmcwConfig::grt_indoor();
    let k = (5.0 / cfg.range_resolution()).round();
    for az in [-40.0f64, -15.0, 0.0, 20.0, 45.0] {
        let f = frame(&[target(5.0, 0.0, az)]);
        // Row 1 of the virtual array: TX1·RX1–4 at columns 0–3, TX3·RX1–4 at columns 4–7.
        let row: Vec<c32> = [
            (0, 0),
            (0, 1),
            (0, 2),
            (0, 3),
            (2, 0),
            (2, 1),
            (2, 2),
            (2, 3),
        ]
        .iter()
        .map(|&(tx, rx)| {
            let (re, im) = dft_at(sample(&f, 0, tx, rx), k, NS);
            c32::new(re as f32, im as f32)
        })
        .collect();
        // Zero-padded 64-point azimuth DFT with fftshift: bin 32 is boresight, right is up.
        let spec: Vec<f64> = (0..64).map(|b| power(&row, b as f64 - 32.0, 64)).collect();
        let bin = argmax(&spec) as f64;
        let expected = 32.0 + 64.0 * az.to_radians().sin() / 2.0;
        assert!(
            (bin - expected).abs() <= 1.0,
            "azimuth {az}°: bin {bin}, expected {expected:.1}"
        );
    }
}

/// Local maxima of the range spectrum within 6 dB of its peak.
fn peaks(spec: &[f64]) -> Vec<usize> {
    let max = spec.iter().cloned().fold(0.0, f64::max);
    (1..spec.len() - 1)
        .filter(|&i| spec[i] > spec[i - 1] && spec[i] >= spec[i + 1] && spec[i] > max / 4.0)
        .collect()
}

#[test]
fn targets_closer_than_the_range_resolution_merge_and_farther_ones_separate() {
    let cfg = FmcwConfig::grt_indoor();
    let dr = cfg.range_resolution();
    let close = frame(&[
        target(4.0, 0.0, 0.0),
        Scatterer {
            phase: 1.0,
            ..target(4.0 + 0.5 * dr, 0.0, 0.0)
        },
    ]);
    assert_eq!(
        peaks(&range_spectrum(&close)).len(),
        1,
        "half a bin apart must merge"
    );
    let apart = frame(&[
        target(4.0, 0.0, 0.0),
        Scatterer {
            phase: 1.0,
            ..target(4.0 + 3.0 * dr, 0.0, 0.0)
        },
    ]);
    assert_eq!(
        peaks(&range_spectrum(&apart)).len(),
        2,
        "three bins apart must separate"
    );
}

#[test]
fn received_power_falls_with_the_fourth_power_of_range() {
    let cfg = FmcwConfig::grt_indoor();
    let peak = |r: f64| {
        power(
            sample(&frame(&[target(r, 0.0, 0.0)]), 0, 0, 0),
            r / cfg.range_resolution(),
            NS,
        )
    };
    for (r1, r2) in [(2.0, 4.0), (1.5, 6.0)] {
        let ratio = peak(r1) / peak(r2);
        let expected = (r2 / r1).powi(4);
        assert!(
            (ratio / expected - 1.0).abs() < 0.05,
            "{r1} m vs {r2} m: ratio {ratio:.1}, expected {expected:.1}"
        );
    }
}

#[test]
fn frames_are_deterministic_and_noise_depends_on_the_seed() {
    let cfg = FmcwConfig::grt_indoor();
    let s = Synthesizer::new(cfg);
    let t = [target(3.0, 0.2, 10.0)];
    let run = |seed| {
        let mut out = vec![c32::new(0.0, 0.0); LOOPS * 3 * 4 * NS];
        s.synthesize(&t, 2.0, seed, &mut out);
        out
    };
    assert_eq!(run(5), run(5));
    assert_ne!(run(5), run(6));
    assert!(
        run(5)
            .iter()
            .all(|z| z.re.fract() == 0.0 && z.im.fract() == 0.0),
        "values are int16 counts"
    );
}

#[test]
fn iiqq_words_round_trip_through_the_dca1000_layout() {
    let f = frame(&[target(2.0, 0.1, 5.0)]);
    let mut words = vec![0i16; f.len() * 2];
    gradeflow_radar::sim::to_iiqq(&f, &mut words);
    let back = gradeflow_fft::iq_from_iiqq(&words).unwrap();
    assert_eq!(back, f);
}

/// Three multipath ghosts and three clutter scatterers of a building frame, the speeds put
/// on the Doppler grid (`on_grid` of a number of quarter bins) and the amplitudes raised to
/// hundreds of counts, so that every term weighs in the comparison.
fn second_bounce_and_clutter(cfg: &FmcwConfig, on_grid: &dyn Fn(f64) -> f64) -> Vec<Scatterer> {
    let building = Building::generate(1003);
    let radar = BuildingRadar::new(&building, &SimParams::default());
    let scene = building.snapshot(40, 10.0, cfg.max_range() as f32 + 1.0);
    let p = radar.params();
    let ghosts = ghosts::ghosts(&scene, &sim::patches(&scene, cfg, p), cfg, p);
    let clutter = radar.clutter().scatterers(&scene, cfg, p);
    assert!(
        ghosts.len() >= 3 && clutter.len() >= 3,
        "{} ghosts and {} clutter scatterers",
        ghosts.len(),
        clutter.len()
    );
    ghosts[..3]
        .iter()
        .chain(&clutter[..3])
        .enumerate()
        .map(|(i, s)| Scatterer {
            radial_velocity: on_grid(7.0 * i as f64 - 17.0),
            amplitude: 300.0 + 150.0 * i as f64,
            ..*s
        })
        .collect()
}

/// Every sample of a frame against the signal model evaluated directly, per scatterer and
/// sample: `a·exp(j(2π f τ + speckle + Doppler per slot · (loop·tx_count + tx) + element))`.
/// Speeds are put on the synthesiser's Doppler grid (a quarter bin), where it is exact.
/// Ghosts and clutter are more scatterers of the same model, so some are among them.
#[test]
fn every_sample_matches_the_signal_model_evaluated_directly() {
    let cfg = FmcwConfig::grt_indoor();
    let [loops, ntx, nrx, _] = cfg.frame_shape();
    let lambda = cfg.wavelength();
    // The speed whose phase advances by `quarter_bins` quarter Doppler bins per loop.
    let on_grid = |quarter_bins: f64| {
        quarter_bins * TAU / (4 * loops) as f64 * lambda / (TAU * 2.0 * cfg.slot_s() * ntx as f64)
    };
    let targets: Vec<Scatterer> = [
        (1.3, 0.0, 20.0, 0.1, 900.0),
        (2.7, 3.0, -35.0, -0.2, 1400.0),
        (2.71, 3.0, 10.0, 0.0, 700.0),
        (5.9, -7.0, 0.0, 0.3, 2500.0),
        (8.4, 41.0, 60.0, -0.1, 400.0),
    ]
    .iter()
    .enumerate()
    .map(|(i, &(range, quarter_bins, az_deg, w, amplitude))| {
        let az: f64 = f64::to_radians(az_deg);
        Scatterer {
            range,
            radial_velocity: on_grid(quarter_bins),
            u: az.sin() * (1.0f64 - w * w).sqrt(),
            w,
            amplitude,
            phase: 0.7 * i as f64,
        }
    })
    .chain(second_bounce_and_clutter(&cfg, &on_grid))
    .collect();
    let got = frame(&targets);
    let mut worst = 0.0f64;
    for c in 0..loops {
        for tx in 0..ntx {
            for rx in 0..nrx {
                for (k, z) in sample(&got, c, tx, rx).iter().enumerate() {
                    let (mut re, mut im) = (0.0f64, 0.0f64);
                    for s in &targets {
                        let t = k as f64 / cfg.sample_rate;
                        let tau = 2.0 * s.range / gradeflow_radar::config::C;
                        let fast =
                            TAU * (cfg.start_hz + cfg.slope_hz_per_s * (cfg.adc_start_s + t)) * tau;
                        let per_slot = TAU * 2.0 * s.radial_velocity * cfg.slot_s() / lambda;
                        let ph = fast
                            + s.phase
                            + per_slot * (c * ntx + tx) as f64
                            + element_phase(tx, rx, s.u, s.w);
                        re += s.amplitude * ph.cos();
                        im += s.amplitude * ph.sin();
                    }
                    let err = (z.re as f64 - re.round())
                        .abs()
                        .max((z.im as f64 - im.round()).abs());
                    worst = worst.max(err);
                }
            }
        }
    }
    // int16 rounding of a float32 sum of eleven terms: at most one count apart.
    assert!(worst <= 1.0, "largest difference {worst} counts");
}

// ---- Multipath ghosts, clutter and the per-building gain and noise floor ----

/// The rig at 1 m height, facing world +y, standing still: sensor x is world x.
fn still_rig() -> Pose {
    Pose {
        position: Vec3::new(0.0, 0.0, 1.0),
        yaw: std::f32::consts::FRAC_PI_2,
        velocity: Vec3::ZERO,
    }
}

fn object(kind: Kind, a: Vec3, b: Vec3, diffuse: f32, specular: f32, shininess: f32) -> Object {
    Object {
        aabb: Aabb::new(a, b),
        kind,
        material: Material {
            albedo: [0.5; 3],
            diffuse,
            specular,
            shininess,
        },
        velocity: Vec3::ZERO,
    }
}

/// A metal cabinet 40 cm across centred 0.5 m right of and 4 m ahead of the rig, at its height.
fn cabinet() -> Object {
    object(
        Kind::Furniture,
        Vec3::new(0.3, 3.8, 0.8),
        Vec3::new(0.7, 4.2, 1.2),
        0.3,
        0.9,
        60.0,
    )
}

/// A painted wall along the rig's walk, 1.5 m to its right (face at x = 1.5).
fn side_wall() -> Object {
    object(
        Kind::Wall,
        Vec3::new(1.5, -1.0, 0.0),
        Vec3::new(1.65, 12.0, 3.0),
        0.02,
        0.6,
        40.0,
    )
}

fn scene(objects: Vec<Object>) -> Snapshot {
    Snapshot::new(1, 0, 0.0, still_rig(), objects, 12.0)
}

/// Distance from the rig to the nearest and farthest points of a box.
fn range_span(b: Aabb, from: Vec3) -> (f64, f64) {
    let far = (b.min - from).abs().max((b.max - from).abs()).length();
    (b.distance(from) as f64, far as f64)
}

#[test]
fn a_target_beside_a_wall_has_a_ghost_behind_the_wall_at_its_mirror_images_range() {
    let cfg = FmcwConfig::grt_indoor();
    let p = SimParams::default();
    let s = scene(vec![side_wall(), cabinet()]);
    let patches = sim::patches(&s, &cfg, &p);
    let ghosts = ghosts::ghosts(&s, &patches, &cfg, &p);
    assert!(!ghosts.is_empty(), "no ghost of the cabinet in the wall");
    // The cabinet mirrored in the plane x = 1.5: x from 2.3 to 2.7.
    let image = Aabb::new(Vec3::new(2.3, 3.8, 0.8), Vec3::new(2.7, 4.2, 1.2));
    let (near, far) = range_span(image, still_rig().position);
    let strongest_direct = patches
        .iter()
        .filter(|h| h.object == 1)
        .map(|h| h.scatterer.amplitude)
        .fold(0.0, f64::max);
    for g in &ghosts {
        assert!(
            g.range >= near - 1e-3 && g.range <= far + 1e-3,
            "ghost at {:.3} m, the image spans {near:.3}-{far:.3} m",
            g.range
        );
        let at = still_rig().position
            + still_rig().to_world(Vec3::new(
                g.u as f32,
                (1.0 - g.u * g.u - g.w * g.w).sqrt() as f32,
                g.w as f32,
            )) * g.range as f32;
        assert!(
            at.x > 1.65,
            "ghost seen at {at}, not behind the wall (x > 1.65)"
        );
        // Two reflections off a wall of |Γ|² = 0.6 and a longer path: ≥ 4.4 dB weaker.
        assert!(g.amplitude <= 0.6 * strongest_direct * 1.001);
        assert_eq!(g.radial_velocity, 0.0, "nothing moves");
    }
    // In the frame: the range profile at the image's range rises well above the wall's own
    // returns there, and falls back without the cabinet.
    let bin = |r: f64| r / cfg.range_resolution();
    let ghost_bin = bin(ghosts[0].range).round();
    let profile = |objects: Vec<Object>| {
        let s = scene(objects);
        power(
            sample(&frame(&sim::scatterers(&s, &cfg, &p)), 0, 0, 0),
            ghost_bin,
            NS,
        )
    };
    let with = profile(vec![side_wall(), cabinet()]);
    let direct_only = power(
        sample(
            &frame(&patches.iter().map(|h| h.scatterer).collect::<Vec<_>>()),
            0,
            0,
            0,
        ),
        ghost_bin,
        NS,
    );
    let wall_only = profile(vec![side_wall()]);
    assert!(
        with > 10.0 * direct_only && with > 10.0 * wall_only,
        "ghost bin {ghost_bin}: {with:.3e} with the ghost, {direct_only:.3e} without it, {wall_only:.3e} the wall alone"
    );
}

#[test]
fn a_target_above_the_floor_has_a_ghost_below_it_and_none_without_a_mirror() {
    let cfg = FmcwConfig::grt_indoor();
    let p = SimParams::default();
    let floor = object(
        Kind::Floor,
        Vec3::new(-6.0, -1.0, -0.2),
        Vec3::new(6.0, 12.0, 0.0),
        0.03,
        0.4,
        30.0,
    );
    let s = scene(vec![floor, cabinet()]);
    let ghosts = ghosts::ghosts(&s, &sim::patches(&s, &cfg, &p), &cfg, &p);
    assert!(!ghosts.is_empty(), "no ghost of the cabinet in the floor");
    let image = Aabb::new(Vec3::new(0.3, 3.8, -1.2), Vec3::new(0.7, 4.2, -0.8));
    let (near, far) = range_span(image, still_rig().position);
    for g in &ghosts {
        assert!(g.range >= near - 1e-3 && g.range <= far + 1e-3);
        // Below the floor: 1 m down from the rig at least 0.8 m farther down.
        assert!(
            g.w * g.range < -1.8 + 1e-3,
            "ghost at elevation {:.3} m",
            g.w * g.range
        );
    }
    let alone = scene(vec![cabinet()]);
    assert!(ghosts::ghosts(&alone, &sim::patches(&alone, &cfg, &p), &cfg, &p).is_empty());
}

#[test]
fn clutter_is_fixed_per_building_near_its_surfaces_and_shows_in_the_range_profile() {
    let cfg = FmcwConfig::grt_indoor();
    let (a, b) = (Building::generate(3), Building::generate(4));
    let clutter = Clutter::generate(&a);
    assert!(clutter == Clutter::generate(&a), "same seed, same clutter");
    assert!(
        clutter != Clutter::generate(&b),
        "another building, other clutter"
    );
    let mut same_plan_other_seed = a.clone();
    same_plan_other_seed.seed = 99;
    // (Compared without printing: the clutter is hundreds of points.)
    assert!(
        clutter != Clutter::generate(&same_plan_other_seed),
        "the seed, not only the plan, draws the clutter"
    );
    // As many as the surface area says, each just off a wall, the floor or the ceiling.
    let surfaces: Vec<Aabb> = a
        .objects
        .iter()
        .filter(|o| matches!(o.kind, Kind::Wall | Kind::Floor | Kind::Ceiling))
        .map(|o| o.aabb)
        .collect();
    // Each face's count is its expected count rounded up or down.
    let faces_and_area = a.objects.iter().fold((0.0, 0.0), |(n, area), o| {
        let e = o.aabb.max - o.aabb.min;
        match o.kind {
            Kind::Floor | Kind::Ceiling => (n + 1.0, area + (e.x * e.y) as f64),
            Kind::Wall => (n + 2.0, area + 2.0 * (e.x.max(e.y) * e.z) as f64),
            _ => (n, area),
        }
    });
    let expected = faces_and_area.1 * DENSITY;
    assert!(
        (clutter.points.len() as f64 - expected).abs() < faces_and_area.0,
        "{} clutter points, {expected:.0} expected",
        clutter.points.len()
    );
    for c in &clutter.points {
        let off = |s: &Aabb| s.distance(c.at);
        assert!(
            surfaces
                .iter()
                .any(|s| off(s) >= STANDOFF_M.0 - 1e-4 && off(s) <= STANDOFF_M.1 + 1e-4),
            "{:?} is not {}-{} m off any surface",
            c.at,
            STANDOFF_M.0,
            STANDOFF_M.1
        );
        let dbsm = 10.0 * c.rcs.log10();
        assert!(dbsm >= RCS_DBSM.0 - 1e-9 && dbsm <= RCS_DBSM.1 + 1e-9);
    }
    // Seen from the rig: some, not all of those in range (walls hide the rest).
    let p = SimParams::default();
    let scene = a.snapshot(30, 10.0, cfg.max_range() as f32 + 1.0);
    let seen = clutter.scatterers(&scene, &cfg, &p);
    let in_range = clutter
        .points
        .iter()
        .filter(|c| (c.at - scene.pose.position).length() < cfg.max_range() as f32 * 0.98)
        .count();
    assert!(
        !seen.is_empty() && seen.len() < in_range,
        "{} seen of {in_range} in range",
        seen.len()
    );
    // Synthesised alone, the strongest is a peak of the range profile.
    let strongest = seen
        .iter()
        .max_by(|x, y| x.amplitude.total_cmp(&y.amplitude))
        .unwrap();
    let spec = range_spectrum(&frame(&seen));
    let k = (strongest.range / cfg.range_resolution()).round() as usize;
    let max = spec.iter().cloned().fold(0.0, f64::max);
    assert!(
        spec[k - 1..=k + 1].iter().any(|&v| v > max / 4.0),
        "no peak at the strongest clutter's {:.2} m",
        strongest.range
    );
}

#[test]
fn two_buildings_differ_in_noise_floor_and_gain_by_the_drawn_amounts() {
    let cfg = FmcwConfig::grt_indoor();
    // Loud nominal noise, so that int16 rounding (1/12 count²) is negligible.
    let nominal = SimParams {
        noise: 40.0,
        ..SimParams::default()
    };
    let (a, b) = (Building::generate(1000), Building::generate(1001));
    let (ra, rb) = (
        BuildingRadar::new(&a, &nominal),
        BuildingRadar::new(&b, &nominal),
    );
    let (va, vb) = (ra.variation(), rb.variation());
    assert!(
        (va.noise_db - vb.noise_db).abs() > 1.0 && (va.gain_db - vb.gain_db).abs() > 1.0,
        "pick two buildings whose draws differ: {va:?} {vb:?}"
    );
    let noise_power = |r: &BuildingRadar| {
        let mut out = vec![c32::new(0.0, 0.0); LOOPS * 3 * 4 * NS];
        Synthesizer::new(cfg.clone()).synthesize(&[], r.params().noise, 7, &mut out);
        out.iter().map(|z| z.norm_sqr() as f64).sum::<f64>() / out.len() as f64
    };
    let measured_db = 10.0 * (noise_power(&ra) / noise_power(&rb)).log10();
    assert!(
        (measured_db - (va.noise_db - vb.noise_db)).abs() < 0.1,
        "noise floors differ by {measured_db:.3} dB, drawn {:.3} dB",
        va.noise_db - vb.noise_db
    );
    // The same scene seen with either building's radar: every return scaled by the gain.
    let scene = a.snapshot(10, 10.0, cfg.max_range() as f32 + 1.0);
    let (sa, sb) = (
        sim::scatterers(&scene, &cfg, ra.params()),
        sim::scatterers(&scene, &cfg, rb.params()),
    );
    assert_eq!(sa.len(), sb.len());
    let expected = 10f64.powf((va.gain_db - vb.gain_db) / 20.0);
    for (x, y) in sa.iter().zip(&sb) {
        assert!((x.amplitude / y.amplitude / expected - 1.0).abs() < 1e-9);
    }
}
