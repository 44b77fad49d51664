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
/// q1 = 0.3 to 1.2 rad is collision-free. With the motion-bound rows (default) no iterate that
/// satisfies them can jump link 1 over the ball between two constrained points, so the SQP
/// ends at a local minimiser of the violation: `infeasible`, the collision family violated and
/// the ball named. With the plain point-wise rows (`collision_motion_bound = false`) the SQP
/// stretches `T` until an interval spans the ball; that result is caught only by the dense
/// check (never `optimal`).
#[test]
fn ocp_blocked_by_the_ball_is_infeasible_and_names_it() {
    use cuspidal::ocp::{self, Connection, Family, OcpSettings, OcpStatus};
    let r = robot::load("nonorth3r").unwrap();
    let cm = block_scene(&r);
    let s = OcpSettings::default();
    let (qa, qt) = ([0.3, 1.012616, 2.602793], [1.2, 1.012616, 2.602793]);
    assert!(cm.is_free(&qa) && cm.is_free(&qt));
    let res = ocp::solve_pair_with_collision(&r, &qa, &qt, Connection::Straight, &s, Some(&cm)).unwrap();
    eprintln!("motion bound: {:?} T {:?} {:?} {:?}", res.status, res.t, res.violated, res.collision);
    assert_eq!(res.status, OcpStatus::Infeasible, "{:?} {:?}", res.violated, res.collision);
    let v = res.violated.iter().find(|v| v.family == Family::Collision).expect("collision family violated");
    assert!(v.pairs.iter().any(|p| p.contains("ball")), "{v:?}");

    let plain = OcpSettings { collision_motion_bound: false, ..OcpSettings::default() };
    let res = ocp::solve_pair_with_collision(&r, &qa, &qt, Connection::Straight, &plain, Some(&cm)).unwrap();
    eprintln!("point-wise: {:?} T {:?} {:?} {:?}", res.status, res.t, res.violated, res.collision);
    assert_ne!(res.status, OcpStatus::Optimal);
}

/// The thin plate of [`PLATE`] between `(0, q2, q3)` and `(pi, q2, q3)` (joint 1 must turn
/// link 1 through it; no collision-free motion exists). The OCP with the motion-bound rows
/// ends `infeasible` naming the plate; with the plain point-wise rows the solver jumps link 1
/// over the 2 mm plate between two constrained points, which the dense check catches (not
/// `optimal`). No returned trajectory is `optimal`, so none tunnels. Independent re-check of
/// the point-wise one: some configuration on its chord-refined samples is inside the plate or
/// on the other side only via it (its joint 1 passes the plate's azimuth pi / 2).
#[test]
fn ocp_thin_plate_is_not_tunnelled() {
    use cuspidal::ocp::{self, Connection, Family, OcpSettings, OcpStatus};
    let r = robot::load("nonorth3r").unwrap();
    let scene = Scene::parse(PLATE, "plate.toml").unwrap();
    let cm = CollisionModel::new(&r, Some(&scene)).unwrap();
    let (qa, qb) = free_pair(&r, &cm);
    let s = OcpSettings::default();
    let res = ocp::solve_pair_with_collision(&r, &qa, &qb, Connection::Straight, &s, Some(&cm)).unwrap();
    eprintln!("motion bound: {:?} T {:?} {:?} {:?}", res.status, res.t, res.violated, res.collision);
    assert_eq!(res.status, OcpStatus::Infeasible, "{:?} {:?}", res.violated, res.collision);
    let v = res.violated.iter().find(|v| v.family == Family::Collision).expect("collision family violated");
    assert!(v.pairs.iter().any(|p| p.contains("plate")), "{v:?}");

    let plain = OcpSettings { collision_motion_bound: false, ..OcpSettings::default() };
    let res = ocp::solve_pair_with_collision(&r, &qa, &qb, Connection::Straight, &plain, Some(&cm)).unwrap();
    eprintln!("point-wise: {:?} T {:?} {:?} {:?}", res.status, res.t, res.violated, res.collision);
    assert_ne!(res.status, OcpStatus::Optimal);
    if let Some(c) = &res.collision {
        if res.status == OcpStatus::VerificationFailed {
            assert!(!c.passed && c.blocking_pair.as_deref().unwrap_or("").contains("plate"), "{c:?}");
        }
    }
}

