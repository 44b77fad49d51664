//! Damped Newton (Levenberg–Marquardt) on the full forward-kinematics equations: the polishing
//! step of every IK solver, and an independent multi-start Newton reference solver used to test
//! completeness.
//!
//! # Equations
//! - Position task: `e = p_target - p(q)` (m), Jacobian `Jv` (3 x 3).
//! - Pose task: `e = [p_target - p(q); log(R_target R(q)^T)]` (m; rad, world frame), Jacobian
//!   `J = [Jv; Jw]` (6 x 6), both from [`kinematics::jacobian_from`].
//!
//! The *residual* of a configuration is `max(|p_target - p(q)|, angle(R(q)^T R_target))` (m and
//! rad; only the first term for position tasks), see [`residual`].

use super::{IkSettings, Target};
use crate::kinematics;
use crate::math::{torus_distance, wrap_to_pi, Frame};
use crate::robot::{Robot, Task, MAX_JOINTS};
use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

/// Largest joint step (rad, max over joints) of one Newton iteration; longer steps are scaled
/// down. Keeps the polish from jumping to a different solution.
const MAX_STEP: f64 = 0.5;

/// The polish stops early once the residual is below this fraction of the tolerance.
const EARLY_STOP: f64 = 1e-3;

/// Residual of `q` (rad) with respect to `target`: the position error (m) for position
/// targets, the max of position error (m) and rotation angle error (rad) for pose targets.
///
/// # Panics
/// When `q` has fewer than `robot.dof()` entries (see [`crate::kinematics`], `# Sizes`).
#[track_caller]
pub fn residual(robot: &Robot, target: &Target, q: &[f64]) -> f64 {
    let tool = kinematics::fk(robot, q);
    residual_of(&tool, target)
}

fn residual_of(tool: &Frame, target: &Target) -> f64 {
    match target {
        Target::Position(p) => (tool.pos - p).norm(),
        Target::Pose(f) => {
            let (dp, da) = tool.distance(f);
            dp.max(da)
        }
    }
}

/// Error vector `[dp; dw]` (dw zero for position targets) at a tool frame.
fn error_of(tool: &Frame, target: &Target) -> Vector6<f64> {
    match target {
        Target::Position(p) => {
            let d = p - tool.pos;
            Vector6::new(d.x, d.y, d.z, 0.0, 0.0, 0.0)
        }
        Target::Pose(f) => {
            let d = f.pos - tool.pos;
            let w = log_so3(&(f.rot * tool.rot.transpose()));
            Vector6::new(d.x, d.y, d.z, w.x, w.y, w.z)
        }
    }
}

/// Rotation vector (rad) `w` with `exp([w]x) = r`, accurate to rounding near the identity
/// (`0.5 vee(R - R^T)` scaled by `theta / sin(theta)`, `theta` from `atan2`) and near `pi`
/// (axis from the symmetric part).
pub fn log_so3(r: &Matrix3<f64>) -> Vector3<f64> {
    let v = 0.5 * Vector3::new(r[(2, 1)] - r[(1, 2)], r[(0, 2)] - r[(2, 0)], r[(1, 0)] - r[(0, 1)]);
    let s = v.norm();
    let c = 0.5 * (r.trace() - 1.0);
    let theta = s.atan2(c);
    if theta < 1e-8 {
        return v;
    }
    if theta < std::f64::consts::PI - 1e-6 {
        return v * (theta / s);
    }
    // Near pi: the symmetric part is cos(theta) I + (1 - cos(theta)) a a^T.
    let b = ((r + r.transpose()) * 0.5 - Matrix3::identity() * c) / (1.0 - c);
    let k = (0..3).max_by(|&i, &j| b[(i, i)].total_cmp(&b[(j, j)])).unwrap_or(0);
    let mut a: Vector3<f64> = b.column(k).into_owned();
    a /= a.norm().max(1e-300);
    // Orient the axis with the (small) antisymmetric part.
    if a.dot(&v) < 0.0 {
        a = -a;
    }
    a * theta
}

