//! The simulator's contracts: ideal pixels count log changes exactly, ground truth follows the closed-form
//! Fresnel physics, frames clip, static scenes give only noise, a seed fixes the output bytes, and the
//! presets produce DAVIS346-like event statistics.

use polfuse_io::format::aedat4::{Aedat4Writer, WriterOptions};
use polfuse_io::{EventBatch, Frame, Item, MosaicLayout, SensorGeometry, Stokes, Truth};
use polfuse_sim::aps::ApsConfig;
use polfuse_sim::dvs::{lin_log, DvsConfig, EventCause};
use polfuse_sim::physics::specular_dolp;
use polfuse_sim::scene::procedural::{Material, Object, ProceduralScene, Shape, Texture};
use polfuse_sim::scene::{Camera, Rect, Scene};
use polfuse_sim::{preset, SimConfig, Simulator, PRESETS};

const G: SensorGeometry = SensorGeometry { width: 64, height: 48 };

fn run(scene: &dyn Scene, cfg: SimConfig, end_us: i64) -> (EventBatch, Vec<Frame>, Vec<Truth>) {
    let mut sim = Simulator::new(scene, cfg).unwrap();
    let (mut ev, mut fr, mut tr) = (EventBatch::new(), Vec::new(), Vec::new());
    sim.run(end_us, &mut |i| {
        match i {
            Item::Events(b) => ev.extend_from(&b),
            Item::Frame(f) => fr.push(f),
            Item::Truth(t) => tr.push(t),
        }
        Ok(())
    })
    .unwrap();
    (ev, fr, tr)
}

/// Brightness growing or shrinking exponentially at a per-column rate: Δ ln I = k(x)·t exactly.
struct Ramp;

impl Ramp {
    fn intensity(x: f64, y: f64, t: f64) -> f64 {
        // The rate varies with x and y, so pixels cross their thresholds at different times.
        let k = (x / 64.0 - 0.5) * 3.0 + 0.7 * y / 48.0;
        (0.3 + 0.2 * (y / 48.0)) * (k * t).exp()
    }
}

impl Scene for Ramp {
    fn stokes(&self, x: f64, y: f64, t: f64) -> Stokes {
        Stokes::from_polarization(Self::intensity(x, y, t), 0.4, 0.3)
    }
    fn changing(&self, _: f64, _: f64) -> Option<Vec<Rect>> {
        Some(vec![Rect {
            x0: 0.0,
            y0: 0.0,
            x1: 64.0,
            y1: 48.0,
        }])
    }
    fn max_speed(&self, _: f64) -> f64 {
        0.0
    }
}

fn ideal(threshold: f64) -> SimConfig {
    SimConfig {
        geometry: G,
        dvs: DvsConfig::ideal(threshold),
        aps: ApsConfig {
            noiseless: true,
            ..ApsConfig::default()
        },
        ..SimConfig::default()
    }
}

#[test]
fn ideal_pixels_count_log_change_within_one_event() {
    count_log_change(0.0);
}

/// With a log offset o the pixels count the change of ln(I + o) (dark current), still within one event.
#[test]
fn ideal_pixels_with_a_log_offset_count_the_change_of_its_log() {
    count_log_change(15.0);
}

