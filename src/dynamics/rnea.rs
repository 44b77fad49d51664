//! Recursive Newton–Euler inverse dynamics, the composite-rigid-body mass matrix and the
//! analytic partial derivatives of the joint torques, all in world-frame spatial algebra.
//!
//! # Derivation of the derivatives
//! With world-frame motion subspaces `S_i = [z_i; o_i x z_i]`, velocities `v_i = v_{i-1} + S_i qd_i`,
//! accelerations `a_i = a_{i-1} + S_i qdd_i + Psi_i qd_i` (`Psi_i = v_{i-1} x S_i = dS_i/dt`,
//! `a_0 = [0; -g]`), body forces `f_i = Y_i a_i + v_i x* Y_i v_i` and `tau_i = S_i . F_i` with
//! `F_i = sum_{k >= i} f_k`, a rotation of joint `j` moves the subtree `k >= j` rigidly:
//! `dS_k/dq_j = S_j x S_k`, `dY_k/dq_j = S_j x* Y_k - Y_k S_j x`, and
//!
//! ```text
//! dv_k/dq_j  = S_j x v_k + Psi_j                       (k >= j)
//! da_k/dq_j  = S_j x a_k + A_j - v_k x Psi_j,  A_j = -S_j x a_j - Psi_j x v_j
//! dv_k/dqd_j = S_j,   da_k/dqd_j = 2 Psi_j - v_k x S_j
//! ```
//!
//! The transport parts (`S_j x .`) cancel in `tau_i = S_i . F_i` when `j <= i`, which leaves
//! (with composites `Yc_i = sum_{k>=i} Y_k`, `Bc_i = sum_{k>=i} (v_k x* Y_k - Y_k v_k x)`,
//! `hc_i = sum_{k>=i} Y_k v_k`)
//!
//! ```text
//! dtau_i/dq_j  = S_i . (Yc_m A_j + Bc_m Psi_j + Psi_j x* hc_m) [+ S_i . (S_j x* F_j) if j > i]
//! dtau_i/dqd_j = S_i . (2 Yc_m Psi_j + Bc_m S_j + S_j x* hc_m)
//! M_ij         = S_i . Yc_m S_j,                                m = max(i, j)
//! ```
//!
//! `B_k` is symmetric (`v x* = -(v x)^T`), which lets the `j < i` entries use the projected rows
//! `Yc_i S_i`, `Bc_i S_i`. The cost is O(n^2) small vector operations plus one 6x6 product per body.

use super::spatial::{cross_f, cross_m, crossm_t_mul, join, BodyInertia};
use crate::robot::{Friction, Robot, MAX_JOINTS};
use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

const N: usize = MAX_JOINTS;

/// World-frame quantities of the chain at one configuration.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Chain {
    /// Number of joints.
    pub n: usize,
    /// Motion subspace `[z_i; o_i x z_i]` of joint `i` (unit axis with its sign).
    pub s: [Vector6<f64>; N],
    /// Mass properties of link `i`, world.
    pub body: [BodyInertia; N],
}

/// The release-mode size check of the public entry points (see [`crate::dynamics`]).
#[inline]
#[track_caller]
fn assert_len(robot: &Robot, v: &[f64], what: &str, func: &str) {
    assert!(
        v.len() >= robot.dof(),
        "dynamics::{func}: `{what}` has {} values, robot `{}` has {} joints (use dynamics::check_sizes first)",
        v.len(),
        robot.name,
        robot.dof()
    );
}

/// Check that `q`, `qd` and `qdd` (or `tau`) have exactly `robot.dof()` entries each.
///
/// # Errors
/// [`crate::kinematics::SizeError`] naming the first slice of the wrong length, with both sizes.
///
/// # Example
/// ```
/// let ur = cuspidal::robot::bundled("ur10").unwrap();
/// let e = cuspidal::dynamics::check_sizes(&ur, &[0.0; 6], &[0.0; 3], &[0.0; 6]).unwrap_err();
/// assert_eq!((e.what, e.got), ("qd", 3));
/// ```
pub fn check_sizes(
    robot: &Robot,
    q: &[f64],
    qd: &[f64],
    qdd: &[f64],
) -> Result<(), crate::kinematics::SizeError> {
    crate::kinematics::check_configuration(robot, q, "q")?;
    crate::kinematics::check_configuration(robot, qd, "qd")?;
    crate::kinematics::check_configuration(robot, qdd, "qdd")
}

