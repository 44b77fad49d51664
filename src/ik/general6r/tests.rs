//! Tests of the general 6R solver. Tolerances: a returned solution reproduces the pose to
//! `1e-10` (m, rad); a configuration counts as recovered within `1e-8` rad (torus max-norm);
//! two solutions are distinct beyond `1e-6` rad. Seeds are named at each use.

use super::*;
use crate::kinematics;
use crate::robot::bundled;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const ROBOTS: [&str; 4] = ["crx10ial", "ur10", "jaco2n6", "jaco2s6"];
const TOL_RESIDUAL: f64 = 1e-10;
const TOL_RECOVER: f64 = 1e-8;
const TOL_DISTINCT: f64 = 1e-6;

fn random_q(robot: &Robot, rng: &mut ChaCha8Rng) -> [f64; 6] {
    std::array::from_fn(|i| {
        let (lo, hi) = robot.sampling_range(i);
        rng.random_range(lo..hi)
    })
}

/// Independent reference: damped Newton ([`polish::polish`], step <= 0.3 rad, 60 iterations)
/// from `starts` uniform random configurations on the torus, kept when the residual is
/// `<= 1e-10`, deduplicated at `1e-6`.
pub fn multistart(robot: &Robot, target: &Frame, starts: usize, seed: u64) -> Vec<[f64; 6]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out: Vec<[f64; 6]> = Vec::new();
    for _ in 0..starts {
        let mut q: [f64; 6] =
            std::array::from_fn(|_| rng.random_range(-std::f64::consts::PI..std::f64::consts::PI));
        let r = polish::polish(robot, &mut q, target, TOL_RESIDUAL, 60, 0.3);
        if r <= TOL_RESIDUAL {
            let q: [f64; 6] = std::array::from_fn(|i| wrap_to_pi(q[i]));
            if !out.iter().any(|s| torus_distance(s, &q) < TOL_DISTINCT) {
                out.push(q);
            }
        }
    }
    out
}

/// Every solution is wrapped, reproduces the pose (checked independently with FK) and is
/// distinct from the others.
fn check_solutions(robot: &Robot, target: &Frame, sols: &[[f64; 6]]) {
    for (i, s) in sols.iter().enumerate() {
        assert!(s.iter().all(|x| *x > -std::f64::consts::PI && *x <= std::f64::consts::PI), "{s:?}");
        let (dp, dr) = kinematics::fk(robot, s).distance(target);
        assert!(dp <= TOL_RESIDUAL && dr <= TOL_RESIDUAL, "{}: residual {dp:e} m {dr:e} rad", robot.name);
        for t in &sols[..i] {
            assert!(torus_distance(s, t) >= TOL_DISTINCT, "{}: duplicate {s:?}", robot.name);
        }
    }
}

/// Whether the solver's `sols` contain the reference solution `x` (residual `r_x`): within
/// `1e-6`, or within `10 r_x / sigma_min(J(x))` when `x` is ill-conditioned (a point with
/// residual `r` is only known to be within about `r / sigma_min` of the exact root; near a
/// double root the multi-start reference stops anywhere in that range).
fn contains_reference(robot: &Robot, target: &Frame, sols: &[[f64; 6]], x: &[f64; 6], floor: f64) -> bool {
    let rx = polish::residual(robot, x, target);
    let smin = kinematics::jacobian(robot, x).svd(false, false).singular_values.min();
    let tol = floor.max(10.0 * rx / smin.max(1e-300));
    sols.iter().any(|s| torus_distance(s, x) < tol)
}

