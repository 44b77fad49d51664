//! Dynamics (issue 5, item 1): RNEA, mass matrix, derivatives, energy balance, UR10 gravity.
//!
//! The independent reference here is a Lagrangian computation written from scratch in this file:
//! link frames by direct composition of the canonical chain, link Jacobians at the centres of
//! mass, `M = sum_i m_i Jv_i^T Jv_i + Jw_i^T R_i I_i R_i^T Jw_i`, the potential energy
//! `V = -sum_i m_i g . c_i` and the Christoffel symbols of `M`.

use crate::common::*;
use cuspidal::dynamics::{
    forward_dynamics, friction_torques, gravity_torques, inverse_dynamics, inverse_dynamics_derivatives,
    mass_matrix,
};
use cuspidal::math::Frame;
use cuspidal::robot::{self, Robot};
use nalgebra::{DMatrix, Matrix3, Matrix6, Vector3};
use rand::{Rng, SeedableRng};

// ---------------------------------------------------------------------------------------------
// Independent reference: link Jacobians at the COMs.

/// World data of every link, by direct composition `base * P_1 * Rz(th_1) * ...` (with
/// `Frame::rot_z` and `Frame::mul`, not the kinematics module).
struct Links {
    n: usize,
    /// A point on joint axis `i` (m).
    o: [Vector3<f64>; 6],
    /// Unit axis of joint `i`, sign included.
    z: [Vector3<f64>; 6],
    /// Centre of mass of link `i` (m).
    com: [Vector3<f64>; 6],
    /// Inertia of link `i` about its COM, world axes (kg m^2).
    inertia: [Matrix3<f64>; 6],
}

fn links(r: &Robot, q: &[f64]) -> Links {
    let mut l = Links {
        n: r.dof(),
        o: [Vector3::zeros(); 6],
        z: [Vector3::zeros(); 6],
        com: [Vector3::zeros(); 6],
        inertia: [Matrix3::zeros(); 6],
    };
    let mut t = r.base;
    for (i, j) in r.joints.iter().enumerate() {
        t = t.mul(&j.pre).mul(&Frame::rot_z(j.sign * q[i] + j.offset));
        l.o[i] = t.pos;
        l.z[i] = t.rot.column(2) * j.sign;
        let lf = t.mul(&j.link_frame);
        l.com[i] = lf.apply(&j.inertial.com);
        l.inertia[i] = lf.rot * j.inertial.inertia * lf.rot.transpose();
    }
    l
}

/// Linear (`Jv`) and angular (`Jw`) Jacobians of link `i` at its COM: column `j <= i` is
/// `z_j x (c_i - o_j)` and `z_j`; columns `j > i` are zero.
fn com_jacobians(l: &Links, i: usize) -> ([Vector3<f64>; 6], [Vector3<f64>; 6]) {
    let mut jv = [Vector3::zeros(); 6];
    let mut jw = [Vector3::zeros(); 6];
    for j in 0..=i {
        jv[j] = l.z[j].cross(&(l.com[i] - l.o[j]));
        jw[j] = l.z[j];
    }
    (jv, jw)
}

/// `M = sum_i m_i Jv_i^T Jv_i + Jw_i^T I_i Jw_i` (kg m^2).
fn mass_lagrange(r: &Robot, q: &[f64]) -> Matrix6<f64> {
    let l = links(r, q);
    let mut m = Matrix6::zeros();
    for i in 0..l.n {
        let mass = r.joints[i].inertial.mass;
        let (jv, jw) = com_jacobians(&l, i);
        for a in 0..l.n {
            for b in 0..l.n {
                m[(a, b)] += mass * jv[a].dot(&jv[b]) + jw[a].dot(&(l.inertia[i] * jw[b]));
            }
        }
    }
    m
}

/// Kinetic energy `sum_i 1/2 m_i |v_ci|^2 + 1/2 w_i . I_i w_i` (J).
fn kinetic(r: &Robot, q: &[f64], qd: &[f64]) -> f64 {
    let l = links(r, q);
    let mut e = 0.0;
    for i in 0..l.n {
        let (jv, jw) = com_jacobians(&l, i);
        let mut v = Vector3::zeros();
        let mut w = Vector3::zeros();
        for j in 0..=i {
            v += jv[j] * qd[j];
            w += jw[j] * qd[j];
        }
        e += 0.5 * r.joints[i].inertial.mass * v.norm_squared() + 0.5 * w.dot(&(l.inertia[i] * w));
    }
    e
}

/// Potential energy `V = -sum_i m_i g . c_i` (J).
fn potential(r: &Robot, q: &[f64]) -> f64 {
    let l = links(r, q);
    (0..l.n).map(|i| -r.joints[i].inertial.mass * r.gravity.dot(&l.com[i])).sum()
}

