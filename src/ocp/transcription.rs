//! Multiple-shooting transcription of the time-optimal OCP (paper eq. 7).
//!
//! # Decision variables
//! `z = [x_1, ..., x_{N-1}, (u_0, h_0), ..., (u_{N-1}, h_{N-1})]` with node states
//! `x_k = [q_k, qd_k, qdd_k]` (rad, rad/s, rad/s^2), the jerk `u_k` (rad/s^3) constant on
//! interval `k`, and a copy `h_k` of the interval length `h = T / N` (s) per interval, tied by
//! the linear equalities `h_{k+1} = h_k` (so the KKT matrix stays banded instead of having one
//! dense column for a global `h`). The boundary states `x_0 = [q0, 0, 0]` and
//! `x_N = [qT, 0, 0]` are constants (rest-to-rest boundary conditions eliminated).
//!
//! # Objective
//! `f = sum_k h_k (1 + k_j |u_k|^2)`, i.e. `T + k_j h sum_k |u_k|^2` (the integral of `|u|^2` is exact for a
//! piecewise-constant jerk).
//!
//! # Constraints
//! - *Simple bounds* (linear, hard in the QP): `q` inside the joint limits (continuous joints
//!   unbounded), `|qd| <= qd_max`, `|qdd| <= qdd_max` at the nodes, `|u| <= jerk_max`,
//!   `h_min <= h <= h_max`.
//! - *Dynamics* (equalities, one per state component and interval): the exact integrator-chain
//!   update `q+ = q + h qd + h^2/2 qdd + h^3/6 u`, `qd+ = qd + h qdd + h^2/2 u`,
//!   `qdd+ = qdd + h u`, rows scaled by `1` (q), `1 / qd_max` (qd), `1 / qdd_max` (qdd).
//! - *Torque* (inequalities at the interior nodes): `(tau_max - tau_i) / tau_max >= 0` and
//!   `(tau_max + tau_i) / tau_max >= 0` with `tau = ID(q_k, qd_k, qdd_k)`.
//! - *Singularity* (inequalities): `s * det(D J(q)) - eps >= 0` at the interior nodes and at
//!   `m` interior points `t_k + j h / (m + 1)` of every interval, where the configuration is the
//!   exact cubic of `x_k` and `u_k`.
//!
//! The boundary nodes' torque and singularity values are constants; [`Problem::check_boundary`]
//! reports them before a solve.

use crate::collision::CollisionModel;
use crate::dynamics;
use crate::kinematics;
use crate::robot::{Robot, MAX_JOINTS};
use nalgebra::DMatrix;

/// Largest state size `3 * MAX_JOINTS`.
pub const MAX_STATE: usize = 3 * MAX_JOINTS;

/// A fixed-size state `[q, qd, qdd]` (first `3n` entries used).
pub type State = [f64; MAX_STATE];

/// Exact solution of the triple integrator with constant jerk `u` after time `t` from state
/// `x = [q, qd, qdd]` (`n` joints): the cubic `q + t qd + t^2/2 qdd + t^3/6 u`, and its
/// derivatives.
#[inline]
pub fn propagate(n: usize, x: &[f64], u: &[f64], t: f64) -> State {
    let mut out = [0.0; MAX_STATE];
    let t2 = t * t / 2.0;
    let t3 = t2 * t / 3.0;
    for i in 0..n {
        let (q, qd, qdd, j) = (x[i], x[n + i], x[2 * n + i], u[i]);
        out[i] = q + t * qd + t2 * qdd + t3 * j;
        out[n + i] = qd + t * qdd + t2 * j;
        out[2 * n + i] = qdd + t * j;
    }
    out
}

/// Which family a nonlinear constraint row belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Family {
    /// Dynamics (shooting) defects.
    Dynamics,
    /// Torque limits.
    Torque,
    /// Singularity constraint `s det(D J) >= eps`.
    Singularity,
    /// Signed distance of a collision pair `d(q) >= d_min` (see [`CollisionRows`]).
    Collision,
}

impl std::fmt::Display for Family {
    /// Plain-language name: `dynamics`, `torque limit`, `singularity (s det(D J) >= eps)`,
    /// `collision distance`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Family::Dynamics => "dynamics",
            Family::Torque => "torque limit",
            Family::Singularity => "singularity (s det(D J) >= eps)",
            Family::Collision => "collision distance",
        })
    }
}

/// The collision constraint family of a [`Problem`]: for every collision pair of `model` and
/// every constrained point (the interior nodes, then with `interior` the singularity interior
/// points of every interval), the row `min(d(q), activation) - d_min >= 0` (m) with the signed
/// distance `d` and its gradient `n . (J_p,b - J_p,a)` from
/// [`CollisionModel::distance_gradient`]. Rows are reserved for every pair at every point, so
/// the Jacobian pattern is fixed; a pair farther than `activation` has the constant value
/// `activation - d_min > 0` and zero gradient (the value is continuous at the switch).
///
/// With `motion_bound` the row is `min(d(q) - h b_p, activation) - d_min >= 0` with
/// `b_p = sum_j c_pj qd_max_j / (2 (m + 1))` ([`CollisionModel::pair_speed`] at the velocity
/// limits; `m` the interior points per interval, 0 without `interior`). The constrained points
/// are `h / (m + 1)` apart, so every time of the trajectory lies within `h / (2 (m + 1))` of
/// one; while `|qd_j| <= qd_max_j` the pair's distance changes by at most `h b_p` over that
/// time, hence `d >= d_min` holds *everywhere* between the points, not only at them: the
/// solver cannot move a link through an obstacle between two constrained points, however
/// thin the obstacle. (The two end pieces of length `h / (2 (m + 1))` start and end at rest,
/// where a joint moves by at most `jerk_max t^3 / 6`; they are covered by the boundary check
/// and the verification substeps.)
#[derive(Clone, Copy)]
pub struct CollisionRows<'a> {
    /// Bodies, obstacles and pairs.
    pub model: &'a CollisionModel,
    /// Smallest admitted distance (m).
    pub d_min: f64,
    /// Pairs closer than this distance (m) are linearised; must exceed `d_min`.
    pub activation: f64,
    /// Also constrain the interior points of every interval (those of the singularity rows).
    pub interior: bool,
    /// Add the conservative motion bound `h b_p` (see above).
    pub motion_bound: bool,
}

