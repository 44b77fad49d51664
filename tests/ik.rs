//! Inverse kinematics (issue 3): every solution, for the 3R positioning robots and the 6R robots.
//!
//! - round trips: for every bundled robot, seeded random configurations inside the limits; the
//!   IK of their FK contains them (mod 2 pi, [`ROUND_TRIP_TOL`]), every solution reproduces the
//!   target to [`RESIDUAL_TOL`] (recomputed here by FK), and no two solutions coincide;
//! - completeness against the multi-start Newton reference ([`newton::reference_solutions`],
//!   [`REF_STARTS`] starts, dedupe [`DEDUPE`]): the solver finds every reference solution;
//! - solution-count fixtures (4 and 2 for the 3R robots; 4, 8, 12, 16 for the CRX; 8 for the UR10
//!   and the j2s6);
//! - near-singular and near-double-root poses, generated on `det J = 0`;
//! - the degenerate 3R families, modified DH, base and tool frames, `q3 = pi`;
//! - joint-limit copies and the candidate sets of paper eqs. (2), (3);
//! - the `cuspidal ik` command.

use cuspidal::ik::{self, newton, three_r, IkSettings, IkSolution, Target};
use cuspidal::kinematics;
use cuspidal::math::{torus_distance, wrap_to_pi, Frame};
use cuspidal::robot::{self, bundled, Robot, Task};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

/// A generating configuration must be among the solutions to this torus distance (rad).
const ROUND_TRIP_TOL: f64 = 1e-8;
/// Every returned solution reproduces the target to this (m and rad).
const RESIDUAL_TOL: f64 = 1e-10;
/// Two solutions closer than this (rad, torus sup-distance) are one.
const DEDUPE: f64 = 1e-6;
/// Residual (m / rad) a Newton solution near a singularity must reach to count as confirmed.
const CONFIRM_TOL: f64 = 1e-12;
/// Starts of the multi-start Newton reference per pose.
const REF_STARTS: usize = 500;

const ROBOTS_3R: [&str; 2] = ["orth3r", "nonorth3r"];
const ROBOTS_6R: [&str; 4] = ["crx10ial", "ur10", "jaco2n6", "jaco2s6"];

fn settings() -> IkSettings {
    IkSettings::default()
}

/// A seeded configuration inside the sampling ranges (limits, or (-pi, pi] when continuous).
fn sample_q(r: &Robot, rng: &mut ChaCha8Rng) -> Vec<f64> {
    (0..r.dof())
        .map(|i| {
            let (lo, hi) = r.sampling_range(i);
            rng.random_range(lo..hi)
        })
        .collect()
}

/// Independent residual: FK of `q` against the target (m / rad).
fn fk_residual(r: &Robot, t: &Target, q: &[f64]) -> f64 {
    let tool = kinematics::fk(r, q);
    match t {
        Target::Position(p) => (tool.pos - p).norm(),
        Target::Pose(f) => {
            let (dp, da) = tool.distance(f);
            dp.max(da)
        }
    }
}

fn nearest(sols: &[IkSolution], q: &[f64]) -> f64 {
    sols.iter().map(|s| torus_distance(&s.q, q)).fold(f64::INFINITY, f64::min)
}

/// Check the common properties of one solve: residuals by FK, wrapped, distinct.
fn check_solutions(r: &Robot, t: &Target, sols: &[IkSolution]) {
    for s in sols {
        let res = fk_residual(r, t, &s.q);
        assert!(res <= RESIDUAL_TOL, "{}: residual {res:e} at q = {:?}", r.name, s.q);
        assert!(s.q.iter().all(|x| *x > -PI && *x <= PI), "{}: not wrapped: {:?}", r.name, s.q);
        let sign = if s.det_j > 0.0 {
            1
        } else if s.det_j < 0.0 {
            -1
        } else {
            0
        };
        assert_eq!(s.sign, sign, "{}: sign of det J {:e}", r.name, s.det_j);
        assert!(s.copies_of.is_none());
    }
    for i in 0..sols.len() {
        for j in 0..i {
            // Closer than DEDUPE only as the two resolved roots of a near double root, which lie
            // on both sides of the fold (opposite det J signs, issue 16.2).
            let d = torus_distance(&sols[i].q, &sols[j].q);
            let fold_pair =
                sols[i].sign * sols[j].sign < 0 && sols[i].multiplicity == 1 && sols[j].multiplicity == 1;
            assert!(
                d > DEDUPE || fold_pair,
                "{}: duplicate solutions {:?} / {:?}",
                r.name,
                sols[i].q,
                sols[j].q
            );
        }
    }
}

struct RoundTrip {
    histogram: [usize; 17],
    worst_residual: f64,
    worst_match: f64,
}

fn round_trip(r: &Robot, count: usize, seed: u64) -> RoundTrip {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut st = RoundTrip { histogram: [0; 17], worst_residual: 0.0, worst_match: 0.0 };
    for _ in 0..count {
        let q = sample_q(r, &mut rng);
        let t = Target::from_q(r, &q);
        let res = ik::solve(r, &t, &settings()).unwrap();
        check_solutions(r, &t, &res.solutions);
        let d = nearest(&res.solutions, &q);
        assert!(
            d <= ROUND_TRIP_TOL,
            "{}: generating configuration q = {q:?} not found (nearest at {d:e}); {} solutions, reason {:?}",
            r.name,
            res.solutions.len(),
            res.reason
        );
        st.worst_match = st.worst_match.max(d);
        for s in &res.solutions {
            st.worst_residual = st.worst_residual.max(s.residual);
        }
        st.histogram[res.solutions.len().min(16)] += 1;
    }
    println!(
        "{}: {count} round trips, worst match {:.2e} rad, worst residual {:.2e}, solution counts {:?}",
        r.name,
        st.worst_match,
        st.worst_residual,
        st.histogram.iter().enumerate().filter(|(_, c)| **c > 0).collect::<Vec<_>>()
    );
    st
}

#[test]
fn round_trip_orth3r_10000() {
    let st = round_trip(&bundled("orth3r").unwrap(), 10_000, 1);
    // A 3R positioning robot has at most 4 solutions, and generic counts are even.
    assert!(st.histogram[5..].iter().all(|c| *c == 0));
}