fn count_log_change(offset: f64) {
    let th = 0.2;
    let mut cfg = ideal(th);
    cfg.dvs.log_offset_dn = offset;
    let (ev, _, _) = run(&Ramp, cfg.clone(), 1_000_000);
    let mut net = vec![0i64; G.pixels()];
    for e in ev.iter() {
        net[e.y as usize * 64 + e.x as usize] += if e.polarity { 1 } else { -1 };
    }
    let (mut checked, mut plain_misses) = (0, 0);
    for y in 0..48u16 {
        for x in 0..64u16 {
            let a = cfg.mosaic.angle_at(x, y).unwrap().radians();
            let irr = |t: f64| {
                Stokes::from_polarization(Ramp::intensity(x as f64 + 0.5, y as f64 + 0.5, t), 0.4, 0.3)
                    .through_polarizer(a)
                    * 255.0
            };
            let (i0, i1) = (irr(0.0) + offset, irr(1.0) + offset);
            if i0.min(i1) <= 20.0 {
                continue; // below the lin-log knee the log law does not hold
            }
            let want = (lin_log(i1) - lin_log(i0)) / th;
            let got = net[y as usize * 64 + x as usize] as f64;
            assert!(
                (got - want).abs() <= 1.0,
                "pixel ({x}, {y}): {got} events for {want:.2} thresholds"
            );
            // What the log of I alone would have predicted.
            let plain = (lin_log(i1 - offset) - lin_log(i0 - offset)) / th;
            plain_misses += usize::from((got - plain).abs() > 1.0);
            checked += 1;
        }
    }
    assert!(checked > 1000, "{checked}");
    if offset > 0.0 {
        assert!(
            plain_misses * 10 > checked,
            "the offset changed {plain_misses} of {checked} pixels' counts"
        );
    }
    // Per-pixel interpolated timestamps: far more distinct times than sampling steps.
    let mut ts = ev.t.clone();
    ts.dedup();
    assert!(ts.len() > ev.len() / 4, "{} distinct of {}", ts.len(), ev.len());
}

fn window_scene(incidence: f64) -> ProceduralScene {
    ProceduralScene {
        background: Texture::new(0.2, 0.0, 20.0, 1),
        background_dolp: 0.0,
        glare: None,
        sky: None,
        road: None,
        objects: vec![Object {
            shape: Shape::Rect {
                half_w: 40.0,
                half_h: 30.0,
            },
            material: Material::Window {
                interior: 0.0,
                sky: 1.0,
                n: 1.5,
                incidence,
                normal_azimuth: 0.3,
            },
            pos0: (32.0, 24.0),
            velocity: (0.0, 0.0),
            growth: 0.0,
        }],
        camera: Camera::default(),
        size: (64.0, 48.0),
    }
}

#[test]
fn ground_truth_matches_closed_form_fresnel() {
    for deg in [20.0f64, 45.0, 56.31, 70.0] {
        let theta = deg.to_radians();
        let scene = window_scene(theta);
        let gt = polfuse_sim::truth::ground_truth(&scene, G, 0);
        let want = specular_dolp(theta, 1.5);
        assert!(
            (gt.dolp[100] as f64 - want).abs() < 1e-5,
            "{deg}°: {} vs {want}",
            gt.dolp[100]
        );
        // AoLP perpendicular to the plane of incidence: normal azimuth + 90°, folded to (−90°, 90°].
        let aolp = 0.3 + std::f64::consts::FRAC_PI_2 - std::f64::consts::PI;
        assert!((gt.aolp[100] as f64 - aolp).abs() < 1e-5, "{}", gt.aolp[100]);
    }
}

#[test]
fn frames_clip_where_the_scene_exceeds_the_range() {
    let g = SensorGeometry::DAVIS346;
    let p = preset("hdr", 0, g).unwrap();
    let cfg = SimConfig {
        aps: p.aps,
        dvs: p.dvs,
        ..SimConfig::default()
    };
    let (_, frames, truth) = run(p.scene.as_ref(), cfg, 25_000);
    let f = &frames[0];
    let max = f.max_value();
    // The right half is glare at 30x full scale: clipped; the dark bottom-left corner is near the floor.
    let right = (0..260)
        .flat_map(|y| (200..346).map(move |x| (x, y)))
        .filter(|&(x, y)| f.at(x, y) == max)
        .count();
    assert!(right > 140 * 250, "clipped pixels: {right}");
    let dark: f64 = (200..260)
        .flat_map(|y| (0..40).map(move |x| (x, y)))
        .map(|(x, y)| f.at(x, y) as f64)
        .sum::<f64>()
        / 2400.0;
    assert!(dark < 12.0, "dark mean {dark} DN of 1023");
    // The frame-only DoLP collapses where clipped, while the truth keeps it (the bright polarizer at
    // (0.8 W, 0.7 H) sits in the glare).
    let unit = f.to_unit_f32();
    let pf = polfuse_io::PolarizationImage::from_mosaic(&unit, g, MosaicLayout::E2P, polfuse_io::StokesConvention::E2p)
        .unwrap();
    let (u, v) = ((0.8 * 346.0 / 2.0 - 3.0) as usize, (0.7 * 260.0 / 2.0) as usize);
    let i = v * 173 + u;
    assert!(truth[0].image.dolp[i] > 0.5, "truth DoLP {}", truth[0].image.dolp[i]);
    assert!(truth[0].image.intensity[i] > 1.0);
    assert_eq!(pf.dolp[i], 0.0);
}