impl std::fmt::Debug for CollisionRows<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CollisionRows")
            .field("scene", &self.model.scene_name)
            .field("pairs", &self.model.pairs.len())
            .field("d_min", &self.d_min)
            .field("activation", &self.activation)
            .field("interior", &self.interior)
            .field("motion_bound", &self.motion_bound)
            .finish()
    }
}

/// Values of objective, gradient, constraints and Jacobian at one point.
#[derive(Clone, Debug)]
pub struct Eval {
    /// Objective `T + k_j h sum |u|^2` (s).
    pub f: f64,
    /// Gradient of the objective (length [`Problem::nv`]).
    pub grad: Vec<f64>,
    /// Scaled constraint values, rows in the order of [`Problem::row_family`]: equalities
    /// (dynamics, `= 0`) first, then inequalities (`>= 0`).
    pub c: Vec<f64>,
    /// Jacobian values in the order of [`Problem::jac_pattern`].
    pub jac: Vec<f64>,
}

/// One OCP instance: robot, boundary configurations, bounds, layout of the variables.
#[derive(Clone, Debug)]
pub struct Problem<'a> {
    /// The robot.
    pub robot: &'a Robot,
    /// Number of joints.
    pub n: usize,
    /// Number of intervals N.
    pub nint: usize,
    /// Interior points per interval for the singularity constraint.
    pub m_int: usize,
    /// Start configuration (rad).
    pub q0: [f64; MAX_JOINTS],
    /// Goal configuration (rad).
    pub qt: [f64; MAX_JOINTS],
    /// `s = sign(det(D J(q0)))`.
    pub sign: f64,
    /// Singularity threshold.
    pub eps: f64,
    /// Jerk weight `k_j`.
    pub k_jerk: f64,
    /// Lower position bounds (rad; `-inf` for continuous joints).
    pub q_lo: [f64; MAX_JOINTS],
    /// Upper position bounds (rad; `+inf` for continuous joints).
    pub q_hi: [f64; MAX_JOINTS],
    /// Velocity limits (rad/s).
    pub qd_max: [f64; MAX_JOINTS],
    /// Factor on the velocity bounds at the nodes (1 unless the verification retry of
    /// [`crate::ocp`] tightened it so that the quadratic velocity between nodes stays inside
    /// `qd_max`); everything else (scales, collision motion bounds, verification) uses
    /// `qd_max`.
    pub qd_node_scale: f64,
    /// Margin (rad) by which the joint position bounds at the interior nodes are tightened
    /// (0 unless the verification retry set it against the cubic's overshoot between nodes).
    pub q_node_margin: f64,
    /// Factor on the torque bounds at the nodes (1 unless the verification retry tightened
    /// it against the torque's excursion between nodes).
    pub tau_node_scale: f64,
    /// Factor on the acceleration bounds at the nodes (1 unless the verification back-off
    /// tightened it against the re-integration's drift from the node states).
    pub qdd_node_scale: f64,
    /// Acceleration limits (rad/s^2).
    pub qdd_max: [f64; MAX_JOINTS],
    /// Jerk limits (rad/s^3).
    pub jerk_max: [f64; MAX_JOINTS],
    /// Torque limits (N m).
    pub tau_max: [f64; MAX_JOINTS],
    /// Bounds on h (s).
    pub h_min: f64,
    /// Upper bound on h (s).
    pub h_max: f64,
    /// Reference interval length for the scaling of h (s).
    pub h_ref: f64,
    /// Collision rows (none by default; see [`Problem::with_collision`]).
    pub collision: Option<CollisionRows<'a>>,
}

/// Scaled constraint value and family of a boundary node that cannot change in the solve.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct BoundaryViolation {
    /// Family.
    pub family: Family,
    /// Node (0 or N).
    pub node: usize,
    /// Joint for torque violations.
    pub joint: Option<usize>,
    /// Amount of violation (N m for torque, det(D J) units for singularity, m for collision).
    pub amount: f64,
    /// The collision pair, e.g. ``link 1 capsule 0 / obstacle `ball` `` (collision only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pair: Option<String>,
}

impl std::fmt::Display for BoundaryViolation {
    /// One plain-language sentence, e.g. `at qT (node 50): s det(D J) is below eps by 1.502e-1`
    /// or `at q0 (node 0): the torque of joint 2 at rest exceeds its limit by 3.100e0 N m`
    /// (joints 1-based).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let at = if self.node == 0 { "q0" } else { "qT" };
        write!(f, "at {at} (node {}): ", self.node)?;
        match self.family {
            Family::Torque => match self.joint {
                Some(j) => write!(
                    f,
                    "the torque of joint {} at rest exceeds its limit by {:.3e} N m",
                    j + 1,
                    self.amount
                ),
                None => write!(f, "a torque at rest exceeds its limit by {:.3e} N m", self.amount),
            },
            Family::Singularity => write!(f, "s det(D J) is below eps by {:.3e}", self.amount),
            Family::Collision => write!(
                f,
                "{} is closer than the minimum distance by {:.3e} m",
                self.pair.as_deref().unwrap_or("a collision pair"),
                self.amount
            ),
            Family::Dynamics => write!(f, "the dynamics are violated by {:.3e}", self.amount),
        }?;
        if let (Some(j), false) = (self.joint, self.family == Family::Torque) {
            write!(f, " (joint {})", j + 1)?;
        }
        Ok(())
    }
}

