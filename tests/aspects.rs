//! Aspect maps: component counts of the paper's robots and of non-cuspidal arms, connectivity
//! of IKS, and independent re-checks of every returned path.

use cuspidal::aspects::grid::GridMap;
use cuspidal::aspects::{
    AspectMap, AspectSettings, Component, Domain, Location, PathResult, PathSettings, PathStatus, Roadmap,
    Sampler,
};
use cuspidal::ik::{self, IkSettings, IkSolution, Target};
use cuspidal::kinematics;
use cuspidal::robot::{self, Robot};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use std::f64::consts::PI;

/// eps of the paper (m^3 for the 3R robots).
const EPS: f64 = 1e-3;

fn data(name: &str) -> Robot {
    robot::load(&format!("{}/tests/data/{name}.toml", env!("CARGO_MANIFEST_DIR"))).unwrap()
}

fn grid(r: &Robot, domain: Domain, res: usize, certified: bool) -> GridMap {
    GridMap::build(
        r,
        &AspectSettings { domain, eps: EPS, resolution: vec![res], certified, ..AspectSettings::default() },
    )
    .unwrap()
}

/// (components, with det J > 0, with det J < 0, non-wrapping ones).
fn counts(comps: &[Component]) -> (usize, usize, usize, usize) {
    let pos = comps.iter().filter(|c| c.sign > 0).count();
    let islands = comps.iter().filter(|c| c.wraps.iter().all(|w| !w)).count();
    (comps.len(), pos, comps.len() - pos, islands)
}

/// Independent dense re-check of a returned path: samples every 1e-3 rad (Euclidean, all
/// joints) along each segment; asserts `s det(D J) >= eps` everywhere, that the path starts at
/// `qa` and ends at `qb + 2 pi end_shift`. Returns the smallest `s det(D J)` seen.
fn recheck(r: &Robot, p: &PathResult, qa: &[f64], qb: &[f64], eps: f64) -> f64 {
    assert!(p.connected(), "{:?}: {}", p.status, p.reason);
    let w = &p.waypoints;
    assert!(!w.is_empty());
    let s = kinematics::scaled_det(r, qa).signum();
    for j in 0..qa.len() {
        assert!((w[0][j] - qa[j]).abs() < 1e-12, "path starts at qa");
        let end = qb[j] + 2.0 * PI * p.end_shift[j] as f64;
        assert!((w[w.len() - 1][j] - end).abs() < 1e-9, "path ends at qb + 2 pi k");
    }
    let mut min = f64::INFINITY;
    for seg in w.windows(2) {
        let len: f64 = seg[0].iter().zip(&seg[1]).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt();
        let steps = ((len / 1e-3).ceil() as usize).max(1);
        for i in 0..=steps {
            let t = i as f64 / steps as f64;
            let q: Vec<f64> = seg[0].iter().zip(&seg[1]).map(|(a, b)| a + t * (b - a)).collect();
            let f = s * kinematics::scaled_det(r, &q);
            assert!(f >= eps, "s det(DJ) = {f} < eps at t = {t} of a segment");
            min = min.min(f);
        }
    }
    if let Some(lb) = p.lower_bound {
        assert!(lb <= min + 1e-12, "proven lower bound {lb} above a sample {min}");
        assert!(lb >= eps);
    }
    min
}

fn iks(r: &Robot, p: Vector3<f64>) -> Vec<IkSolution> {
    ik::solve(r, &Target::Position(p), &IkSettings::default()).unwrap().solutions
}

#[test]
fn orth3r_torus_has_two_aspects_one_per_sign() {
    let r = robot::bundled("orth3r").unwrap();
    let m = grid(&r, Domain::Torus, 256, false);
    let (n, pos, neg, islands) = counts(&m.components());
    assert_eq!((n, pos, neg), (2, 1, 1));
    assert_eq!(islands, 0, "both aspects wrap around the torus");
}

