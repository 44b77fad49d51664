//! Forward kinematics, the geometric Jacobian at the tool point, `det J`, the manipulability
//! `mu` and the gradient of `det J`.
//!
//! All functions here are allocation-free: they work on fixed-size nalgebra types sized for
//! [`MAX_JOINTS`] and use the first `n` columns.
//!
//! # Conventions
//! - World frame: the robot's base frame composed with `Robot::base`.
//! - `J` is the geometric Jacobian at the tool point, `[Jv; Jw]` (6 x n), columns
//!   `[w_i x (p - o_i); w_i]` with `w_i` the unit joint axis (sign included) and `o_i` a point on
//!   it. Position tasks use `Jv` (3 x 3).
//! - `det J` is the determinant of `Jv` (position tasks) or of the 6x6 `J` (pose tasks); the
//!   latter does not depend on the tool point.
//! - `det(D J)` with `D = diag(1/L, 1/L, 1/L, 1, 1, 1)` equals `det J / L^3` for pose tasks and
//!   `det J` for position tasks; `mu = |det(D J)|` (paper eq. 6).
//!
//! # Sizes
//! Every function taking a configuration `q` (rad) needs at least `robot.dof()` entries (entries
//! past `robot.dof()` are ignored). A shorter slice panics with a message that names the function
//! and both sizes (a release-mode check, one comparison; the hot paths stay allocation-free).
//! Callers handling untrusted input check first with [`check_configuration`] or call
//! [`try_evaluate`], which return a typed [`SizeError`] instead.

use crate::math::Frame;
use crate::robot::{Robot, Task, MAX_JOINTS};
use nalgebra::{Matrix3, Matrix6, Vector3};

/// A configuration slice of the wrong length (see the module's `# Sizes`).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{what}: configuration has {got} values, robot `{robot}` has {dof} joints")]
pub struct SizeError {
    /// Which input (`q`, `qd`, ...).
    pub what: &'static str,
    /// Robot name.
    pub robot: String,
    /// Joints of the robot.
    pub dof: usize,
    /// Values given.
    pub got: usize,
}

/// Check that `q` has exactly `robot.dof()` entries.
///
/// # Errors
/// [`SizeError`] with both sizes otherwise.
pub fn check_configuration(robot: &Robot, q: &[f64], what: &'static str) -> Result<(), SizeError> {
    if q.len() == robot.dof() {
        Ok(())
    } else {
        Err(SizeError { what, robot: robot.name.clone(), dof: robot.dof(), got: q.len() })
    }
}

/// The release-mode size check of the panicking entry points.
#[inline]
#[track_caller]
pub(crate) fn assert_size(robot: &Robot, q: &[f64], func: &'static str) {
    assert!(
        q.len() >= robot.dof(),
        "{func}: configuration has {} values, robot `{}` has {} joints (use kinematics::check_configuration first)",
        q.len(),
        robot.name,
        robot.dof()
    );
}

/// Results of one forward-kinematics evaluation.
#[derive(Clone, Copy, Debug)]
pub struct KinData {
    /// Number of joints used.
    pub n: usize,
    /// World frame of joint `i` after its rotation (z along the joint axis before the sign).
    pub joint: [Frame; MAX_JOINTS],
    /// World unit axis of joint `i`, sign included.
    pub axis: [Vector3<f64>; MAX_JOINTS],
    /// World tool frame; its origin is the tool point.
    pub tool: Frame,
}

impl Default for KinData {
    fn default() -> Self {
        KinData {
            n: 0,
            joint: [Frame::identity(); MAX_JOINTS],
            axis: [Vector3::zeros(); MAX_JOINTS],
            tool: Frame::identity(),
        }
    }
}

/// Evaluate the forward kinematics of every joint frame and the tool at `q` (rad).
///
/// # Panics
/// When `q` has fewer than `robot.dof()` entries (see the module's `# Sizes`).
#[inline]
#[track_caller]
pub fn forward(robot: &Robot, q: &[f64]) -> KinData {
    assert_size(robot, q, "kinematics::forward");
    let mut d = KinData { n: robot.dof(), ..Default::default() };
    let mut t = robot.base;
    for (i, j) in robot.joints.iter().enumerate() {
        t = t.mul(&j.pre).mul_rot_z(j.sign * q[i] + j.offset);
        d.joint[i] = t;
        d.axis[i] = t.rot.column(2).into_owned() * j.sign;
    }
    d.tool = t.mul(&robot.flange).mul(&robot.tool);
    d
}