impl<'a> Problem<'a> {
    /// Build a problem; `q0`, `qt` have `robot.dof()` entries (checked by the caller).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        robot: &'a Robot,
        q0: &[f64],
        qt: &[f64],
        nint: usize,
        m_int: usize,
        eps: f64,
        k_jerk: f64,
        h_min: f64,
        h_max: f64,
    ) -> Self {
        let n = robot.dof();
        let mut p = Problem {
            robot,
            n,
            nint,
            m_int,
            q0: [0.0; MAX_JOINTS],
            qt: [0.0; MAX_JOINTS],
            sign: 1.0,
            eps,
            k_jerk,
            q_lo: [0.0; MAX_JOINTS],
            q_hi: [0.0; MAX_JOINTS],
            qd_max: [0.0; MAX_JOINTS],
            qd_node_scale: 1.0,
            q_node_margin: 0.0,
            tau_node_scale: 1.0,
            qdd_node_scale: 1.0,
            qdd_max: [0.0; MAX_JOINTS],
            jerk_max: [0.0; MAX_JOINTS],
            tau_max: [0.0; MAX_JOINTS],
            h_min,
            h_max,
            h_ref: 0.02,
            collision: None,
        };
        for (i, j) in robot.joints.iter().enumerate() {
            p.q0[i] = q0[i];
            p.qt[i] = qt[i];
            let l = &j.limits;
            if l.continuous {
                p.q_lo[i] = f64::NEG_INFINITY;
                p.q_hi[i] = f64::INFINITY;
            } else {
                p.q_lo[i] = l.q_min;
                p.q_hi[i] = l.q_max;
            }
            p.qd_max[i] = l.qd_max;
            p.qdd_max[i] = l.qdd_max;
            p.jerk_max[i] = l.jerk_max;
            p.tau_max[i] = l.tau_max;
        }
        let d0 = kinematics::scaled_det(robot, q0);
        p.sign = if d0 < 0.0 { -1.0 } else { 1.0 };
        p
    }

    /// Add the collision rows of `rows` (see [`CollisionRows`]).
    pub fn with_collision(mut self, rows: CollisionRows<'a>) -> Self {
        self.collision = Some(rows);
        self
    }

    /// State size `3n`.
    #[inline]
    pub fn nx(&self) -> usize {
        3 * self.n
    }

    /// Number of decision variables `(N-1) 3n + N (n + 1)`.
    #[inline]
    pub fn nv(&self) -> usize {
        (self.nint - 1) * self.nx() + self.nint * (self.n + 1)
    }

    /// Base index of `x_k` in `z`, `None` for the constant boundary states.
    #[inline]
    pub fn ix(&self, k: usize) -> Option<usize> {
        if k == 0 || k >= self.nint {
            None
        } else {
            Some((k - 1) * self.nx())
        }
    }

    /// Base index of `u_k` in `z`.
    #[inline]
    pub fn iu(&self, k: usize) -> usize {
        (self.nint - 1) * self.nx() + k * (self.n + 1)
    }

    /// Index of `h_k` (interval `k`'s copy of the interval length) in `z`.
    #[inline]
    pub fn ih(&self, k: usize) -> usize {
        self.iu(k) + self.n
    }

    /// The interval length `h = h_0` (s) of `z`.
    #[inline]
    pub fn h(&self, z: &[f64]) -> f64 {
        z[self.ih(0)]
    }

    /// Indices `(h_k, h_{k+1})` of the `N - 1` linear linking equalities `h_{k+1} - h_k = 0`.
    pub fn h_links(&self) -> Vec<(usize, usize)> {
        (0..self.nint - 1).map(|k| (self.ih(k), self.ih(k + 1))).collect()
    }

    /// Number of dynamics (equality) rows `N 3n`.
    #[inline]
    pub fn m_dyn(&self) -> usize {
        self.nint * self.nx()
    }

    /// Number of torque rows `2 (N-1) n` (upper and lower per node and joint).
    #[inline]
    pub fn m_tau(&self) -> usize {
        2 * (self.nint - 1) * self.n
    }

    /// Number of singularity rows `(N-1) + N m`.
    #[inline]
    pub fn m_sing(&self) -> usize {
        (self.nint - 1) + self.nint * self.m_int
    }

    /// Points constrained by the collision rows: `N - 1` nodes, plus `N m` interior points
    /// when [`CollisionRows::interior`].
    #[inline]
    pub fn coll_points(&self) -> usize {
        match &self.collision {
            None => 0,
            Some(c) => (self.nint - 1) + if c.interior { self.nint * self.m_int } else { 0 },
        }
    }

    /// Number of collision pairs (0 without collision rows).
    #[inline]
    pub fn coll_pairs(&self) -> usize {
        self.collision.as_ref().map_or(0, |c| c.model.pairs.len())
    }

    /// Number of collision rows: pairs times constrained points.
    #[inline]
    pub fn m_coll(&self) -> usize {
        self.coll_points() * self.coll_pairs()
    }

    /// Number of single inequality rows after the torque pairs (singularity and collision),
    /// each with its own elastic slack in the SQP.
    #[inline]
    pub fn m_single(&self) -> usize {
        self.m_sing() + self.m_coll()
    }

    /// Total number of nonlinear rows.
    #[inline]
    pub fn m_nl(&self) -> usize {
        self.m_dyn() + self.m_tau() + self.m_sing() + self.m_coll()
    }

    /// For a collision row `r`: `(pair, k, j)` with `j = 0` at node `k` and `j = 1..m` at
    /// interior point `j` of interval `k`; `None` for other rows.
    pub fn collision_row(&self, r: usize) -> Option<(usize, usize, usize)> {
        let r0 = self.m_dyn() + self.m_tau() + self.m_sing();
        let np = self.coll_pairs();
        if r < r0 || r >= self.m_nl() || np == 0 {
            return None;
        }
        let (pt, pair) = ((r - r0) / np, (r - r0) % np);
        let (k, j) = self.coll_point(pt);
        Some((pair, k, j))
    }

    /// Collision point index -> `(k, j)` (see [`Problem::collision_row`]).
    #[inline]
    fn coll_point(&self, pt: usize) -> (usize, usize) {
        if pt < self.nint - 1 {
            (pt + 1, 0)
        } else {
            let t = pt - (self.nint - 1);
            (t / self.m_int, t % self.m_int + 1)
        }
    }

    /// Family of nonlinear row `r`.
    pub fn row_family(&self, r: usize) -> Family {
        if r < self.m_dyn() {
            Family::Dynamics
        } else if r < self.m_dyn() + self.m_tau() {
            Family::Torque
        } else if r < self.m_dyn() + self.m_tau() + self.m_sing() {
            Family::Singularity
        } else {
            Family::Collision
        }
    }

    /// Where row `r` sits: `(node or interval k, joint or point index, family)`. For dynamics
    /// the second entry is the state component; for torque the joint; for singularity `0` at a
    /// node and `j = 1..m` at interior point `j` of interval `k`.
    pub fn row_location(&self, r: usize) -> (Family, usize, usize) {
        let (md, mt) = (self.m_dyn(), self.m_tau());
        if let Some((_, k, j)) = self.collision_row(r) {
            return (Family::Collision, k, j);
        }
        if r < md {
            (Family::Dynamics, r / self.nx(), r % self.nx())
        } else if r < md + mt {
            let p = (r - md) / 2;
            (Family::Torque, p / self.n + 1, p % self.n)
        } else {
            let s = r - md - mt;
            if s < self.nint - 1 {
                (Family::Singularity, s + 1, 0)
            } else {
                let t = s - (self.nint - 1);
                (Family::Singularity, t / self.m_int, t % self.m_int + 1)
            }
        }
    }

    /// Scale of each variable (q: 1 rad, qd: qd_max, qdd: qdd_max, u: jerk_max, h: h_ref).
    pub fn var_scale(&self) -> Vec<f64> {
        let n = self.n;
        let mut s = vec![1.0; self.nv()];
        for k in 1..self.nint {
            let b = self.ix(k).unwrap();
            for i in 0..n {
                s[b + i] = 1.0;
                s[b + n + i] = self.qd_max[i];
                s[b + 2 * n + i] = self.qdd_max[i];
            }
        }
        for k in 0..self.nint {
            for i in 0..n {
                s[self.iu(k) + i] = self.jerk_max[i];
            }
        }
        for k in 0..self.nint {
            s[self.ih(k)] = self.h_ref;
        }
        s
    }

    /// Simple bounds `(lo, hi)` of every variable.
    pub fn var_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        let n = self.n;
        let mut lo = vec![0.0; self.nv()];
        let mut hi = vec![0.0; self.nv()];
        for k in 1..self.nint {
            let b = self.ix(k).unwrap();
            for i in 0..n {
                lo[b + i] = self.q_lo[i] + self.q_node_margin;
                hi[b + i] = self.q_hi[i] - self.q_node_margin;
                lo[b + n + i] = -self.qd_max[i] * self.qd_node_scale;
                hi[b + n + i] = self.qd_max[i] * self.qd_node_scale;
                lo[b + 2 * n + i] = -self.qdd_max[i] * self.qdd_node_scale;
                hi[b + 2 * n + i] = self.qdd_max[i] * self.qdd_node_scale;
            }
        }
        for k in 0..self.nint {
            for i in 0..n {
                lo[self.iu(k) + i] = -self.jerk_max[i];
                hi[self.iu(k) + i] = self.jerk_max[i];
            }
        }
        for k in 0..self.nint {
            lo[self.ih(k)] = self.h_min;
            hi[self.ih(k)] = self.h_max;
        }
        (lo, hi)
    }

    /// State of node `k` from `z` (boundary states are the constants).
    pub fn state(&self, z: &[f64], k: usize) -> State {
        let mut x = [0.0; MAX_STATE];
        match self.ix(k) {
            Some(b) => x[..self.nx()].copy_from_slice(&z[b..b + self.nx()]),
            None => {
                let q = if k == 0 { &self.q0 } else { &self.qt };
                x[..self.n].copy_from_slice(&q[..self.n]);
            }
        }
        x
    }

    /// Jerk of interval `k` from `z`.
    #[inline]
    pub fn input<'z>(&self, z: &'z [f64], k: usize) -> &'z [f64] {
        &z[self.iu(k)..self.iu(k) + self.n]
    }

    /// Scale of dynamics row component `c` (0..3n).
    #[inline]
    fn dyn_scale(&self, c: usize) -> f64 {
        let (b, i) = (c / self.n, c % self.n);
        match b {
            0 => 1.0,
            1 => 1.0 / self.qd_max[i],
            _ => 1.0 / self.qdd_max[i],
        }
    }

    /// Interior-point fractions `theta_j = j / (m + 1)`.
    #[inline]
    fn theta(&self, j: usize) -> f64 {
        j as f64 / (self.m_int + 1) as f64
    }

    /// Torque and singularity values at the boundary nodes that violate their constraints
    /// (these are constants of the problem: no solve can fix them).
    pub fn check_boundary(&self) -> Vec<BoundaryViolation> {
        let mut out = Vec::new();
        let zero = [0.0; MAX_JOINTS];
        for (node, q) in [(0, &self.q0), (self.nint, &self.qt)] {
            let tau = dynamics::inverse_dynamics(self.robot, &q[..self.n], &zero[..self.n], &zero[..self.n]);
            for i in 0..self.n {
                let a = tau[i].abs() - self.tau_max[i];
                if a > 0.0 {
                    out.push(BoundaryViolation {
                        family: Family::Torque,
                        node,
                        joint: Some(i),
                        amount: a,
                        pair: None,
                    });
                }
            }
            let g = self.sign * kinematics::scaled_det(self.robot, &q[..self.n]) - self.eps;
            if g < 0.0 {
                out.push(BoundaryViolation {
                    family: Family::Singularity,
                    node,
                    joint: None,
                    amount: -g,
                    pair: None,
                });
            }
            if let Some(cr) = &self.collision {
                for (p, d, _) in self.pair_distances(cr, &q[..self.n], &[]) {
                    if d < cr.d_min {
                        out.push(BoundaryViolation {
                            family: Family::Collision,
                            node,
                            joint: None,
                            amount: cr.d_min - d,
                            pair: Some(cr.model.pair_name(p)),
                        });
                    }
                }
            }
        }
        out
    }

    /// Visit every Jacobian entry `(row, col, value)` in a fixed order that does not depend on
    /// the values (so the sparsity pattern is fixed), and fill the constraint values `c`. Rows
    /// are nonlinear row indices. Each constraint family is one function writing its own block
    /// of rows (in the order of [`Problem::row_family`]); a new family (e.g. collision
    /// distances) is one more such function, its row count in [`Problem::m_nl`] and its
    /// [`Family`] in [`Problem::row_family`] / [`Problem::row_location`].
    fn visit_jacobian(&self, z: &[f64], c: &mut [f64], mut push: impl FnMut(usize, usize, f64)) {
        self.dynamics_rows(z, c, &mut push);
        self.torque_rows(z, c, &mut push);
        self.singularity_node_rows(z, c, &mut push);
        self.singularity_interior_rows(z, c, &mut push);
        self.collision_rows(z, c, &mut push);
    }

    /// Motion-bound rates `b_p` (m/s) of every pair (zeros without
    /// [`CollisionRows::motion_bound`]); see [`CollisionRows`].
    pub fn collision_rates(&self) -> Vec<f64> {
        let Some(cr) = &self.collision else { return Vec::new() };
        let np = cr.model.pairs.len();
        if !cr.motion_bound {
            return vec![0.0; np];
        }
        let m = if cr.interior { self.m_int } else { 0 };
        let cover = 1.0 / (2.0 * (m + 1) as f64);
        (0..np).map(|p| cover * cr.model.pair_speed(p, &self.qd_max[..self.n])).collect()
    }

    /// Every pair with `(pair, distance, gradient)` whose signed distance at `q` is below the
    /// activation distance plus `extra[p]` (m, m/rad; `extra` may be empty). A pair whose witness normal is undefined (capsule axes
    /// intersecting: deep penetration) gets its exact distance 0 and a zero gradient.
    fn pair_distances(
        &self,
        cr: &CollisionRows<'_>,
        q: &[f64],
        extra: &[f64],
    ) -> Vec<(usize, f64, [f64; MAX_JOINTS])> {
        let kin = kinematics::forward(cr.model.robot(), q);
        let placed = cr.model.place(&kin);
        let mut out = Vec::new();
        for p in 0..cr.model.pairs.len() {
            match cr.model.pair_contact(p, &placed, cr.activation + extra.get(p).copied().unwrap_or(0.0)) {
                Some(c) => out.push((p, c.distance, cr.model.distance_gradient(q, &c))),
                None => {
                    if cr.model.pair_distance(p, &placed) <= 0.0 {
                        out.push((p, 0.0, [0.0; MAX_JOINTS]));
                    }
                }
            }
        }
        out
    }

    /// Collision rows (last [`Problem::m_coll`] rows): point-major, pair-minor; see
    /// [`CollisionRows`]. At an interior point the configuration is the exact cubic of
    /// `(x_k, u_k, h_k)` and the chain rule is that of the interior singularity rows.
    fn collision_rows(&self, z: &[f64], c: &mut [f64], push: &mut impl FnMut(usize, usize, f64)) {
        let Some(cr) = self.collision else { return };
        let n = self.n;
        let np = cr.model.pairs.len();
        let r0 = self.m_dyn() + self.m_tau() + self.m_sing();
        let mut val = vec![0.0; np];
        let mut grad = vec![[0.0; MAX_JOINTS]; np];
        // d(row)/dh through the motion bound: -b_p while the pair is active, else 0
        let mut dbound = vec![0.0; np];
        let rates = self.collision_rates();
        let mut extra = vec![0.0; np];
        for pt in 0..self.coll_points() {
            let (k, jp) = self.coll_point(pt);
            let x = self.state(z, k);
            let u = self.input(z, k.min(self.nint - 1));
            let hk = z[self.ih(k.min(self.nint - 1))];
            let (th, t) = if jp == 0 { (0.0, 0.0) } else { (self.theta(jp), self.theta(jp) * z[self.ih(k)]) };
            let xs = if jp == 0 { x } else { propagate(n, &x, u, t) };
            val.iter_mut().for_each(|v| *v = cr.activation - cr.d_min);
            grad.iter_mut().for_each(|g| *g = [0.0; MAX_JOINTS]);
            dbound.iter_mut().for_each(|v| *v = 0.0);
            for p in 0..np {
                extra[p] = hk * rates[p];
            }
            for (p, d, g) in self.pair_distances(&cr, &xs[..n], &extra) {
                let e = d - extra[p];
                if e < cr.activation {
                    val[p] = e - cr.d_min;
                    grad[p] = g;
                    dbound[p] = -rates[p];
                }
            }
            for p in 0..np {
                let r = r0 + pt * np + p;
                c[r] = val[p];
                let g = &grad[p];
                if jp == 0 {
                    let b = self.ix(k).unwrap();
                    for j in 0..n {
                        push(r, b + j, g[j]);
                    }
                    push(r, self.ih(k), dbound[p]);
                    continue;
                }
                if let Some(b) = self.ix(k) {
                    let coef = [1.0, t, t * t / 2.0];
                    for (blk, cf) in coef.iter().enumerate() {
                        for i in 0..n {
                            push(r, b + blk * n + i, g[i] * cf);
                        }
                    }
                }
                let bu = self.iu(k);
                for i in 0..n {
                    push(r, bu + i, g[i] * t * t * t / 6.0);
                }
                let dh: f64 = (0..n).map(|i| g[i] * th * xs[n + i]).sum::<f64>() + dbound[p];
                push(r, self.ih(k), dh);
            }
        }
    }

    /// Dynamics (shooting defects), rows `0..m_dyn`.
    fn dynamics_rows(&self, z: &[f64], c: &mut [f64], push: &mut impl FnMut(usize, usize, f64)) {
        let n = self.n;
        let nx = self.nx();
        // --- dynamics ---
        for k in 0..self.nint {
            let h = z[self.ih(k)];
            let ih = self.ih(k);
            let x = self.state(z, k);
            let xn = self.state(z, k + 1);
            let u = self.input(z, k);
            let f = propagate(n, &x, u, h);
            let (bx, bxn, bu) = (self.ix(k), self.ix(k + 1), self.iu(k));
            for blk in 0..3 {
                for i in 0..n {
                    let cc = blk * n + i;
                    let r = k * nx + cc;
                    let sc = self.dyn_scale(cc);
                    c[r] = sc * (xn[cc] - f[cc]);
                    if let Some(b) = bxn {
                        push(r, b + cc, sc);
                    }
                    let (qd, qdd, uu) = (x[n + i], x[2 * n + i], u[i]);
                    // d F / d(x_k components, u, h) for this row
                    let (dx, du, dh): ([f64; 3], f64, f64) = match blk {
                        0 => ([1.0, h, h * h / 2.0], h * h * h / 6.0, qd + h * qdd + h * h / 2.0 * uu),
                        1 => ([0.0, 1.0, h], h * h / 2.0, qdd + h * uu),
                        _ => ([0.0, 0.0, 1.0], h, uu),
                    };
                    if let Some(b) = bx {
                        for (bb, &v) in dx.iter().enumerate().skip(blk) {
                            push(r, b + bb * n + i, -sc * v);
                        }
                    }
                    push(r, bu + i, -sc * du);
                    push(r, ih, -sc * dh);
                }
            }
        }
    }

    /// Torque limits at the interior nodes, rows `m_dyn..m_dyn + m_tau`.
    fn torque_rows(&self, z: &[f64], c: &mut [f64], push: &mut impl FnMut(usize, usize, f64)) {
        let n = self.n;
        // --- torque ---
        let r0 = self.m_dyn();
        for k in 1..self.nint {
            let x = self.state(z, k);
            let b = self.ix(k).unwrap();
            let (tau, dq, dqd, dqdd) =
                dynamics::inverse_dynamics_derivatives(self.robot, &x[..n], &x[n..2 * n], &x[2 * n..3 * n]);
            for i in 0..n {
                let r = r0 + 2 * ((k - 1) * n + i);
                let s = 1.0 / self.tau_max[i];
                let lim = self.tau_max[i] * self.tau_node_scale;
                c[r] = s * (lim - tau[i]);
                c[r + 1] = s * (lim + tau[i]);
                for (blk, m) in [&dq, &dqd, &dqdd].iter().enumerate() {
                    for j in 0..n {
                        push(r, b + blk * n + j, -s * m[(i, j)]);
                    }
                }
                for (blk, m) in [&dq, &dqd, &dqdd].iter().enumerate() {
                    for j in 0..n {
                        push(r + 1, b + blk * n + j, s * m[(i, j)]);
                    }
                }
            }
        }
    }

    /// Singularity constraint at the interior nodes, rows `m_dyn + m_tau ..` (`N - 1` rows).
    fn singularity_node_rows(&self, z: &[f64], c: &mut [f64], push: &mut impl FnMut(usize, usize, f64)) {
        let n = self.n;
        let r0 = self.m_dyn();
        // --- singularity at nodes ---
        let r1 = r0 + self.m_tau();
        for k in 1..self.nint {
            let x = self.state(z, k);
            let b = self.ix(k).unwrap();
            let (d, g) = kinematics::scaled_det_gradient(self.robot, &x[..n]);
            let r = r1 + k - 1;
            c[r] = self.sign * d - self.eps;
            for j in 0..n {
                push(r, b + j, self.sign * g[j]);
            }
        }
    }

    /// Singularity constraint at the `m` interior points of every interval (last `N m` rows).
    fn singularity_interior_rows(&self, z: &[f64], c: &mut [f64], push: &mut impl FnMut(usize, usize, f64)) {
        let n = self.n;
        let r1 = self.m_dyn() + self.m_tau();
        // --- singularity at interior points ---
        let r2 = r1 + self.nint - 1;
        for k in 0..self.nint {
            let h = z[self.ih(k)];
            let ih = self.ih(k);
            let x = self.state(z, k);
            let u = self.input(z, k);
            let bx = self.ix(k);
            let bu = self.iu(k);
            for jp in 1..=self.m_int {
                let th = self.theta(jp);
                let t = th * h;
                let xs = propagate(n, &x, u, t);
                let (d, g) = kinematics::scaled_det_gradient(self.robot, &xs[..n]);
                let r = r2 + k * self.m_int + (jp - 1);
                c[r] = self.sign * d - self.eps;
                let mut dh = 0.0;
                // dq_i/dh = theta * (qd + t qdd + t^2/2 u) = theta * qd(t)
                for i in 0..n {
                    dh += g[i] * th * xs[n + i];
                }
                if let Some(b) = bx {
                    let coef = [1.0, t, t * t / 2.0];
                    for (blk, cf) in coef.iter().enumerate() {
                        for i in 0..n {
                            push(r, b + blk * n + i, self.sign * g[i] * cf);
                        }
                    }
                }
                for i in 0..n {
                    push(r, bu + i, self.sign * g[i] * t * t * t / 6.0);
                }
                push(r, ih, self.sign * dh);
            }
        }
    }

    /// The Jacobian sparsity pattern `(row, col)`, in the order of [`Eval::jac`].
    pub fn jac_pattern(&self, z: &[f64]) -> Vec<(usize, usize)> {
        let mut c = vec![0.0; self.m_nl()];
        let mut pat = Vec::new();
        self.visit_jacobian(z, &mut c, |r, col, _| pat.push((r, col)));
        pat
    }

    /// Objective and its gradient.
    pub fn objective(&self, z: &[f64]) -> (f64, Vec<f64>) {
        let mut grad = vec![0.0; self.nv()];
        let mut f = 0.0;
        for k in 0..self.nint {
            let h = z[self.ih(k)];
            let mut su = 0.0;
            for i in 0..self.n {
                let v = z[self.iu(k) + i];
                su += v * v;
                grad[self.iu(k) + i] = 2.0 * self.k_jerk * h * v;
            }
            grad[self.ih(k)] = 1.0 + self.k_jerk * su;
            f += h * (1.0 + self.k_jerk * su);
        }
        (f, grad)
    }

    /// Evaluate objective, gradient, scaled constraints and Jacobian at `z`.
    pub fn eval(&self, z: &[f64]) -> Eval {
        let (f, grad) = self.objective(z);
        let mut c = vec![0.0; self.m_nl()];
        let mut jac = Vec::new();
        self.visit_jacobian(z, &mut c, |_, _, v| jac.push(v));
        Eval { f, grad, c, jac }
    }

    /// Constraint values only (no Jacobian).
    pub fn constraints(&self, z: &[f64]) -> (f64, Vec<f64>) {
        let (f, _) = self.objective(z);
        let mut c = vec![0.0; self.m_nl()];
        self.visit_jacobian(z, &mut c, |_, _, _| {});
        (f, c)
    }

    /// Violation of each row: `|c|` for equalities, `max(0, -c)` for inequalities.
    pub fn row_violation(&self, c: &[f64]) -> Vec<f64> {
        let md = self.m_dyn();
        c.iter().enumerate().map(|(r, &v)| if r < md { v.abs() } else { (-v).max(0.0) }).collect()
    }

    /// The local variable list of Hessian block `k` (interval k): `[q_k, qd_k, qdd_k, u_k, h_k]`
    /// mapped to global indices (`None` for the constant `x_0`).
    pub fn block_vars(&self, k: usize) -> Vec<Option<usize>> {
        let nx = self.nx();
        let mut v = Vec::with_capacity(nx + self.n + 1);
        match self.ix(k) {
            Some(b) => v.extend((0..nx).map(|c| Some(b + c))),
            None => v.extend((0..nx).map(|_| None)),
        }
        v.extend((0..self.n).map(|i| Some(self.iu(k) + i)));
        v.push(Some(self.ih(k)));
        v
    }

    /// Upper-triangular Hessian pattern `(row, col)` of the blocks, in the order
    /// [`Problem::hessian_values`] fills values, followed by the diagonal of every variable.
    pub fn hess_pattern(&self) -> Vec<(usize, usize)> {
        let mut pat = Vec::new();
        for k in 0..self.nint {
            let vars = self.block_vars(k);
            for b in 0..vars.len() {
                for a in 0..=b {
                    if let (Some(ga), Some(gb)) = (vars[a], vars[b]) {
                        pat.push((ga.min(gb), ga.max(gb)));
                    }
                }
            }
        }
        for i in 0..self.nv() {
            pat.push((i, i));
        }
        pat
    }

    /// The local (dense, `(4n+1)^2`) Hessian of the Lagrangian `f + sum_r y_r c_r` restricted to
    /// block `k`, exact for the objective, the dynamics and (with `sing_curv`) the singularity
    /// rows (finite differences of the analytic det gradient); torque curvature is not included.
    /// `y` are the multipliers of the scaled rows in the convention
    /// `L = f + y_eq . c_eq - y_in . c_in` (clarabel's duals).
    fn block_hessian(&self, z: &[f64], y: &[f64], k: usize, sing_curv: bool) -> DMatrix<f64> {
        let n = self.n;
        let nx = self.nx();
        let nb = nx + n + 1;
        let lh = nb - 1; // local index of h
        let lu = nx; // local base of u
        let mut hm = DMatrix::<f64>::zeros(nb, nb);
        let h = z[self.ih(k)];
        let x = self.state(z, k);
        let u = self.input(z, k);
        let add = |hm: &mut DMatrix<f64>, a: usize, b: usize, v: f64| {
            hm[(a, b)] += v;
            if a != b {
                hm[(b, a)] += v;
            }
        };
        // objective: k_j h |u_k|^2
        for i in 0..n {
            add(&mut hm, lu + i, lu + i, 2.0 * self.k_jerk * h);
            add(&mut hm, lu + i, lh, 2.0 * self.k_jerk * u[i]);
        }
        // dynamics rows of interval k: c = sc (x+ - F), Hessian -sc * y * d2F
        for i in 0..n {
            let (qdd, uu) = (x[2 * n + i], u[i]);
            let yq = y[k * nx + i] * self.dyn_scale(i);
            let yd = y[k * nx + n + i] * self.dyn_scale(n + i);
            let ya = y[k * nx + 2 * n + i] * self.dyn_scale(2 * n + i);
            // F_q: d2/dh dqd = 1, dh dqdd = h, dh du = h^2/2, dh2 = qdd + h u
            add(&mut hm, n + i, lh, -yq);
            add(&mut hm, 2 * n + i, lh, -yq * h);
            add(&mut hm, lu + i, lh, -yq * h * h / 2.0);
            add(&mut hm, lh, lh, -yq * (qdd + h * uu));
            // F_qd: dh dqdd = 1, dh du = h, dh2 = u
            add(&mut hm, 2 * n + i, lh, -yd);
            add(&mut hm, lu + i, lh, -yd * h);
            add(&mut hm, lh, lh, -yd * uu);
            // F_qdd: dh du = 1
            add(&mut hm, lu + i, lh, -ya);
        }
        if sing_curv {
            let r1 = self.m_dyn() + self.m_tau();
            // node k (k >= 1): -y * s * Hdet on q_k
            if k >= 1 {
                let yr = y[r1 + k - 1];
                if yr.abs() > 1e-12 {
                    let hd = self.det_hessian(&x[..n]);
                    for a in 0..n {
                        for b in 0..n {
                            hm[(a, b)] -= yr * self.sign * hd[(a, b)];
                        }
                    }
                }
            }
            let r2 = r1 + self.nint - 1;
            for jp in 1..=self.m_int {
                let yr = y[r2 + k * self.m_int + jp - 1];
                if yr.abs() <= 1e-12 {
                    continue;
                }
                let th = self.theta(jp);
                let xs = propagate(n, &x, u, th * h);
                let hd = self.det_hessian(&xs[..n]);
                let (_, g) = kinematics::scaled_det_gradient(self.robot, &xs[..n]);
                self.add_point_curvature(&mut hm, &x, u, h, th, &hd, &g, yr * self.sign);
            }
        }
        if let (true, Some(cr)) = (sing_curv, &self.collision) {
            // collision rows: -y * Hd of each active pair, at node k and the interior points
            let np = cr.model.pairs.len();
            let r0 = self.m_dyn() + self.m_tau() + self.m_sing();
            let rates = self.collision_rates();
            for pt in 0..self.coll_points() {
                let (kk, jp) = self.coll_point(pt);
                if kk != k {
                    continue;
                }
                let th = if jp == 0 { 0.0 } else { self.theta(jp) };
                let xs = propagate(n, &x, u, th * h);
                for p in 0..np {
                    let yr = y[r0 + pt * np + p];
                    if yr.abs() <= 1e-12 {
                        continue;
                    }
                    if let Some((g, hd)) = self.pair_hessian(cr, &xs[..n], p, h * rates[p]) {
                        self.add_point_curvature(&mut hm, &x, u, h, th, &hd, &g, yr);
                    }
                }
            }
        }
        hm
    }

    /// Gradient and Hessian (central differences of the analytic gradient, step 1e-6 rad,
    /// symmetrised) of pair `p`'s signed distance at `q`, when the pair is active (distance
    /// minus the motion bound `extra` below the activation distance).
    fn pair_hessian(
        &self,
        cr: &CollisionRows<'_>,
        q: &[f64],
        p: usize,
        extra: f64,
    ) -> Option<([f64; MAX_JOINTS], DMatrix<f64>)> {
        let n = self.n;
        let grad = |q: &[f64]| -> Option<(f64, [f64; MAX_JOINTS])> {
            let kin = kinematics::forward(cr.model.robot(), q);
            let placed = cr.model.place(&kin);
            let c = cr.model.pair_contact(p, &placed, cr.activation + extra + 1e-3)?;
            Some((c.distance, cr.model.distance_gradient(q, &c)))
        };
        let (d0, g0) = grad(q)?;
        if d0 - extra >= cr.activation {
            return None;
        }
        let hd = fd_hessian(n, q, |q| grad(q).map(|(_, g)| g))?;
        Some((g0, hd))
    }

    /// Subtract `w` times the curvature of `phi(q(t))` from block Hessian `hm`, where
    /// `q(t)` is the exact cubic at `t = th h` of the block's `(x, u, h)` (`th = 0`: the node),
    /// `hd` the Hessian and `g` the gradient of `phi` at `q(t)`.
    #[allow(clippy::too_many_arguments)]
    fn add_point_curvature(
        &self,
        hm: &mut DMatrix<f64>,
        x: &[f64],
        u: &[f64],
        h: f64,
        th: f64,
        hd: &DMatrix<f64>,
        g: &[f64],
        w: f64,
    ) {
        let n = self.n;
        let nx = self.nx();
        let nb = nx + n + 1;
        let (lh, lu) = (nb - 1, nx);
        let t = th * h;
        let xs = propagate(n, x, u, t);
        // M: local Jacobian of q(t) (n x nb)
        let mut m = DMatrix::<f64>::zeros(n, nb);
        for i in 0..n {
            m[(i, i)] = 1.0;
            m[(i, n + i)] = t;
            m[(i, 2 * n + i)] = t * t / 2.0;
            m[(i, lu + i)] = t * t * t / 6.0;
            m[(i, lh)] = th * xs[n + i];
        }
        let mut hg = m.transpose() * hd * &m;
        // second derivatives of q_i(w) weighted by g_i
        for i in 0..n {
            let gi = g[i];
            let (qdd, uu) = (x[2 * n + i], u[i]);
            let put = |hg: &mut DMatrix<f64>, a: usize, b: usize, v: f64| {
                hg[(a, b)] += v;
                if a != b {
                    hg[(b, a)] += v;
                }
            };
            put(&mut hg, n + i, lh, gi * th);
            put(&mut hg, 2 * n + i, lh, gi * th * t);
            put(&mut hg, lu + i, lh, gi * th * t * t / 2.0);
            put(&mut hg, lh, lh, gi * th * th * (qdd + t * uu));
        }
        *hm -= hg * w;
    }

    /// Hessian of `det(D J)` at `q` by central differences of its analytic gradient
    /// (step 1e-6 rad), symmetrised.
    pub fn det_hessian(&self, q: &[f64]) -> DMatrix<f64> {
        fd_hessian(self.n, q, |q| Some(kinematics::scaled_det_gradient(self.robot, q).1))
            .expect("the det gradient is always defined")
    }

    /// Hessian values in the order of [`Problem::hess_pattern`]: every block's exact
    /// Lagrangian curvature projected onto the PSD cone (in scaled variables), then the
    /// diagonal damping `damping / scale_i^2`. The sum is positive semidefinite.
    pub fn hessian_values(
        &self,
        z: &[f64],
        y: &[f64],
        damping: f64,
        sing_curv: bool,
        scale: &[f64],
    ) -> Vec<f64> {
        let mut out = Vec::new();
        for k in 0..self.nint {
            let vars = self.block_vars(k);
            let mut hm = self.block_hessian(z, y, k, sing_curv);
            let nb = vars.len();
            // zero the rows / cols of constants, scale, project
            let s: Vec<f64> = vars.iter().map(|v| v.map(|g| scale[g]).unwrap_or(0.0)).collect();
            for a in 0..nb {
                for b in 0..nb {
                    hm[(a, b)] *= s[a] * s[b];
                }
            }
            let hp = project_psd(hm);
            for b in 0..nb {
                for a in 0..=b {
                    if let (Some(_), Some(_)) = (vars[a], vars[b]) {
                        out.push(hp[(a, b)] / (s[a] * s[b]));
                    }
                }
            }
        }
        for &sc in scale.iter().take(self.nv()) {
            out.push(damping / (sc * sc));
        }
        out
    }
}