#[test]
fn orth3r_four_iks_two_per_aspect_joined_by_verified_paths() {
    let r = robot::bundled("orth3r").unwrap();
    // (rho, z) = (1.3, 0) lies in the 4-IKS region (paper Fig. 1b).
    let sols = iks(&r, Vector3::new(1.3, 0.0, 0.0));
    assert_eq!(sols.len(), 4);
    for certified in [false, true] {
        let m = grid(&r, Domain::Torus, 256, certified);
        for sign in [1i8, -1] {
            let pair: Vec<&IkSolution> = sols.iter().filter(|s| s.sign == sign).collect();
            assert_eq!(pair.len(), 2, "two IKS with det J sign {sign}");
            let (a, b) = (&pair[0].q, &pair[1].q);
            let c = m.connected(a, b).unwrap();
            assert!(c.same_component, "{c:?}");
            let p = m.path(a, b, &PathSettings::default()).unwrap();
            let min = recheck(&r, &p, a, b, EPS);
            assert!(min >= EPS);
            if certified {
                assert!(p.proven, "certified map: the re-check is a proof");
            }
        }
    }
}

#[test]
fn nonorth3r_torus_has_four_aspects_with_encapsulated_islands() {
    let r = robot::bundled("nonorth3r").unwrap();
    let m = grid(&r, Domain::Torus, 256, false);
    let comps = m.components();
    let (n, pos, neg, islands) = counts(&comps);
    assert_eq!((n, pos, neg), (4, 3, 1));
    // Two singularity-encapsulated regions: components of one sign that do not wrap.
    assert_eq!(islands, 2);
    let island_signs: Vec<i8> = comps.iter().filter(|c| c.wraps.iter().all(|w| !w)).map(|c| c.sign).collect();
    assert!(island_signs.iter().all(|&s| s == island_signs[0]));
}

/// Inside the +-2 pi limits every box component is a piece of one torus aspect, and the pieces
/// of each aspect fill four times its torus volume (the box holds 2 x 2 periods); an island
/// appears at least four times.
#[test]
fn nonorth3r_limits_counts_follow_from_the_copies() {
    let r = robot::bundled("nonorth3r").unwrap();
    let torus = grid(&r, Domain::Torus, 256, false);
    let boxed = grid(&r, Domain::Limits, 512, false); // same spacing: 4 pi / 512 = 2 pi / 256
    let tc = torus.components();
    let bc = boxed.components();
    assert!(bc.len() > tc.len());
    let mut vol = vec![0.0; tc.len()];
    let mut pieces = vec![0usize; tc.len()];
    for c in &bc {
        let x = [c.representative[1], c.representative[2]];
        let t = torus.component_at(&x);
        assert_ne!(t, u32::MAX, "box component {} maps into a torus aspect", c.id);
        assert_eq!(tc[t as usize].sign, c.sign);
        vol[t as usize] += c.volume;
        pieces[t as usize] += 1;
    }
    for (t, c) in tc.iter().enumerate() {
        let rel = (vol[t] - 4.0 * c.volume).abs() / (4.0 * c.volume);
        assert!(rel < 0.01, "aspect {t}: box volume {} vs 4 x {}", vol[t], c.volume);
        if c.wraps.iter().all(|w| !w) {
            assert!(pieces[t] >= 4, "island {t} appears {} times", pieces[t]);
        } else {
            assert!(pieces[t] >= 2);
        }
    }
}

