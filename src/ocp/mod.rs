//! The time-optimal multiple-shooting OCP (paper eq. 7) between two configurations.
//!
//! - [`settings`]: [`OcpSettings`], every parameter with its default, loadable from TOML.
//! - [`transcription`]: variables, objective, constraints (dynamics, torque, singularity at
//!   the nodes and at interior points of each interval), Jacobians and the PSD Hessian.
//! - [`sqp`]: the Sl1QP trust-region SQP over clarabel QPs.
//! - [`guess`]: the jerk-limited time scaling of the aspect path (initial guess).
//! - [`verify`]: dense exact re-integration and the check of every constraint between nodes.
//! - [`collision`]: the check of a verified trajectory against collision bodies (scene obstacles,
//!   self-collision) at and between the verification substeps, naming the blocking pair.
//!
//! [`solve_pair`] runs the whole chain and reports an [`OcpStatus`]; `Err` only for misuse
//! (wrong lengths, non-finite values, invalid settings). When the SQP ends optimal but the
//! verification (default tolerance 1e-6 relative on every bound, at 40 substeps per interval,
//! see [`verify`]) finds the position, velocity, acceleration or torque limits or the
//! singularity margin exceeded only between the nodes (where the transcription does not
//! constrain them), the OCP is re-solved warm from that solution with node bounds tightened by
//! the measured excess plus a margin, in rounds until the verification passes
//! ([`OcpSettings::verify_retries`], default 8 rounds), each verified against the original
//! limits. [`OcpResult`] reports `T_transcription` (the untightened optimum), `T` (the verified
//! duration) and `tightening_rounds`.
//!
//! # Example
//! ```no_run
//! use cuspidal::ocp::{solve_pair, Connection, OcpSettings, OcpStatus};
//! let robot = cuspidal::robot::load("orth3r").unwrap();
//! let r = solve_pair(&robot, &[0.0, -1.0, 1.0], &[0.5, -0.8, 1.3], Connection::Straight, &OcpSettings::default()).unwrap();
//! assert_eq!(r.status, OcpStatus::Optimal);
//! assert!(r.verification.unwrap().passed);
//! ```

// Index loops over joints and nodes read best in this numerical code.
#![allow(clippy::needless_range_loop)]

pub mod collision;
pub mod guess;
pub mod settings;
pub mod sqp;
pub mod transcription;
pub mod verify;

pub use settings::{OcpSettings, SettingsError, MAX_NODES, MAX_VERIFY_SAMPLES};
pub use sqp::{SqpStatus, Violated};
pub use transcription::{BoundaryViolation, CollisionRows, Family, Problem};

use crate::collision::CollisionModel;
pub use verify::{Sample, Trajectory, Verification};

use serde::Serialize;
use std::time::Instant;
use thiserror::Error;

/// Misuse of the OCP entry points.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum OcpError {
    /// A configuration has the wrong number of entries.
    #[error("{what}: robot has {expected} joints, got {got} values")]
    Size {
        /// Which input.
        what: &'static str,
        /// Robot dof.
        expected: usize,
        /// Given length.
        got: usize,
    },
    /// A value is not finite.
    #[error("{what}: entry {index} is not finite")]
    NotFinite {
        /// Which input.
        what: &'static str,
        /// Index.
        index: usize,
    },
    /// A boundary configuration lies outside the joint limits.
    #[error("{what}: joint {joint} = {value} rad is outside its limits [{lo}, {hi}]")]
    OutOfLimits {
        /// Which input.
        what: &'static str,
        /// Joint index.
        joint: usize,
        /// Value (rad).
        value: f64,
        /// Lower limit.
        lo: f64,
        /// Upper limit.
        hi: f64,
    },
    /// Invalid settings.
    #[error(transparent)]
    Settings(#[from] SettingsError),
}

/// How the pair is connected according to the aspect map (the caller's knowledge).
#[derive(Clone, Copy, Debug)]
pub enum Connection<'p> {
    /// A polyline of configurations from `q0` to `qT` inside one aspect component.
    Path(&'p [Vec<f64>]),
    /// No aspect information: seed with the straight line (the paper's setting).
    Straight,
    /// The aspect map says the pair lies in different components: nothing is solved.
    NotConnected,
}