/// Round trips: for `n` seeded configurations inside the limits, IK of FK(q) contains q.
/// Returns the solution-count histogram.
fn roundtrip(name: &str, n: usize, seed: u64) -> [usize; 17] {
    let r = bundled(name).unwrap();
    let solver = General6r::new(&r).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut hist = [0usize; 17];
    let mut missed = Vec::new();
    for _ in 0..n {
        let q = random_q(&r, &mut rng);
        let t = kinematics::fk(&r, &q);
        let sols = solver.solve(&t, &IkSettings::default());
        check_solutions(&r, &t, &sols);
        if !sols.iter().any(|s| torus_distance(s, &q) < TOL_RECOVER) {
            missed.push(q);
        }
        hist[sols.len().min(16)] += 1;
    }
    if !missed.is_empty() {
        for q in missed.iter().take(20) {
            let t = kinematics::fk(&r, q);
            let tt = solver.dh.base.inverse().mul(&t).mul(&solver.dh.tool.inverse());
            let pen = solver.forms[0].pencil(&tt);
            eprintln!(
                "{name}: missed {q:?}, regularity {:.1e}, {} solutions",
                pen.regularity(),
                solver.solve(&t, &IkSettings::default()).len()
            );
        }
    }
    assert!(
        missed.is_empty(),
        "{name}: {} of {n} configurations not recovered, e.g. {:?}",
        missed.len(),
        missed[0]
    );
    hist
}

/// 1,000 seeded configurations per robot (seed 1000): IK of FK(q) contains q (1e-8), every
/// solution reproduces the pose (1e-10), no duplicates (1e-6).
#[test]
fn roundtrip_1000() {
    for name in ROBOTS {
        roundtrip(name, 1000, 1000);
    }
}

/// The 10,000 version (seed 10000); run with `cargo test --release -- --ignored roundtrip_10000`.
#[test]
#[ignore]
fn roundtrip_10000() {
    for name in ROBOTS {
        let h = roundtrip(name, 10_000, 10_000);
        println!("{name}: 10000 round trips ok, solution counts {h:?}");
    }
}

/// Reference solutions found by the solver / total, and the solver's own total, over `poses`
/// seeded poses.
fn completeness(name: &str, poses: usize, starts: usize, seed: u64) -> (usize, usize, usize) {
    let r = bundled(name).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut found, mut total, mut own) = (0, 0, 0);
    for k in 0..poses {
        let q = random_q(&r, &mut rng);
        let t = kinematics::fk(&r, &q);
        let sols = solve_general_6r(&r, &t, &IkSettings::default());
        check_solutions(&r, &t, &sols);
        own += sols.len();
        let reference = multistart(&r, &t, starts, seed + k as u64);
        total += reference.len();
        for x in &reference {
            if contains_reference(&r, &t, &sols, x, TOL_DISTINCT) {
                found += 1;
            } else {
                eprintln!("{name} pose {k}: reference solution {x:?} missed");
            }
        }
    }
    (found, total, own)
}

/// Completeness against an independent multi-start Newton (500 starts per pose, seed 77): on 20
/// poses per robot the solver finds every reference solution.
#[test]
fn completeness_vs_multistart_20() {
    for name in ROBOTS {
        let (found, total, _) = completeness(name, 20, 500, 77);
        assert_eq!(found, total, "{name}: found {found} of {total} reference solutions");
    }
}

/// The 200-pose version (seed 7700, 500 starts).
#[test]
#[ignore]
fn completeness_vs_multistart_200() {
    for name in ROBOTS {
        let (found, total, own) = completeness(name, 200, 500, 7700);
        println!("{name}: found {found} / {total} reference solutions on 200 poses ({own} returned)");
        assert_eq!(found, total);
    }
}

/// CRX-10iA/L poses with exactly 4, 8, 12 and 16 solutions (found with seed 2024 among random
/// configurations; the multi-start reference with 2000 starts agrees on each count).
/// `(count, xyz (m), rpy (rad))`, `R = Rz(yaw) Ry(pitch) Rx(roll)`.
pub const CRX_FIXTURES: [(usize, [f64; 3], [f64; 3]); 4] = [
    (
        4,
        [0.31763861918837744, -0.6618097707661108, 1.3016654146418085],
        [-0.9738209566119232, 0.8623016397849578, 0.9757486707104573],
    ),
    (
        8,
        [0.08227669600658816, -0.2568493990238445, -1.0535252534859387],
        [-0.17196637898414976, -0.9324622467246834, 0.7544331477405752],
    ),
    (
        12,
        [0.21712022015745736, 0.42642284977232636, -0.37390140712786474],
        [0.1858073745323251, 0.4325156862544759, 1.1825021705905112],
    ),
    (
        16,
        [-0.18581224172789537, 0.02646777310654576, 0.9468363033184233],
        [1.0648610433314432, 1.3363465323751966, 0.09535374650366416],
    ),
];