/// Paper Sec. II-C: a 4-IKS pose with one IKS inside an encapsulated region, connected to no
/// other IKS, while two others share an aspect.
#[test]
fn nonorth3r_encapsulated_iks_is_connected_to_no_other() {
    let r = robot::bundled("nonorth3r").unwrap();
    let sols = iks(&r, Vector3::new(0.25, 0.0, 0.0));
    assert_eq!(sols.len(), 4);
    for certified in [false, true] {
        let m = grid(&r, Domain::Torus, 256, certified);
        let comps = m.components();
        let loc: Vec<Location> = sols.iter().map(|s| m.locate(&s.q).unwrap()).collect();
        let ids: Vec<u32> = loc.iter().map(|l| l.component().expect("every IKS located")).collect();
        let inside: Vec<usize> =
            (0..4).filter(|&i| comps[ids[i] as usize].wraps.iter().all(|w| !w)).collect();
        assert_eq!(inside.len(), 1, "exactly one IKS in an island: {ids:?}");
        let e = inside[0];
        let ps = PathSettings::default();
        for i in 0..4 {
            if i == e {
                continue;
            }
            assert_ne!(ids[i], ids[e]);
            let p = m.path(&sols[e].q, &sols[i].q, &ps).unwrap();
            assert!(!p.connected());
        }
        // The two IKS of the negative aspect are connected (the robot is cuspidal).
        let neg: Vec<usize> = (0..4).filter(|&i| sols[i].sign < 0).collect();
        assert_eq!(neg.len(), 2);
        assert_eq!(ids[neg[0]], ids[neg[1]]);
        let p = m.path(&sols[neg[0]].q, &sols[neg[1]].q, &ps).unwrap();
        recheck(&r, &p, &sols[neg[0]].q, &sols[neg[1]].q, EPS);
    }
}

#[test]
fn counts_stable_from_256_to_1024_and_equal_in_certified_mode() {
    for (name, expect) in [("orth3r", (2, 1, 1, 0)), ("nonorth3r", (4, 3, 1, 2))] {
        let r = robot::bundled(name).unwrap();
        for res in [256, 512, 1024] {
            let c = counts(&grid(&r, Domain::Torus, res, false).components());
            assert_eq!(c, expect, "{name} grid at {res}");
        }
        for res in [256, 512] {
            let c = counts(&grid(&r, Domain::Torus, res, true).components());
            assert_eq!(c, expect, "{name} certified at {res}");
        }
    }
}

/// Singular curves that cross themselves (elbow lines q3 = 0, pi and the shoulder curve):
/// opposite quadrants of one sign must stay separate aspects. Both arms are non-cuspidal with 4
/// aspects; random poses never have two IKS in one aspect.
#[test]
fn self_crossing_singular_curves_do_not_leak() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    for name in ["puma3r", "elbow3r"] {
        let r = data(name);
        for (res, certified) in [(256, false), (1024, false), (256, true)] {
            let c = counts(&grid(&r, Domain::Torus, res, certified).components());
            assert_eq!((c.0, c.1, c.2), (4, 2, 2), "{name} at {res}, certified {certified}");
        }
        let m = grid(&r, Domain::Torus, 512, false);
        let mut checked = 0;
        for _ in 0..200 {
            let q: Vec<f64> = (0..3).map(|_| rng.random_range(-PI..PI)).collect();
            let sols = iks(&r, kinematics::fk(&r, &q).pos);
            let ids: Vec<u32> = sols.iter().filter_map(|s| m.locate(&s.q).unwrap().component()).collect();
            let mut sorted = ids.clone();
            sorted.sort_unstable();
            sorted.dedup();
            assert_eq!(sorted.len(), ids.len(), "{name}: two IKS share an aspect at q = {q:?}");
            checked += usize::from(ids.len() >= 2);
        }
        assert!(checked > 150, "{name}: {checked} poses with located IKS");
    }
}

/// Random pairs: a pair in different components is never reported connected, and every
/// returned path passes the independent dense re-check (grid and certified maps, both 3R
/// robots, torus and limits). Seed 5, 25 pairs per map.
#[test]
fn every_returned_path_is_rechecked_and_never_crosses_a_singularity() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let ps = PathSettings::default();
    for name in ["orth3r", "nonorth3r"] {
        let r = robot::bundled(name).unwrap();
        for (domain, certified) in [(Domain::Torus, false), (Domain::Torus, true), (Domain::Limits, false)] {
            let m = grid(&r, domain, 256, certified);
            let (mut connected, mut separate) = (0, 0);
            for _ in 0..25 {
                let span = if domain == Domain::Torus { PI } else { 2.0 * PI };
                let qa: Vec<f64> = (0..3).map(|_| rng.random_range(-span..span)).collect();
                let qb: Vec<f64> = (0..3).map(|_| rng.random_range(-span..span)).collect();
                let c = m.connected(&qa, &qb).unwrap();
                let p = m.path(&qa, &qb, &ps).unwrap();
                if !c.same_component {
                    assert!(!p.connected(), "different components reported connected");
                    separate += 1;
                    continue;
                }
                assert_ne!(p.status, PathStatus::RecheckFailed, "{}", p.reason);
                recheck(&r, &p, &qa, &qb, EPS);
                connected += 1;
                if domain == Domain::Limits {
                    assert!(p.waypoints.iter().all(|w| r.within_limits(w)));
                }
            }
            assert!(connected >= 3 && separate >= 3, "{name} {domain}: {connected} / {separate}");
        }
    }
}