/// World tool pose at `q` (rad).
#[inline]
#[track_caller]
pub fn fk(robot: &Robot, q: &[f64]) -> Frame {
    assert_size(robot, q, "kinematics::fk");
    forward(robot, q).tool
}

/// World frames of the links (where the inertials are expressed) at `q` (rad).
#[track_caller]
pub fn link_frames(robot: &Robot, q: &[f64]) -> [Frame; MAX_JOINTS] {
    assert_size(robot, q, "kinematics::link_frames");
    let d = forward(robot, q);
    let mut out = [Frame::identity(); MAX_JOINTS];
    for (i, j) in robot.joints.iter().enumerate() {
        out[i] = d.joint[i].mul(&j.link_frame);
    }
    out
}

/// Task coordinates of a configuration: the tool position (m) for position tasks.
#[track_caller]
pub fn tool_point(robot: &Robot, q: &[f64]) -> Vector3<f64> {
    assert_size(robot, q, "kinematics::tool_point");
    fk(robot, q).pos
}

/// Geometric Jacobian at the tool point from a forward-kinematics result: 6 x 6, the first
/// `n` columns used, rows `[v (m/s); w (rad/s)]` per unit joint rate.
#[inline]
pub fn jacobian_from(d: &KinData) -> Matrix6<f64> {
    let mut jm = Matrix6::zeros();
    let p = d.tool.pos;
    for i in 0..d.n {
        let w = d.axis[i];
        let v = w.cross(&(p - d.joint[i].pos));
        jm.fixed_view_mut::<3, 1>(0, i).copy_from(&v);
        jm.fixed_view_mut::<3, 1>(3, i).copy_from(&w);
    }
    jm
}

/// Geometric Jacobian at the tool point at `q` (rad); see [`jacobian_from`].
#[track_caller]
pub fn jacobian(robot: &Robot, q: &[f64]) -> Matrix6<f64> {
    assert_size(robot, q, "kinematics::jacobian");
    jacobian_from(&forward(robot, q))
}

#[inline]
fn det_of(task: Task, jm: &Matrix6<f64>) -> f64 {
    match task {
        Task::Position => jm.fixed_view::<3, 3>(0, 0).into_owned().determinant(),
        Task::Pose => det6(jm),
    }
}

/// Determinant of a 6x6 matrix by Gaussian elimination with partial pivoting on a stack copy
/// (about three times faster than the generic LU for this size).
#[inline]
pub fn det6(m: &Matrix6<f64>) -> f64 {
    // Row-major copy: a[r][c].
    let mut a = [[0.0f64; 6]; 6];
    for (r, row) in a.iter_mut().enumerate() {
        for (c, x) in row.iter_mut().enumerate() {
            *x = m[(r, c)];
        }
    }
    let mut det = 1.0;
    for k in 0..6 {
        let mut p = k;
        let mut best = a[k][k].abs();
        for (r, row) in a.iter().enumerate().skip(k + 1) {
            if row[k].abs() > best {
                best = row[k].abs();
                p = r;
            }
        }
        if best < f64::MIN_POSITIVE {
            // Zero or subnormal: 1 / pivot would overflow and 0 * inf give NaN; singular.
            return 0.0;
        }
        if p != k {
            a.swap(p, k);
            det = -det;
        }
        let piv = a[k][k];
        det *= piv;
        let inv = 1.0 / piv;
        let pivot_row = a[k];
        for row in a.iter_mut().skip(k + 1) {
            let f = row[k] * inv;
            if f != 0.0 {
                for c in (k + 1)..6 {
                    row[c] -= f * pivot_row[c];
                }
            }
        }
    }
    det
}

/// `det J` at `q`: of `Jv` (3x3, m^3) for position tasks, of `J` (6x6, m^3) for pose tasks.
#[inline]
#[track_caller]
pub fn det_j(robot: &Robot, q: &[f64]) -> f64 {
    assert_size(robot, q, "kinematics::det_j");
    det_of(robot.task, &jacobian(robot, q))
}

