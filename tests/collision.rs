//! Collision bodies: an obstacle that splits an aspect component changes the connectivity
//! answer; a thin obstacle is never tunnelled by a checked segment or a returned path.

use cuspidal::aspects::{self, AspectMap, AspectSettings, Location, PathSettings, Sampler};
use cuspidal::collision::{CollisionModel, Scene};
use cuspidal::kinematics;
use cuspidal::robot::{self, Robot};
use std::f64::consts::PI;
use std::sync::Arc;

/// A 2 mm thick strip in the plane `x = 0`, `1.1 < y < 3` m, `|z| < 0.1` m: joint 1 of the
/// non-orthogonal 3R cannot turn its first link (along x1 at z = 0, 1.178 m long, radius
/// 0.05 m) through it.
const PLATE: &str = "margin = 0.0\ntolerance = 0.001\n[[obstacles]]\nname = \"plate\"\nshape = \"box\"\n\
                     half_extents = [0.001, 0.95, 0.1]\nxyz = [0.0, 2.05, 0.0]\n";

fn settings() -> AspectSettings {
    AspectSettings {
        sampler: Sampler::Roadmap,
        roadmap_samples: 20000,
        roadmap_k: 12,
        seed: 1,
        ..AspectSettings::default()
    }
}

/// `(q2, q3)` on a 0.25 rad grid where `(0, q2, q3)` and `(pi, q2, q3)` are free of the plate
/// and `mu >= 0.05`.
fn free_pair(r: &Robot, cm: &CollisionModel) -> (Vec<f64>, Vec<f64>) {
    for i in 0..25 {
        for k in 0..25 {
            let (q2, q3) = (-3.0 + 0.25 * i as f64, -3.0 + 0.25 * k as f64);
            let qa = vec![0.0, q2, q3];
            let qb = vec![PI, q2, q3];
            if kinematics::scaled_det(r, &qa).abs() >= 0.05 && cm.is_free(&qa) && cm.is_free(&qb) {
                return (qa, qb);
            }
        }
    }
    panic!("no free pair")
}

/// Without the plate, `(0, q2, q3)` and `(pi, q2, q3)` (same `det J`, joint 1 does not enter
/// it) lie in one component and a path joins them. With the plate they lie in two different
/// components (joint 1 has limits +-2 pi, so the only way round crosses the plate), the map
/// says so, and the path query fails; a configuration on the same side stays connected.
#[test]
fn obstacle_splits_a_component() {
    let r = robot::load("nonorth3r").unwrap();
    let scene = Scene::parse(PLATE, "plate.toml").unwrap();
    let with = Arc::new(CollisionModel::new(&r, Some(&scene)).unwrap());
    let without = Arc::new(CollisionModel::new(&r, None).unwrap());
    let (qa, qb) = free_pair(&r, &with);
    let ps = PathSettings::default();

    let m0 = aspects::build_with_collision(&r, &settings(), Some(without)).unwrap();
    let c0 = m0.connected(&qa, &qb).unwrap();
    assert!(c0.same_component, "without the plate: {c0:?}");
    assert!(m0.path(&qa, &qb, &ps).unwrap().connected());

    let m1 = aspects::build_with_collision(&r, &settings(), Some(with.clone())).unwrap();
    let c1 = m1.connected(&qa, &qb).unwrap();
    assert!(
        matches!(c1.a, Location::Component { .. }) && matches!(c1.b, Location::Component { .. }),
        "{c1:?}"
    );
    assert!(!c1.same_component, "the plate must split the component: {c1:?}");
    assert!(!m1.path(&qa, &qb, &ps).unwrap().connected());
    // Same side of the plate (q1 from 0 to -1.2 rad): still connected, and the path clears it.
    let qc = vec![-1.2, qa[1], qa[2]];
    if with.is_free(&qc) {
        let p = m1.path(&qa, &qc, &ps).unwrap();
        assert!(p.connected(), "{}", p.reason);
        assert_dense_free(&with, &p.waypoints);
    }
}

