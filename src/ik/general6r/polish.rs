//! Newton polishing of 6R candidates on the full pose equations.
//!
//! Residual of a configuration: `max(|p(q) - p*| (m), angle(R(q)^T R*) (rad))`, in the world
//! frame. A Newton step solves `J dq = [p* - p; log(R* R^T)]` with the geometric Jacobian at the
//! tool point ([`kinematics::jacobian_from`]); near a singular `J` the step is the minimum-norm
//! least-squares step (SVD with a relative cut-off), so polishing converges (linearly) onto
//! solutions at singularities too.

use crate::kinematics;
use crate::math::{rotation_angle, Frame};
use crate::robot::Robot;
use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

/// Rotation vector (axis times angle, rad) of a rotation matrix, robust near 0 and pi.
pub fn log_so3(r: &Matrix3<f64>) -> Vector3<f64> {
    let v = Vector3::new(r[(2, 1)] - r[(1, 2)], r[(0, 2)] - r[(2, 0)], r[(1, 0)] - r[(0, 1)]);
    let s = 0.5 * v.norm();
    let c = 0.5 * (r.trace() - 1.0);
    let angle = s.atan2(c);
    if angle < 1e-6 {
        return v * 0.5;
    }
    if angle < 3.0 {
        return v * (0.5 * angle / s);
    }
    // Near pi: axis from the symmetric part, sign from the skew part.
    let b = (r + r.transpose()) * 0.5 - Matrix3::identity() * c;
    // b = (1 - c) u u^T
    let mut k = 0;
    for i in 1..3 {
        if b[(i, i)] > b[(k, k)] {
            k = i;
        }
    }
    let mut u: Vector3<f64> = b.column(k).into_owned();
    u /= u.norm().max(1e-300);
    if u.dot(&v) < 0.0 {
        u = -u;
    }
    u * angle
}

/// Pose residual of `q` (rad) against `target`: `max(position error (m), rotation angle (rad))`.
pub fn residual(robot: &Robot, q: &[f64; 6], target: &Frame) -> f64 {
    let t = kinematics::fk(robot, q);
    let dp = (t.pos - target.pos).norm();
    let dr = rotation_angle(&(t.rot.transpose() * target.rot));
    dp.max(dr)
}

/// Error twist `[p* - p; log(R* R^T)]` and residual at `q`.
fn error(robot: &Robot, q: &[f64; 6], target: &Frame) -> (Vector6<f64>, f64, Matrix6<f64>) {
    let d = kinematics::forward(robot, q);
    let jm = kinematics::jacobian_from(&d);
    let dp = target.pos - d.tool.pos;
    let w = log_so3(&(target.rot * d.tool.rot.transpose()));
    let e = Vector6::new(dp.x, dp.y, dp.z, w.x, w.y, w.z);
    (e, dp.norm().max(w.norm()), jm)
}

fn step(jm: &Matrix6<f64>, e: &Vector6<f64>) -> Vector6<f64> {
    if let Some(dq) = jm.lu().solve(e) {
        // Reject steps from an ill-conditioned inverse (fall through to SVD).
        if dq.iter().all(|x| x.is_finite()) && dq.norm() < 1e3 {
            let r = jm * dq - e;
            if r.norm() <= 1e-6 * (1.0 + e.norm()) {
                return dq;
            }
        }
    }
    let svd = jm.svd(true, true);
    let smax = svd.singular_values.max();
    svd.solve(e, 1e-12 * smax.max(1e-300)).unwrap_or_else(|_| Vector6::zeros())
}

/// Newton-polish `q` (rad) in place towards `target`; returns the final residual.
///
/// At most `max_iter` steps; a step longer than `max_step` rad (max-norm) is scaled down.
/// Stops early once the residual is below `tol / 100` or stops decreasing after reaching `tol`.
pub fn polish(
    robot: &Robot,
    q: &mut [f64; 6],
    target: &Frame,
    tol: f64,
    max_iter: usize,
    max_step: f64,
) -> f64 {
    let (mut e, mut res, mut jm) = error(robot, q, target);
    for _ in 0..max_iter {
        if res <= tol * 1e-2 {
            break;
        }
        let mut dq = step(&jm, &e);
        let m = dq.amax();
        if !m.is_finite() {
            break;
        }
        if m > max_step {
            dq *= max_step / m;
        }
        let mut qn = *q;
        for i in 0..6 {
            qn[i] += dq[i];
        }
        let (en, rn, jn) = error(robot, &qn, target);
        if rn >= res && res <= tol {
            break;
        }
        *q = qn;
        e = en;
        res = rn;
        jm = jn;
    }
    residual(robot, q, target)
}