/// The labels and components do not depend on the number of threads (slab decomposition).
#[test]
fn components_do_not_depend_on_the_thread_count() {
    let r = robot::bundled("nonorth3r").unwrap();
    let build = |threads: usize, certified: bool| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| grid(&r, Domain::Torus, 200, certified))
    };
    for certified in [false, true] {
        let a = build(1, certified).components();
        let b = build(3, certified).components();
        assert_eq!(a, b);
    }
}

/// CRX-10iA/L inside its joint limits: a 4D grid over q2..q5 (default-test resolutions 16 and
/// 20 per joint; the 48^4 run is in benches/grid.rs) has one major component per sign, holding
/// all but 0.1 % of the admissible volume. Coarse grids also show a few pockets of 5-11 nodes in
/// the cell layer at the q2 limit whose volume shrinks with the resolution (0.41, 0.12, 0.01
/// rad^4 at 16, 20, 32): slivers the grid does not resolve, not counted here.
#[test]
fn crx_limits_grid_components() {
    let r = robot::bundled("crx10ial").unwrap();
    for res in [16, 20] {
        let m = grid(&r, Domain::Limits, res, false);
        let axes: Vec<usize> = m.axes().iter().map(|a| a.joint).collect();
        assert_eq!(axes, vec![1, 2, 3, 4]);
        let comps = m.components();
        let total: f64 = comps.iter().map(|c| c.volume).sum();
        let major: Vec<&Component> = comps.iter().filter(|c| c.volume >= 1e-3 * total).collect();
        assert_eq!(major.len(), 2, "at {res}");
        assert_ne!(major[0].sign, major[1].sign);
        let vol: f64 = major.iter().map(|c| c.volume).sum();
        assert!(vol >= 0.999 * total);
    }
}

/// The paper shows the CRX is cuspidal even inside its joint limits: a pose with 8 or more IKS
/// (copies inside the limits included) with two IKS in one component joined by a verified path.
/// Needs the general 6R IK (`ik::solve` on a pose task). Seed 21, up to 400 random poses.
#[test]
fn crx_pose_with_two_iks_in_one_component_joined_by_a_verified_path() {
    let r = robot::bundled("crx10ial").unwrap();
    let m = grid(&r, Domain::Limits, 24, false);
    let ps = PathSettings::default();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
    let mut tried_8 = 0;
    for _ in 0..400 {
        let q: Vec<f64> = (0..6)
            .map(|j| {
                let (lo, hi) = r.sampling_range(j);
                rng.random_range(lo..hi)
            })
            .collect();
        let target = Target::from_q(&r, &q);
        let res = ik::solve(&r, &target, &IkSettings::default()).unwrap();
        let sols: Vec<IkSolution> =
            ik::with_copies(&r, &res.solutions).into_iter().filter(|s| s.within_limits).collect();
        if sols.len() < 8 {
            continue;
        }
        tried_8 += 1;
        let loc: Vec<Option<u32>> = sols.iter().map(|s| m.locate(&s.q).unwrap().component()).collect();
        for i in 0..sols.len() {
            for j in i + 1..sols.len() {
                if loc[i].is_none() || loc[i] != loc[j] {
                    continue;
                }
                let p = m.path(&sols[i].q, &sols[j].q, &ps).unwrap();
                if p.connected() {
                    recheck(&r, &p, &sols[i].q, &sols[j].q, EPS);
                    return;
                }
            }
        }
    }
    panic!("no 8-IKS pose with a verified connection found ({tried_8} poses with >= 8 IKS tried)");
}