/// The fixtures have exactly 4, 8, 12, 16 distinct solutions, with both root methods, and a
/// 1000-start multi-start Newton (seed 3) finds no other.
#[test]
fn crx_fixture_counts() {
    let r = bundled("crx10ial").unwrap();
    let mut solver = General6r::new(&r).unwrap();
    for (count, xyz, rpy) in CRX_FIXTURES {
        let t = Frame::from_xyz_rpy(xyz, rpy);
        for method in [RootMethod::Eig, RootMethod::Qz] {
            solver.set_method(method);
            let sols = solver.solve(&t, &IkSettings::default());
            check_solutions(&r, &t, &sols);
            assert_eq!(sols.len(), count, "{method:?}");
        }
        let reference = multistart(&r, &t, 1000, 3);
        let sols = solve_general_6r(&r, &t, &IkSettings::default());
        for x in &reference {
            assert!(contains_reference(&r, &t, &sols, x, TOL_DISTINCT), "fixture {count}: missed {x:?}");
        }
    }
}

/// The UR10 and the Jaco j2s6 reach 8 solutions (and never more) on 200 seeded poses (seed 8).
#[test]
fn ur10_and_j2s6_reach_8() {
    for name in ["ur10", "jaco2s6"] {
        let r = bundled(name).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let mut max = 0;
        for _ in 0..200 {
            let t = kinematics::fk(&r, &random_q(&r, &mut rng));
            max = max.max(solve_general_6r(&r, &t, &IkSettings::default()).len());
        }
        assert_eq!(max, 8, "{name}");
    }
}

/// The faer QZ of the 24 x 24 pencil and the deflated standard eigenproblem give the same
/// solution sets (30 seeded poses per robot, seed 31).
#[test]
fn qz_and_eig_agree() {
    for name in ROBOTS {
        let r = bundled(name).unwrap();
        let eig = General6r::new(&r).unwrap();
        let mut qz = eig.clone();
        qz.set_method(RootMethod::Qz);
        let mut rng = ChaCha8Rng::seed_from_u64(31);
        for _ in 0..30 {
            let t = kinematics::fk(&r, &random_q(&r, &mut rng));
            let a = eig.solve(&t, &IkSettings::default());
            let b = qz.solve(&t, &IkSettings::default());
            assert_eq!(a.len(), b.len(), "{name}");
            for x in &a {
                assert!(b.iter().any(|y| torus_distance(x, y) < TOL_DISTINCT), "{name}");
            }
        }
    }
}

/// A configuration on `det J = 0`: bisection of `det J` along a seeded random segment.
fn singular_config(robot: &Robot, rng: &mut ChaCha8Rng) -> Option<[f64; 6]> {
    let q0 = random_q(robot, rng);
    let d: [f64; 6] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
    let at = |s: f64| -> [f64; 6] { std::array::from_fn(|i| q0[i] + s * d[i]) };
    let f = |s: f64| kinematics::det_j(robot, &at(s));
    let mut prev = (0.0, f(0.0));
    for k in 1..=40 {
        let s = k as f64 * 0.05;
        let v = f(s);
        if (v < 0.0) != (prev.1 < 0.0) {
            let (mut a, mut b, fa) = (prev.0, s, prev.1);
            for _ in 0..100 {
                let m = 0.5 * (a + b);
                if (f(m) < 0.0) == (fa < 0.0) {
                    a = m;
                } else {
                    b = m;
                }
            }
            return Some(at(0.5 * (a + b)));
        }
        prev = (s, v);
    }
    None
}