/// `plan::plan_pairs_with` with a collision model in the [`PlanOptions`]: the straight motion
/// QA -> QB passes through the ball, the planned one is `optimal` and collision-free at and
/// between the verification substeps (min distance above the margin), and an independent
/// re-check of the dense samples (100 per interval) keeps the distance above `margin`.
///
/// [`PlanOptions`]: cuspidal::plan::PlanOptions
#[test]
fn plan_with_collision_model_goes_around_the_ball() {
    use cuspidal::ocp::{OcpSettings, OcpStatus};
    use cuspidal::plan::{plan_pairs_with, PlanOptions};
    let r = robot::load("nonorth3r").unwrap();
    let cm = Arc::new(ball_on_the_way(&r, &QA, &QB));
    let s = OcpSettings::default();
    let opts = PlanOptions { collision: Some(cm.clone()), ..Default::default() };
    let rep = plan_pairs_with(&r, &[(QA.to_vec(), QB.to_vec())], None, &PathSettings::default(), &s, &opts)
        .unwrap();
    let res = &rep.pairs[0].result;
    assert_eq!(res.status, OcpStatus::Optimal, "{:?} {:?}", res.violated, res.collision);
    let c = res.collision.as_ref().expect("collision check reported");
    assert!(c.passed && c.min_distance > cm.margin, "{c:?}");
    let samples = res.trajectory.as_ref().unwrap().resample(&r, 100);
    for sm in &samples {
        let (d, _) = cm.clearance(&sm.q).unwrap();
        assert!(d > cm.margin, "distance {d} at t = {}", sm.t);
    }
}