/// Why a pair is infeasible, found before any solve.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
#[non_exhaustive]
pub enum Infeasibility {
    /// `det J(q0)` and `det J(qT)` have opposite signs: `det J` is continuous, so every motion
    /// from `q0` to `qT` crosses `det J = 0` and no singularity-free motion exists (for any
    /// `eps`, any duration, any path).
    OppositeDetSigns {
        /// `det J(q0)` (m^3; `Jv` for position tasks, the 6x6 `J` for pose tasks).
        det_q0: f64,
        /// `det J(qT)` (same units).
        det_qt: f64,
    },
}

impl std::fmt::Display for Infeasibility {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Infeasibility::OppositeDetSigns { det_q0, det_qt } => write!(
                f,
                "q0 and qT have opposite det J signs (det J(q0) = {det_q0:.4e}, det J(qT) = {det_qt:.4e}): every motion between them crosses a singularity, so no singularity-free motion exists"
            ),
        }
    }
}

/// The [`Infeasibility`] of a pair that no solve can change, if any.
///
/// # Errors
/// [`OcpError::Size`] / [`OcpError::NotFinite`] for a bad configuration.
pub fn pair_infeasibility(
    robot: &crate::robot::Robot,
    q0: &[f64],
    qt: &[f64],
) -> Result<Option<Infeasibility>, OcpError> {
    for (q, what) in [(q0, "q0"), (qt, "qT")] {
        if q.len() != robot.dof() {
            return Err(OcpError::Size { what, expected: robot.dof(), got: q.len() });
        }
        if let Some(index) = q.iter().position(|v| !v.is_finite()) {
            return Err(OcpError::NotFinite { what, index });
        }
    }
    let (det_q0, det_qt) = (crate::kinematics::det_j(robot, q0), crate::kinematics::det_j(robot, qt));
    Ok((det_q0 * det_qt < 0.0).then_some(Infeasibility::OppositeDetSigns { det_q0, det_qt }))
}

/// Final status of one OCP.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum OcpStatus {
    /// Converged and verified.
    Optimal,
    /// The problem (or its boundary) violates constraints that the solver cannot remove.
    Infeasible,
    /// The SQP iteration limit was reached.
    MaxIter,
    /// The QP solver failed.
    NumericalError,
    /// The caller's aspect map puts the pair in different components; not solved.
    NotConnected,
    /// The SQP converged but the dense re-integration violates a constraint.
    VerificationFailed,
    /// Not solved by the planner: a lower bound on its duration exceeds the best time found.
    Pruned,
}

impl OcpStatus {
    /// The lowercase name used in JSON.
    pub fn as_str(self) -> &'static str {
        match self {
            OcpStatus::Optimal => "optimal",
            OcpStatus::Infeasible => "infeasible",
            OcpStatus::MaxIter => "max_iter",
            OcpStatus::NumericalError => "numerical_error",
            OcpStatus::NotConnected => "not_connected",
            OcpStatus::VerificationFailed => "verification_failed",
            OcpStatus::Pruned => "pruned",
        }
    }
}

/// Everything one OCP solve reports.
#[derive(Clone, Debug, Serialize)]
pub struct OcpResult {
    /// Final status.
    pub status: OcpStatus,
    /// Duration `T` of the final iterate (s); `None` when nothing was solved.
    #[serde(rename = "T")]
    pub t: Option<f64>,
    /// Duration of the initial guess (s).
    pub t_guess: Option<f64>,
    /// Objective `T + k_j h sum |u|^2` of the final iterate.
    pub objective: Option<f64>,
    /// SQP iterations (QP solves).
    pub iterations: usize,
    /// Accepted SQP steps.
    pub accepted_steps: usize,
    /// Wall time of the solve, guess and verification included (ms).
    pub solve_ms: f64,
    /// Time inside clarabel (ms).
    pub qp_ms: f64,
    /// Interior-point iterations of all QPs together (a load-independent cost measure).
    pub ipm_iterations: usize,
    /// Largest scaled constraint violation of the final iterate.
    pub max_violation: Option<f64>,
    /// Constraint families violated at the final iterate (for `infeasible`: which and where).
    pub violated: Vec<Violated>,
    /// Violated constraints at the boundary nodes (constants of the problem).
    pub boundary: Vec<BoundaryViolation>,
    /// For `infeasible` found before any solve: why, in plain language through `Display`
    /// (e.g. q0 and qT with opposite det J signs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<Infeasibility>,
    /// Dense verification of the final iterate (present whenever a trajectory exists).
    pub verification: Option<Verification>,
    /// The trajectory (final iterate).
    #[serde(skip)]
    pub trajectory: Option<Trajectory>,
    /// Whether one clarabel solver object was reused for every QP.
    pub qp_solver_reused: bool,
    /// Collision check of the final iterate at and between the verification substeps (only
    /// with a collision model, see [`solve_pair_with_collision`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub collision: Option<collision::CollisionCheck>,
    /// Collision pairs left out of the SQP by [`OcpSettings::collision_prune`] (and shown
    /// inactive along the solution); `Some(0)` when the check failed and the OCP was solved
    /// again with every pair; `None` when nothing was pruned.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub collision_pruned: Option<usize>,
    /// Re-solves made after a verification failure between the nodes (see
    /// [`OcpSettings::verify_retries`]); `iterations`, `ipm_iterations` and `qp_ms` include them.
    pub verify_retries: usize,
    /// Duration (s) of the documented problem's optimum: the first, untightened solve (the
    /// transcription at the given bounds). `T` is the verified trajectory's duration, equal to
    /// this when no back-off round was needed and at least this otherwise; `None` when nothing
    /// was solved.
    #[serde(rename = "T_transcription")]
    pub t_transcription: Option<f64>,
    /// Back-off tightening rounds it took (see [`OcpSettings::verify_retries`]); equal to
    /// `verify_retries` (kept under its old name).
    pub tightening_rounds: usize,
}