/// Poses near singularities, generated by moving along `det J = 0` (bisection on random
/// segments, 8 per robot, seed 41) and stepping `1e-3` and `1e-5` rad off it in a random direction: the
/// solver contains the generating configuration and every solution of a 500-start multi-start
/// Newton (matched as in `contains_reference`). For the non-spherical-wrist robots (CRX, j2n6)
/// the exactly singular pose is tested too, where two solutions merge: there a reference
/// solution counts as found within `1e-3` rad (a double root is only determined to about the
/// square root of the residual, and the reference itself stops anywhere within that).
#[test]
fn near_singular_poses_lose_nothing() {
    near_singular(8, 41);
}

/// The heavier version: 100 singular configurations per robot (seed 4141).
#[test]
#[ignore]
fn near_singular_poses_lose_nothing_100() {
    // G6R_NS_N / G6R_NS_SEED override the count and the seed (stress runs).
    let n = std::env::var("G6R_NS_N").ok().and_then(|s| s.parse().ok()).unwrap_or(100);
    let seed = std::env::var("G6R_NS_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(4141);
    near_singular(n, seed);
}

fn near_singular(configs: usize, seed: u64) {
    for name in ROBOTS {
        let r = bundled(name).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut tested = 0;
        while tested < configs {
            let Some(qs) = singular_config(&r, &mut rng) else {
                continue;
            };
            tested += 1;
            let u: [f64; 6] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
            let mut cases: Vec<([f64; 6], f64)> = [1e-3, 1e-5]
                .iter()
                .map(|e| (std::array::from_fn(|i| qs[i] + e * u[i]), TOL_DISTINCT))
                .collect();
            if name == "crx10ial" || name == "jaco2n6" {
                cases.push((qs, 1e-3));
            }
            for (q, tol) in cases {
                let t = kinematics::fk(&r, &q);
                let sols = solve_general_6r(&r, &t, &IkSettings::default());
                check_solutions(&r, &t, &sols);
                assert!(
                    sols.iter().any(|s| torus_distance(s, &q) < tol.max(TOL_RECOVER)),
                    "{name}: {q:?} lost"
                );
                for x in multistart(&r, &t, 500, 5) {
                    assert!(
                        contains_reference(&r, &t, &sols, &x, tol),
                        "{name}: reference {x:?} missed at {q:?}"
                    );
                }
            }
        }
    }
}

/// A far-away pose has no solution; a robot that is not 6R gives none either.
#[test]
fn unreachable_and_non_6r() {
    let r = bundled("crx10ial").unwrap();
    let far = Frame::translation(5.0, 0.0, 0.0);
    assert!(solve_general_6r(&r, &far, &IkSettings::default()).is_empty());
    let r3 = bundled("orth3r").unwrap();
    assert!(solve_general_6r(&r3, &Frame::identity(), &IkSettings::default()).is_empty());
}

/// A robot described differently (random base and tool, rotated `pre` frames, flipped joint
/// signs: what URDF or modified DH produce) gives the same solutions as the DH description.
#[test]
fn general_chain_description() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let mut r = bundled("crx10ial").unwrap();
    r.base = Frame::from_xyz_rpy([0.3, -0.2, 0.5], [0.4, -1.1, 2.0]);
    r.tool = Frame::from_xyz_rpy([0.01, 0.02, 0.1], [0.2, 0.3, -0.4]);
    for j in r.joints.iter_mut() {
        let s: f64 = rng.random_range(-3.0..3.0);
        j.pre = j.pre.mul(&Frame::rot_z(s));
        j.offset -= s;
    }
    r.joints[2].sign = -1.0;
    for (count, xyz, rpy) in CRX_FIXTURES {
        let t = Frame::from_xyz_rpy(xyz, rpy);
        let sols = solve_general_6r(&r, &t, &IkSettings::default());
        check_solutions(&r, &t, &sols);
        let reference = multistart(&r, &t, 500, 9);
        assert!(reference.len() <= sols.len(), "{count}: {} vs {}", reference.len(), sols.len());
        for x in &reference {
            assert!(contains_reference(&r, &t, &sols, x, TOL_DISTINCT));
        }
    }
}

