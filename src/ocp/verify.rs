//! Verification of a solved trajectory by dense exact re-integration.
//!
//! The piecewise-constant jerk is integrated exactly (cubic) from `x(0) = [q0, 0, 0]`, ignoring
//! the node states of the solver, at `substeps + 1` points of every interval. At each point
//! the joint, velocity, acceleration, jerk and torque limits and `s * det(D J(q)) >= eps` are
//! checked; the terminal state is compared with `[qT, 0, 0]`. The largest violation of every
//! family is reported in its own units.

use super::settings::OcpSettings;
use super::transcription::{propagate, Problem, State, MAX_STATE};
use crate::dynamics;
use crate::kinematics;
use serde::Serialize;

/// A trajectory with piecewise-constant jerk on N intervals of length `h`.
#[derive(Clone, Debug, Serialize)]
pub struct Trajectory {
    /// Number of joints.
    pub n: usize,
    /// Interval length (s).
    pub h: f64,
    /// Node states `[q, qd, qdd]` as solved (N + 1 entries, `3n` values each).
    pub nodes: Vec<Vec<f64>>,
    /// Jerk per interval (N entries, `n` values each, rad/s^3).
    pub jerk: Vec<Vec<f64>>,
    /// Start configuration (rad).
    pub q0: Vec<f64>,
}

/// One sample of the re-integrated trajectory.
#[derive(Clone, Debug, Serialize)]
pub struct Sample {
    /// Time (s).
    pub t: f64,
    /// Whether the sample is a node (`t = k h`).
    pub node: bool,
    /// Interval index.
    pub interval: usize,
    /// Configuration (rad).
    pub q: Vec<f64>,
    /// Velocity (rad/s).
    pub qd: Vec<f64>,
    /// Acceleration (rad/s^2).
    pub qdd: Vec<f64>,
    /// Jerk (rad/s^3), the value of the interval (for the last node, of the last interval).
    pub jerk: Vec<f64>,
    /// Inverse-dynamics torque (N m).
    pub tau: Vec<f64>,
    /// `det(D J(q))`.
    pub det: f64,
}

impl Trajectory {
    /// Build from a solver vector of `p`.
    pub fn from_z(p: &Problem, z: &[f64]) -> Self {
        let n = p.n;
        let h = p.h(z);
        let nodes = (0..=p.nint).map(|k| p.state(z, k)[..3 * n].to_vec()).collect();
        let jerk = (0..p.nint).map(|k| p.input(z, k).to_vec()).collect();
        Trajectory { n, h, nodes, jerk, q0: p.q0[..n].to_vec() }
    }

    /// Duration `T = N h` (s).
    pub fn duration(&self) -> f64 {
        self.h * self.jerk.len() as f64
    }

    /// Re-integrate exactly from `[q0, 0, 0]` with `substeps` samples per interval (nodes
    /// included once), computing torques and `det(D J)`.
    pub fn resample(&self, robot: &crate::robot::Robot, substeps: usize) -> Vec<Sample> {
        let n = self.n;
        let mut out = Vec::with_capacity(self.jerk.len() * substeps + 1);
        let mut x: State = [0.0; MAX_STATE];
        x[..n].copy_from_slice(&self.q0);
        let nint = self.jerk.len();
        for k in 0..nint {
            let u = &self.jerk[k];
            for sidx in 0..substeps {
                let t = self.h * sidx as f64 / substeps as f64;
                let xs = propagate(n, &x, u, t);
                out.push(self.sample(robot, k as f64 * self.h + t, sidx == 0, k, &xs, u));
            }
            x = propagate(n, &x, u, self.h);
        }
        let last = &self.jerk[nint - 1];
        out.push(self.sample(robot, nint as f64 * self.h, true, nint, &x, last));
        out
    }

    fn sample(
        &self,
        robot: &crate::robot::Robot,
        t: f64,
        node: bool,
        k: usize,
        x: &State,
        u: &[f64],
    ) -> Sample {
        let n = self.n;
        let tau = dynamics::inverse_dynamics(robot, &x[..n], &x[n..2 * n], &x[2 * n..3 * n]);
        Sample {
            t,
            node,
            interval: k,
            q: x[..n].to_vec(),
            qd: x[n..2 * n].to_vec(),
            qdd: x[2 * n..3 * n].to_vec(),
            jerk: u.to_vec(),
            tau: tau[..n].to_vec(),
            det: kinematics::scaled_det(robot, &x[..n]),
        }
    }
}