#[test]
fn a_static_scene_gives_only_noise_events() {
    let scene = window_scene(0.8);
    let (ev, _, _) = run(&scene, ideal(0.2), 500_000);
    assert!(ev.is_empty(), "{} events without noise", ev.len());
    let mut cfg = ideal(0.2);
    cfg.dvs.shot_noise_hz = 2.0;
    let (ev, _, _) = run(&scene, cfg, 500_000);
    let expected = 2.0 * 0.5 * G.pixels() as f64;
    assert!(
        (ev.len() as f64 - expected).abs() < 4.0 * expected.sqrt() + 1.0,
        "{} vs {expected}",
        ev.len()
    );
    assert!((ev.on_count() as f64 / ev.len() as f64 - 0.5).abs() < 0.1);
}

/// Events and their causes, as [`Simulator::run_labelled`] hands them.
fn run_labelled(scene: &dyn Scene, cfg: SimConfig, end_us: i64) -> (EventBatch, Vec<EventCause>) {
    let mut sim = Simulator::new(scene, cfg).unwrap();
    let (mut ev, mut causes) = (EventBatch::new(), Vec::new());
    sim.run_labelled(end_us, &mut |i, c| {
        if let Item::Events(b) = i {
            assert_eq!(b.len(), c.len(), "a cause per event");
            ev.extend_from(&b);
            causes.extend_from_slice(c);
        }
        Ok(())
    })
    .unwrap();
    (ev, causes)
}

fn count(causes: &[EventCause], c: EventCause) -> usize {
    causes.iter().filter(|&&x| x == c).count()
}

#[test]
fn every_event_says_what_made_it() {
    // Still: shot noise, leak and hot pixels only, each labelled as what made it.
    let scene = window_scene(0.8);
    let mut cfg = ideal(0.2);
    cfg.dvs.shot_noise_hz = 2.0;
    cfg.dvs.leak_hz = 4.0;
    cfg.dvs.hot_pixel_fraction = 0.01;
    cfg.dvs.hot_pixel_hz = 50.0;
    let (ev, causes) = run_labelled(&scene, cfg.clone(), 500_000);
    assert_eq!(count(&causes, EventCause::Signal), 0, "a still scene made signal");
    let px = G.pixels() as f64;
    let shots = count(&causes, EventCause::Shot) as f64;
    assert!(
        (shots - 2.0 * 0.5 * px).abs() < 4.0 * (px).sqrt(),
        "{shots} shot events"
    );
    // Leak at 4 Hz lowers the reference by one threshold every 0.25 s: two ON events per pixel in
    // 0.5 s (the pixels' rates spread by 10^(0.1·N(0, 1))).
    let leaks = count(&causes, EventCause::Leak) as f64;
    assert!(
        leaks > 1.5 * px && leaks < 2.5 * px,
        "{leaks} leak events for {px} pixels"
    );
    let hot = count(&causes, EventCause::Hot) as f64;
    let want = (0.01 * px).round() * 50.0 * 0.5;
    assert!(
        (hot - want).abs() < 5.0 * want.sqrt(),
        "{hot} hot events, {want} expected"
    );
    for (i, c) in causes.iter().enumerate() {
        if matches!(c, EventCause::Leak | EventCause::Hot) {
            assert!(ev.polarity[i], "a {} event is ON", c.name());
        }
    }
    // The labels do not change the events.
    let (plain, _, _) = run(&scene, cfg, 500_000);
    assert_eq!(plain, ev);
    // Moving, without noise: every event is signal.
    let (ev, causes) = run_labelled(&Ramp, ideal(0.2), 300_000);
    assert!(ev.len() > 1000);
    assert_eq!(count(&causes, EventCause::Signal), ev.len());
    for c in EventCause::ALL {
        assert_eq!(EventCause::from_code(c as u8), Some(c));
    }
    assert_eq!(EventCause::from_code(4), None);
}