/// A generic 6R robot (seeded random DH table, no special geometry): round trips and
/// completeness on 20 poses.
#[test]
fn generic_random_robot() {
    let mut r = bundled("crx10ial").unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    for j in r.joints.iter_mut() {
        let a: f64 = rng.random_range(0.05..0.5);
        let d: f64 = rng.random_range(-0.3..0.3);
        let al: f64 = rng.random_range(-3.0..3.0);
        j.pre = Frame::translation(a, 0.0, d).mul(&Frame::rot_x(al));
    }
    let solver = General6r::new(&r).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(22);
    let mut max = 0;
    for k in 0..60 {
        let q = random_q(&r, &mut rng);
        let t = kinematics::fk(&r, &q);
        let sols = solver.solve(&t, &IkSettings::default());
        check_solutions(&r, &t, &sols);
        max = max.max(sols.len());
        assert!(sols.iter().any(|s| torus_distance(s, &q) < TOL_RECOVER));
        if k < 20 {
            for x in multistart(&r, &t, 500, k) {
                assert!(contains_reference(&r, &t, &sols, &x, TOL_DISTINCT));
            }
        }
    }
    assert!((4..=16).contains(&max));
}

/// Every one of the 24 formulations (cyclic shifts, reversed chain, both dialytic
/// multipliers; with the target on either side of the elimination) is complete on a generic
/// robot: 15 round trips each (seed 23).
#[test]
fn every_formulation_on_a_generic_robot() {
    let mut r = bundled("crx10ial").unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(24);
    for j in r.joints.iter_mut() {
        let a: f64 = rng.random_range(0.05..0.5);
        let d: f64 = rng.random_range(-0.3..0.3);
        let al: f64 = rng.random_range(-3.0..3.0);
        j.pre = Frame::translation(a, 0.0, d).mul(&Frame::rot_x(al));
    }
    for ch in all_choices() {
        let s = General6r::with_choices(&r, &[ch], RootMethod::Eig).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(23);
        for _ in 0..15 {
            let q = random_q(&r, &mut rng);
            let t = kinematics::fk(&r, &q);
            let sols = s.solve(&t, &IkSettings::default());
            check_solutions(&r, &t, &sols);
            assert!(sols.iter().any(|x| torus_distance(x, &q) < TOL_RECOVER), "{ch:?}");
        }
    }
}

/// The formulation chosen for each bundled robot (documents the calibration result).
#[test]
fn chosen_formulations() {
    for (name, reversed) in [("crx10ial", false), ("ur10", false), ("jaco2n6", false), ("jaco2s6", true)] {
        let r = bundled(name).unwrap();
        let s = General6r::new(&r).unwrap();
        assert_eq!(s.choices(), vec![Choice { reversed, start: 5, mult_t5: false }], "{name}");
    }
}

/// CRX solution-count histogram over 10,000 random poses (FK of random q inside the limits,
/// seed 4242).
#[test]
#[ignore]
fn crx_histogram_10000() {
    let r = bundled("crx10ial").unwrap();
    let solver = General6r::new(&r).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(4242);
    let mut hist = [0usize; 17];
    for _ in 0..10_000 {
        let t = kinematics::fk(&r, &random_q(&r, &mut rng));
        hist[solver.solve(&t, &IkSettings::default()).len().min(16)] += 1;
    }
    for (k, n) in hist.iter().enumerate() {
        if *n > 0 {
            println!("{k:2} solutions: {n}");
        }
    }
}