/// The factor `det D` relating `det(D J) = det D * det J`: `1 / L^3` for pose tasks, 1 otherwise.
#[inline]
pub fn det_scale(robot: &Robot) -> f64 {
    match robot.task {
        Task::Position => 1.0,
        Task::Pose => robot.char_length.powi(-3),
    }
}

/// The signed scaled determinant `det(D J)` (dimensionless for pose tasks, m^3 for position).
#[inline]
#[track_caller]
pub fn scaled_det(robot: &Robot, q: &[f64]) -> f64 {
    assert_size(robot, q, "kinematics::scaled_det");
    det_j(robot, q) * det_scale(robot)
}

/// Manipulability `mu = |det(D J)|` (paper eq. 6).
#[inline]
#[track_caller]
pub fn manipulability(robot: &Robot, q: &[f64]) -> f64 {
    assert_size(robot, q, "kinematics::manipulability");
    scaled_det(robot, q).abs()
}

/// Everything a caller usually needs at once.
#[derive(Clone, Copy, Debug)]
pub struct KinEval {
    /// World tool pose.
    pub tool: Frame,
    /// Geometric Jacobian (first `n` columns used).
    pub jacobian: Matrix6<f64>,
    /// `det J` (unscaled).
    pub det_j: f64,
    /// `mu = |det(D J)|`.
    pub mu: f64,
}

/// FK, Jacobian, `det J` and `mu` in one pass.
///
/// # Panics
/// When `q` has fewer than `robot.dof()` entries; [`try_evaluate`] returns an error instead.
#[inline]
#[track_caller]
pub fn evaluate(robot: &Robot, q: &[f64]) -> KinEval {
    assert_size(robot, q, "kinematics::evaluate");
    let d = forward(robot, q);
    let jm = jacobian_from(&d);
    let det = det_of(robot.task, &jm);
    KinEval { tool: d.tool, jacobian: jm, det_j: det, mu: (det * det_scale(robot)).abs() }
}

/// [`evaluate`] for untrusted input.
///
/// # Errors
/// [`SizeError`] when `q` does not have exactly `robot.dof()` entries.
///
/// # Example
/// ```
/// let crx = cuspidal::robot::bundled("crx10ial").unwrap();
/// let e = cuspidal::kinematics::try_evaluate(&crx, &[0.1, 0.2, 0.3]).unwrap_err();
/// assert_eq!((e.dof, e.got), (6, 3));
/// ```
pub fn try_evaluate(robot: &Robot, q: &[f64]) -> Result<KinEval, SizeError> {
    check_configuration(robot, q, "q")?;
    Ok(evaluate(robot, q))
}

/// Derivative of the Jacobian columns with respect to `q_i`, from a forward-kinematics result.
///
/// For `j > i` the joint-`i` rotation carries axis `j` and the tool point rigidly:
/// `d[c_j; w_j] = [w_i x c_j; w_i x w_j]`; for `j <= i` only the tool point moves:
/// `d[c_j; w_j] = [w_j x c_i; 0]`, with `c_j = w_j x (p - o_j)`.
#[inline]
pub fn jacobian_derivative(d: &KinData, jm: &Matrix6<f64>, i: usize) -> Matrix6<f64> {
    let mut dj = Matrix6::zeros();
    let wi = d.axis[i];
    let ci: Vector3<f64> = jm.fixed_view::<3, 1>(0, i).into_owned();
    for j in 0..d.n {
        let wj = d.axis[j];
        if j > i {
            let cj: Vector3<f64> = jm.fixed_view::<3, 1>(0, j).into_owned();
            dj.fixed_view_mut::<3, 1>(0, j).copy_from(&wi.cross(&cj));
            dj.fixed_view_mut::<3, 1>(3, j).copy_from(&wi.cross(&wj));
        } else {
            dj.fixed_view_mut::<3, 1>(0, j).copy_from(&wj.cross(&ci));
        }
    }
    dj
}