fn write(name: &str, seed: u64, dir: &std::path::Path) -> Vec<u8> {
    let p = preset(name, seed, G).unwrap();
    let cfg = SimConfig {
        geometry: G,
        dvs: p.dvs,
        aps: p.aps,
        seed,
        ..SimConfig::default()
    };
    let path = dir.join(format!("{name}-{seed}.aedat4"));
    let mut w = Aedat4Writer::create(&path, G, WriterOptions::default()).unwrap();
    let mut sim = Simulator::new(p.scene.as_ref(), cfg).unwrap();
    sim.run(200_000, &mut |i| {
        match &i {
            Item::Events(b) => w.write_events(b).unwrap(),
            Item::Frame(f) => w.write_frame(f).unwrap(),
            Item::Truth(_) => {}
        }
        Ok(())
    })
    .unwrap();
    w.finish().unwrap();
    std::fs::read(path).unwrap()
}

#[test]
fn the_same_seed_gives_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let a = write("polarized-objects", 7, dir.path());
    let b = write("polarized-objects", 7, dir.path());
    assert_eq!(a, b);
    let c = write("polarized-objects", 8, dir.path());
    assert_ne!(a, c);
}

#[test]
fn presets_have_davis346_like_statistics() {
    for (name, _) in PRESETS {
        let g = SensorGeometry::DAVIS346;
        let p = preset(name, 1, g).unwrap();
        let cfg = SimConfig {
            dvs: p.dvs,
            aps: p.aps,
            seed: 1,
            ..SimConfig::default()
        };
        let (ev, frames, truth) = run(p.scene.as_ref(), cfg, 300_000);
        let rate = ev.len() as f64 / 0.3;
        // Frames at 20, 60, ..., 300 ms: mid-exposures up to and including the end.
        assert_eq!(frames.len(), 8, "{name}");
        assert_eq!(truth.len(), 8, "{name}");
        assert!(ev.is_time_ordered());
        if *name == "static" {
            assert!(rate < 1e4, "{name}: {rate} ev/s from noise only");
            continue;
        }
        assert!((1e4..1e7).contains(&rate), "{name}: {rate} ev/s");
        let on = ev.on_count() as f64 / ev.len() as f64;
        assert!((0.2..0.8).contains(&on), "{name}: ON fraction {on}");
        let mut ch = [0usize; 4];
        for e in ev.iter() {
            ch[MosaicLayout::E2P.angle_at(e.x, e.y).unwrap().channel()] += 1;
        }
        // Short windows of rotating polarizers favour some channels (physics); none may be degenerate.
        for c in ch {
            let f = c as f64 / ev.len() as f64;
            assert!((0.02..0.6).contains(&f), "{name}: channel balance {ch:?}");
        }
    }
}

#[test]
fn image_based_scene_from_a_real_mosaic() {
    let Some(f) = polfuse_io::testing::shared_fixtures(env!("CARGO_MANIFEST_DIR")) else {
        return;
    };
    let p = f.join("polarization/carps_IMX250MZR.png");
    let g = SensorGeometry::DAVIS346;
    let pr = preset(&format!("image:{}", p.display()), 0, g).unwrap();
    let gt = polfuse_sim::truth::ground_truth(pr.scene.as_ref(), g, 0);
    let mut d = gt.dolp.clone();
    d.sort_by(|a, b| a.total_cmp(b));
    let median = d[d.len() / 2];
    assert!(median > 0.3, "carps are strongly polarized (median DoLP {median})");
    // The camera rolls at 0.05 rad/s: AoLP of a texel turns by −2·0.05·t in Stokes space (−0.05·t in angle).
    let cfg = SimConfig {
        dvs: pr.dvs,
        aps: pr.aps,
        ..SimConfig::default()
    };
    let (ev, frames, _) = run(pr.scene.as_ref(), cfg, 100_000);
    assert!(!ev.is_empty());
    assert_eq!(frames.len(), 3);
}