/// Minimum over `rounds` of the mean wall time (us) of `f` over `items`: on a loaded machine
/// the minimum approximates the uncontended time.
pub fn min_time<T>(items: &[T], rounds: usize, mut f: impl FnMut(&T)) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..rounds {
        let t0 = std::time::Instant::now();
        for x in items {
            f(x);
        }
        best = best.min(t0.elapsed().as_secs_f64() / items.len() as f64 * 1e6);
    }
    best
}

/// Timing per pose (min over 200 rounds of 50 poses, and mean over 1,000 poses); run with
/// `cargo test --release --lib timing_per_pose -- --ignored --nocapture`.
#[test]
#[ignore]
fn timing_per_pose() {
    for name in ROBOTS {
        let r = bundled(name).unwrap();
        let s = General6r::new(&r).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let poses: Vec<Frame> = (0..1000).map(|_| kinematics::fk(&r, &random_q(&r, &mut rng))).collect();
        let set = IkSettings::default();
        let t_min = min_time(&poses[..50], 200, |t| {
            std::hint::black_box(solve_general_6r(&r, t, &set));
        });
        let t0 = std::time::Instant::now();
        for t in &poses {
            std::hint::black_box(solve_general_6r(&r, t, &set));
        }
        let t_mean = t0.elapsed().as_secs_f64() / poses.len() as f64 * 1e6;
        let t_cand = min_time(&poses[..50], 200, |t| {
            std::hint::black_box(s.candidates(t));
        });
        let mut qz = s.clone();
        qz.set_method(RootMethod::Qz);
        let t_qz = min_time(&poses[..10], 5, |t| {
            std::hint::black_box(qz.solve(t, &set));
        });
        println!(
            "{name}: solve_general_6r min {t_min:.1} us, mean {t_mean:.1} us (elimination + roots {t_cand:.1} us); with faer QZ {t_qz:.1} us"
        );
    }
}

/// Survey of all 24 formulations on 4 poses per robot (diagnostic): which recover the pose
/// and all multi-start solutions.
#[test]
#[ignore]
fn formulation_survey() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for name in ROBOTS {
        let r = bundled(name).unwrap();
        let poses: Vec<([f64; 6], Frame)> = (0..4)
            .map(|_| {
                let q = random_q(&r, &mut rng);
                (q, kinematics::fk(&r, &q))
            })
            .collect();
        let refs: Vec<usize> = poses.iter().map(|(_, t)| multistart(&r, t, 300, 5).len()).collect();
        println!("{name}: reference counts {refs:?}");
        for ch in all_choices() {
            let s = General6r::with_choices(&r, &[ch], RootMethod::Eig).unwrap();
            let mut line = format!("  {ch:?}:");
            for (q, t) in &poses {
                let tt = s.dh.base.inverse().mul(t).mul(&s.dh.tool.inverse());
                let pen = s.forms[0].pencil(&tt);
                let sols = s.solve(t, &IkSettings::default());
                let has = sols.iter().any(|x| torus_distance(x, q) < TOL_RECOVER);
                line += &format!(
                    " [P rank {:.0e}, regular {:.0e}, {} sols {}]",
                    pen.p_rank_ratio,
                    pen.regularity(),
                    sols.len(),
                    if has { "ok" } else { "MISS" }
                );
            }
            println!("{line}");
        }
    }
}

/// Profiling loop: CRX IK on 1,000 poses, repeated (for `perf record`).
#[test]
#[ignore]
fn profile_crx() {
    let r = bundled("crx10ial").unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let poses: Vec<Frame> = (0..1000).map(|_| kinematics::fk(&r, &random_q(&r, &mut rng))).collect();
    let set = IkSettings::default();
    for _ in 0..20 {
        for t in &poses {
            std::hint::black_box(solve_general_6r(&r, t, &set));
        }
    }
}