/// The scenario of experiments/collision_amc.toml: after the ball is placed, the time-optimal
/// return from q_b1 to q_a2 (another IKS of z_a in the same aspect) is collision-free at and
/// between the verification substeps, while the return to q_a1 collides with the ball, and the
/// check names it.
#[test]
fn ocp_return_is_checked_against_the_obstacle() {
    let r = robot::load("nonorth3r").unwrap();
    let path = format!("{}/experiments/scenes/nonorth3r_block.toml", env!("CARGO_MANIFEST_DIR"));
    let scene = Scene::load(std::path::Path::new(&path)).unwrap();
    let cm = CollisionModel::new(&r, Some(&scene)).unwrap();
    let s = cuspidal::ocp::OcpSettings::default();
    let qb1 = [0.3, 5.083185, 1.9];
    for (qt, free) in [([-1.674004, 2.13356, 1.258117], true), ([0.627529, 1.012616, 2.602793], false)] {
        let res = cuspidal::ocp::solve_pair(&r, &qb1, &qt, cuspidal::ocp::Connection::Straight, &s).unwrap();
        assert_eq!(res.status, cuspidal::ocp::OcpStatus::Optimal, "{qt:?}");
        let samples = res.trajectory.as_ref().unwrap().resample(&r, s.verify_substeps);
        let c = cuspidal::ocp::collision::verify_collision(&cm, &samples);
        assert_eq!(c.passed, free, "{qt:?}: {c:?}");
        if !free {
            assert!(c.blocking_pair.as_deref().unwrap().contains("ball"), "{c:?}");
        }
    }
}

/// Independent re-check: samples every 2e-4 rad along the polyline; the exact distance of
/// every pair stays above `margin - tolerance` (the guarantee of the conservative check).
fn assert_dense_free(cm: &CollisionModel, pts: &[Vec<f64>]) {
    for w in pts.windows(2) {
        let len: f64 = w[0].iter().zip(&w[1]).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt();
        let steps = (len / 2e-4).ceil() as usize;
        for i in 0..=steps {
            let t = i as f64 / steps.max(1) as f64;
            let q: Vec<f64> = w[0].iter().zip(&w[1]).map(|(a, b)| a + t * (b - a)).collect();
            let (d, p) = cm.clearance(&q).unwrap();
            assert!(
                d >= cm.margin - cm.tolerance,
                "distance {d} at {q:?} ({})",
                p.map(|p| cm.pair_name(p)).unwrap_or_default()
            );
        }
    }
}

/// Segments that turn joint 1 from 0 to pi sweep link 1 through the 2 mm plate. For every
/// `(q2, q3)` on a 0.25 rad grid with both ends free, the conservative check blocks the segment
/// (naming the plate); for some of them a fixed step between 0.1 and 0.4 rad sees no collision
/// at any of its samples, so a fixed-step check would have tunnelled.
#[test]
fn thin_plate_is_not_tunnelled() {
    let r = robot::load("nonorth3r").unwrap();
    let scene = Scene::parse(PLATE, "plate.toml").unwrap();
    let cm = CollisionModel::new(&r, Some(&scene)).unwrap();
    let mut tested = 0;
    let mut fixed_step_missed = 0;
    for i in 0..25 {
        for k in 0..25 {
            let (q2, q3) = (-3.0 + 0.25 * i as f64, -3.0 + 0.25 * k as f64);
            let (qa, qb) = ([0.0, q2, q3], [PI, q2, q3]);
            if !(cm.is_free(&qa) && cm.is_free(&qb)) {
                continue;
            }
            tested += 1;
            let c = cm.check_segment(&qa, &qb);
            assert!(!c.free, "tunnelled at q2 = {q2}, q3 = {q3}");
            let name = cm.pair_name(c.blocking.unwrap());
            assert!(name.contains("plate"), "{name}");
            let missed = (0..=300).map(|s| 0.1 + 0.001 * s as f64).any(|step| {
                let n = (PI / step).floor() as usize;
                (0..=n).all(|j| cm.is_free(&[j as f64 * step, q2, q3]))
            });
            fixed_step_missed += missed as usize;
        }
    }
    assert!(tested > 50, "only {tested} free segments");
    assert!(fixed_step_missed > 0, "every fixed step saw the plate: the test would not show tunnelling");
}

fn block_scene(r: &Robot) -> CollisionModel {
    let path = format!("{}/experiments/scenes/nonorth3r_block.toml", env!("CARGO_MANIFEST_DIR"));
    let scene = Scene::load(std::path::Path::new(&path)).unwrap();
    CollisionModel::new(r, Some(&scene)).unwrap()
}