/// Adjugate of a 3x3 matrix (valid when singular).
fn adjugate3(m: &Matrix3<f64>) -> Matrix3<f64> {
    let c =
        |r0: usize, r1: usize, c0: usize, c1: usize| m[(r0, c0)] * m[(r1, c1)] - m[(r0, c1)] * m[(r1, c0)];
    Matrix3::new(
        c(1, 2, 1, 2),
        -c(0, 2, 1, 2),
        c(0, 1, 1, 2),
        -c(1, 2, 0, 2),
        c(0, 2, 0, 2),
        -c(0, 1, 0, 2),
        c(1, 2, 0, 1),
        -c(0, 2, 0, 1),
        c(0, 1, 0, 1),
    )
}

/// Adjugate of a 6x6 matrix by cofactors (valid when singular).
fn adjugate6(m: &Matrix6<f64>) -> Matrix6<f64> {
    let mut adj = Matrix6::zeros();
    for r in 0..6 {
        for c in 0..6 {
            let minor = m.remove_row(r).remove_column(c);
            let sign = if (r + c) % 2 == 0 { 1.0 } else { -1.0 };
            // adj = cof^T
            adj[(c, r)] = sign * minor.determinant();
        }
    }
    adj
}

/// `det J` and its gradient with respect to `q` (per rad), from
/// `d det J / dq_i = tr(adj(J) dJ/dq_i)`, valid at singularities.
#[track_caller]
pub fn det_j_gradient(robot: &Robot, q: &[f64]) -> (f64, [f64; MAX_JOINTS]) {
    assert_size(robot, q, "kinematics::det_j_gradient");
    let d = forward(robot, q);
    let jm = jacobian_from(&d);
    let mut g = [0.0; MAX_JOINTS];
    match robot.task {
        Task::Position => {
            let j3: Matrix3<f64> = jm.fixed_view::<3, 3>(0, 0).into_owned();
            let adj = adjugate3(&j3);
            for (i, gi) in g.iter_mut().enumerate().take(d.n) {
                let dj = jacobian_derivative(&d, &jm, i);
                let dj3: Matrix3<f64> = dj.fixed_view::<3, 3>(0, 0).into_owned();
                *gi = (adj * dj3).trace();
            }
            (j3.determinant(), g)
        }
        Task::Pose => {
            let det = det6(&jm);
            // adj(J) = det(J) J^-1 when J is safely invertible (|det| well above the Hadamard
            // bound times 1e-6); exact cofactors otherwise, which stay valid at singularities.
            let hadamard: f64 = (0..6).map(|c| jm.column(c).norm()).product();
            let adj = match (det.abs() > 1e-6 * hadamard).then(|| jm.try_inverse()).flatten() {
                Some(inv) => inv * det,
                None => adjugate6(&jm),
            };
            for (i, gi) in g.iter_mut().enumerate().take(d.n) {
                let dj = jacobian_derivative(&d, &jm, i);
                // tr(adj * dJ) without forming the product.
                let mut s = 0.0;
                for r in 0..6 {
                    for c in 0..d.n {
                        s += adj[(c, r)] * dj[(r, c)];
                    }
                }
                *gi = s;
            }
            (det, g)
        }
    }
}

/// `det(D J)` and its gradient (see [`det_j_gradient`] and [`scaled_det`]).
#[track_caller]
pub fn scaled_det_gradient(robot: &Robot, q: &[f64]) -> (f64, [f64; MAX_JOINTS]) {
    assert_size(robot, q, "kinematics::scaled_det_gradient");
    let (det, mut g) = det_j_gradient(robot, q);
    let s = det_scale(robot);
    for gi in g.iter_mut() {
        *gi *= s;
    }
    (det * s, g)
}