impl OcpResult {
    fn empty(status: OcpStatus) -> Self {
        OcpResult {
            status,
            t: None,
            t_guess: None,
            objective: None,
            iterations: 0,
            accepted_steps: 0,
            solve_ms: 0.0,
            qp_ms: 0.0,
            ipm_iterations: 0,
            max_violation: None,
            violated: Vec::new(),
            boundary: Vec::new(),
            reason: None,
            verification: None,
            trajectory: None,
            qp_solver_reused: true,
            collision: None,
            collision_pruned: None,
            verify_retries: 0,
            t_transcription: None,
            tightening_rounds: 0,
        }
    }
}

fn check_q(robot: &crate::robot::Robot, q: &[f64], what: &'static str) -> Result<(), OcpError> {
    if q.len() != robot.dof() {
        return Err(OcpError::Size { what, expected: robot.dof(), got: q.len() });
    }
    for (i, (&v, j)) in q.iter().zip(&robot.joints).enumerate() {
        if !v.is_finite() {
            return Err(OcpError::NotFinite { what, index: i });
        }
        if !j.limits.contains(v) {
            return Err(OcpError::OutOfLimits {
                what,
                joint: i,
                value: v,
                lo: j.limits.q_min,
                hi: j.limits.q_max,
            });
        }
    }
    Ok(())
}

/// Build the transcription of `settings` for the pair and its initial guess `z0`.
pub fn build<'a>(
    robot: &'a crate::robot::Robot,
    q0: &[f64],
    qt: &[f64],
    path: Option<&[Vec<f64>]>,
    s: &OcpSettings,
) -> (Problem<'a>, Vec<f64>) {
    build_with_collision(robot, q0, qt, path, s, None)
}

/// [`build`] with the collision rows of `cm` (see [`transcription::CollisionRows`]; bound
/// `max(collision_d_min, margin + 1e-3)`, activation `collision_activation`).
pub fn build_with_collision<'a>(
    robot: &'a crate::robot::Robot,
    q0: &[f64],
    qt: &[f64],
    path: Option<&[Vec<f64>]>,
    s: &OcpSettings,
    cm: Option<&'a CollisionModel>,
) -> (Problem<'a>, Vec<f64>) {
    let mut p = Problem::new(robot, q0, qt, s.nodes, s.interior_points, s.eps, s.k_jerk, s.h_min, s.h_max);
    if let Some(model) = cm {
        let d_min = s.collision_d_min.max(model.margin + 1e-3);
        p = p.with_collision(CollisionRows {
            model,
            d_min,
            activation: s.collision_activation.max(d_min + 1e-3),
            interior: s.collision_interior,
            motion_bound: s.collision_motion_bound,
        });
    }
    let straight = [q0.to_vec(), qt.to_vec()];
    let poly: &[Vec<f64>] = path.unwrap_or(&straight);
    let z0 = guess::initial_guess(&p, poly);
    p.h_ref = p.h(&z0);
    (p, z0)
}