/// [`inverse_dynamics`] for untrusted input.
///
/// # Errors
/// [`crate::kinematics::SizeError`] (see [`check_sizes`]).
pub fn try_inverse_dynamics(
    robot: &Robot,
    q: &[f64],
    qd: &[f64],
    qdd: &[f64],
) -> Result<[f64; N], crate::kinematics::SizeError> {
    check_sizes(robot, q, qd, qdd)?;
    Ok(inverse_dynamics(robot, q, qd, qdd))
}

/// Evaluate the joint axes and link inertias in the world frame at `q` (rad).
#[inline]
#[track_caller]
pub(crate) fn chain(robot: &Robot, q: &[f64]) -> Chain {
    let n = robot.dof();
    debug_assert!(n <= N, "at most {N} joints");
    assert_len(robot, q, "q", "chain");
    let mut c = Chain {
        n,
        s: [Vector6::zeros(); N],
        body: [BodyInertia { mass: 0.0, com: Vector3::zeros(), inertia: Matrix3::zeros() }; N],
    };
    let mut t = robot.base;
    for (i, j) in robot.joints.iter().enumerate() {
        t = t.mul(&j.pre).mul_rot_z(j.sign * q[i] + j.offset);
        let z: Vector3<f64> = t.rot.column(2) * j.sign;
        c.s[i] = join(&z, &t.pos.cross(&z));
        let lf = &j.link_frame;
        let r = t.rot * lf.rot;
        c.body[i] = BodyInertia {
            mass: j.inertial.mass,
            com: t.rot * (lf.rot * j.inertial.com + lf.pos) + t.pos,
            inertia: r * j.inertial.inertia * r.transpose(),
        };
    }
    c
}

/// The spatial acceleration that stands in for gravity: `[0; -g]`.
#[inline]
fn gravity_accel(robot: &Robot) -> Vector6<f64> {
    join(&Vector3::zeros(), &(-robot.gravity))
}

/// Friction torque of one joint (N m) and its derivative with respect to `qd` (N m s/rad).
#[inline]
pub(crate) fn friction_and_slope(f: &Friction, qd: f64) -> (f64, f64) {
    let mut tau = f.viscous * qd;
    let mut slope = f.viscous;
    if f.coulomb != 0.0 {
        if f.smoothing > 0.0 {
            let t = (qd / f.smoothing).tanh();
            tau += f.coulomb * t;
            slope += f.coulomb * (1.0 - t * t) / f.smoothing;
        } else {
            // Unsmoothed Coulomb friction (not produced by the loaders): sign(qd), slope 0.
            let sign = if qd == 0.0 { 0.0 } else { qd.signum() };
            tau += f.coulomb * sign;
        }
    }
    (tau, slope)
}

/// RNEA on an evaluated chain, without friction. `qd = None` means zero velocity.
#[inline]
pub(crate) fn rnea_chain(robot: &Robot, c: &Chain, qd: Option<&[f64]>, qdd: Option<&[f64]>) -> [f64; N] {
    let n = c.n;
    let mut f = [Vector6::zeros(); N];
    let mut v = Vector6::zeros();
    let mut a = gravity_accel(robot);
    for i in 0..n {
        let s = &c.s[i];
        if let Some(qdd) = qdd {
            a += s * qdd[i];
        }
        if let Some(qd) = qd {
            let psi = cross_m(&v, s);
            v += s * qd[i];
            a += psi * qd[i];
            let h = c.body[i].apply(&v);
            f[i] = c.body[i].apply(&a) + cross_f(&v, &h);
        } else {
            f[i] = c.body[i].apply(&a);
        }
    }
    let mut tau = [0.0; N];
    let mut total = Vector6::zeros();
    for i in (0..n).rev() {
        total += f[i];
        tau[i] = c.s[i].dot(&total);
    }
    tau
}