fn run_cli(args: &[&str]) -> (i32, String, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_cuspidal"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run cuspidal");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn temp_file(name: &str, text: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("cuspidal_coll_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// `plan pair --scene`: the OCP carries the collision rows, so the straight motion through the
/// ball becomes an `optimal` (exit 0) trajectory whose collision check (in the JSON summary)
/// passed with a minimum distance above the margin.
#[test]
fn cli_plan_pair_with_scene_avoids_the_ball() {
    let r = robot::load("nonorth3r").unwrap();
    let mid: Vec<f64> = QA.iter().zip(&QB).map(|(a, b)| 0.5 * (a + b)).collect();
    let p = kinematics::fk(&r, &mid).pos;
    let text = format!(
        "margin = 0.005\n[[obstacles]]\nname = \"ball\"\nshape = \"sphere\"\nradius = 0.06\nxyz = [{}, {}, {}]\n",
        p.x, p.y, p.z
    );
    let scene = temp_file("ball.toml", &text);
    let q = |v: &[f64]| v.iter().map(|x| format!("{x}")).collect::<Vec<_>>().join(",");
    let (code, out, err) = run_cli(&[
        "plan",
        "pair",
        "nonorth3r",
        "--q0",
        &q(&QA),
        "--qT",
        &q(&QB),
        "--scene",
        scene.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(code, 0, "{err}\n{out}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["status"], "optimal");
    assert_eq!(v["collision"]["passed"], true, "{}", v["collision"]);
    assert!(v["collision"]["min_distance"].as_f64().unwrap() > 0.005, "{}", v["collision"]);
}

/// Bad scenes are errors (exit 2) naming the file and the field, never a panic.
#[test]
fn cli_bad_scene_is_a_clear_error() {
    let cases = [
        ("neg.toml", "[[obstacles]]\nname = \"b\"\nshape = \"sphere\"\nradius = -0.1\n", "radius"),
        ("unknown.toml", "margn = 0.1\n", "margn"),
        ("shape.toml", "[[obstacles]]\nname = \"b\"\nshape = \"blob\"\n", "blob"),
        ("margin.toml", "margin = -1\n", "margin"),
        ("syntax.toml", "[[obstacles]\n", "syntax.toml"),
    ];
    for (name, text, field) in cases {
        let p = temp_file(name, text);
        for cmd in [
            &["plan", "pair", "nonorth3r", "--q0", "0,1,2", "--qT", "0,1.5,2"][..],
            &["plan", "amc", "nonorth3r", "--q0", "0.3,1,2"][..],
        ] {
            let mut args: Vec<&str> = cmd.to_vec();
            args.extend(["--scene", p.to_str().unwrap()]);
            let (code, out, err) = run_cli(&args);
            assert_eq!(code, 2, "{name} {cmd:?}: {err}\n{out}");
            assert!(err.contains(field), "{name}: {err}");
            assert!(!err.contains("panicked"), "{name}: {err}");
        }
    }
    let (code, _, err) = run_cli(&[
        "plan",
        "pair",
        "nonorth3r",
        "--q0",
        "0,1,2",
        "--qT",
        "0,1.5,2",
        "--scene",
        "/nonexistent/s.toml",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("/nonexistent/s.toml"), "{err}");
}

/// Pair pruning (`collision_prune`, default on) is exact: on the collision_amc return
/// q_b1 -> q_a2 it leaves some far pairs out of the SQP (`collision_pruned > 0`) and gives the
/// same `optimal` trajectory as the OCP with every pair (`T` within 1e-6 s; the collision
/// check, over every pair, passes with the same minimum distance within 1e-6 m).
#[test]
fn ocp_pair_pruning_gives_the_unpruned_result() {
    use cuspidal::ocp::{self, Connection, OcpSettings, OcpStatus};
    let r = robot::load("nonorth3r").unwrap();
    let cm = block_scene(&r);
    let (qb1, qa2) = ([0.3, 5.083185, 1.9], [-1.674004, 2.13356, 1.258117]);
    let s = OcpSettings::default();
    let pruned = ocp::solve_pair_with_collision(&r, &qb1, &qa2, Connection::Straight, &s, Some(&cm)).unwrap();
    let full_s = OcpSettings { collision_prune: false, ..OcpSettings::default() };
    let full =
        ocp::solve_pair_with_collision(&r, &qb1, &qa2, Connection::Straight, &full_s, Some(&cm)).unwrap();
    assert_eq!(pruned.status, OcpStatus::Optimal);
    assert_eq!(full.status, OcpStatus::Optimal);
    assert!(pruned.collision_pruned.unwrap_or(0) > 0, "{:?}", pruned.collision_pruned);
    assert!((pruned.t.unwrap() - full.t.unwrap()).abs() < 1e-6, "{:?} {:?}", pruned.t, full.t);
    let (a, b) = (pruned.collision.unwrap(), full.collision.unwrap());
    assert!(a.passed && b.passed);
    assert_eq!(a.pairs.len(), cm.pairs.len());
    assert!((a.min_distance - b.min_distance).abs() < 1e-6);
}

/// `plan::amc_with` passes the collision model to every OCP: from q_a2 the other IKS of its
/// point in the same aspect are q_a1 and its `2 pi` copies, all inside the ball, so without an
/// aspect map every pair is `infeasible` before solving (no OCP runs), its boundary violation
/// naming the ball, and there is no winner.
#[test]
fn plan_amc_with_collision_model_rejects_goals_in_the_ball() {
    use cuspidal::ocp::{Family, OcpSettings, OcpStatus};
    use cuspidal::plan::{amc_with, PlanOptions};
    let r = robot::load("nonorth3r").unwrap();
    let cm = Arc::new(block_scene(&r));
    let qa2 = [-1.674004, 2.13356, 1.258117];
    let opts = PlanOptions { collision: Some(cm), ..Default::default() };
    let rep = amc_with(&r, &qa2, None, &PathSettings::default(), &OcpSettings::default(), &opts).unwrap();
    assert!(!rep.pairs.is_empty());
    assert!(rep.best.is_none());
    for p in &rep.pairs {
        assert_eq!(p.result.status, OcpStatus::Infeasible, "{:?}", p.qt);
        let b =
            p.result.boundary.iter().find(|b| b.family == Family::Collision).expect("collision at the goal");
        assert!(b.pair.as_deref().unwrap().contains("ball"), "{b:?}");
    }
}