/// Which joints `det J` depends on ("relevant" joints), decided numerically: joint `i` is
/// relevant when `|d det J / dq_i|` exceeds `1e-9` times the largest gradient entry at any of
/// 64 deterministic sample configurations inside the sampling ranges. For every serial robot
/// `q_1` is irrelevant, and for pose tasks `q_n` too.
pub fn relevant_joints(robot: &Robot) -> Vec<bool> {
    use rand::{Rng, SeedableRng};
    let n = robot.dof();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x5eed);
    let mut max_g = [0.0f64; MAX_JOINTS];
    let mut q = [0.0; MAX_JOINTS];
    for _ in 0..64 {
        for (i, qi) in q.iter_mut().enumerate().take(n) {
            let (lo, hi) = robot.sampling_range(i);
            *qi = rng.random_range(lo..hi);
        }
        let (_, g) = det_j_gradient(robot, &q[..n]);
        for i in 0..n {
            max_g[i] = max_g[i].max(g[i].abs());
        }
    }
    let top = max_g.iter().copied().fold(0.0, f64::max);
    (0..n).map(|i| max_g[i] > 1e-9 * top.max(1e-300)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::bundled;

    #[test]
    fn orth3r_zero_pose() {
        // Standard DH a = (0.5, 1, 0.75), d = (0, 0.5, 0), alpha = (-pi/2, pi/2, 0), q = 0:
        // A1 = Tx(0.5) Rx(-pi/2); A2 = Tz(0.5) Tx(1) Rx(pi/2); A3 = Tx(0.75).
        // p = (0.5 + 1 + 0.75, 0.5 * (-1)... ) computed by hand below.
        let r = bundled("orth3r").unwrap();
        let p = fk(&r, &[0.0, 0.0, 0.0]).pos;
        // After A1: frame rotated by -pi/2 about x: its z axis is world +y... (Rx(-pi/2) maps z -> (0, 1, 0)).
        // A2 translates along its z by 0.5 -> world y += 0.5, and along x by 1.
        assert!((p - Vector3::new(2.25, 0.5, 0.0)).norm() < 1e-12, "{p}");
    }

    #[test]
    fn wrong_sizes_are_typed_errors_or_clear_panics() {
        // issue 14 item 8: evaluate(&crx, &[three values]) panicked with index out of bounds
        let crx = bundled("crx10ial").unwrap();
        let e = try_evaluate(&crx, &[0.1, 0.2, 0.3]).unwrap_err();
        assert_eq!((e.dof, e.got, e.what), (6, 3, "q"));
        assert!(e.to_string().contains("3 values") && e.to_string().contains("6 joints"), "{e}");
        assert!(try_evaluate(&crx, &[0.1; 7]).is_err());
        assert!(try_evaluate(&crx, &[0.1; 6]).is_ok());
        assert!(check_configuration(&crx, &[0.0; 6], "q").is_ok());
        type F = fn(&Robot, &[f64]);
        let entries: [(&str, F); 10] = [
            ("evaluate", |r, q| {
                let _ = evaluate(r, q);
            }),
            ("forward", |r, q| {
                let _ = forward(r, q);
            }),
            ("fk", |r, q| {
                let _ = fk(r, q);
            }),
            ("link_frames", |r, q| {
                let _ = link_frames(r, q);
            }),
            ("tool_point", |r, q| {
                let _ = tool_point(r, q);
            }),
            ("jacobian", |r, q| {
                let _ = jacobian(r, q);
            }),
            ("det_j", |r, q| {
                let _ = det_j(r, q);
            }),
            ("scaled_det", |r, q| {
                let _ = scaled_det(r, q);
            }),
            ("manipulability", |r, q| {
                let _ = manipulability(r, q);
            }),
            ("det_j_gradient", |r, q| {
                let _ = det_j_gradient(r, q);
            }),
        ];
        for (name, f) in entries {
            let err = std::panic::catch_unwind(|| f(&crx, &[0.1, 0.2, 0.3])).unwrap_err();
            let msg = err.downcast_ref::<String>().cloned().unwrap_or_default();
            assert!(msg.contains("configuration has 3 values") && msg.contains("6 joints"), "{name}: {msg}");
        }
    }

    #[test]
    fn det6_matches_lu() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for _ in 0..200 {
            let m = Matrix6::from_fn(|_, _| rng.random_range(-1.0..1.0));
            let a = det6(&m);
            let b = m.determinant();
            assert!((a - b).abs() < 1e-12 * (1.0 + b.abs()), "{a} vs {b}");
        }
        let mut s = Matrix6::<f64>::identity();
        s[(5, 5)] = 0.0;
        assert_eq!(det6(&s), 0.0);
    }
}