/// Gravity torques as the gradient of `V`: `g_j = -sum_i m_i g . Jv_i[:, j]` (N m).
fn gravity_lagrange(r: &Robot, q: &[f64]) -> [f64; 6] {
    let l = links(r, q);
    let mut g = [0.0; 6];
    for i in 0..l.n {
        let (jv, _) = com_jacobians(&l, i);
        for (j, gj) in g.iter_mut().enumerate().take(i + 1) {
            *gj -= r.joints[i].inertial.mass * r.gravity.dot(&jv[j]);
        }
    }
    g
}

/// Coriolis and centrifugal torques from the Christoffel symbols of the reference `M`:
/// `c_k = sum_ij (dM_kj/dq_i - 1/2 dM_ij/dq_k) qd_i qd_j`, `dM/dq` by central differences of
/// [`mass_lagrange`] with step `h` (rad).
fn coriolis_christoffel(r: &Robot, q: &[f64], qd: &[f64], h: f64) -> [f64; 6] {
    let n = r.dof();
    let mut dm = [Matrix6::zeros(); 6];
    for (i, d) in dm.iter_mut().enumerate().take(n) {
        let mut qp = q.to_vec();
        let mut qm = q.to_vec();
        qp[i] += h;
        qm[i] -= h;
        *d = (mass_lagrange(r, &qp) - mass_lagrange(r, &qm)) / (2.0 * h);
    }
    let mut c = [0.0; 6];
    for (k, ck) in c.iter_mut().enumerate().take(n) {
        for i in 0..n {
            for j in 0..n {
                *ck += (dm[i][(k, j)] - 0.5 * dm[k][(i, j)]) * qd[i] * qd[j];
            }
        }
    }
    c
}

// ---------------------------------------------------------------------------------------------
// Sampling.

/// A seeded state: q inside the sampling ranges, qd and qdd uniform in +-limits.
fn random_state(r: &Robot, rng: &mut rand_chacha::ChaCha8Rng) -> ([f64; 6], [f64; 6], [f64; 6]) {
    let (mut q, mut qd, mut qdd) = ([0.0; 6], [0.0; 6], [0.0; 6]);
    for i in 0..r.dof() {
        let (lo, hi) = r.sampling_range(i);
        let l = &r.joints[i].limits;
        q[i] = rng.random_range(lo..hi);
        qd[i] = rng.random_range(-l.qd_max..l.qd_max);
        qdd[i] = rng.random_range(-l.qdd_max..l.qdd_max);
    }
    (q, qd, qdd)
}

fn without_friction(r: &Robot) -> Robot {
    let mut r = r.clone();
    for j in &mut r.joints {
        j.friction.viscous = 0.0;
        j.friction.coulomb = 0.0;
    }
    r
}

fn max_abs(m: &Matrix6<f64>) -> f64 {
    m.iter().fold(0.0, |a, x| a.max(x.abs()))
}

// ---------------------------------------------------------------------------------------------
// Derivatives.

/// Central-difference step for q (rad) and qdd (rad/s^2).
const FD_H: f64 = 1e-5;
/// Central-difference step for qd (rad/s): smaller, because the smoothed Coulomb term
/// `coulomb tanh(qd / 0.02)` has a third derivative up to `2 coulomb / 0.02^3 = 2.5e6 N m s^3`.
const FD_H_QD: f64 = 1e-7;
/// Tolerance on each derivative entry: `FD_TOL_REL * (1 + scale)` where `scale` is the largest
/// entry of that derivative matrix. The truncation error is `h^2/6 |tau'''|` (~1e-10 relative
/// for the rigid-body terms at h = 1e-5, at most 4e-9 N m s for the Coulomb term at h = 1e-7)
/// and the round-off `eps |tau| / h` (~1e-8 N m per unit for |tau| ~ 1e3 N m at h = 1e-7).
const FD_TOL_REL: f64 = 2e-6;