#[test]
fn wet_road_glare_is_horizontally_polarized_and_objects_move_in_depth() {
    let g = SensorGeometry::DAVIS346;
    let p = preset("mixed", 3, g).unwrap();
    let gt = polfuse_sim::truth::ground_truth(p.scene.as_ref(), g, 0);
    // Bottom-left corner of the road (no car there at t = 0 for this seed is not guaranteed: use the
    // median over a bottom band): the glare's AoLP is near 0 (horizontal) and its DoLP clearly above
    // the unpolarized asphalt's.
    let (w, h) = g.macro_size();
    let band: Vec<usize> = (h - 8..h).flat_map(|v| (0..w).map(move |u| v * w + u)).collect();
    let mut d: Vec<f32> = band.iter().map(|&i| gt.dolp[i]).collect();
    d.sort_by(|a, b| a.total_cmp(b));
    assert!(d[d.len() / 2] > 0.05, "road DoLP median {}", d[d.len() / 2]);
    let horizontal = band.iter().filter(|&&i| gt.aolp[i].abs() < 0.1).count();
    assert!(
        horizontal > band.len() / 2,
        "{horizontal} of {} road macro-pixels horizontal",
        band.len()
    );
    // An approaching sphere grows: its polarized area increases over time.
    let p = preset("polarized-objects", 0, g).unwrap();
    let area = |t: i64| {
        polfuse_sim::truth::ground_truth(p.scene.as_ref(), g, t)
            .dolp
            .iter()
            .filter(|&&d| d > 0.1)
            .count()
    };
    assert!(area(1_000_000) > area(0), "{} vs {}", area(1_000_000), area(0));
}

#[test]
fn car_bodies_are_polarized_dielectrics() {
    let scene = ProceduralScene {
        background: Texture::new(0.2, 0.0, 20.0, 1),
        background_dolp: 0.0,
        glare: None,
        sky: None,
        road: None,
        objects: vec![Object::new(
            Shape::Rect {
                half_w: 30.0,
                half_h: 20.0,
            },
            Material::Sphere {
                intensity: 0.4,
                n: 1.5,
                specular: 0.8,
            },
            (32.0, 24.0),
            (0.0, 0.0),
        )],
        camera: Camera::default(),
        size: (64.0, 48.0),
    };
    let gt = polfuse_sim::truth::ground_truth(&scene, G, 0);
    // Near the top and bottom edges of the body the surface is steep: clearly polarized; at the middle not.
    assert!(gt.dolp[3 * 32 + 16] > 0.1, "edge DoLP {}", gt.dolp[3 * 32 + 16]);
    assert!(gt.dolp[12 * 32 + 16] < 0.05, "centre DoLP {}", gt.dolp[12 * 32 + 16]);
}

#[test]
fn static_then_move_is_still_then_fast() {
    let g = SensorGeometry::DAVIS346;
    let p = preset("static-then-move", 2, g).unwrap();
    let (ev, frames, truth) = run(p.scene.as_ref(), p.sim_config(2), 1_700_000);
    let rate =
        |t0: i64, t1: i64| ev.t.iter().filter(|&&t| t >= t0 && t < t1).count() as f64 / ((t1 - t0) as f64 * 1e-6);
    // Still: 0.5 Hz of noise per pixel (about 45,000 events per second), nothing else.
    let still = rate(0, 1_450_000);
    assert!((2e4..8e4).contains(&still), "{still} events/s while still");
    // Then a pan of 300 px/s with roll: many times more.
    let moving = rate(1_520_000, 1_700_000);
    assert!(moving > 20.0 * still, "{moving} events/s moving against {still} still");
    // The truth does not change while still, and does once the camera moves.
    let at = |t: i64| truth.iter().find(|x| x.timestamp_us >= t).unwrap();
    assert_eq!(at(100_000).image, at(1_400_000).image);
    assert_ne!(at(1_400_000).image, at(1_650_000).image);
    assert!(frames.len() >= 40);
}
