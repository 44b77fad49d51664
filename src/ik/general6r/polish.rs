//! Newton polishing of 6R candidates on the full pose equations.
//!
//! Residual of a configuration: `max(|p(q) - p*| (m), angle(R(q)^T R*) (rad))`, in the world
//! frame. A Newton step solves `J dq = [p* - p; log(R* R^T)]` with the geometric Jacobian at the
//! tool point ([`kinematics::jacobian_from`]); near a singular `J` the step is the minimum-norm
//! least-squares step (SVD with a relative cut-off), so polishing converges (linearly) onto
//! solutions at singularities too.

use super::eig::Lu;
use crate::kinematics;
use crate::math::{rotation_angle, Frame};
use crate::robot::Robot;
use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

/// Step halvings of the backtracking line search (down to `2^-40` of the Newton step).
const MAX_HALVINGS: usize = 40;

/// A polished configuration counts as converged when the Newton correction is below this (rad)
/// ...
pub const STEP_TOL: f64 = 1e-9;
/// ... or, when the steps run out or none decreases the residual any more, if it is below this
/// fraction of the tolerance: at an exactly double root the Newton correction cannot shrink below about the
/// square root of the rounding error.
pub const STUCK_FRACTION: f64 = 1e-2;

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

fn rows6(m: &Matrix6<f64>) -> [[f64; 6]; 6] {
    std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)]))
}