/// Whether the target kind fits the robot's task.
fn fits(robot: &Robot, target: &Target) -> bool {
    matches!((robot.task, target), (Task::Position, Target::Position(_)) | (Task::Pose, Target::Pose(_)))
}

/// One damped Newton solve from `q` (modified in place). Returns the final residual (whether or
/// not it met `tol`).
fn lm(robot: &Robot, target: &Target, q: &mut [f64], max_iter: usize, tol: f64) -> f64 {
    let n = robot.dof();
    let mut d = kinematics::forward(robot, q);
    let mut r = residual_of(&d.tool, target);
    let mut e = error_of(&d.tool, target);
    let mut lambda = 0.0f64;
    let mut trial = [0.0; MAX_JOINTS];
    for _ in 0..max_iter {
        if r <= EARLY_STOP * tol || !r.is_finite() {
            break;
        }
        let jm = kinematics::jacobian_from(&d);
        let mut dq = [0.0; MAX_JOINTS];
        let ok = match robot.task {
            Task::Position => {
                let j3: Matrix3<f64> = jm.fixed_view::<3, 3>(0, 0).into_owned();
                let e3 = Vector3::new(e[0], e[1], e[2]);
                let sol = if lambda == 0.0 {
                    j3.lu().solve(&e3)
                } else {
                    let jtj = j3.transpose() * j3 + Matrix3::identity() * lambda;
                    jtj.cholesky().map(|c| c.solve(&(j3.transpose() * e3)))
                };
                match sol {
                    Some(s) if s.iter().all(|x| x.is_finite()) => {
                        dq[..3].copy_from_slice(s.as_slice());
                        true
                    }
                    _ => false,
                }
            }
            Task::Pose => {
                let sol = if lambda == 0.0 {
                    jm.lu().solve(&e)
                } else {
                    let jtj = jm.transpose() * jm + Matrix6::identity() * lambda;
                    jtj.cholesky().map(|c| c.solve(&(jm.transpose() * e)))
                };
                match sol {
                    Some(s) if s.iter().all(|x| x.is_finite()) => {
                        dq[..6].copy_from_slice(s.as_slice());
                        true
                    }
                    _ => false,
                }
            }
        };
        if !ok {
            // Singular Newton system: switch to damping proportional to the Jacobian scale.
            let scale = (jm.norm_squared() / n as f64).max(1e-12);
            lambda = if lambda == 0.0 { 1e-9 * scale } else { lambda * 10.0 };
            if lambda > 1e6 * scale {
                break;
            }
            continue;
        }
        let step = dq[..n].iter().fold(0.0f64, |m, x| m.max(x.abs()));
        if step > MAX_STEP {
            let s = MAX_STEP / step;
            dq[..n].iter_mut().for_each(|x| *x *= s);
        }
        for i in 0..n {
            trial[i] = q[i] + dq[i];
        }
        let dt = kinematics::forward(robot, &trial[..n]);
        let et = error_of(&dt.tool, target);
        if et.norm() < e.norm() {
            q.copy_from_slice(&trial[..n]);
            d = dt;
            e = et;
            r = residual_of(&d.tool, target);
            lambda = if lambda < 1e-12 { 0.0 } else { lambda * 0.1 };
            if step < 1e-16 {
                break;
            }
        } else {
            if r <= 1e-2 * tol {
                // Near the rounding floor: no further progress is possible or needed.
                break;
            }
            let scale = (jm.norm_squared() / n as f64).max(1e-12);
            lambda = if lambda == 0.0 { 1e-6 * scale } else { lambda * 10.0 };
            if lambda > 1e8 * scale {
                break;
            }
        }
    }
    r
}