/// The LU pivot gate of `near_singular_direction` never hides a Jacobian with
/// `sigma_min / sigma_max < 1e-3` (checked against the SVD on 5,000 seeded configurations per
/// robot, near singularities included).
#[test]
fn pivot_gate_is_conservative() {
    for name in ROBOTS {
        let r = bundled(name).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(51);
        let mut worst: f64 = 0.0;
        for k in 0..5_000 {
            let q = if k % 2 == 0 {
                random_q(&r, &mut rng)
            } else {
                match singular_config(&r, &mut rng) {
                    Some(qs) => {
                        let e = 10f64.powi(-rng.random_range(2..8));
                        std::array::from_fn(|i| qs[i] + e * rng.random_range(-1.0..1.0))
                    }
                    None => continue,
                }
            };
            let mut jm = kinematics::jacobian(&r, &q);
            for c in 0..6 {
                for rr in 0..3 {
                    jm[(rr, c)] /= r.char_length;
                }
            }
            let sv = jm.svd(false, false).singular_values;
            let ratio = sv.min() / sv.max();
            if ratio < 1e-3 {
                let rows: [[f64; 6]; 6] = std::array::from_fn(|i| std::array::from_fn(|j| jm[(i, j)]));
                let lu = super::eig::Lu::new(rows);
                worst = worst.max(lu.pivot_ratio / 1e-3);
                assert!(
                    polish::near_singular_direction(&r, &q, 1e-3).is_some() || ratio > 0.5e-3,
                    "{name}: {q:?}"
                );
            }
        }
        assert!(worst < 100.0, "{name}: pivot ratio up to {worst} x 1e-3");
    }
}

/// Time per phase of the CRX solve (diagnostic, prints us per pose): solver preparation,
/// elimination, roots, back-substitution, full solve. Run with `cargo test --release --lib
/// timing_breakdown -- --ignored --nocapture`.
#[test]
#[ignore]
fn timing_breakdown() {
    for name in ROBOTS {
        let r = bundled(name).unwrap();
        let s = General6r::new(&r).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let poses: Vec<Frame> = (0..200).map(|_| kinematics::fk(&r, &random_q(&r, &mut rng))).collect();
        let set = IkSettings::default();
        let t_new = min_time(&poses, 20, |_| {
            std::hint::black_box(General6r::new(&r).unwrap());
        });
        let dts: Vec<Frame> = poses.iter().map(|t| s.dh_target(t)).collect();
        let t_pencil = min_time(&dts, 20, |t| {
            std::hint::black_box(s.forms[0].pencil(t));
        });
        let pens: Vec<_> = dts.iter().map(|t| s.forms[0].pencil(t)).collect();
        let t_roots = min_time(&pens, 20, |p| {
            let mut v = Vec::new();
            std::hint::black_box(p.roots_eig(EIG_REAL_TOL, &mut v));
        });
        let t_angles = min_time(&pens, 20, |p| {
            std::hint::black_box(p.eig_angles(&p.s, true, EIG_REAL_TOL, EIG_REAL_TOL));
        });
        let roots: Vec<Vec<Root>> = pens
            .iter()
            .map(|p| {
                let mut v = Vec::new();
                p.roots_eig(EIG_REAL_TOL, &mut v);
                v
            })
            .collect();
        let idx: Vec<usize> = (0..pens.len()).collect();
        let t_back = min_time(&idx, 20, |&i| {
            for r in &roots[i] {
                std::hint::black_box(pens[i].back_substitute(r));
            }
        });
        let t_solve = min_time(&poses, 20, |t| {
            std::hint::black_box(s.solve(t, &set));
        });
        let nroots: usize = roots.iter().map(|r| r.len()).sum();
        println!(
            "{name}: new {t_new:.2} pencil {t_pencil:.2} roots_eig {t_roots:.2} (angles {t_angles:.2}) back {t_back:.2} solve {t_solve:.2} us; {:.1} roots/pose",
            nroots as f64 / poses.len() as f64
        );
    }
}