/// Joint-space mass matrix of an evaluated chain (composite rigid bodies).
#[inline]
pub(crate) fn mass_chain(c: &Chain) -> Matrix6<f64> {
    let n = c.n;
    let mut m = Matrix6::zeros();
    let mut yc = Matrix6::zeros();
    for i in (0..n).rev() {
        yc += c.body[i].matrix();
        let ys = yc * c.s[i];
        for j in 0..=i {
            let mij = ys.dot(&c.s[j]);
            m[(i, j)] = mij;
            m[(j, i)] = mij;
        }
    }
    m
}

/// Joint torques (N m) `tau = M(q) qdd + C(q, qd) qd + g(q) + tau_f(qd)` by recursive Newton–Euler.
///
/// # Arguments
/// - `q` (rad), `qd` (rad/s), `qdd` (rad/s^2): at least `robot.dof()` entries each; entries
///   past `robot.dof()` are ignored.
///
/// # Panics
/// When a slice is shorter than `robot.dof()`, with a message naming it and both sizes;
/// [`try_inverse_dynamics`] returns an error instead.
///
/// # Behaviour
/// Gravity is `robot.gravity` (world, m/s^2); friction is `tau_f = viscous qd + coulomb
/// tanh(qd / smoothing)` per joint ([`friction_torques`]). The first `robot.dof()` entries of the
/// result are used, the rest are zero. Allocation-free.
///
/// # Example
/// ```
/// use cuspidal::dynamics::{inverse_dynamics, gravity_torques};
/// let r = cuspidal::robot::load("ur10").unwrap();
/// let q = [0.1, -1.0, 0.5, 0.2, 0.3, 0.0];
/// let tau = inverse_dynamics(&r, &q, &[0.0; 6], &[0.0; 6]);
/// let g = gravity_torques(&r, &q);
/// assert!((tau[1] - g[1]).abs() < 1e-12);
/// ```
#[track_caller]
pub fn inverse_dynamics(robot: &Robot, q: &[f64], qd: &[f64], qdd: &[f64]) -> [f64; N] {
    for (v, w) in [(q, "q"), (qd, "qd"), (qdd, "qdd")] {
        assert_len(robot, v, w, "inverse_dynamics");
    }
    let c = chain(robot, q);
    let mut tau = rnea_chain(robot, &c, Some(qd), Some(qdd));
    for (i, j) in robot.joints.iter().enumerate() {
        tau[i] += friction_and_slope(&j.friction, qd[i]).0;
    }
    tau
}

