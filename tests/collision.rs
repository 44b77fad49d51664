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