/// Solve the time-optimal OCP from `q0` to `qt` (rad) at rest, seeded by `conn`, and verify it.
///
/// # Returns
/// An [`OcpResult`]: `not_connected` without solving for [`Connection::NotConnected`];
/// `infeasible` without solving when `det J(q0)` and `det J(qT)` have opposite signs (then
/// `reason` is [`Infeasibility::OppositeDetSigns`] with both values), or when a boundary node violates its torque or singularity
/// constraint (then `boundary` says which), or when the SQP ends at a local minimiser of the
/// violation (then `violated` lists families and nodes); `optimal` only when the dense
/// verification passes, else `verification_failed`.
pub fn solve_pair(
    robot: &crate::robot::Robot,
    q0: &[f64],
    qt: &[f64],
    conn: Connection<'_>,
    s: &OcpSettings,
) -> Result<OcpResult, OcpError> {
    solve_pair_with_collision(robot, q0, qt, conn, s, None)
}

/// [`solve_pair`] with collision bodies: the signed-distance rows `d(q) >= d_min` of every pair
/// of `cm` at the nodes (and interior points) enter the SQP, a boundary configuration closer
/// than `d_min` is `infeasible` (the [`BoundaryViolation`] names the pair), an SQP that stops
/// at a local minimiser of the violation reports the blocking pairs and nodes in `violated`,
/// and `optimal` additionally requires [`collision::verify_collision`] to pass at and between
/// the verification substeps (else `verification_failed`, with `collision` saying where).
pub fn solve_pair_with_collision(
    robot: &crate::robot::Robot,
    q0: &[f64],
    qt: &[f64],
    conn: Connection<'_>,
    s: &OcpSettings,
    cm: Option<&CollisionModel>,
) -> Result<OcpResult, OcpError> {
    s.validate()?;
    check_q(robot, q0, "q0")?;
    check_q(robot, qt, "qT")?;
    let path = match conn {
        Connection::NotConnected => return Ok(OcpResult::empty(OcpStatus::NotConnected)),
        Connection::Path(p) => {
            for (k, q) in p.iter().enumerate() {
                let _ = k;
                if q.len() != robot.dof() {
                    return Err(OcpError::Size { what: "path", expected: robot.dof(), got: q.len() });
                }
                if let Some(i) = q.iter().position(|v| !v.is_finite()) {
                    return Err(OcpError::NotFinite { what: "path", index: i });
                }
            }
            Some(p)
        }
        Connection::Straight => None,
    };
    let t0 = Instant::now();
    if let Some(why) = pair_infeasibility(robot, q0, qt)? {
        let mut r = OcpResult::empty(OcpStatus::Infeasible);
        r.reason = Some(why);
        r.solve_ms = t0.elapsed().as_secs_f64() * 1e3;
        return Ok(r);
    }
    let Some(model) = cm else { return Ok(solve_built(robot, q0, qt, path, s, None, t0)) };
    if !s.collision_prune {
        return Ok(solve_built(robot, q0, qt, path, s, Some(model), t0));
    }
    let (kept, reduced) = prune_pairs(robot, q0, qt, path, s, model);
    if kept.len() == model.pairs.len() {
        return Ok(solve_built(robot, q0, qt, path, s, Some(model), t0));
    }
    let mut r = solve_built(robot, q0, qt, path, s, Some(&reduced), t0);
    let pruned_ok =
        r.trajectory.as_ref().is_none_or(|traj| pruned_pairs_inactive(robot, s, model, &kept, traj));
    if !pruned_ok {
        r = solve_built(robot, q0, qt, path, s, Some(model), t0);
        r.collision_pruned = Some(0);
        return Ok(r);
    }
    // the collision check covers every pair, pruned or not
    if let Some(traj) = &r.trajectory {
        let c = collision::verify_collision(model, &traj.resample(robot, s.verify_substeps));
        if r.status == OcpStatus::Optimal && !c.passed {
            r.status = OcpStatus::VerificationFailed;
        }
        r.collision = Some(c);
    }
    r.collision_pruned = Some(model.pairs.len() - kept.len());
    r.solve_ms = t0.elapsed().as_secs_f64() * 1e3;
    Ok(r)
}