#[test]
fn round_trip_nonorth3r_10000() {
    let st = round_trip(&bundled("nonorth3r").unwrap(), 10_000, 2);
    assert!(st.histogram[5..].iter().all(|c| *c == 0));
}

#[test]
fn round_trip_crx10ial_10000() {
    round_trip(&bundled("crx10ial").unwrap(), 10_000, 3);
}

#[test]
fn round_trip_ur10_10000() {
    round_trip(&bundled("ur10").unwrap(), 10_000, 4);
}

#[test]
fn round_trip_jaco2n6_10000() {
    round_trip(&bundled("jaco2n6").unwrap(), 10_000, 5);
}

#[test]
fn round_trip_jaco2s6_10000() {
    round_trip(&bundled("jaco2s6").unwrap(), 10_000, 6);
}

// ---------------------------------------------------------------------------------------------
// Completeness against the multi-start Newton reference.

struct Completeness {
    reference_total: usize,
    reference_found: usize,
    solver_total: usize,
}

/// `poses` seeded poses; the solver must find every reference solution (torus distance
/// [`DEDUPE`]) and return nothing with a residual above [`RESIDUAL_TOL`].
fn completeness(r: &Robot, poses: usize, seed: u64) -> Completeness {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut c = Completeness { reference_total: 0, reference_found: 0, solver_total: 0 };
    let mut missing = Vec::new();
    for k in 0..poses {
        let q = sample_q(r, &mut rng);
        let t = Target::from_q(r, &q);
        let res = ik::solve(r, &t, &settings()).unwrap();
        check_solutions(r, &t, &res.solutions);
        let reference = newton::reference_solutions(r, &t, REF_STARTS, seed * 1000 + k as u64, DEDUPE);
        c.reference_total += reference.len();
        c.solver_total += res.solutions.len();
        for rq in &reference {
            if nearest(&res.solutions, rq) <= DEDUPE {
                c.reference_found += 1;
            } else {
                missing.push((q.clone(), rq.clone()));
            }
        }
    }
    println!(
        "{}: {poses} poses, reference solutions found {}/{}, solver solutions {} (reference {} starts)",
        r.name, c.reference_found, c.reference_total, c.solver_total, REF_STARTS
    );
    assert!(missing.is_empty(), "{}: reference solutions missed (pose q, missed q): {missing:?}", r.name);
    assert!(c.solver_total >= c.reference_total);
    c
}

#[test]
fn completeness_3r_20_poses() {
    for (k, name) in ROBOTS_3R.iter().enumerate() {
        completeness(&bundled(name).unwrap(), 20, 10 + k as u64);
    }
}

#[test]
#[ignore = "heavy: 200 poses x 500 Newton starts per robot"]
fn completeness_3r_200_poses() {
    for (k, name) in ROBOTS_3R.iter().enumerate() {
        completeness(&bundled(name).unwrap(), 200, 20 + k as u64);
    }
}

#[test]
fn completeness_6r_20_poses() {
    for (k, name) in ROBOTS_6R.iter().enumerate() {
        completeness(&bundled(name).unwrap(), 20, 30 + k as u64);
    }
}

#[test]
#[ignore = "heavy: 200 poses x 500 Newton starts per robot"]
fn completeness_6r_200_poses() {
    for (k, name) in ROBOTS_6R.iter().enumerate() {
        completeness(&bundled(name).unwrap(), 200, 40 + k as u64);
    }
}

// ---------------------------------------------------------------------------------------------
// Solution-count fixtures: configurations whose pose has the stated number of solutions
// (distinct mod 2 pi). Found by `search_count_fixtures` (seeded sampling) and confirmed by the
// multi-start Newton reference.

/// orth3r: a 4-solution and a 2-solution configuration (rad).
const ORTH3R_4: [f64; 3] = [-3.6545, -5.3472, -3.8077];
const ORTH3R_2: [f64; 3] = [-1.4279, 6.237, 1.2174];
/// nonorth3r: a 4-solution and a 2-solution configuration (rad).
const NONORTH3R_4: [f64; 3] = [-3.6545, -5.3472, -3.8077];
const NONORTH3R_2: [f64; 3] = [-1.4279, 6.237, 1.2174];
/// CRX-10iA/L: configurations whose pose has 4, 8, 12 and 16 solutions (rad).
const CRX_4: [f64; 6] = [-1.8349, -0.7817, 0.1486, -1.8323, -0.3392, 1.7617];
const CRX_8: [f64; 6] = [-0.7135, 3.1168, 0.9131, -1.2181, -2.1943, -1.2099];
const CRX_12: [f64; 6] = [1.0031, -1.7281, -2.7316, 1.6554, -3.0256, 0.415];
const CRX_16: [f64; 6] = [2.765, -2.2101, 3.9796, -2.5695, 3.0218, -0.2261];
/// UR10 and Jaco j2s6: configurations whose pose has 8 solutions (rad).
const UR10_8: [f64; 6] = [0.9001, -4.2291, 5.3504, -4.5459, 2.7461, -1.1388];
const J2S6_8: [f64; 6] = [-0.7139, 5.4458, 3.6861, -1.154, 1.312, -0.9679];

fn count_of(name: &str, q: &[f64]) -> usize {
    let r = bundled(name).unwrap();
    let t = Target::from_q(&r, q);
    let res = ik::solve(&r, &t, &settings()).unwrap();
    check_solutions(&r, &t, &res.solutions);
    assert!(nearest(&res.solutions, q) <= ROUND_TRIP_TOL);
    res.solutions.len()
}

#[test]
fn solution_counts_3r() {
    assert_eq!(count_of("orth3r", &ORTH3R_4), 4);
    assert_eq!(count_of("orth3r", &ORTH3R_2), 2);
    assert_eq!(count_of("nonorth3r", &NONORTH3R_4), 4);
    assert_eq!(count_of("nonorth3r", &NONORTH3R_2), 2);
}

#[test]
fn solution_counts_6r() {
    assert_eq!(count_of("crx10ial", &CRX_4), 4);
    assert_eq!(count_of("crx10ial", &CRX_8), 8);
    assert_eq!(count_of("crx10ial", &CRX_12), 12);
    assert_eq!(count_of("crx10ial", &CRX_16), 16);
    assert_eq!(count_of("ur10", &UR10_8), 8);
    assert_eq!(count_of("jaco2s6", &J2S6_8), 8);
}