/// A ball of radius 0.06 m centred on the tool point of the straight line's midpoint
/// between `qa` and `qb` (the last capsule covers the tool point).
fn ball_on_the_way(r: &Robot, qa: &[f64], qb: &[f64]) -> CollisionModel {
    let mid: Vec<f64> = qa.iter().zip(qb).map(|(a, b)| 0.5 * (a + b)).collect();
    let p = kinematics::fk(r, &mid).pos;
    let text = format!(
        "margin = 0.005\n[[obstacles]]\nname = \"ball\"\nshape = \"sphere\"\nradius = 0.06\nxyz = [{}, {}, {}]\n",
        p.x, p.y, p.z
    );
    CollisionModel::new(r, Some(&Scene::parse(&text, "ball.toml").unwrap())).unwrap()
}

const QA: [f64; 3] = [0.3, 1.0, 2.0];
const QB: [f64; 3] = [0.3, 1.6, 2.0];

/// The collision rows' Jacobian (distance gradients through the node states and, at the
/// interior points, through the exact cubic of `(x_k, u_k, h_k)`) agrees with central finite
/// differences (step 1e-6, tolerance 1e-5 + 1e-4 |value|) on the active rows of the
/// straight-line guess, which passes through the ball.
#[test]
fn ocp_collision_rows_match_finite_differences() {
    use cuspidal::ocp::{self, OcpSettings};
    let r = robot::load("nonorth3r").unwrap();
    let cm = ball_on_the_way(&r, &QA, &QB);
    let s = OcpSettings::default();
    let (p, z) = ocp::build_with_collision(&r, &QA, &QB, None, &s, Some(&cm));
    assert!(p.m_coll() > 0);
    let e = p.eval(&z);
    let pat = p.jac_pattern(&z);
    let act = p.collision.unwrap().activation - p.collision.unwrap().d_min;
    let rows: Vec<usize> = (0..p.m_nl())
        .filter(|&r| p.collision_row(r).is_some() && e.c[r] < act - 0.02)
        .step_by(3)
        .take(12)
        .collect();
    assert!(rows.len() >= 4, "too few active rows: {}", rows.len());
    assert!(rows.iter().any(|&r| p.collision_row(r).unwrap().2 > 0), "no interior-point row");
    let mut cols: Vec<usize> = pat.iter().filter(|(r, _)| rows.contains(r)).map(|&(_, c)| c).collect();
    cols.sort_unstable();
    cols.dedup();
    let d = 1e-6;
    let mut checked = 0;
    for &col in &cols {
        let mut zp = z.clone();
        zp[col] += d;
        let mut zm = z.clone();
        zm[col] -= d;
        let (_, cp) = p.constraints(&zp);
        let (_, cm_) = p.constraints(&zm);
        for &row in &rows {
            let fd = (cp[row] - cm_[row]) / (2.0 * d);
            let an: f64 =
                pat.iter().zip(&e.jac).filter(|((r, c), _)| *r == row && *c == col).map(|(_, v)| v).sum();
            assert!((fd - an).abs() <= 1e-5 + 1e-4 * an.abs(), "row {row} col {col}: fd {fd} analytic {an}");
            checked += 1;
        }
    }
    assert!(checked > 20);
}

/// The straight line from QA to QB moves the tool through the ball: without collision rows
/// the optimal trajectory collides (the check names the ball); with them the OCP is `optimal`
/// and collision-free at and between the verification substeps.
#[test]
fn ocp_with_collision_rows_goes_around_the_ball() {
    use cuspidal::ocp::{self, Connection, OcpSettings, OcpStatus};
    let r = robot::load("nonorth3r").unwrap();
    let cm = ball_on_the_way(&r, &QA, &QB);
    assert!(cm.is_free(&QA) && cm.is_free(&QB));
    let s = OcpSettings::default();
    let plain = ocp::solve_pair(&r, &QA, &QB, Connection::Straight, &s).unwrap();
    assert_eq!(plain.status, OcpStatus::Optimal);
    let c = ocp::collision::verify_collision(&cm, &plain.trajectory.unwrap().resample(&r, s.verify_substeps));
    assert!(!c.passed && c.blocking_pair.unwrap().contains("ball"));
    let res = ocp::solve_pair_with_collision(&r, &QA, &QB, Connection::Straight, &s, Some(&cm)).unwrap();
    assert_eq!(res.status, OcpStatus::Optimal, "{:?} {:?}", res.violated, res.collision);
    let c = res.collision.as_ref().unwrap();
    assert!(c.passed && c.min_distance > cm.margin, "{c:?}");
    assert!(res.t.unwrap() >= plain.t.unwrap() - 1e-6);
}