/// The roadmap over all joints of the orthogonal 3R: its large components carry both signs,
/// and it joins the two negative IKS of the 4-IKS pose by a verified path (lazy edge checks).
#[test]
fn roadmap_joins_iks_of_one_aspect() {
    let r = robot::bundled("orth3r").unwrap();
    let s = AspectSettings {
        domain: Domain::Torus,
        eps: EPS,
        sampler: Sampler::Roadmap,
        roadmap_samples: 6000,
        roadmap_k: 14,
        seed: 3,
        ..AspectSettings::default()
    };
    let m = Roadmap::build(&r, &s).unwrap();
    let mut comps = m.components();
    comps.sort_by_key(|c| std::cmp::Reverse(c.nodes));
    let total: u64 = comps.iter().map(|c| c.nodes).sum();
    assert!(comps[0].nodes + comps[1].nodes > total * 9 / 10);
    assert_ne!(comps[0].sign, comps[1].sign);
    let sols = iks(&r, Vector3::new(1.3, 0.0, 0.0));
    let neg: Vec<&IkSolution> = sols.iter().filter(|s| s.sign < 0).collect();
    let p = m.path(&neg[0].q, &neg[1].q, &PathSettings::default()).unwrap();
    recheck(&r, &p, &neg[0].q, &neg[1].q, EPS);
    // Opposite signs are never connected.
    let pos: Vec<&IkSolution> = sols.iter().filter(|s| s.sign > 0).collect();
    let p = m.path(&neg[0].q, &pos[0].q, &PathSettings::default()).unwrap();
    assert!(!p.connected());
}

/// Issue 15 item 12: a grid above `max_nodes` is refused before allocating, with its shape, the
/// memory estimate and the settings to change; `max_nodes` itself is bounded.
#[test]
fn oversized_grids_are_refused_with_an_estimate() {
    let crx = robot::bundled("crx10ial").unwrap();
    let t0 = std::time::Instant::now();
    let s = AspectSettings { domain: Domain::Torus, resolution: vec![215], ..AspectSettings::default() };
    let Err(e) = GridMap::build(&crx, &s) else { panic!("a 215^4 grid was built") };
    let msg = e.to_string();
    assert!(matches!(e, cuspidal::aspects::AspectError::TooLarge { .. }), "{msg}");
    assert!(msg.contains("215 x 215 x 215 x 215") && msg.contains("GB"), "{msg}");
    assert!(msg.contains("--resolution") && msg.contains("max_nodes"), "{msg}");
    assert!(t0.elapsed().as_secs_f64() < 5.0);
    // max_nodes = 2^31 (a ~27 GB 6R grid) is not a valid setting
    let big = AspectSettings { max_nodes: 1 << 31, ..AspectSettings::default() };
    let e = big.validate(4).unwrap_err().to_string();
    assert!(e.contains("max_nodes") && e.contains("GB"), "{e}");
    AspectSettings { max_nodes: cuspidal::aspects::MAX_GRID_NODES, ..AspectSettings::default() }
        .validate(4)
        .unwrap();
    // certified mode: one subdivided cell of 8 levels on 4 axes is 2^32 subcells, refused before
    // labelling (it allocated 4 GB per uncertain cell)
    let cert = AspectSettings {
        domain: Domain::Torus,
        resolution: vec![4],
        certified: true,
        subdivision_levels: 8,
        ..AspectSettings::default()
    };
    let t0 = std::time::Instant::now();
    let Err(e) = GridMap::build(&crx, &cert) else { panic!("built") };
    assert!(e.to_string().contains("--levels"), "{e}");
    assert!(t0.elapsed().as_secs_f64() < 5.0);
    // a small max_nodes stops the certified labelling once the subcells exceed it
    let small = AspectSettings { resolution: vec![8], subdivision_levels: 2, max_nodes: 5000, ..cert };
    assert!(matches!(GridMap::build(&crx, &small), Err(cuspidal::aspects::AspectError::TooLarge { .. })));
    // the default max_nodes keeps the defaults and the certified CRX map at resolution 16
    assert!(AspectSettings::default().max_nodes >= 1 << 28);
}