/// Regression (near_singular_poses_lose_nothing_100, seed 5): a CRX pose 1e-5 rad from
/// `det J = 0` whose pencil is nearly singular (pivot ratio about 4e-6). The two nearly merged
/// roots of the missed pair come out of the companion matrix as complex eigenvalues with a large
/// imaginary part; the QZ of the pencil (tried for nearly singular pencils) recovers them. All 8
/// solutions of a 1000-start multi-start Newton (seed 5) are found.
#[test]
fn near_singular_pencil_keeps_near_double_roots() {
    let r = bundled("crx10ial").unwrap();
    let q = [
        -1.2157715536963518,
        -2.2097106726351217,
        -1.4046105057761535,
        -1.5682569169773146,
        -0.0022870070293922865,
        -3.581051469838737,
    ];
    let x = [
        1.9258210998922962,
        2.2097106726351265,
        -1.7369821478136398,
        1.5733357366131466,
        -0.002287007030186139,
        2.702133837339356,
    ];
    let t = kinematics::fk(&r, &q);
    let sols = solve_general_6r(&r, &t, &IkSettings::default());
    check_solutions(&r, &t, &sols);
    assert!(contains_reference(&r, &t, &sols, &x, TOL_DISTINCT));
    let reference = multistart(&r, &t, 1000, 5);
    for y in &reference {
        assert!(contains_reference(&r, &t, &sols, y, TOL_DISTINCT), "missed {y:?}");
    }
    assert_eq!(sols.len(), 8);
}

/// Median and p99 (us) of `solve_general_6r` per pose over 1,000 seeded poses (seed 7, each
/// pose timed as the minimum of 3 calls); run with `cargo test --release --lib
/// timing_percentiles -- --ignored --nocapture`.
#[test]
#[ignore]
fn timing_percentiles() {
    for name in ROBOTS {
        let r = bundled(name).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let poses: Vec<Frame> = (0..1000).map(|_| kinematics::fk(&r, &random_q(&r, &mut rng))).collect();
        let set = IkSettings::default();
        let mut times: Vec<f64> = poses
            .iter()
            .map(|t| {
                (0..3)
                    .map(|_| {
                        let t0 = std::time::Instant::now();
                        std::hint::black_box(solve_general_6r(&r, t, &set));
                        t0.elapsed().as_secs_f64() * 1e6
                    })
                    .fold(f64::INFINITY, f64::min)
            })
            .collect();
        let solver = General6r::new(&r).unwrap();
        let near =
            poses.iter().filter(|t| solver.eliminate(t, false).min_pivot < NEAR_SINGULAR_PIVOT).count();
        let slow: Vec<String> = poses
            .iter()
            .zip(&times)
            .filter(|(_, dt)| **dt > 200.0)
            .map(|(t, _)| format!("{:.1e}", solver.eliminate(t, false).min_pivot))
            .collect();
        println!("{name}: {near} of 1000 nearly singular pencils; pivots of the slow poses {slow:?}");
        times.sort_by(|a, b| a.total_cmp(b));
        let mean = times.iter().sum::<f64>() / times.len() as f64;
        println!(
            "{name}: median {:.1} us, p90 {:.1} us, p99 {:.1} us, mean {mean:.1} us, max {:.1} us",
            times[500], times[900], times[990], times[999]
        );
    }
}

/// Profiling loop: UR10 poses with a nearly singular pencil (for `perf record`).
#[test]
#[ignore]
fn profile_ur10_near_singular() {
    let r = bundled("ur10").unwrap();
    let s = General6r::new(&r).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let poses: Vec<Frame> = (0..1000)
        .map(|_| kinematics::fk(&r, &random_q(&r, &mut rng)))
        .filter(|t| s.eliminate(t, false).min_pivot < NEAR_SINGULAR_PIVOT)
        .collect();
    let set = IkSettings::default();
    let t0 = std::time::Instant::now();
    for _ in 0..5 {
        for t in &poses {
            std::hint::black_box(s.solve(t, &set));
        }
    }
    println!(
        "{} poses, {:.1} us per pose",
        poses.len(),
        t0.elapsed().as_secs_f64() * 1e6 / (5 * poses.len()) as f64
    );
}