/// Polish `q` (rad, modified in place) onto `target` by damped Newton on the full FK equations.
///
/// # Behavior
/// Pure Newton steps while they reduce the error, Levenberg–Marquardt damping otherwise, steps
/// capped at 0.5 rad per joint, at most `settings.max_polish_iter` iterations.
///
/// # Returns
/// `Some(residual)` when the final residual (m / rad, see [`residual`]) is at most
/// `settings.tol_residual`, else `None` (then `q` holds the last iterate). Also `None` when the
/// target kind does not fit the task or `q.len() != robot.dof()`.
pub fn polish(robot: &Robot, target: &Target, q: &mut [f64], settings: &IkSettings) -> Option<f64> {
    if !fits(robot, target) || q.len() != robot.dof() {
        return None;
    }
    let r = lm(robot, target, q, settings.max_polish_iter, settings.tol_residual);
    (r <= settings.tol_residual).then_some(r)
}

/// Iterations of each reference Newton run.
const REFERENCE_MAX_ITER: usize = 200;

/// Residual (m / rad) a reference Newton run must reach to count as a solution.
pub const REFERENCE_TOL: f64 = 1e-10;

/// One reference run: damped Newton, then, when it converged, a fresh undamped restart from the
/// result, which refines solutions that the damping left at a residual just under the tolerance
/// near singularities.
fn reference_run(robot: &Robot, target: &Target, q: &mut [f64]) -> f64 {
    let r = lm(robot, target, q, REFERENCE_MAX_ITER, REFERENCE_TOL);
    if r <= REFERENCE_TOL && r > EARLY_STOP * REFERENCE_TOL {
        let mut q2 = q.to_vec();
        let r2 = lm(robot, target, &mut q2, REFERENCE_MAX_ITER, REFERENCE_TOL);
        if r2 < r {
            q.copy_from_slice(&q2);
            return r2;
        }
    }
    r
}