#[test]
fn derivatives_match_central_differences() {
    // Seed 5, 60 states per bundled robot.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    for r in bundled_robots() {
        let n = r.dof();
        let mut worst = [0.0f64; 3];
        for _ in 0..60 {
            let (q, qd, qdd) = random_state(&r, &mut rng);
            let (tau, dq, dqd, m) = inverse_dynamics_derivatives(&r, &q, &qd, &qdd);
            let tau_ref = inverse_dynamics(&r, &q, &qd, &qdd);
            for i in 0..6 {
                assert!((tau[i] - tau_ref[i]).abs() <= 1e-12 * (1.0 + tau_ref[i].abs()));
            }
            let mut fd = [Matrix6::zeros(); 3];
            for j in 0..n {
                for (k, h) in [(0usize, FD_H), (1, FD_H_QD), (2, FD_H)] {
                    let mut xp = [q, qd, qdd];
                    let mut xm = [q, qd, qdd];
                    xp[k][j] += h;
                    xm[k][j] -= h;
                    let tp = inverse_dynamics(&r, &xp[0], &xp[1], &xp[2]);
                    let tm = inverse_dynamics(&r, &xm[0], &xm[1], &xm[2]);
                    for i in 0..n {
                        fd[k][(i, j)] = (tp[i] - tm[i]) / (2.0 * h);
                    }
                }
            }
            for (k, an) in [dq, dqd, m].iter().enumerate() {
                let scale = max_abs(&fd[k]);
                let err = max_abs(&(an - fd[k]));
                worst[k] = worst[k].max(err / (1.0 + scale));
                assert!(
                    err <= FD_TOL_REL * (1.0 + scale),
                    "{}: d tau / d{} differs from central differences by {err:.3e} (scale {scale:.3e}) at q = {q:?}, qd = {qd:?}",
                    r.name,
                    ["q", "qd", "qdd"][k]
                );
                // Unused rows and columns are zero.
                for i in 0..6 {
                    for j in n..6 {
                        assert_eq!(an[(i, j)], 0.0);
                        assert_eq!(an[(j, i)], 0.0);
                    }
                }
            }
        }
        eprintln!(
            "{}: worst relative FD deviation dq {:.2e}, dqd {:.2e}, dqdd {:.2e}",
            r.name, worst[0], worst[1], worst[2]
        );
    }
}