/// Largest violation of each constraint family (own units: rad, rad/s, rad/s^2, rad/s^3, N m,
/// det(D J) units below `eps`; terminal: max abs state error), and the verdict.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Verification {
    /// All checks within tolerance.
    pub passed: bool,
    /// Joint position limits (rad).
    pub q: f64,
    /// Velocity limits (rad/s).
    pub qd: f64,
    /// The largest velocity excess relative to its limit, `max(|qd_i| / qd_max_i) - 1`
    /// clipped at 0 (dimensionless).
    pub qd_rel: f64,
    /// Acceleration limits (rad/s^2).
    pub qdd: f64,
    /// Jerk limits (rad/s^3).
    pub jerk: f64,
    /// Torque limits (N m).
    pub torque: f64,
    /// The largest torque excess relative to its limit, `max(|tau_i| / tau_max_i) - 1`
    /// clipped at 0 (dimensionless).
    pub torque_rel: f64,
    /// `max(0, eps - s det(D J))` over the samples.
    pub singularity: f64,
    /// Terminal state error of the re-integration (max over components).
    pub terminal: f64,
    /// Smallest `mu = |det(D J)|` over the samples.
    pub min_mu: f64,
    /// Smallest `s det(D J)` over the samples.
    pub min_signed_det: f64,
    /// `det(D J)` kept the sign of the start at every sample.
    pub sign_kept: bool,
    /// Samples per interval used.
    pub substeps: usize,
    /// The families that failed.
    pub failed: Vec<String>,
}

/// Verify `traj` against the limits of `p` (see the module docs).
pub fn verify(p: &Problem, traj: &Trajectory, s: &OcpSettings) -> Verification {
    let n = p.n;
    let samples = traj.resample(p.robot, s.verify_substeps.max(20));
    let mut v = Verification {
        passed: true,
        q: 0.0,
        qd: 0.0,
        qd_rel: 0.0,
        qdd: 0.0,
        jerk: 0.0,
        torque: 0.0,
        torque_rel: 0.0,
        singularity: 0.0,
        terminal: 0.0,
        min_mu: f64::INFINITY,
        min_signed_det: f64::INFINITY,
        sign_kept: true,
        substeps: s.verify_substeps.max(20),
        failed: Vec::new(),
    };
    let (mut rq, mut rqd, mut rqdd, mut rj, mut rt) = (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for sm in &samples {
        for i in 0..n {
            let vq = (p.q_lo[i] - sm.q[i]).max(sm.q[i] - p.q_hi[i]).max(0.0);
            v.q = v.q.max(vq);
            let e = (sm.qd[i].abs() - p.qd_max[i]).max(0.0);
            v.qd = v.qd.max(e);
            rqd = rqd.max(e / p.qd_max[i]);
            let e = (sm.qdd[i].abs() - p.qdd_max[i]).max(0.0);
            v.qdd = v.qdd.max(e);
            rqdd = rqdd.max(e / p.qdd_max[i]);
            let e = (sm.jerk[i].abs() - p.jerk_max[i]).max(0.0);
            v.jerk = v.jerk.max(e);
            rj = rj.max(e / p.jerk_max[i]);
            let e = (sm.tau[i].abs() - p.tau_max[i]).max(0.0);
            v.torque = v.torque.max(e);
            rt = rt.max(e / p.tau_max[i]);
        }
        rq = rq.max(v.q);
        let sd = p.sign * sm.det;
        v.min_signed_det = v.min_signed_det.min(sd);
        v.min_mu = v.min_mu.min(sm.det.abs());
        if sd <= 0.0 {
            v.sign_kept = false;
        }
        v.singularity = v.singularity.max(p.eps - sd);
    }
    v.singularity = v.singularity.max(0.0);
    let last = samples.last().unwrap();
    let mut term = 0.0f64;
    for i in 0..n {
        term = term.max((last.q[i] - p.qt[i]).abs()).max(last.qd[i].abs()).max(last.qdd[i].abs());
    }
    v.terminal = term;
    v.qd_rel = rqd;
    v.torque_rel = rt;
    let tol = s.verify_tol_rel;
    let sing_bad = !v.sign_kept || v.min_signed_det < (1.0 - s.verify_tol_eps) * p.eps;
    let mut fail = |name: &str, bad: bool| {
        if bad {
            v.failed.push(name.to_string());
        }
    };
    fail("q", rq > s.verify_tol_q);
    fail("qd", rqd > tol);
    fail("qdd", rqdd > tol);
    fail("jerk", rj > tol);
    fail("torque", rt > tol);
    fail("terminal", term > s.verify_tol_terminal);
    fail("singularity", sing_bad);
    v.passed = v.failed.is_empty();
    v
}