/// Independent multi-start Newton reference: every solution found from `starts` random
/// configurations drawn uniformly on the torus `(-pi, pi]^n` (ChaCha8 seeded with `seed`).
///
/// # Behavior
/// Each start runs damped Newton ([`polish`]'s iteration, up to 200 iterations); a run counts
/// when its residual is at most [`REFERENCE_TOL`] (1e-10 m / rad). Converged configurations are
/// wrapped to `(-pi, pi]` and deduplicated: two are one when their torus distance
/// ([`torus_distance`], rad) is at most `dedupe_tol`. Used by the tests to check completeness of
/// the algebraic solvers; it is slow (`starts` Newton runs) and not complete itself.
///
/// # Returns
/// The distinct solutions (rad), in order of discovery. Empty when the target kind does not fit
/// the task.
pub fn reference_solutions(
    robot: &Robot,
    target: &Target,
    starts: usize,
    seed: u64,
    dedupe_tol: f64,
) -> Vec<Vec<f64>> {
    use rand::{Rng, SeedableRng};
    use rayon::prelude::*;
    let n = robot.dof();
    if !fits(robot, target) {
        return Vec::new();
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let pi = std::f64::consts::PI;
    let inits: Vec<Vec<f64>> =
        (0..starts).map(|_| (0..n).map(|_| rng.random_range(-pi..pi)).collect()).collect();
    let found: Vec<Option<Vec<f64>>> = inits
        .into_par_iter()
        .map(|mut q| {
            let r = reference_run(robot, target, &mut q);
            if r <= REFERENCE_TOL {
                q.iter_mut().for_each(|x| *x = wrap_to_pi(*x));
                Some(q)
            } else {
                None
            }
        })
        .collect();
    let mut out: Vec<Vec<f64>> = Vec::new();
    for q in found.into_iter().flatten() {
        if !out.iter().any(|p| torus_distance(p, &q) <= dedupe_tol) {
            out.push(q);
        }
    }
    out
}

/// Run the reference Newton from one given start `q` (rad); `Some(wrapped solution)` when it
/// converges to [`REFERENCE_TOL`]. Used by tests to confirm solutions near a known
/// configuration.
pub fn reference_from(robot: &Robot, target: &Target, q: &[f64]) -> Option<Vec<f64>> {
    if !fits(robot, target) || q.len() != robot.dof() {
        return None;
    }
    let mut q = q.to_vec();
    let r = reference_run(robot, target, &mut q);
    (r <= REFERENCE_TOL).then(|| q.iter().map(|x| wrap_to_pi(*x)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::bundled;
    use rand::{Rng, SeedableRng};

    #[test]
    fn polish_converges_from_nearby_start() {
        // Seed 7; a 1e-3 rad perturbation of a random configuration polishes back to
        // residual <= 1e-10 for both task kinds.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for name in ["orth3r", "nonorth3r", "crx10ial", "ur10"] {
            let r = bundled(name).unwrap();
            let n = r.dof();
            for _ in 0..50 {
                let q: Vec<f64> = (0..n).map(|_| rng.random_range(-3.0..3.0)).collect();
                let tool = kinematics::fk(&r, &q);
                let target = match r.task {
                    Task::Position => Target::Position(tool.pos),
                    Task::Pose => Target::Pose(tool),
                };
                let mut q1: Vec<f64> = q.iter().map(|x| x + rng.random_range(-1e-3..1e-3)).collect();
                let res = polish(&r, &target, &mut q1, &IkSettings::default());
                assert!(res.is_some(), "{name}: polish failed from q = {q:?}");
                assert!(residual(&r, &target, &q1) <= 1e-10);
            }
        }
    }

    #[test]
    fn log_so3_inverts_exp() {
        use nalgebra::Rotation3;
        // Angles from 1e-12 to pi - 1e-9: exp(log(R)) = R to 1e-14, |w| = angle to 1e-12.
        for (k, angle) in
            [1e-12, 1e-7, 1e-3, 0.5, 2.0, 3.0, std::f64::consts::PI - 1e-7, std::f64::consts::PI - 1e-9]
                .iter()
                .enumerate()
        {
            let axis = nalgebra::Unit::new_normalize(Vector3::new(0.3 + k as f64, -0.5, 0.8));
            let r = *Rotation3::from_axis_angle(&axis, *angle).matrix();
            let w = log_so3(&r);
            let r2 = *Rotation3::new(w).matrix();
            assert!((r - r2).norm() < 1e-14, "angle {angle}");
            assert!((w.norm() - angle).abs() < 1e-12, "angle {angle}");
        }
    }

    #[test]
    fn polish_rejects_wrong_target_kind() {
        let r = bundled("orth3r").unwrap();
        let mut q = vec![0.0; 3];
        let t = Target::Pose(Frame::identity());
        assert!(polish(&r, &t, &mut q, &IkSettings::default()).is_none());
    }

    #[test]
    fn polish_fails_on_unreachable_target() {
        // orth3r reaches at most 2.25 + 0.5 m; a point 10 m away is never a solution.
        let r = bundled("orth3r").unwrap();
        let mut q = vec![0.1, 0.2, 0.3];
        let t = Target::Position(Vector3::new(10.0, 0.0, 0.0));
        assert!(polish(&r, &t, &mut q, &IkSettings::default()).is_none());
    }

    #[test]
    fn reference_finds_the_generating_configuration() {
        // orth3r, seed 3, 300 starts: the configuration that generated the target is among the
        // distinct reference solutions (torus distance 1e-6).
        let r = bundled("orth3r").unwrap();
        let q = [0.3, -1.1, 2.0];
        let t = Target::Position(kinematics::fk(&r, &q).pos);
        let sols = reference_solutions(&r, &t, 300, 3, 1e-6);
        assert!(!sols.is_empty() && sols.len() <= 4, "{sols:?}");
        assert!(sols.iter().any(|s| torus_distance(s, &q) < 1e-6));
        for s in &sols {
            assert!(residual(&r, &t, s) <= REFERENCE_TOL);
        }
    }
}