/// Motion-bound rates `b_p` (m/s) of every pair of `model` for the settings `s` (see
/// [`transcription::CollisionRows`]; zeros without the motion bound).
fn pair_rates(robot: &crate::robot::Robot, s: &OcpSettings, model: &CollisionModel) -> Vec<f64> {
    let m = if s.collision_interior { s.interior_points } else { 0 };
    let qd: Vec<f64> = robot.joints.iter().map(|j| j.limits.qd_max).collect();
    let cover = 1.0 / (2.0 * (m + 1) as f64);
    (0..model.pairs.len())
        .map(|p| if s.collision_motion_bound { cover * model.pair_speed(p, &qd) } else { 0.0 })
        .collect()
}

/// The pairs to keep in the SQP (see [`OcpSettings::collision_prune`]) and the model reduced
/// to them.
fn prune_pairs(
    robot: &crate::robot::Robot,
    q0: &[f64],
    qt: &[f64],
    path: Option<&[Vec<f64>]>,
    s: &OcpSettings,
    model: &CollisionModel,
) -> (Vec<usize>, CollisionModel) {
    let (p, z0) = build(robot, q0, qt, path, s);
    let h = p.h(&z0);
    let traj = Trajectory::from_z(&p, &z0);
    let samples = traj.resample(robot, s.interior_points + 1);
    let rates = pair_rates(robot, s, model);
    let unit = vec![1.0; robot.dof()];
    let act = s.collision_activation.max(s.collision_d_min.max(model.margin + 1e-3) + 1e-3);
    let mut dmin = vec![f64::INFINITY; model.pairs.len()];
    for sm in &samples {
        let placed = model.place(&crate::kinematics::forward(robot, &sm.q));
        for (pi, d) in dmin.iter_mut().enumerate() {
            *d = d.min(model.pair_distance(pi, &placed));
        }
    }
    let kept: Vec<usize> = (0..model.pairs.len())
        .filter(|&pi| {
            dmin[pi] <= act + 2.0 * h * rates[pi] + s.collision_prune_reserve * model.pair_speed(pi, &unit)
        })
        .collect();
    let mut reduced = model.clone();
    reduced.pairs = kept.iter().map(|&pi| model.pairs[pi].clone()).collect();
    (kept, reduced)
}

/// Whether every pair of `model` not in `kept` has its effective clearance `d - h b_p` above
/// the activation distance at every constrained point (nodes and interior points) of `traj`,
/// so its rows would have been constant there.
fn pruned_pairs_inactive(
    robot: &crate::robot::Robot,
    s: &OcpSettings,
    model: &CollisionModel,
    kept: &[usize],
    traj: &Trajectory,
) -> bool {
    let rates = pair_rates(robot, s, model);
    let act = s.collision_activation.max(s.collision_d_min.max(model.margin + 1e-3) + 1e-3);
    let sub = if s.collision_interior { s.interior_points + 1 } else { 1 };
    let pruned: Vec<usize> = (0..model.pairs.len()).filter(|p| !kept.contains(p)).collect();
    traj.resample(robot, sub).iter().all(|sm| {
        let placed = model.place(&crate::kinematics::forward(robot, &sm.q));
        pruned.iter().all(|&pi| model.pair_distance(pi, &placed) - traj.h * rates[pi] > act)
    })
}