fn step(jm: &Matrix6<f64>, e: &Vector6<f64>) -> Vector6<f64> {
    let lu = Lu::new(rows6(jm));
    let mut x: [f64; 6] = std::array::from_fn(|i| e[i]);
    if lu.pivot_ratio > 1e-14 && lu.solve(&mut x) {
        let dq = Vector6::from_column_slice(&x);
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

/// Newton-polish `q` (rad) in place towards `target`; returns the final residual, or
/// `f64::INFINITY` if it did not converge.
///
/// At most `max_iter` steps; a step longer than `max_step` rad (max-norm) is scaled down and
/// halved (up to 40 times) until the residual decreases. Converged means: residual `<= tol`
/// *and* the next Newton correction below [`STEP_TOL`] rad (or, at the end, the residual below
/// [`STUCK_FRACTION`] `* tol`), so that a point in the flat valley
/// between two nearly coincident roots (where the residual can be below `tol` far from either
/// root) is not taken for a solution; the iteration goes on to one of the roots.
pub fn polish(
    robot: &Robot,
    q: &mut [f64; 6],
    target: &Frame,
    tol: f64,
    max_iter: usize,
    max_step: f64,
) -> f64 {
    polish_from(robot, q, target, tol, max_iter, max_step, None).0
}

/// Result of [`polish_budgeted`].
#[derive(Clone, Copy, Debug)]
pub struct Polished {
    /// Final residual (m or rad); `f64::INFINITY` if not converged.
    pub residual: f64,
    /// Residual of the start.
    pub initial: f64,
    /// Geometric Jacobian at the final configuration.
    pub jacobian: Matrix6<f64>,
}

/// Iteration budget of [`polish_budgeted`].
#[derive(Clone, Copy, Debug)]
pub struct Budget {
    /// Newton steps at most.
    pub max_iter: usize,
    /// Longest step (rad, max-norm).
    pub max_step: f64,
    /// A start with a residual above this (m or rad) is "poor"...
    pub poor_start: f64,
    /// ... and gets at most this many steps.
    pub poor_iter: usize,
}

/// [`polish`] with a cheaper budget for poor starts (see [`Budget`]).
pub fn polish_budgeted(
    robot: &Robot,
    q: &mut [f64; 6],
    target: &Frame,
    tol: f64,
    budget: &Budget,
) -> Polished {
    let (residual, initial, jacobian) = polish_from(
        robot,
        q,
        target,
        tol,
        budget.max_iter,
        budget.max_step,
        Some((budget.poor_start, budget.poor_iter)),
    );
    Polished { residual, initial, jacobian }
}

fn polish_from(
    robot: &Robot,
    q: &mut [f64; 6],
    target: &Frame,
    tol: f64,
    max_iter: usize,
    max_step: f64,
    budget: Option<(f64, usize)>,
) -> (f64, f64, Matrix6<f64>) {
    let (mut e, mut res, mut jm) = error(robot, q, target);
    let r0 = res;
    let max_iter = match budget {
        Some((poor, k)) if r0 > poor => max_iter.min(k),
        _ => max_iter,
    };
    let mut converged = false;
    for it in 0..=max_iter {
        let mut dq = step(&jm, &e);
        let m = dq.amax();
        if !m.is_finite() {
            break;
        }
        if res <= tol && m <= STEP_TOL {
            converged = true;
            break;
        }
        if it == max_iter {
            break;
        }
        if m > max_step {
            dq *= max_step / m;
        }
        // Backtracking on the residual. Many halvings are allowed: at a point where J is
        // nearly singular (the flat valley at a fold between two close roots) the Newton step
        // is huge and only a tiny fraction of it decreases the residual.
        let mut alpha = 1.0;
        let mut moved = false;
        for _ in 0..MAX_HALVINGS {
            let qn: [f64; 6] = std::array::from_fn(|i| q[i] + alpha * dq[i]);
            let (en, rn, jn) = error(robot, &qn, target);
            if rn < res {
                *q = qn;
                e = en;
                res = rn;
                jm = jn;
                moved = true;
                break;
            }
            alpha *= 0.5;
        }
        if !moved {
            break;
        }
    }
    // Out of steps or no step decreases the residual: at the rounding floor of an
    // ill-conditioned (e.g. exactly double) root if the residual is tiny, else stuck.
    converged = converged || res <= tol * STUCK_FRACTION;
    (if converged { res } else { f64::INFINITY }, r0, jm)
}

/// If the geometric Jacobian at `q` (linear rows scaled by `1 / char_length`) has
/// `sigma_min < ratio * sigma_max`, an approximate right singular vector of `sigma_min`
/// (unit, joint space), else `None`. Gated by the LU pivots of `J` (`min/max > 100 ratio`: no),
/// then three steps of inverse iteration on `J^T J`; exactly singular Jacobians give their
/// null vector by SVD.
pub fn near_singular_direction(robot: &Robot, q: &[f64; 6], ratio: f64) -> Option<Vector6<f64>> {
    near_singular_direction_of(robot, kinematics::jacobian(robot, q), ratio)
}

/// [`near_singular_direction`] of a given Jacobian `jm` of `robot`.
pub fn near_singular_direction_of(robot: &Robot, mut jm: Matrix6<f64>, ratio: f64) -> Option<Vector6<f64>> {
    let l = if robot.char_length > 0.0 { robot.char_length } else { 1.0 };
    for c in 0..6 {
        for r in 0..3 {
            jm[(r, c)] /= l;
        }
    }
    // sigma_max >= ||J||_F / sqrt(6).
    let smax_lo = jm.norm() / 6f64.sqrt();
    let lu = Lu::new(rows6(&jm));
    // Cheap gate: well away from a singularity the LU pivots are not small either.
    if lu.pivot_ratio > 100.0 * ratio {
        return None;
    }
    let lut = Lu::new(rows6(&jm.transpose()));
    let mut x = [0.41, -0.33, 0.57, 0.29, -0.48, 0.36];
    let mut smin_est = f64::INFINITY;
    for _ in 0..3 {
        // y = (J^T J)^-1 x = J^-1 J^-T x
        let nx = x.iter().map(|v| v * v).sum::<f64>().sqrt();
        let mut y = x;
        if !(lut.solve(&mut y) && lu.solve(&mut y)) {
            return svd_null(&jm);
        }
        let ny = y.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !ny.is_finite() || ny == 0.0 {
            return svd_null(&jm);
        }
        // ||(J^T J)^-1 x|| / ||x|| <= 1 / sigma_min^2, -> equality as x converges.
        smin_est = (nx / ny).sqrt();
        x = y.map(|v| v / ny);
    }
    if smin_est < ratio * smax_lo {
        Some(Vector6::from_column_slice(&x))
    } else {
        None
    }
}

fn svd_null(jm: &Matrix6<f64>) -> Option<Vector6<f64>> {
    let svd = jm.svd(false, true);
    let k = svd.singular_values.imin();
    Some(svd.v_t?.row(k).transpose())
}