/// A goal inside the ball (q_a1 of the collision_amc scenario) is `infeasible` before any
/// solve, and the boundary violation names the pair and the node N.
#[test]
fn ocp_goal_in_collision_is_infeasible_naming_the_pair() {
    use cuspidal::ocp::{self, Connection, Family, OcpSettings, OcpStatus};
    let r = robot::load("nonorth3r").unwrap();
    let cm = block_scene(&r);
    let s = OcpSettings::default();
    let (qb1, qa1) = ([0.3, 5.083185, 1.9], [0.627529, 1.012616, 2.602793]);
    let res = ocp::solve_pair_with_collision(&r, &qb1, &qa1, Connection::Straight, &s, Some(&cm)).unwrap();
    assert_eq!(res.status, OcpStatus::Infeasible);
    let b = res.boundary.iter().find(|b| b.family == Family::Collision).unwrap();
    assert_eq!(b.node, s.nodes);
    assert!(b.pair.as_deref().unwrap().contains("ball"), "{b:?}");
}

/// Overhead of the collision rows on the nonorth3r_block scene (run with `--release
/// --ignored --nocapture`): best of 3 wall times of each solve with and without the rows.
#[test]
#[ignore]
fn bench_ocp_collision_overhead() {
    use cuspidal::ocp::{self, Connection, OcpSettings};
    let r = robot::load("nonorth3r").unwrap();
    let cm = block_scene(&r);
    let s = OcpSettings::default();
    let qb1 = [0.3, 5.083185, 1.9];
    let qa2 = [-1.674004, 2.13356, 1.258117];
    let (p, _) = ocp::build_with_collision(&r, &qb1, &qa2, None, &s, Some(&cm));
    println!("pairs {} collision rows {} of {} nonlinear rows", p.coll_pairs(), p.m_coll(), p.m_nl());
    let ball = ball_on_the_way(&r, &QA, &QB);
    for (name, qa, qb, cm) in [
        ("q_b1 -> q_a2", qb1, qa2, &cm),
        ("q_a2 -> q_b1", qa2, qb1, &cm),
        ("QA -> QB (ball on the way)", QA, QB, &ball),
    ] {
        for with in [false, true] {
            let mut best = f64::INFINITY;
            let mut last = None;
            for _ in 0..3 {
                let res = ocp::solve_pair_with_collision(
                    &r,
                    &qa,
                    &qb,
                    Connection::Straight,
                    &s,
                    with.then_some(cm),
                )
                .unwrap();
                best = best.min(res.solve_ms);
                last = Some(res);
            }
            let res = last.unwrap();
            println!(
                "{name} collision rows {with}: {:?} T {:.4} s, {} QPs, {} IPM its, best {:.1} ms (qp {:.1} ms), min distance {:?}",
                res.status,
                res.t.unwrap(),
                res.iterations,
                res.ipm_iterations,
                best,
                res.qp_ms,
                res.collision.map(|c| c.min_distance)
            );
        }
    }
}

/// Joint 1 alone sweeps link 1 (at z = 0) through the ball at q1 ~ 0.7 rad, so no motion from
/// q1 = 0.3 to 1.2 rad is collision-free. Known limitation (see the module docs of
/// `ocp::collision`): the point-wise rows let link 1 jump over the ball between two constrained
/// points (the SQP stretches T until an interval spans the ball); the result must not be
/// `optimal`, and the dense collision check names the ball.
#[test]
fn ocp_blocked_by_the_ball_is_not_optimal_and_names_it() {
    use cuspidal::ocp::{self, Connection, OcpSettings, OcpStatus};
    let r = robot::load("nonorth3r").unwrap();
    let cm = block_scene(&r);
    let s = OcpSettings::default();
    let (qa, qt) = ([0.3, 1.012616, 2.602793], [1.2, 1.012616, 2.602793]);
    assert!(cm.is_free(&qa) && cm.is_free(&qt));
    let res = ocp::solve_pair_with_collision(&r, &qa, &qt, Connection::Straight, &s, Some(&cm)).unwrap();
    assert_ne!(res.status, OcpStatus::Optimal);
    let named = res.violated.iter().flat_map(|v| v.pairs.iter()).any(|p| p.contains("ball"))
        || res
            .collision
            .as_ref()
            .is_some_and(|c| !c.passed && c.blocking_pair.as_deref().unwrap_or("").contains("ball"));
    assert!(named, "{:?} {:?} {:?}", res.status, res.violated, res.collision);
}