/// Joint torques and their partial derivatives: `(tau, dtau/dq, dtau/dqd, dtau/dqdd = M(q))`.
///
/// `tau` is [`inverse_dynamics`] (N m); `dtau/dq` (N m/rad), `dtau/dqd` (N m s/rad, friction
/// included) and `M(q)` (kg m^2) are 6x6 with row `i` = joint torque `i`, column `j` = variable
/// `j`; the first `robot.dof()` rows and columns are used, the rest are zero.
///
/// # Behaviour
/// Exact analytic derivatives of the recursive Newton–Euler algorithm (see the module docs for
/// the recursions), not finite differences. Allocation-free; about 2 us for a 6R (benches/rnea.rs).
///
/// # Panics
/// When a slice is shorter than `robot.dof()` (see [`inverse_dynamics`]).
#[track_caller]
pub fn inverse_dynamics_derivatives(
    robot: &Robot,
    q: &[f64],
    qd: &[f64],
    qdd: &[f64],
) -> ([f64; N], Matrix6<f64>, Matrix6<f64>, Matrix6<f64>) {
    let n = robot.dof();
    for (v, w) in [(q, "q"), (qd, "qd"), (qdd, "qdd")] {
        assert_len(robot, v, w, "inverse_dynamics_derivatives");
    }
    let c = chain(robot, q);
    let s = &c.s;

    // Forward pass: velocities, accelerations, Psi = dS/dt, momenta, body forces.
    let mut vs = [Vector6::zeros(); N];
    let mut acc = [Vector6::zeros(); N];
    let mut psi = [Vector6::zeros(); N];
    let mut h = [Vector6::zeros(); N];
    let mut f = [Vector6::zeros(); N];
    // Y_k and B_k go straight into the composite arrays and are summed in place below.
    let mut yc = [Matrix6::zeros(); N];
    let mut bc = [Matrix6::zeros(); N];
    let mut v = Vector6::zeros();
    let mut a = gravity_accel(robot);
    for i in 0..n {
        psi[i] = cross_m(&v, &s[i]);
        v += s[i] * qd[i];
        a += s[i] * qdd[i] + psi[i] * qd[i];
        vs[i] = v;
        acc[i] = a;
        let body = &c.body[i];
        h[i] = body.apply(&v);
        f[i] = body.apply(&a) + cross_f(&v, &h[i]);
        yc[i] = body.matrix();
        // B = v x* Y - Y v x = -(C + C^T), C = (v x)^T Y.
        let cm = crossm_t_mul(&v, &yc[i]);
        bc[i] = -(cm + cm.transpose());
    }

    // Backward pass: composites and torques.
    let mut tau = [0.0; N];
    let mut hc = h;
    let mut fc = f;
    let mut ys = [Vector6::zeros(); N];
    let mut bs = [Vector6::zeros(); N];
    for i in (0..n).rev() {
        if i + 1 < n {
            let (lo, hi) = yc.split_at_mut(i + 1);
            lo[i] += hi[0];
            let (lo, hi) = bc.split_at_mut(i + 1);
            lo[i] += hi[0];
            let (hn, fnext) = (hc[i + 1], fc[i + 1]);
            hc[i] += hn;
            fc[i] += fnext;
        }
        tau[i] = s[i].dot(&fc[i]);
        ys[i] = yc[i] * s[i];
        bs[i] = bc[i] * s[i];
    }

    let mut dq = Matrix6::zeros();
    let mut dqd = Matrix6::zeros();
    let mut m = Matrix6::zeros();
    for j in 0..n {
        let sj = &s[j];
        let pj = &psi[j];
        let aj = -(cross_m(sj, &acc[j]) + cross_m(pj, &vs[j]));
        // Rows i <= j: the full vectors at the composite of j.
        let dfull = yc[j] * aj + bc[j] * pj + cross_f(pj, &hc[j]) + cross_f(sj, &fc[j]);
        let efull = yc[j] * (pj * 2.0) + bs[j] + cross_f(sj, &hc[j]);
        for i in 0..=j {
            dq[(i, j)] = s[i].dot(&dfull);
            dqd[(i, j)] = s[i].dot(&efull);
        }
        // Rows i > j: projected rows of the composite of i.
        for i in j + 1..n {
            let si = &s[i];
            dq[(i, j)] = ys[i].dot(&aj) + bs[i].dot(pj) + cross_m(si, pj).dot(&hc[i]);
            dqd[(i, j)] = 2.0 * ys[i].dot(pj) + bs[i].dot(sj) + cross_m(si, sj).dot(&hc[i]);
        }
        // Mass matrix, lower triangle mirrored.
        for i in j..n {
            let mij = ys[i].dot(sj);
            m[(i, j)] = mij;
            m[(j, i)] = mij;
        }
    }

    for (i, jt) in robot.joints.iter().enumerate() {
        let (tf, slope) = friction_and_slope(&jt.friction, qd[i]);
        tau[i] += tf;
        dqd[(i, i)] += slope;
    }
    (tau, dq, dqd, m)
}

/// Joint-space mass matrix `M(q)` (kg m^2), 6x6 with the first `robot.dof()` rows and columns
/// used (the rest zero), by the composite-rigid-body algorithm. Symmetric positive definite for
/// a valid robot.
///
/// # Panics
/// When `q` is shorter than `robot.dof()` (see [`inverse_dynamics`]).
#[track_caller]
pub fn mass_matrix(robot: &Robot, q: &[f64]) -> Matrix6<f64> {
    assert_len(robot, q, "q", "mass_matrix");
    mass_chain(&chain(robot, q))
}