/// Build, check the boundary, solve and verify (the body of [`solve_pair_with_collision`]).
fn solve_built(
    robot: &crate::robot::Robot,
    q0: &[f64],
    qt: &[f64],
    path: Option<&[Vec<f64>]>,
    s: &OcpSettings,
    cm: Option<&CollisionModel>,
    t0: Instant,
) -> OcpResult {
    let (p, z0) = build_with_collision(robot, q0, qt, path, s, cm);
    let t_guess = p.h(&z0) * p.nint as f64;
    let boundary = p.check_boundary();
    if !boundary.is_empty() {
        let mut r = OcpResult::empty(OcpStatus::Infeasible);
        r.boundary = boundary;
        r.t_guess = Some(t_guess);
        r.solve_ms = t0.elapsed().as_secs_f64() * 1e3;
        return r;
    }
    let mut out = sqp::solve(&p, z0, s);
    let mut traj = Trajectory::from_z(&p, &out.z);
    let mut ver = verify::verify(&p, &traj, s);
    // the documented problem's optimum (the first, untightened solve)
    let t_transcription = traj.duration();
    // failures only between the nodes: back-off tightening rounds, each re-solved warm from the
    // last solution with the node bounds tightened by the measured excess (+ a margin) and
    // verified against the original limits, until the verification passes or the budget is
    // spent (see OcpSettings::verify_retries)
    const MARGIN: f64 = 1e-4;
    let mut retries = 0;
    let (mut qd_scale, mut qdd_scale, mut tau_scale, mut q_margin, mut eps_node, mut m_int) =
        (1.0, 1.0, 1.0, 0.0, s.eps, s.interior_points);
    while out.status == SqpStatus::Optimal
        && !ver.passed
        && retries < s.verify_retries
        && ver.failed.iter().all(|f| {
            ["q", "qd", "qdd", "torque"].contains(&f.as_str())
                || (f == "singularity" && (ver.sign_kept || m_int > 0))
        })
    {
        retries += 1;
        let failed = |name: &str| ver.failed.iter().any(|f| f == name);
        if failed("torque") {
            tau_scale *= (1.0 - MARGIN) / (1.0 + ver.torque_rel);
        }
        if failed("qd") {
            qd_scale *= (1.0 - MARGIN) / (1.0 + ver.qd_rel);
        }
        if failed("qdd") {
            qdd_scale *= (1.0 - MARGIN) / (1.0 + ver.qdd_rel);
        }
        if failed("q") {
            q_margin += 1.1 * ver.q + 1e-6;
        }
        if failed("singularity") {
            if ver.sign_kept {
                let deficit = (s.eps - ver.min_signed_det).max(0.0);
                eps_node += deficit * (1.0 + MARGIN) + MARGIN * s.eps;
            } else {
                m_int = (2 * m_int).min(16);
            }
        }
        let s2 = OcpSettings { interior_points: m_int, ..s.clone() };
        let (mut p2, _) = build_with_collision(robot, q0, qt, path, &s2, cm);
        p2.qd_node_scale = qd_scale;
        p2.qdd_node_scale = qdd_scale;
        p2.q_node_margin = q_margin;
        p2.tau_node_scale = tau_scale;
        p2.eps = eps_node;
        let (lo, hi) = p2.var_bounds();
        if lo.iter().zip(&hi).any(|(l, h)| l > h) || !p2.check_boundary().is_empty() {
            break;
        }
        let mut z = out.z.clone();
        sqp::clip(&mut z, &lo, &hi);
        let o2 = sqp::solve(&p2, z, &s2);
        if o2.status != SqpStatus::Optimal {
            // keep the verified-but-failing optimum rather than a failed re-solve
            break;
        }
        out = sqp::SqpOutcome {
            iterations: out.iterations + o2.iterations,
            accepted: out.accepted + o2.accepted,
            qp_ms: out.qp_ms + o2.qp_ms,
            ipm_iterations: out.ipm_iterations + o2.ipm_iterations,
            eval_ms: out.eval_ms + o2.eval_ms,
            solver_reused: out.solver_reused && o2.solver_reused,
            ..o2
        };
        traj = Trajectory::from_z(&p, &out.z);
        ver = verify::verify(&p, &traj, s);
    }
    let coll = cm.map(|m| collision::verify_collision(m, &traj.resample(robot, s.verify_substeps)));
    let coll_ok = coll.as_ref().is_none_or(|c| c.passed);
    let status = match out.status {
        SqpStatus::Optimal if ver.passed && coll_ok => OcpStatus::Optimal,
        SqpStatus::Optimal => OcpStatus::VerificationFailed,
        SqpStatus::Infeasible => OcpStatus::Infeasible,
        SqpStatus::MaxIter => OcpStatus::MaxIter,
        SqpStatus::NumericalError => OcpStatus::NumericalError,
    };
    OcpResult {
        status,
        t: Some(traj.duration()),
        t_guess: Some(t_guess),
        objective: Some(out.objective),
        iterations: out.iterations,
        accepted_steps: out.accepted,
        solve_ms: t0.elapsed().as_secs_f64() * 1e3,
        qp_ms: out.qp_ms,
        ipm_iterations: out.ipm_iterations,
        max_violation: Some(out.max_violation),
        violated: out.violated,
        boundary,
        reason: None,
        verification: Some(ver),
        trajectory: Some(traj),
        qp_solver_reused: out.solver_reused,
        collision: coll,
        collision_pruned: None,
        verify_retries: retries,
        t_transcription: Some(t_transcription),
        tightening_rounds: retries,
    }
}