#[test]
fn derivatives_match_central_differences_at_rest_and_slow() {
    // Special states: at rest (qd = 0 exactly, where the Coulomb slope is largest) and with
    // |qd| ~ the smoothing velocity. Seed 6.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
    for r in bundled_robots() {
        let n = r.dof();
        for trial in 0..10 {
            let (q, mut qd, qdd) = random_state(&r, &mut rng);
            for x in qd.iter_mut() {
                *x = if trial < 5 { 0.0 } else { *x * 0.02 };
            }
            let (_, dq, dqd, _) = inverse_dynamics_derivatives(&r, &q, &qd, &qdd);
            for (k, an, h) in [(0usize, dq, FD_H), (1, dqd, FD_H_QD)] {
                let mut fd = Matrix6::zeros();
                for j in 0..n {
                    let mut xp = [q, qd];
                    let mut xm = [q, qd];
                    xp[k][j] += h;
                    xm[k][j] -= h;
                    let tp = inverse_dynamics(&r, &xp[0], &xp[1], &qdd);
                    let tm = inverse_dynamics(&r, &xm[0], &xm[1], &qdd);
                    for i in 0..n {
                        fd[(i, j)] = (tp[i] - tm[i]) / (2.0 * h);
                    }
                }
                let scale = max_abs(&fd);
                let err = max_abs(&(an - fd));
                assert!(err <= FD_TOL_REL * (1.0 + scale), "{} k={k}: {err:.3e} (scale {scale:.3e})", r.name);
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Mass matrix.

#[test]
fn mass_matrix_symmetric_positive_definite() {
    // 1,000 configurations per bundled robot (seed 11). Symmetry is checked on M assembled from
    // RNEA columns (not symmetric by construction), positive definiteness by the smallest
    // eigenvalue of the n x n block.
    const SYM_TOL_REL: f64 = 1e-12;
    for r in bundled_robots() {
        let n = r.dof();
        let mut min_ratio = f64::INFINITY;
        for q in random_configs(&r, 1000, 11) {
            let g = gravity_torques(&r, &q);
            let mut mc = Matrix6::zeros();
            for j in 0..n {
                let mut e = [0.0; 6];
                e[j] = 1.0;
                let t = inverse_dynamics(&r, &q, &[0.0; 6], &e);
                for i in 0..n {
                    mc[(i, j)] = t[i] - g[i];
                }
            }
            let asym = max_abs(&(mc - mc.transpose()));
            assert!(asym <= SYM_TOL_REL * max_abs(&mc), "{}: asymmetry {asym:.3e}", r.name);
            let m = mass_matrix(&r, &q);
            let block = DMatrix::from_fn(n, n, |i, j| m[(i, j)]);
            let eig = block.symmetric_eigen().eigenvalues;
            let (lo, hi) = (eig.min(), eig.max());
            assert!(lo > 0.0, "{}: M not positive definite at q = {q:?}: eigenvalues {eig}", r.name);
            min_ratio = min_ratio.min(lo / hi);
        }
        eprintln!("{}: smallest eigenvalue ratio lambda_min / lambda_max of M: {min_ratio:.3e}", r.name);
    }
}

#[test]
fn rnea_equals_mass_matrix_times_qdd_plus_bias() {
    // Pinocchio-style check (unittest/rnea.cpp): RNEA(q, qd, qdd) = M(q) qdd + h(q, qd),
    // h = RNEA(q, qd, 0), M's columns = RNEA(q, 0, e_j) - g(q); M from `mass_matrix` and from
    // the derivatives agree with the columns. 200 states per robot, seed 12.
    const TOL_REL: f64 = 1e-11;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(12);
    for r in bundled_robots() {
        let n = r.dof();
        for _ in 0..200 {
            let (q, qd, qdd) = random_state(&r, &mut rng);
            let m = mass_matrix(&r, &q);
            let g = gravity_torques(&r, &q);
            let mut mc = Matrix6::zeros();
            for j in 0..n {
                let mut e = [0.0; 6];
                e[j] = 1.0;
                let t = inverse_dynamics(&r, &q, &[0.0; 6], &e);
                for i in 0..n {
                    mc[(i, j)] = t[i] - g[i];
                }
            }
            let scale = max_abs(&m);
            assert!(max_abs(&(m - mc)) <= TOL_REL * scale, "{}", r.name);
            let (_, _, _, md) = inverse_dynamics_derivatives(&r, &q, &qd, &qdd);
            assert!(max_abs(&(m - md)) <= TOL_REL * scale, "{}", r.name);
            let h = inverse_dynamics(&r, &q, &qd, &[0.0; 6]);
            let tau = inverse_dynamics(&r, &q, &qd, &qdd);
            for i in 0..n {
                let mq: f64 = (0..n).map(|j| m[(i, j)] * qdd[j]).sum();
                let pred = mq + h[i];
                assert!(
                    (tau[i] - pred).abs() <= TOL_REL * (1.0 + tau[i].abs() + h[i].abs()),
                    "{}: joint {i}: {} vs {pred}",
                    r.name,
                    tau[i]
                );
            }
            for i in n..6 {
                assert_eq!(tau[i], 0.0);
                assert_eq!(g[i], 0.0);
            }
        }
    }
}

#[test]
fn mass_matrix_and_gravity_match_link_jacobians() {
    // Independent Lagrangian reference (top of this file). 300 configurations per robot, seed 13.
    const TOL_REL: f64 = 1e-11;
    for r in bundled_robots() {
        let n = r.dof();
        for q in random_configs(&r, 300, 13) {
            let m = mass_matrix(&r, &q);
            let ml = mass_lagrange(&r, &q);
            let scale = max_abs(&ml);
            assert!(
                max_abs(&(m - ml)) <= TOL_REL * scale,
                "{}: M differs by {:.3e}",
                r.name,
                max_abs(&(m - ml))
            );
            let g = gravity_torques(&r, &q);
            let gl = gravity_lagrange(&r, &q);
            let gscale = gl.iter().fold(1.0f64, |a, x| a.max(x.abs()));
            for i in 0..n {
                assert!((g[i] - gl[i]).abs() <= TOL_REL * gscale, "{}: g_{i} {} vs {}", r.name, g[i], gl[i]);
            }
        }
    }
}

#[test]
fn coriolis_matches_christoffel_symbols() {
    // c(q, qd) = RNEA(q, qd, 0) - g(q) - tau_f(qd) against the Christoffel symbols of the
    // reference M. dM/dq by central differences (h = 1e-5 rad, error ~1e-10 relative);
    // tolerance 1e-7 relative to (1 + max |c|). 50 states per robot, seed 14.
    const H: f64 = 1e-5;
    const TOL_REL: f64 = 1e-7;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(14);
    for r in bundled_robots() {
        let n = r.dof();
        for _ in 0..50 {
            let (q, qd, _) = random_state(&r, &mut rng);
            let h = inverse_dynamics(&r, &q, &qd, &[0.0; 6]);
            let g = gravity_torques(&r, &q);
            let f = friction_torques(&r, &qd);
            let cref = coriolis_christoffel(&r, &q, &qd, H);
            let scale = cref.iter().fold(0.0f64, |a, x| a.max(x.abs()));
            for i in 0..n {
                let c = h[i] - g[i] - f[i];
                assert!(
                    (c - cref[i]).abs() <= TOL_REL * (1.0 + scale),
                    "{}: c_{i} = {c} vs Christoffel {}",
                    r.name,
                    cref[i]
                );
            }
        }
    }
}

#[test]
fn urdf_ur10_has_the_same_dynamics_as_the_dh_ur10() {
    // tests/data/ur10.urdf has the same kinematics and inertials as robots/ur10.toml, written in
    // rotated link frames whose joint axes are not their z axes: the dynamics must agree.
    const TOL_REL: f64 = 1e-9; // the URDF stores its numbers with finite digits
    let toml = robot::load("ur10").unwrap();
    let urdf = robot::load(&data_path("ur10.urdf")).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(15);
    for _ in 0..50 {
        let (q, qd, qdd) = random_state(&toml, &mut rng);
        let (ta, dqa, dqda, ma) = inverse_dynamics_derivatives(&toml, &q, &qd, &qdd);
        let (tb, dqb, dqdb, mb) = inverse_dynamics_derivatives(&urdf, &q, &qd, &qdd);
        let tscale = ta.iter().fold(1.0f64, |a, x| a.max(x.abs()));
        for i in 0..6 {
            assert!((ta[i] - tb[i]).abs() <= TOL_REL * tscale, "tau_{i}: {} vs {}", ta[i], tb[i]);
        }
        for (a, b) in [(dqa, dqb), (dqda, dqdb), (ma, mb)] {
            assert!(max_abs(&(a - b)) <= TOL_REL * (1.0 + max_abs(&a)));
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Energy balance along simulated motions.

/// State of the simulation: q, qd, the work of the joint torques W and the friction losses D.
#[derive(Clone, Copy)]
struct SimState {
    q: [f64; 6],
    qd: [f64; 6],
    work: f64,
    loss: f64,
}

/// Applied torques: gravity compensation plus `M_ii(q0) * 3 rad/s^2 * sin(2 t + i)`, so every
/// joint accelerates by a few rad/s^2 whatever its inertia.
fn applied(r: &Robot, diag: &[f64; 6], t: f64, q: &[f64]) -> [f64; 6] {
    let g = gravity_torques(r, q);
    let mut tau = [0.0; 6];
    for i in 0..r.dof() {
        tau[i] = g[i] + diag[i] * 3.0 * (2.0 * t + i as f64).sin();
    }
    tau
}

fn derivative(r: &Robot, diag: &[f64; 6], t: f64, x: &SimState) -> SimState {
    let n = r.dof();
    let tau = applied(r, diag, t, &x.q);
    let qdd = forward_dynamics(r, &x.q, &x.qd, &tau);
    let f = friction_torques(r, &x.qd);
    let mut d = SimState { q: x.qd, qd: qdd, work: 0.0, loss: 0.0 };
    for i in 0..n {
        d.work += tau[i] * x.qd[i];
        d.loss += f[i] * x.qd[i];
    }
    d
}

fn axpy(x: &SimState, a: f64, d: &SimState) -> SimState {
    let mut y = *x;
    for i in 0..6 {
        y.q[i] += a * d.q[i];
        y.qd[i] += a * d.qd[i];
    }
    y.work += a * d.work;
    y.loss += a * d.loss;
    y
}

/// Integrate with classical RK4 for `duration` s at step `dt` s.
fn simulate(r: &Robot, x0: SimState, duration: f64, dt: f64) -> SimState {
    let mut diag = [0.0; 6];
    let m0 = mass_matrix(r, &x0.q);
    for (i, d) in diag.iter_mut().enumerate() {
        *d = m0[(i, i)];
    }
    let steps = (duration / dt).round() as usize;
    let mut x = x0;
    for k in 0..steps {
        let t = k as f64 * dt;
        let k1 = derivative(r, &diag, t, &x);
        let k2 = derivative(r, &diag, t + 0.5 * dt, &axpy(&x, 0.5 * dt, &k1));
        let k3 = derivative(r, &diag, t + 0.5 * dt, &axpy(&x, 0.5 * dt, &k2));
        let k4 = derivative(r, &diag, t + dt, &axpy(&x, dt, &k3));
        for (kk, w) in [(k1, 1.0), (k2, 2.0), (k3, 2.0), (k4, 1.0)] {
            x = axpy(&x, dt * w / 6.0, &kk);
        }
    }
    x
}

/// Energy-balance residual `E(T) - E(0) - (W - D)` (J), E = kinetic + potential from the
/// independent reference, together with the energy scale `max(|E|, |W|, |D|, 1 J)`.
fn balance(r: &Robot, x0: &SimState, x1: &SimState) -> (f64, f64) {
    let e0 = kinetic(r, &x0.q, &x0.qd) + potential(r, &x0.q);
    let e1 = kinetic(r, &x1.q, &x1.qd) + potential(r, &x1.q);
    let residual = e1 - e0 - (x1.work - x1.loss);
    let scale = [e0.abs(), e1.abs(), x1.work.abs(), x1.loss.abs(), 1.0].into_iter().fold(0.0, f64::max);
    (residual, scale)
}

/// Coulomb smoothing velocity (rad/s) used by the energy test with friction. The bundled files'
/// 0.02 rad/s gives the light wrists a friction slope `coulomb / 0.02` of 100 N m s/rad against
/// an inertia of ~3e-4 kg m^2 (UR10 joint 6): a time constant of ~3 us that explicit RK4 cannot
/// step over. The balance `dE/dt = tau . qd - tau_f . qd` holds for any friction law, so the test
/// uses a softer tanh (still crossed by the joint rates, which reach a few rad/s).
const ENERGY_TEST_SMOOTHING: f64 = 0.5;

fn energy_balance_case(friction: bool) {
    // Every bundled robot, 0.5 s from a seeded state (seed 21), RK4 at dt = 1e-4 s and 5e-5 s.
    // The residual must be below ENERGY_TOL_REL * scale at the fine step and shrink like dt^4
    // between the two steps (ratio >= 8; RK4 gives ~16) unless it is already at round-off.
    const DURATION: f64 = 0.5;
    const DT_COARSE: f64 = 1e-4;
    const DT_FINE: f64 = 5e-5;
    const ENERGY_TOL_REL: f64 = 1e-7;
    const ROUNDOFF_REL: f64 = 1e-11;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
    for r in bundled_robots() {
        let r = if friction {
            let mut r = r;
            for j in &mut r.joints {
                j.friction.smoothing = ENERGY_TEST_SMOOTHING;
            }
            r
        } else {
            without_friction(&r)
        };
        let (q, qd, _) = random_state(&r, &mut rng);
        let mut x0 = SimState { q, qd, work: 0.0, loss: 0.0 };
        for v in x0.qd.iter_mut() {
            *v *= 0.5;
        }
        let coarse = simulate(&r, x0, DURATION, DT_COARSE);
        let fine = simulate(&r, x0, DURATION, DT_FINE);
        let (rc, scale) = balance(&r, &x0, &coarse);
        let (rf, _) = balance(&r, &x0, &fine);
        eprintln!(
            "{} (friction {friction}): work {:.4} J, friction loss {:.4} J, residual {rc:.2e} J (dt {DT_COARSE:e}), {rf:.2e} J (dt {DT_FINE:e})",
            r.name, fine.work, fine.loss
        );
        assert!(rf.abs() <= ENERGY_TOL_REL * scale, "{}: residual {rf:.3e} J of scale {scale:.3e}", r.name);
        assert!(
            rf.abs() <= ROUNDOFF_REL * scale || rc.abs() >= 8.0 * rf.abs(),
            "{}: residual does not converge like RK4: {rc:.3e} -> {rf:.3e}",
            r.name
        );
        if friction {
            assert!(fine.loss > 0.0, "{}: friction must dissipate", r.name);
        } else {
            assert_eq!(fine.loss, 0.0);
        }
    }
}

#[test]
fn energy_balance_without_friction() {
    energy_balance_case(false);
}

#[test]
fn energy_balance_with_friction_losses() {
    energy_balance_case(true);
}

// ---------------------------------------------------------------------------------------------
// UR10 gravity torques by hand.

/// Gravity torques of the UR10 for `q5 = 0` (any q1, q2, q3, q4, q6), computed by hand from the
/// DH table and COMs of robots/ur10.toml.
///
/// Standard DH: a = (0, -0.612, -0.5723, 0, 0, 0) m, d = (0.1273, 0, 0, 0.163941, 0.1157, 0.0922) m,
/// alpha = (pi/2, 0, 0, pi/2, -pi/2, 0); COMs in DH frame i: c1 = (0.021, 0, 0.027),
/// c2 = (0.38, 0, 0.158), c3 = (0.24, 0, 0.068), c4 = c5 = (0, 0.007, 0.018), c6 = (0, 0, -0.026);
/// masses (7.1, 12.7, 4.27, 2.0, 2.0, 0.365) kg; gravity 9.81 m/s^2 along -z.
///
/// Frame 1 = Rz(q1) Tz(d1) Rx(pi/2): its z axis z1 is horizontal, `-y'` where x', y' are the world
/// x, y axes turned by q1 about z. Axes 2, 3, 4 are z1, z2, z3, all parallel to `-y'` (alpha2 =
/// alpha3 = 0): the arm moves in the vertical (x', z) plane, and a rotation by theta about `-y'`
/// turns the in-plane direction (1, 0) to (cos theta, sin theta) (x' towards z). In that plane,
/// with c2 = cos q2, c23 = cos(q2 + q3), s234 = sin(q2 + q3 + q4):
/// - `x(o1) = 0`, `x(o2) = a2 c2`, `x(o3) = x(o2) + a3 c23` (the d offsets point along -y');
/// - link 2's COM `x = (a2 + 0.38) c2` (its z offset 0.158 is along -y'), link 3's
///   `x = x(o2) + (a3 + 0.24) c23`;
/// - frame 4 = frame 3 Rz(q4) Tz(d4) Rx(pi/2): x4 = (c234, s234) in the plane, y4 = -y', z4 =
///   (s234, -c234); link 4's COM is `o3 + 0.007 y4 + 0.018 z4`, so `x = x(o3) + 0.018 s234`;
/// - o5 = o4 + d5 z4, `x(o5) = x(o3) + 0.1157 s234`; frame 5 = frame 4 Rx(-pi/2) (q5 = 0):
///   y5 = -z4, z5 = y4 = -y'; link 5's COM `o5 + 0.007 y5 + 0.018 z5`, `x = x(o5) - 0.007 s234`;
/// - link 6's COM is on axis z5 through o5 (`o5 + (d6 - 0.026) z5`), `x = x(o5)`.
///
/// A weight `m g` (downwards) at horizontal position x exerts about an axis `-y'` through a point
/// at x0 the moment `-m g (x - x0)`; the holding torque is its negative:
/// `tau_j = g sum_{i >= j} m_i (x_i - x(o_{j-1}))` for j = 2, 3, 4.
/// Joint 1 is vertical: tau1 = 0. Joint 5 turns about z4 = (s234, -c234) through o5: only the
/// offsets along y' = -z5 have a moment, 0.018 (link 5) and d6 - 0.026 = 0.0662 (link 6), each
/// `r (0, -1, 0) x (0, 0, -m g) = (m g r, 0, 0)`, whose component along z4 is `m g r s234`; the
/// holding torque is `tau5 = -g s234 (2.0 * 0.018 + 0.365 * 0.0662)`. Link 6's COM lies on axis 6:
/// tau6 = 0.
fn ur10_gravity_by_hand(q: &[f64; 6]) -> [f64; 6] {
    assert_eq!(q[4], 0.0, "the hand computation assumes q5 = 0");
    let g = 9.81;
    let (a2, a3, d5, d6) = (-0.612, -0.5723, 0.1157, 0.0922);
    let (m2, m3, m4, m5, m6) = (12.7, 4.27, 2.0, 2.0, 0.365);
    let c2 = q[1].cos();
    let c23 = (q[1] + q[2]).cos();
    let s234 = (q[1] + q[2] + q[3]).sin();
    let x_o2 = a2 * c2;
    let x_o3 = x_o2 + a3 * c23;
    let x_c2 = (a2 + 0.38) * c2;
    let x_c3 = x_o2 + (a3 + 0.24) * c23;
    let x_c4 = x_o3 + 0.018 * s234;
    let x_o5 = x_o3 + d5 * s234;
    let x_c5 = x_o5 - 0.007 * s234;
    let x_c6 = x_o5;
    let tau2 = g * (m2 * x_c2 + m3 * x_c3 + m4 * x_c4 + m5 * x_c5 + m6 * x_c6);
    let tau3 = g * (m3 * (x_c3 - x_o2) + m4 * (x_c4 - x_o2) + m5 * (x_c5 - x_o2) + m6 * (x_c6 - x_o2));
    let tau4 = g * (m4 * (x_c4 - x_o3) + m5 * (x_c5 - x_o3) + m6 * (x_c6 - x_o3));
    let tau5 = -g * s234 * (m5 * 0.018 + m6 * (d6 - 0.026));
    [0.0, tau2, tau3, tau4, tau5, 0.0]
}

#[test]
fn ur10_gravity_torques_match_hand_computation() {
    // Tolerance 1e-10 N m: the hand formulas are exact, so only round-off separates them.
    const TOL: f64 = 1e-10;
    let r = robot::load("ur10").unwrap();

    // q = 0: the arm is horizontal along -x; joints 2 and 3 carry every link beyond them:
    // tau2 = 9.81 * (12.7 * (-0.232) + 4.27 * (-0.9443) + (2 + 2 + 0.365) * (-1.1843))
    //      = 9.81 * (-2.9464 - 4.032161 - 5.1694695) = -119.1722 N m,
    // tau3 = 9.81 * (4.27 * (-0.3323) + 4.365 * (-0.5723)) = -38.4259 N m, the rest 0.
    let t0 = gravity_torques(&r, &[0.0; 6]);
    let tau2_0 = 9.81 * (12.7 * (-0.232) + 4.27 * (-0.9443) + 4.365 * (-1.1843));
    let tau3_0 = 9.81 * (4.27 * (-0.3323) + 4.365 * (-0.5723));
    assert!((tau2_0 - -119.1722f64).abs() < 1e-3 && (tau3_0 - -38.4259f64).abs() < 1e-3, "{tau2_0} {tau3_0}");
    let expect0 = [0.0, tau2_0, tau3_0, 0.0, 0.0, 0.0];
    for i in 0..6 {
        assert!((t0[i] - expect0[i]).abs() < TOL, "q = 0, joint {}: {} vs {}", i + 1, t0[i], expect0[i]);
    }

    // Upright (q2 = -pi/2: x2 = (0, -1) in the plane, and a2, a3 < 0, so the arm points up),
    // a bent elbow with a turned wrist, and 20 seeded configurations with q5 = 0 (seed 31).
    let mut qs: Vec<[f64; 6]> = vec![
        [0.0, -std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0, 0.0],
        [0.7, -0.4, 1.2, -0.9, 0.0, 2.0],
        [-2.5, 2.9, -1.7, 0.4, 0.0, -1.0],
    ];
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(31);
    for _ in 0..20 {
        let mut q = [0.0; 6];
        for (i, x) in q.iter_mut().enumerate() {
            if i != 4 {
                *x = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
            }
        }
        qs.push(q);
    }
    for q in &qs {
        let t = gravity_torques(&r, q);
        let e = ur10_gravity_by_hand(q);
        for i in 0..6 {
            assert!((t[i] - e[i]).abs() < TOL, "q = {q:?}, joint {}: {} vs hand {}", i + 1, t[i], e[i]);
        }
    }
}

#[test]
fn forward_dynamics_inverts_inverse_dynamics() {
    // qdd = FD(q, qd, ID(q, qd, qdd)) to 1e-9 relative, friction on. 100 states per robot, seed 41.
    const TOL_REL: f64 = 1e-9;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(41);
    for r in bundled_robots() {
        for _ in 0..100 {
            let (q, qd, qdd) = random_state(&r, &mut rng);
            let tau = inverse_dynamics(&r, &q, &qd, &qdd);
            let back = forward_dynamics(&r, &q, &qd, &tau);
            for i in 0..r.dof() {
                assert!(
                    (back[i] - qdd[i]).abs() <= TOL_REL * (1.0 + qdd[i].abs()),
                    "{}: {back:?} vs {qdd:?}",
                    r.name
                );
            }
        }
    }
}

/// Issue 14 item 8: the dynamics entry points with a short slice fail with a message naming
/// the slice and both sizes (release builds included), and the checked forms return a typed
/// error.
#[test]
fn short_slices_are_typed_errors_or_clear_panics() {
    use cuspidal::dynamics::{check_sizes, try_inverse_dynamics};
    let r = robot::bundled("ur10").unwrap();
    let (z6, z3) = ([0.0; 6], [0.0; 3]);
    let e = try_inverse_dynamics(&r, &z6, &z3, &z6).unwrap_err();
    assert_eq!((e.what, e.dof, e.got), ("qd", 6, 3));
    assert!(check_sizes(&r, &z3, &z6, &z6).unwrap_err().to_string().contains("robot `"));
    assert!(try_inverse_dynamics(&r, &z6, &z6, &z6).is_ok());
    type F = fn(&Robot, &[f64], &[f64]);
    let entries: [(&str, &str, F); 6] = [
        ("inverse_dynamics", "`qdd`", |r, a, b| {
            let _ = inverse_dynamics(r, a, a, b);
        }),
        ("inverse_dynamics_derivatives", "`qdd`", |r, a, b| {
            let _ = inverse_dynamics_derivatives(r, a, a, b);
        }),
        ("mass_matrix", "`q`", |r, _, b| {
            let _ = mass_matrix(r, b);
        }),
        ("gravity_torques", "`q`", |r, _, b| {
            let _ = gravity_torques(r, b);
        }),
        ("friction_torques", "`qd`", |r, _, b| {
            let _ = friction_torques(r, b);
        }),
        ("forward_dynamics", "`tau`", |r, a, b| {
            let _ = forward_dynamics(r, a, a, b);
        }),
    ];
    for (name, what, f) in entries {
        let err = std::panic::catch_unwind(|| f(&r, &z6, &z3)).unwrap_err();
        let msg = err.downcast_ref::<String>().cloned().unwrap_or_default();
        assert!(msg.contains(name) && msg.contains(what) && msg.contains("3 values"), "{name}: {msg}");
    }
}