/// Projection of a symmetric matrix onto the PSD cone (negative eigenvalues set to zero).
pub fn project_psd(m: DMatrix<f64>) -> DMatrix<f64> {
    let n = m.nrows();
    if m.iter().all(|v| *v == 0.0) {
        return m;
    }
    let eig = nalgebra::SymmetricEigen::new(m);
    let mut out = DMatrix::<f64>::zeros(n, n);
    for (k, &l) in eig.eigenvalues.iter().enumerate() {
        if l > 0.0 {
            let v = eig.eigenvectors.column(k);
            out += (v * v.transpose()) * l;
        }
    }
    out
}

/// Hessian of a function of the `n` joints by central differences (step 1e-6 rad) of its
/// analytic gradient `grad`, symmetrised; `None` when `grad` is undefined at a probe.
fn fd_hessian(
    n: usize,
    q: &[f64],
    mut grad: impl FnMut(&[f64]) -> Option<[f64; MAX_JOINTS]>,
) -> Option<DMatrix<f64>> {
    let mut hd = DMatrix::<f64>::zeros(n, n);
    let d = 1e-6;
    let mut qq = [0.0; MAX_JOINTS];
    qq[..n].copy_from_slice(&q[..n]);
    for j in 0..n {
        qq[j] = q[j] + d;
        let gp = grad(&qq[..n])?;
        qq[j] = q[j] - d;
        let gm = grad(&qq[..n])?;
        qq[j] = q[j];
        for i in 0..n {
            hd[(i, j)] = (gp[i] - gm[i]) / (2.0 * d);
        }
    }
    Some((&hd + hd.transpose()) * 0.5)
}