/// Issue 15 item 12: roadmap sizes are bounded (`--samples 100000000` used 3.7 GB).
#[test]
fn roadmap_sizes_are_bounded() {
    let s = AspectSettings {
        sampler: Sampler::Roadmap,
        roadmap_samples: 100_000_000,
        ..AspectSettings::default()
    };
    let e = s.validate(6).unwrap_err().to_string();
    assert!(e.contains("roadmap_samples") && e.contains("--samples") && e.contains("GB"), "{e}");
    let s = AspectSettings { sampler: Sampler::Roadmap, roadmap_k: 100_000, ..AspectSettings::default() };
    assert!(s.validate(6).unwrap_err().to_string().contains("roadmap_k"));
    let ok = AspectSettings {
        sampler: Sampler::Roadmap,
        roadmap_samples: cuspidal::aspects::MAX_ROADMAP_SAMPLES,
        ..AspectSettings::default()
    };
    ok.validate(6).unwrap();
    let t0 = std::time::Instant::now();
    let (code, _, err) =
        crate::common::run_cli(&["aspects", "orth3r", "--roadmap", "--samples", "100000000"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("roadmap_samples"), "{err}");
    assert!(t0.elapsed().as_secs_f64() < 10.0);
}

/// Issue 15 item 18 / issue 14 item 6: the workspace section of a robot that is not a 3R
/// position robot says so (it said "grid too large ... 68719476736 nodes"); issue 15 item 12:
/// `--width` is bounded (20000 aborted), `--width 0` is refused (it was ignored).
#[test]
fn workspace_section_checks_the_robot_and_its_sizes_first() {
    use cuspidal::aspects::workspace;
    for name in ["ur10", "crx10ial"] {
        let r = robot::bundled(name).unwrap();
        let e = workspace::check_robot(&r).unwrap_err().to_string();
        assert!(e.contains("needs a 3R position robot") && e.contains("pose task"), "{e}");
        let e = workspace::workspace_section(&r, None, 64, 100).unwrap_err().to_string();
        assert!(e.contains("needs a 3R position robot"), "{e}");
        let png = std::env::temp_dir().join(format!("cuspidal_ws_{name}_{}.png", std::process::id()));
        let (code, _, err) = crate::common::run_cli(&["workspace", name, "--png", png.to_str().unwrap()]);
        assert_eq!(code, 2, "{err}");
        assert!(err.contains("needs a 3R position robot") && !err.contains("too large"), "{err}");
    }
    let r = robot::bundled("orth3r").unwrap();
    workspace::check_robot(&r).unwrap();
    for w in [0, 20000] {
        let e = workspace::check_sizes(256, w).unwrap_err().to_string();
        assert!(e.contains("width"), "{e}");
        let png = std::env::temp_dir().join(format!("cuspidal_ws_w{w}_{}.png", std::process::id()));
        let (code, _, err) = crate::common::run_cli(&[
            "workspace",
            "orth3r",
            "--png",
            png.to_str().unwrap(),
            "--width",
            &w.to_string(),
        ]);
        assert_eq!(code, 2, "{err}");
        assert!(err.contains("width"), "{err}");
    }
    assert!(workspace::check_sizes(100_000, 700).unwrap_err().to_string().contains("resolution"));
    // the section's buffers are estimated before they are allocated
    assert!(workspace::section_bytes(8192, 8192, 32, 4, 512) > workspace::MAX_SECTION_BYTES);
    let sec = workspace::workspace_section(&r, None, 32, 64).unwrap();
    assert_eq!(sec.nx, 64);
}

/// Issue 15 item 18: a `--q0` of the wrong length is reported as `--q0` (it said `--q`).
#[test]
fn connect_names_the_q0_flag() {
    let (code, _, err) = crate::common::run_cli(&["connect", "orth3r", "--q0", "1,2", "--same-pose"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--q0:") && err.contains("got 2 values"), "{err}");
}