/// The fixtures agree with the multi-start reference (2000 starts).
#[test]
#[ignore = "heavy: confirms the count fixtures with 2000 Newton starts each"]
fn solution_count_fixtures_match_reference() {
    let cases: Vec<(&str, Vec<f64>, usize)> = vec![
        ("orth3r", ORTH3R_4.to_vec(), 4),
        ("orth3r", ORTH3R_2.to_vec(), 2),
        ("nonorth3r", NONORTH3R_4.to_vec(), 4),
        ("nonorth3r", NONORTH3R_2.to_vec(), 2),
        ("crx10ial", CRX_4.to_vec(), 4),
        ("crx10ial", CRX_8.to_vec(), 8),
        ("crx10ial", CRX_12.to_vec(), 12),
        ("crx10ial", CRX_16.to_vec(), 16),
        ("ur10", UR10_8.to_vec(), 8),
        ("jaco2s6", J2S6_8.to_vec(), 8),
    ];
    for (name, q, n) in cases {
        let r = bundled(name).unwrap();
        let t = Target::from_q(&r, &q);
        let reference = newton::reference_solutions(&r, &t, 2000, 99, DEDUPE);
        assert_eq!(reference.len(), n, "{name}: reference count at {q:?}");
    }
}

/// Seeded search for count fixtures; prints the first configuration found per wanted count
/// (by the multi-start reference, 2000 starts; the solver's count is printed next to it).
/// Run with `FIXTURE_ROBOTS=crx10ial cargo test --test main ik::search_count_fixtures --
/// --ignored --nocapture`.
#[test]
#[ignore = "fixture search, prints results"]
fn search_count_fixtures() {
    let only = std::env::var("FIXTURE_ROBOTS").unwrap_or_default();
    let wanted: [(&str, &[usize]); 5] = [
        ("orth3r", &[2, 4]),
        ("nonorth3r", &[2, 4]),
        ("crx10ial", &[4, 8, 12, 16]),
        ("ur10", &[8]),
        ("jaco2s6", &[8]),
    ];
    for (name, counts) in wanted {
        if !only.is_empty() && !only.split(',').any(|n| n == name) {
            continue;
        }
        let r = bundled(name).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(1234);
        let mut todo: Vec<usize> = counts.to_vec();
        let starts = if r.task == Task::Position { 500 } else { 2000 };
        for k in 0..2000u64 {
            if todo.is_empty() {
                break;
            }
            let q = sample_q(&r, &mut rng);
            let q: Vec<f64> = q.iter().map(|x| (x * 1e4).round() / 1e4).collect();
            let t = Target::from_q(&r, &q);
            let n = newton::reference_solutions(&r, &t, starts, k, DEDUPE).len();
            if let Some(i) = todo.iter().position(|c| *c == n) {
                todo.remove(i);
                let solver = ik::solve(&r, &t, &settings()).map(|s| s.solutions.len()).unwrap_or(0);
                println!("{name}: {n} reference solutions (solver {solver}) at q = {q:?} (try {k})");
            }
        }
        if !todo.is_empty() {
            println!("{name}: counts {todo:?} not found");
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Near singularities and near double roots.

/// Newton onto `det J = 0` along the gradient: `q <- q - det / |grad|^2 grad`.
fn onto_singularity(r: &Robot, q: &mut [f64]) -> bool {
    for _ in 0..50 {
        let (det, g) = kinematics::det_j_gradient(r, q);
        let gn: f64 = g[..r.dof()].iter().map(|x| x * x).sum();
        if gn < 1e-24 {
            return false;
        }
        if det.abs() < 1e-13 {
            return true;
        }
        for i in 0..r.dof() {
            q[i] -= det / gn * g[i];
        }
    }
    kinematics::det_j(r, q).abs() < 1e-13
}

/// Number of clusters of configurations, joining those within `radius` (rad) of a cluster's
/// first member.
fn clusters(qs: &[Vec<f64>], radius: f64) -> usize {
    let mut heads: Vec<&Vec<f64>> = Vec::new();
    for q in qs {
        if !heads.iter().any(|h| torus_distance(h, q) <= radius) {
            heads.push(q);
        }
    }
    heads.len()
}

/// Poses a distance `delta` (rad, random direction) away from singular configurations: no
/// solution Newton confirms is lost. Newton confirmation: the multi-start reference plus
/// Newton runs started around the singular configuration.
fn near_singular(r: &Robot, count: usize, seed: u64, starts: usize, deltas: &[f64]) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut done = 0;
    let mut ref_total = 0;
    let mut attempts = 0;
    while done < count {
        attempts += 1;
        assert!(attempts < 20 * count, "{}: could not reach det J = 0", r.name);
        let mut qs = sample_q(r, &mut rng);
        if !onto_singularity(r, &mut qs) {
            continue;
        }
        for &delta in deltas {
            let dir: Vec<f64> = (0..r.dof()).map(|_| rng.random_range(-1.0..1.0)).collect();
            let norm = dir.iter().map(|x| x * x).sum::<f64>().sqrt();
            let q: Vec<f64> = qs.iter().zip(&dir).map(|(a, d)| a + delta * d / norm).collect();
            let t = Target::from_q(r, &q);
            let res = ik::solve(r, &t, &settings()).unwrap();
            check_solutions(r, &t, &res.solutions);
            let mut confirmed = newton::reference_solutions(r, &t, starts, seed + done as u64, DEDUPE);
            for _ in 0..20 {
                let q1: Vec<f64> = qs.iter().map(|x| x + rng.random_range(-1e-2..1e-2)).collect();
                if let Some(s) = newton::reference_from(r, &t, &q1) {
                    if !confirmed.iter().any(|c| torus_distance(c, &s) <= DEDUPE) {
                        confirmed.push(s);
                    }
                }
            }
            // Near self-motion singularities (the UR10's and j2s6's wrist) Newton can stall
            // below 1e-10 on the nearly-continuous solution curve without reaching a solution;
            // a confirmed solution is one the reference refines to CONFIRM_TOL.
            confirmed.retain(|c| newton::residual(r, &t, c) <= CONFIRM_TOL);
            ref_total += confirmed.len();
            // Near a double root the two merging solutions are about `delta` apart and a
            // Newton-confirmed solution is only (residual / delta) accurate (at delta = 0, a fold
            // or cusp, residual^(1/2) or residual^(1/3)): every confirmed solution must lie within
            // 1e-9 / delta, clamped to [1e-6, 1e-3] rad, of a solver solution; and, clustering
            // both sets at that radius, the solver has at least as many clusters (so one solver
            // solution does not stand for two well-separated confirmed ones).
            let tol = if delta == 0.0 { 1e-3 } else { (1e-9 / delta).clamp(DEDUPE, 1e-3) };
            for c in &confirmed {
                let d = nearest(&res.solutions, c);
                assert!(
                    d <= tol,
                    "{}: delta {delta:e}: Newton-confirmed solution {c:?} lost (nearest {d:e}); singular q = {qs:?}, q = {q:?}, solver {:?} res {:?}",
                    r.name, res.solutions.iter().map(|s| &s.q).collect::<Vec<_>>(), newton::residual(r, &t, c)
                );
            }
            let solver_q: Vec<Vec<f64>> = res.solutions.iter().map(|s| s.q.clone()).collect();
            assert!(
                clusters(&confirmed, tol) <= clusters(&solver_q, tol),
                "{}: delta {delta:e}: {} confirmed clusters, {} solver clusters; singular q = {qs:?}",
                r.name,
                clusters(&confirmed, tol),
                clusters(&solver_q, tol)
            );
            if delta > 0.0 {
                let d = nearest(&res.solutions, &q);
                assert!(
                    d <= tol,
                    "{}: delta {delta:e}: generating q lost ({d:e}), singular q = {qs:?}",
                    r.name
                );
            }
        }
        done += 1;
    }
    println!(
        "{}: {count} singular configurations x 4 offsets, {ref_total} Newton-confirmed solutions, none lost",
        r.name
    );
}

#[test]
fn near_singular_3r() {
    for (k, name) in ROBOTS_3R.iter().enumerate() {
        near_singular(&bundled(name).unwrap(), 50, 50 + k as u64, 200, &[0.0, 1e-7, 1e-5, 1e-3]);
    }
}

#[test]
fn near_singular_6r() {
    for (k, name) in ROBOTS_6R.iter().enumerate() {
        // No exact singular poses here: the wrist singularities of the UR10 and the j2s6 are
        // self-motions (a continuum of solutions), and Newton-confirmed points on the continuum
        // are arbitrary.
        near_singular(&bundled(name).unwrap(), 10, 60 + k as u64, 500, &[1e-6, 1e-4, 1e-2]);
    }
}

// ---------------------------------------------------------------------------------------------
// 3R geometry: degenerate families, conventions, frames.

/// A 3R positioning robot with standard-DH rows `(a, alpha, d, offset)` (m, rad), built on the
/// orth3r's limits and inertials.
fn dh_3r(name: &str, rows: [(f64, f64, f64, f64); 3]) -> Robot {
    let mut r = bundled("orth3r").unwrap();
    r.name = name.to_string();
    r.dh = None;
    let l: Vec<Frame> =
        rows.iter().map(|(a, al, d, _)| Frame::translation(*a, 0.0, *d).mul(&Frame::rot_x(*al))).collect();
    for i in 0..3 {
        r.joints[i].pre = if i == 0 { Frame::identity() } else { l[i - 1] };
        r.joints[i].offset = rows[i].3;
    }
    r.flange = l[2];
    r
}

/// Round trips plus completeness against the reference on a few poses.
fn check_robot(r: &Robot, round_trips: usize, poses: usize, seed: u64) {
    round_trip(r, round_trips, seed);
    completeness(r, poses, seed + 1);
}

/// A test robot and the check of its geometry class.
type FamilyCase = (Robot, fn(three_r::Family) -> bool);

#[test]
fn degenerate_families_3r() {
    use three_r::Family;
    let cases: Vec<FamilyCase> = vec![
        (
            dh_3r("a1 = 0", [(0.0, -PI / 2.0, 0.3, 0.0), (1.0, PI / 2.0, 0.5, 0.2), (0.75, 0.0, 0.0, 0.0)]),
            |f| f == Family::IntersectingAxes12,
        ),
        (
            dh_3r("alpha1 = 0", [(0.5, 0.0, 0.1, 0.0), (1.0, PI / 2.0, 0.5, 0.0), (0.75, 0.3, 0.2, 0.0)]),
            |f| f == Family::ParallelAxes12,
        ),
        (dh_3r("alpha1 = pi", [(0.5, PI, 0.1, 0.0), (1.0, 0.7, 0.5, 0.0), (0.75, 0.3, 0.2, 0.0)]), |f| {
            f == Family::ParallelAxes12
        }),
        (
            dh_3r(
                "axes 2, 3 parallel",
                [(0.5, -PI / 2.0, 0.1, 0.0), (1.0, 0.0, 0.2, 0.0), (0.75, 0.4, 0.3, 0.0)],
            ),
            |f| f == Family::ParallelAxes23,
        ),
        (
            dh_3r(
                "axes 2, 3 intersect",
                [(0.5, -PI / 2.0, 0.1, 0.0), (0.0, PI / 3.0, 0.4, 0.0), (0.75, 0.2, 0.3, 0.0)],
            ),
            |f| matches!(f, Family::IntersectingAxes23 { .. }),
        ),
        (
            dh_3r(
                "puma-like",
                [(0.0, -PI / 2.0, 0.4, 0.0), (1.0, 0.0, 0.2, -PI / 2.0), (0.8, PI / 2.0, 0.1, 0.0)],
            ),
            |f| f == Family::IntersectingAxes12,
        ),
        (
            dh_3r("general, offsets", [(0.4, -1.2, 0.1, 0.3), (0.9, 0.8, -0.2, -1.0), (0.6, 0.5, 0.3, 2.0)]),
            |f| f == Family::General,
        ),
    ];
    for (k, (r, family_ok)) in cases.iter().enumerate() {
        let f = three_r::ThreeR::new(r).unwrap().family();
        assert!(family_ok(f), "{}: family {f:?}", r.name);
        check_robot(r, 2000, 10, 100 + 10 * k as u64);
    }
}

#[test]
fn literal_nonorth3r_reading_is_parallel_axes_family() {
    // The paper's printed nonorth3r parameters read literally as standard DH: alpha1 = 0.
    let r =
        robot::load(&format!("{}/tests/data/nonorth3r_literal.toml", env!("CARGO_MANIFEST_DIR"))).unwrap();
    assert_eq!(three_r::ThreeR::new(&r).unwrap().family(), three_r::Family::ParallelAxes12);
    check_robot(&r, 2000, 10, 200);
}

#[test]
fn random_canonical_chains_with_base_and_tool() {
    // Random pre-transforms, base, flange and tool (not DH-shaped), random joint signs and
    // offsets: the solver works on the canonical chain. Seed 300.
    let mut rng = ChaCha8Rng::seed_from_u64(300);
    for k in 0..10 {
        let mut r = bundled("orth3r").unwrap();
        r.name = format!("random chain {k}");
        r.dh = None;
        let frame = |rng: &mut ChaCha8Rng| {
            Frame::from_xyz_rpy(
                [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)],
                [rng.random_range(-PI..PI), rng.random_range(-1.5..1.5), rng.random_range(-PI..PI)],
            )
        };
        for j in 0..3 {
            r.joints[j].pre = frame(&mut rng);
            r.joints[j].sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            r.joints[j].offset = rng.random_range(-PI..PI);
        }
        r.base = frame(&mut rng);
        r.flange = frame(&mut rng);
        r.tool = frame(&mut rng);
        check_robot(&r, 1000, 5, 310 + 10 * k);
    }
}

const ORTH3R_MDH: &str = r#"
name = "orth3r_mdh_inline"
task = "position"
convention = "mdh"
[base]
xyz = [0.1, -0.2, 0.3]
rpy = [0.2, -0.1, 0.4]
[tool]
xyz = [0.75, 0.0, 0.0]
[[joints]]
a = 0.0
alpha = 0.0
d = 0.0
q_min = "-2*pi"
q_max = "2*pi"
qd_max = 1.0
qdd_max = 1.0
jerk_max = 1.0
tau_max = 1.0
mass = 1.0
com = [0.0, 0.0, 0.0]
inertia = [0.1, 0.0, 0.0, 0.1, 0.0, 0.1]
[[joints]]
a = 0.5
alpha = "-pi/2"
d = 0.5
q_min = "-2*pi"
q_max = "2*pi"
qd_max = 1.0
qdd_max = 1.0
jerk_max = 1.0
tau_max = 1.0
mass = 1.0
com = [0.0, 0.0, 0.0]
inertia = [0.1, 0.0, 0.0, 0.1, 0.0, 0.1]
[[joints]]
a = 1.0
alpha = "pi/2"
d = 0.0
q_min = "-2*pi"
q_max = "2*pi"
qd_max = 1.0
qdd_max = 1.0
jerk_max = 1.0
tau_max = 1.0
mass = 1.0
com = [0.0, 0.0, 0.0]
inertia = [0.1, 0.0, 0.0, 0.1, 0.0, 0.1]
"#;

#[test]
fn modified_dh_robot_gives_the_same_solutions() {
    // The orth3r written in modified DH with a base frame: the solutions of a world point equal
    // those of the standard-DH orth3r for the point moved into its base frame.
    let file = robot::file::RobotFile::parse(ORTH3R_MDH, "inline").unwrap();
    let m = file.build("inline").unwrap();
    let s = bundled("orth3r").unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(400);
    for _ in 0..500 {
        let q = sample_q(&s, &mut rng);
        let pm = kinematics::fk(&m, &q).pos;
        let ps = kinematics::fk(&s, &q).pos;
        let rm = ik::solve(&m, &Target::Position(pm), &settings()).unwrap();
        let rs = ik::solve(&s, &Target::Position(ps), &settings()).unwrap();
        assert_eq!(rm.solutions.len(), rs.solutions.len());
        for a in &rm.solutions {
            assert!(nearest(&rs.solutions, &a.q) < 1e-8);
        }
    }
    check_robot(&m, 1000, 5, 410);
}

#[test]
fn joint_values_at_pi_are_not_special() {
    // Configurations with q_i = pi exactly (theta_3 = pi is x = infinity of the plain
    // half-angle substitution).
    for name in ROBOTS_3R {
        let r = bundled(name).unwrap();
        for q in [[0.3, -0.7, PI], [PI, 0.4, PI], [0.2, PI, -1.0], [PI, PI, PI], [0.0, 0.0, 0.0]] {
            let t = Target::from_q(&r, &q);
            let res = ik::solve(&r, &t, &settings()).unwrap();
            check_solutions(&r, &t, &res.solutions);
            assert!(nearest(&res.solutions, &q) <= ROUND_TRIP_TOL, "{name}: q = {q:?}");
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Copies and candidate sets.

#[test]
fn copies_and_candidate_sets() {
    let r = bundled("orth3r").unwrap();
    let za = Target::from_q(&r, &ORTH3R_4);
    let zb = Target::from_q(&r, &ORTH3R_2);
    let sa = ik::solve(&r, &za, &settings()).unwrap().solutions;
    let sb = ik::solve(&r, &zb, &settings()).unwrap().solutions;
    let ca = ik::with_copies(&r, &sa);
    let cb = ik::with_copies(&r, &sb);
    // Limits +-2 pi: 8 configurations per solution, all inside, each equal to its base mod 2 pi.
    assert_eq!(ca.len(), 8 * sa.len());
    for c in &ca {
        assert!(c.within_limits && r.within_limits(&c.q));
        let base = &sa[c.copies_of.unwrap_or_else(|| sa.iter().position(|s| s.q == c.q).unwrap())];
        assert!(torus_distance(&c.q, &base.q) < 1e-12);
        assert!(fk_residual(&r, &za, &c.q) <= RESIDUAL_TOL);
    }
    // R(q0, z): the admissible configurations with the sign of det J(q0).
    let q0 = &sa[0];
    let cand = ik::candidates_q0(&r, &q0.q, &zb).unwrap();
    assert_eq!(cand.len(), cb.iter().filter(|c| c.sign == q0.sign).count());
    assert!(cand.iter().all(|c| c.sign == q0.sign));
    // R(z0, zT) for z0 != zT: all same-sign pairs of admissible configurations.
    let pairs = ik::candidate_pairs(&r, &za, &zb).unwrap();
    let expect: usize = [-1i8, 1]
        .iter()
        .map(|s| ca.iter().filter(|c| c.sign == *s).count() * cb.iter().filter(|c| c.sign == *s).count())
        .sum();
    assert_eq!(pairs.len(), expect);
    assert!(pairs.iter().all(|(a, b)| a.sign == b.sign));
    // z0 == zT: unordered pairs of configurations of different solutions, same sign.
    let amc = ik::candidate_pairs(&r, &za, &za).unwrap();
    let mut expect = 0;
    for i in 0..ca.len() {
        for j in (i + 1)..ca.len() {
            let bi = ca[i].copies_of.unwrap_or(i);
            let bj = ca[j].copies_of.unwrap_or(j);
            if ca[i].sign == ca[j].sign && bi != bj {
                expect += 1;
            }
        }
    }
    assert_eq!(amc.len(), expect);
    for (a, b) in &amc {
        assert!(torus_distance(&a.q, &b.q) > DEDUPE);
    }
    // Typed errors, no panics.
    assert!(ik::candidates_q0(&r, &[f64::NAN, 0.0, 0.0], &zb).is_err());
    assert!(ik::candidate_pairs(&r, &za, &Target::Pose(Frame::identity())).is_err());
}

// ---------------------------------------------------------------------------------------------
// The `cuspidal ik` command.

fn run_cli(args: &[&str]) -> (i32, String, String) {
    let out =
        std::process::Command::new(env!("CARGO_BIN_EXE_cuspidal")).args(args).output().expect("run cuspidal");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn csv(v: &[f64]) -> String {
    v.iter().map(|x| format!("{x:.17}")).collect::<Vec<_>>().join(",")
}

#[test]
fn cli_ik_position_json() {
    let r = bundled("orth3r").unwrap();
    let p = kinematics::fk(&r, &ORTH3R_4).pos;
    let (code, out, err) =
        run_cli(&["ik", "orth3r", "--position", &csv(p.as_slice()), "--json", "--no-copies"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let sols = v["solutions"].as_array().unwrap();
    assert_eq!(sols.len(), 4);
    for s in sols {
        let q: Vec<f64> = s["q"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
        assert!(fk_residual(&r, &Target::Position(p), &q) <= RESIDUAL_TOL);
        for key in ["det_j", "sign", "mu", "residual"] {
            assert!(s[key].is_number(), "{key}");
        }
        assert!(s["copies_of"].is_null());
    }
    // With copies (default): 8 configurations per solution inside +-2 pi.
    let (code, out, _) = run_cli(&["ik", "orth3r", "--position", &csv(p.as_slice()), "--json"]);
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["solutions"].as_array().unwrap().len(), 32);
}

#[test]
fn cli_ik_from_q_negative_and_degrees() {
    let q = [-0.3, 1.2, -2.0];
    let (code, out, err) = run_cli(&["ik", "orth3r", "--from-q", &csv(&q), "--json", "--no-copies"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let found = v["solutions"].as_array().unwrap().iter().any(|s| {
        let sq: Vec<f64> = s["q"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
        torus_distance(&sq, &q) < 1e-8
    });
    assert!(found, "{out}");
    let qd: Vec<f64> = q.iter().map(|x| x.to_degrees()).collect();
    let (code, out2, err) =
        run_cli(&["ik", "orth3r", "--from-q", &csv(&qd), "--deg", "--json", "--no-copies"]);
    assert_eq!(code, 0, "{err}");
    let v2: serde_json::Value = serde_json::from_str(&out2).unwrap();
    assert_eq!(v["solutions"].as_array().unwrap().len(), v2["solutions"].as_array().unwrap().len());
    // Human-readable output works too.
    let (code, out, _) = run_cli(&["ik", "orth3r", "--from-q", &csv(&q)]);
    assert_eq!(code, 0);
    assert!(out.contains("det J"), "{out}");
}

#[test]
fn cli_ik_unreachable_and_malformed() {
    let (code, out, err) = run_cli(&["ik", "orth3r", "--position", "10,0,0", "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(v["solutions"].as_array().unwrap().is_empty());
    assert!(v["reason"].as_str().unwrap().contains("unreachable"));
    for args in [
        vec!["ik", "orth3r", "--position", "1,2"],
        vec!["ik", "orth3r", "--position", "1,x,2"],
        vec!["ik", "orth3r", "--position", "nan,0,0"],
        vec!["ik", "orth3r", "--pose", "1,0,0,0,0,0"],
        vec!["ik", "orth3r"],
        vec!["ik", "orth3r", "--position", "1,0,0", "--from-q", "0,0,0"],
        vec!["ik", "orth3r", "--from-q", "0,0"],
        vec!["ik", "crx10ial", "--position", "1,0,0"],
        vec!["ik", "crx10ial", "--matrix", "1,0,0,0,0,2,0,0,0,0,1,0,0,0,0,1"],
        vec!["ik", "crx10ial", "--quat", "0.5,0,0.5,0,0,0,0"],
        vec!["ik", "no_such_robot", "--position", "1,0,0"],
    ] {
        let (code, _, err) = run_cli(&args);
        assert_eq!(code, 2, "{args:?} should be exit 2; stderr: {err}");
        assert!(err.contains("error"), "{args:?}: {err}");
    }
}

#[test]
fn cli_ik_pose_forms_agree() {
    // --pose (rpy), --matrix and --quat of the same CRX pose give the same solutions.
    let r = bundled("crx10ial").unwrap();
    let q = [0.3, -0.5, 0.8, 1.1, -0.7, 0.4];
    let f = kinematics::fk(&r, &q);
    let rpy = f.rpy();
    let pose = [f.pos.x, f.pos.y, f.pos.z, rpy[0], rpy[1], rpy[2]];
    let m = f.to_matrix4();
    let mut mv = Vec::new();
    for i in 0..4 {
        for j in 0..4 {
            mv.push(m[(i, j)]);
        }
    }
    let uq = f.to_isometry().rotation;
    let quat = [f.pos.x, f.pos.y, f.pos.z, uq.w, uq.i, uq.j, uq.k];
    let mut counts = Vec::new();
    for (flag, vals) in
        [("--pose", pose.to_vec()), ("--matrix", mv), ("--quat", quat.to_vec()), ("--from-q", q.to_vec())]
    {
        let (code, out, err) = run_cli(&["ik", "crx10ial", flag, &csv(&vals), "--json", "--no-copies"]);
        assert_eq!(code, 0, "{flag}: {err}");
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        let sols = v["solutions"].as_array().unwrap();
        let found = sols.iter().any(|s| {
            let sq: Vec<f64> = s["q"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
            torus_distance(&sq, &q) < 1e-8
        });
        assert!(found, "{flag}: generating configuration not found: {out}");
        counts.push(sols.len());
    }
    assert!(counts.iter().all(|c| *c == counts[0]), "{counts:?}");
    let _ = wrap_to_pi(0.0);
}

/// orth3r with every joint limited to +-1000 rad: about 318 values per joint, 3.2e7 copies per
/// solution (issue 15 item 12: the enumeration used 3.4 GB and aborted).
fn wide_limits_orth3r() -> Robot {
    let mut r = bundled("orth3r").unwrap();
    for j in r.joints.iter_mut() {
        j.limits.q_min = -1000.0;
        j.limits.q_max = 1000.0;
        j.limits.continuous = false;
    }
    r
}

#[test]
fn copies_beyond_max_copies_are_refused_before_enumerating() {
    let r = wide_limits_orth3r();
    let t = Target::from_q(&r, &ORTH3R_4);
    let s = IkSettings::default();
    let res = ik::solve(&r, &t, &s).unwrap();
    assert_eq!(res.solutions.len(), 4);
    let t0 = std::time::Instant::now();
    let count = ik::count_copies(&r, &res.solutions);
    assert!(count > 4 * 300u128.pow(3), "{count}");
    match ik::try_with_copies(&r, &res.solutions, &s) {
        Err(ik::IkError::TooManyCopies { count: c, max, .. }) => {
            assert_eq!((c, max), (count, ik::DEFAULT_MAX_COPIES));
        }
        other => panic!("expected TooManyCopies, got {other:?}"),
    }
    let msg = ik::try_with_copies(&r, &res.solutions, &s).unwrap_err().to_string();
    assert!(msg.contains("max_copies") && msg.contains("MB") && msg.contains("--no-copies"), "{msg}");
    // the infallible form stays bounded: the solutions only
    assert_eq!(ik::with_copies(&r, &res.solutions).len(), 4);
    // the candidate sets propagate the error
    assert!(matches!(ik::candidates_q0(&r, &ORTH3R_4, &t), Err(ik::IkError::TooManyCopies { .. })));
    assert!(matches!(ik::candidate_pairs(&r, &t, &t), Err(ik::IkError::TooManyCopies { .. })));
    assert!(t0.elapsed().as_secs_f64() < 5.0, "{:?}", t0.elapsed());
    // max_copies = 0 is invalid
    let zero = IkSettings { max_copies: 0, ..IkSettings::default() };
    assert!(matches!(ik::try_with_copies(&r, &res.solutions, &zero), Err(ik::IkError::Settings(_))));
}

#[test]
fn count_copies_matches_the_enumeration() {
    // bundled limits (+-2 pi on orth3r: 8 values per solution), and narrow / shifted limits
    let mut r = bundled("orth3r").unwrap();
    let t = Target::from_q(&r, &ORTH3R_4);
    let res = ik::solve(&r, &t, &IkSettings::default()).unwrap();
    for (lo, hi) in [(-2.0 * PI, 2.0 * PI), (0.82, 5.46), (-7.0, 1.0), (-0.1, 0.1)] {
        r.joints[1].limits.q_min = lo;
        r.joints[1].limits.q_max = hi;
        let all = ik::try_with_copies(&r, &res.solutions, &IkSettings::default()).unwrap();
        assert_eq!(ik::count_copies(&r, &res.solutions), all.len() as u128, "limits [{lo}, {hi}]");
    }
}

#[test]
fn cli_ik_too_many_copies_is_exit_2_naming_the_setting() {
    let dir = std::env::temp_dir().join(format!("cuspidal_ik_copies_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("wide.toml");
    std::fs::write(&f, crate::common::to_mdh_toml(&wide_limits_orth3r())).unwrap();
    let q = csv(&ORTH3R_4);
    let (code, out, err) = run_cli(&["ik", f.to_str().unwrap(), "--from-q", &q]);
    if err.contains("q_min") || err.contains("q_max") {
        // a loader that refuses +-1000 rad limits is also a fix at the root
        assert_eq!(code, 2, "{err}");
        return;
    }
    assert_eq!(code, 2, "{out}{err}");
    assert!(err.contains("max_copies") && err.contains("--no-copies"), "{err}");
    let (code, _, err) = run_cli(&["ik", f.to_str().unwrap(), "--from-q", &q, "--no-copies"]);
    assert_eq!(code, 0, "{err}");
}

#[test]
fn ik_entry_points_check_configuration_sizes() {
    let crx = bundled("crx10ial").unwrap();
    assert!(matches!(
        Target::try_from_q(&crx, &[0.1, 0.2, 0.3]),
        Err(ik::IkError::SizeMismatch { dof: 6, got: 3, .. })
    ));
    assert!(matches!(Target::try_from_q(&crx, &[f64::NAN; 6]), Err(ik::IkError::NonFinite { .. })));
    assert!(Target::try_from_q(&crx, &[0.1; 6]).is_ok());
    let e = std::panic::catch_unwind(|| Target::from_q(&crx, &[0.1, 0.2, 0.3])).unwrap_err();
    let msg = e.downcast_ref::<String>().cloned().unwrap_or_default();
    assert!(msg.contains("3 values") && msg.contains("6 joints"), "{msg}");
}

/// Issue 16.2b: singular 6R poses with a positive-dimensional solution set report it (joints,
/// relation, `continuum` in the result) with the original configuration on it; the UR home pose
/// is never `unreachable`.
#[test]
fn continuum_at_singular_6r_poses() {
    let s = settings();
    for (name, q, relation) in [
        ("jaco2s6", vec![0.3, 3.0, 1.5, 0.6, PI, 0.7], "q4 + q6"),
        ("crx10ial", vec![0.0, 0.0, -PI / 2.0, 0.0, 0.0, 0.0], "q1 + q4"),
        // q5 = 0: axes 2, 3, 4, 6 parallel, the planar 4R chain inside its reach: a curved
        // one-parameter family in q2, q3, q4, q6 keeping the planar angle q2 + q3 + q4 + q6.
        ("ur10", vec![0.3, -1.2, 1.0, -0.7, 0.0, 0.4], "q2 + q3 + q4 + q6"),
    ] {
        let r = bundled(name).unwrap();
        let t = Target::Pose(kinematics::fk(&r, &q));
        let res = ik::solve(&r, &t, &s).unwrap();
        assert!(res.reason.as_deref().unwrap_or("").starts_with("continuum"), "{name}: {:?}", res.reason);
        let c = res
            .continuum
            .iter()
            .find(|c| c.contains(&q))
            .unwrap_or_else(|| panic!("{name}: {:?}", res.continuum));
        assert!(c.relation.as_deref().unwrap_or("").starts_with(relation), "{name}: {:?}", c.relation);
        if name == "ur10" {
            assert_eq!(c.joints, [2, 3, 4, 6], "{c:?}");
        }
        // No isolated solution lies on a reported component.
        assert!(res.solutions.iter().all(|x| !res.continuum.iter().any(|c| c.contains(&x.q))), "{name}");
    }
    let r = bundled("ur10").unwrap();
    let q = [0.0, -PI / 2.0, 0.0, -PI / 2.0, 0.0, 0.0];
    let t = Target::Pose(kinematics::fk(&r, &q));
    let res = ik::solve(&r, &t, &s).unwrap();
    assert!(!res.solutions.is_empty() || !res.continuum.is_empty(), "ur10 home: {:?}", res.reason);
    assert!(!res.reason.as_deref().unwrap_or("").starts_with("unreachable"), "{:?}", res.reason);
    // The home pose is an isolated, degenerate solution, not a continuum: axes 2, 3, 4, 6 are
    // parallel and coplanar with the arm fully stretched (axis 6 at |a2| + |a3| + d5 from axis 2,
    // the planar chain's maximal reach), so the planar subproblem has the single solution and
    // stepping along either null direction leaves the solution set at second order. It is
    // reported once, with multiplicity >= 2, and no continuum.
    assert!(res.continuum.is_empty(), "{res:?}");
    let home = res.solutions.iter().find(|x| torus_distance(&x.q, &q) < 1e-4).expect("home solution");
    assert!(home.multiplicity >= 2, "{home:?}");
    // Isolation: Newton runs started 0.05 rad around home all come back to it (on the UR q5 = 0
    // continuum above they land all along the curve, up to 0.05 rad apart).
    let mut rng = ChaCha8Rng::seed_from_u64(1616);
    let tight = IkSettings { tol_residual: 1e-12, max_polish_iter: 200, ..s.clone() };
    let spread = |q0: &[f64], rng: &mut ChaCha8Rng| {
        let t = Target::Pose(kinematics::fk(&r, q0));
        let mut worst = 0.0f64;
        for _ in 0..40 {
            let dir: Vec<f64> = (0..6).map(|_| rng.random_range(-1.0..1.0)).collect();
            let n = dir.iter().map(|x| x * x).sum::<f64>().sqrt();
            let mut x: Vec<f64> = q0.iter().zip(&dir).map(|(a, d)| a + 0.05 * d / n).collect();
            if newton::polish(&r, &t, &mut x, &tight).is_some() {
                worst = worst.max(torus_distance(&x, q0));
            }
        }
        worst
    };
    let at_home = spread(&q, &mut rng);
    let on_curve = spread(&[0.3, -1.2, 1.0, -0.7, 0.0, 0.4], &mut rng);
    eprintln!("newton spread from 0.05 rad: home {at_home:e}, ur10 q5 = 0 continuum {on_curve:e}");
    assert!(at_home < 1e-4 && on_curve > 1e-2, "home {at_home:e}, continuum {on_curve:e}");
    for i in 0..res.solutions.len() {
        for j in 0..i {
            assert!(torus_distance(&res.solutions[i].q, &res.solutions[j].q) > 1e-3, "{res:?}");
        }
    }
}

/// Issue 16.2b: target frames 1e-9 away (a random 1e-9 m translation and 1e-9 rad rotation in
/// task space, 30 per pose) from the continuum poses have isolated solution sets: no continuum
/// is reported, at most 16 solutions, and every root of the 200-start Newton reference (refined
/// to 1e-13) lies within 1e-3 rad of a solver solution. (A joint-space offset moves the pose
/// along the range of J only, i.e. onto another continuum pose.)
#[test]
fn near_continuum_poses_are_isolated() {
    let mut rng = ChaCha8Rng::seed_from_u64(162);
    let unit = |rng: &mut ChaCha8Rng| {
        let v = nalgebra::Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        v / v.norm()
    };
    for (name, qs) in [
        ("jaco2s6", vec![0.3, 3.0, 1.5, 0.6, PI, 0.7]),
        ("crx10ial", vec![0.0, 0.0, -PI / 2.0, 0.0, 0.0, 0.0]),
        ("ur10", vec![0.3, -1.2, 1.0, -0.7, 0.0, 0.4]),
        ("ur10", vec![0.0, -PI / 2.0, 0.0, -PI / 2.0, 0.0, 0.0]),
    ] {
        let r = bundled(name).unwrap();
        let f0 = kinematics::fk(&r, &qs);
        for k in 0..30 {
            let dp = unit(&mut rng) * 1e-9;
            let w = unit(&mut rng) * 1e-9;
            let rot = nalgebra::Rotation3::new(w).into_inner() * f0.rot;
            let t = Target::Pose(Frame { rot, pos: f0.pos + dp });
            let res = ik::solve(&r, &t, &settings()).unwrap();
            check_solutions(&r, &t, &res.solutions);
            assert!(res.continuum.is_empty(), "{name} {k}: {:?}", res.reason);
            let mut confirmed = newton::reference_solutions(&r, &t, 200, 162 + k, DEDUPE);
            // Roots only: next to a continuum pose the residual stays ~1e-12 along stretches of
            // the nearby curve (e.g. 5.8e-13 at a point that no Newton step improves); a root
            // polishes to the rounding floor.
            let floor = IkSettings { tol_residual: 1e-13, max_polish_iter: 200, ..settings() };
            confirmed.retain_mut(|c| newton::polish(&r, &t, c, &floor).is_some());
            for c in &confirmed {
                let d = nearest(&res.solutions, c);
                assert!(d <= 1e-3, "{name} {k}: confirmed {c:?} lost ({d:e}); reason {:?}", res.reason);
            }
            assert!(res.solutions.len() <= 16, "{name} {k}: {}", res.solutions.len());
        }
    }
}