/// Gravity torques `g(q)` (N m): the torques that hold the robot at rest at `q` (rad), friction
/// excluded.
///
/// # Panics
/// When `q` is shorter than `robot.dof()` (see [`inverse_dynamics`]).
#[track_caller]
pub fn gravity_torques(robot: &Robot, q: &[f64]) -> [f64; N] {
    assert_len(robot, q, "q", "gravity_torques");
    rnea_chain(robot, &chain(robot, q), None, None)
}

/// Friction torques (N m) at joint rates `qd` (rad/s): `viscous qd + coulomb tanh(qd / smoothing)`
/// per joint.
///
/// # Panics
/// When `qd` is shorter than `robot.dof()` (see [`inverse_dynamics`]).
#[track_caller]
pub fn friction_torques(robot: &Robot, qd: &[f64]) -> [f64; N] {
    assert_len(robot, qd, "qd", "friction_torques");
    let mut tau = [0.0; N];
    for (i, j) in robot.joints.iter().enumerate() {
        tau[i] = friction_and_slope(&j.friction, qd[i]).0;
    }
    tau
}

/// Forward dynamics `qdd = M(q)^-1 (tau - h(q, qd))` (rad/s^2), `h` = Coriolis, centrifugal,
/// gravity and friction torques. For simulation and tests.
///
/// Solved by Cholesky on the `n x n` block; if `M` is not positive definite (an invalid robot),
/// the result is NaN.
///
/// # Panics
/// When a slice is shorter than `robot.dof()` (see [`inverse_dynamics`]).
#[track_caller]
pub fn forward_dynamics(robot: &Robot, q: &[f64], qd: &[f64], tau: &[f64]) -> [f64; N] {
    let n = robot.dof();
    for (v, w) in [(q, "q"), (qd, "qd"), (tau, "tau")] {
        assert_len(robot, v, w, "forward_dynamics");
    }
    let c = chain(robot, q);
    let mut bias = rnea_chain(robot, &c, Some(qd), None);
    for (i, j) in robot.joints.iter().enumerate() {
        bias[i] += friction_and_slope(&j.friction, qd[i]).0;
    }
    let mut m = mass_chain(&c);
    let mut rhs = Vector6::zeros();
    for i in 0..N {
        if i < n {
            rhs[i] = tau[i] - bias[i];
        } else {
            m[(i, i)] = 1.0;
        }
    }
    let mut out = [0.0; N];
    match m.cholesky() {
        Some(ch) => {
            let x = ch.solve(&rhs);
            out[..n].copy_from_slice(&x.as_slice()[..n]);
        }
        None => out[..n].fill(f64::NAN),
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Frame;
    use crate::robot::{Inertial, Joint, JointLimits, Task};

    /// A planar 2R arm moving in the world x-y plane (both axes along +z), gravity along -y,
    /// COMs on the link x axes.
    fn planar_2r(l1: f64, m1: f64, m2: f64, c1: f64, c2: f64, izz: [f64; 2]) -> Robot {
        let limits = JointLimits {
            q_min: -10.0,
            q_max: 10.0,
            continuous: false,
            qd_max: 1.0,
            qdd_max: 1.0,
            jerk_max: 1.0,
            tau_max: 1.0,
        };
        let joint = |pre: Frame, mass: f64, c: f64, iz: f64| Joint {
            name: "j".into(),
            pre,
            sign: 1.0,
            offset: 0.0,
            limits,
            link_frame: Frame::identity(),
            inertial: Inertial {
                mass,
                com: Vector3::new(c, 0.0, 0.0),
                inertia: Matrix3::from_diagonal(&Vector3::new(iz, iz, iz)),
            },
            friction: Friction { viscous: 0.0, coulomb: 0.0, smoothing: 0.02 },
        };
        Robot {
            name: "planar2r".into(),
            source: "test".into(),
            task: Task::Position,
            joints: vec![
                joint(Frame::identity(), m1, c1, izz[0]),
                joint(Frame::translation(l1, 0.0, 0.0), m2, c2, izz[1]),
            ],
            // Joint axes along world +z; gravity along -y (in the plane of motion).
            base: Frame::identity(),
            flange: Frame::identity(),
            tool: Frame::identity(),
            char_length: 1.0,
            gravity: Vector3::new(0.0, -9.81, 0.0),
            dh: None,
            collision: Default::default(),
        }
    }

    #[test]
    fn planar_2r_matches_textbook() {
        // Textbook double pendulum (Spong, Robot Modeling and Control, sec. 7.4.1) with
        // link inertias I1, I2 about the COMs, COM distances lc1, lc2, first link length l1:
        // M11 = m1 lc1^2 + m2 (l1^2 + lc2^2 + 2 l1 lc2 c2) + I1 + I2, M12 = m2 (lc2^2 + l1 lc2 c2) + I2,
        // M22 = m2 lc2^2 + I2; h = -m2 l1 lc2 s2; C qd = [h qd2 (2 qd1 + qd2); -h qd1^2];
        // g1 = (m1 lc1 + m2 l1) g c1 + m2 lc2 g c12, g2 = m2 lc2 g c12 (angles from the x axis,
        // gravity along -y).
        let (l1, m1, m2, lc1, lc2, i1, i2, g) = (0.8, 3.0, 2.0, 0.35, 0.3, 0.05, 0.02, 9.81);
        let r = planar_2r(l1, m1, m2, lc1, lc2, [i1, i2]);
        let tol = 1e-12; // absolute, N m: closed form vs recursion, roundoff only
        for (q1, q2, qd1, qd2, qdd1, qdd2) in
            [(0.3f64, -0.7f64, 1.1, -0.4, 0.5, 2.0), (-2.0, 1.5, -0.3, 0.9, -1.2, 0.1)]
        {
            let (c1, c2, c12, s2) = (q1.cos(), q2.cos(), (q1 + q2).cos(), q2.sin());
            let m11 = m1 * lc1 * lc1 + m2 * (l1 * l1 + lc2 * lc2 + 2.0 * l1 * lc2 * c2) + i1 + i2;
            let m12 = m2 * (lc2 * lc2 + l1 * lc2 * c2) + i2;
            let m22 = m2 * lc2 * lc2 + i2;
            let hh = -m2 * l1 * lc2 * s2;
            let g1 = (m1 * lc1 + m2 * l1) * g * c1 + m2 * lc2 * g * c12;
            let g2 = m2 * lc2 * g * c12;
            let t1 = m11 * qdd1 + m12 * qdd2 + hh * qd2 * (2.0 * qd1 + qd2) + g1;
            let t2 = m12 * qdd1 + m22 * qdd2 - hh * qd1 * qd1 + g2;
            let tau = inverse_dynamics(&r, &[q1, q2], &[qd1, qd2], &[qdd1, qdd2]);
            assert!((tau[0] - t1).abs() < tol && (tau[1] - t2).abs() < tol, "{tau:?} vs {t1} {t2}");
            let m = mass_matrix(&r, &[q1, q2]);
            assert!((m[(0, 0)] - m11).abs() < tol && (m[(0, 1)] - m12).abs() < tol);
            assert!((m[(1, 1)] - m22).abs() < tol && m[(2, 2)] == 0.0);
            let (tau_d, _, _, md) = inverse_dynamics_derivatives(&r, &[q1, q2], &[qd1, qd2], &[qdd1, qdd2]);
            assert!((tau_d[0] - t1).abs() < tol && (md - m).norm() < tol);
        }
    }

    #[test]
    fn friction_slope() {
        let f = Friction { viscous: 2.0, coulomb: 3.0, smoothing: 0.05 };
        let (t, s) = friction_and_slope(&f, 0.01);
        let h = 1e-6;
        let fd = (friction_and_slope(&f, 0.01 + h).0 - friction_and_slope(&f, 0.01 - h).0) / (2.0 * h);
        assert!((t - (0.02 + 3.0 * (0.2f64).tanh())).abs() < 1e-15);
        assert!((s - fd).abs() < 1e-6, "{s} vs {fd}");
    }
}
