//! Inverse kinematics: every solution of a tool position (3R positioning robots) or pose (6R).
//!
//! - [`three_r`]: 3R positioning robots, a univariate quartic in `tan(q3/2)`.
//! - [`general6r`]: general 6R robots, Raghavan–Roth / Manocha–Canny elimination to a
//!   generalized eigenproblem.
//! - [`newton`]: damped Newton polishing on the full equations, and the independent multi-start
//!   Newton reference used to test completeness.
//!
//! Every returned solution reproduces the target to [`IkSettings::tol_residual`]; a
//! least-squares "closest" configuration is never returned as a solution.
//!
//! # Entry points
//! - [`solve`]: the distinct solutions of a target, wrapped to `(-pi, pi]`, each with `det J`,
//!   its sign, `mu` and the residual.
//! - [`with_copies`]: the joint-limit copies `q + 2 pi k` of those solutions (paper Sec. II-B).
//! - [`candidates_q0`], [`candidate_pairs`]: the candidate sets of paper eqs. (2) and (3).

pub mod continuum;
pub mod general6r;
pub mod newton;
pub mod three_r;

use crate::kinematics;
use crate::math::{torus_distance, wrap_to_pi, Frame};
use crate::robot::{Robot, Task};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use thiserror::Error;

/// Settings of the IK solvers.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct IkSettings {
    /// A solution is accepted when its residual (max of position error in m and rotation
    /// error in rad) is at most this. Default 1e-10.
    pub tol_residual: f64,
    /// Two solutions closer than this on the torus (rad, max over joints) are one. Default 1e-6.
    pub tol_dedupe: f64,
    /// Maximum Newton polishing iterations per candidate. Default 30.
    pub max_polish_iter: usize,
    /// Largest number of configurations (solutions and their joint-limit copies `q + 2 pi k`
    /// together) that [`try_with_copies`] and the candidate sets enumerate, a memory guard:
    /// limits of `+-1000 rad` give about `318^n` copies per solution. The count is computed
    /// before anything is allocated (each configuration takes about [`COPY_BYTES`] bytes).
    /// Default [`DEFAULT_MAX_COPIES`] (100 000, about 13 MB; `+-2 pi` limits on all six joints
    /// of a 6R with 16 solutions give at most 16 * 3^6 = 11 664).
    pub max_copies: usize,
}

/// Default of [`IkSettings::max_copies`].
pub const DEFAULT_MAX_COPIES: usize = 100_000;

/// Approximate memory of one enumerated configuration ([`IkSolution`] with a 6-joint `q`), bytes.
pub const COPY_BYTES: usize = 136;

impl Default for IkSettings {
    fn default() -> Self {
        IkSettings {
            tol_residual: 1e-10,
            tol_dedupe: 1e-6,
            max_polish_iter: 30,
            max_copies: DEFAULT_MAX_COPIES,
        }
    }
}

impl IkSettings {
    /// Check the settings: tolerances finite and positive.
    pub fn validate(&self) -> Result<(), IkError> {
        if !(self.tol_residual.is_finite() && self.tol_residual > 0.0) {
            return Err(IkError::Settings(format!(
                "tol_residual must be finite and > 0, got {}",
                self.tol_residual
            )));
        }
        if !(self.tol_dedupe.is_finite() && self.tol_dedupe > 0.0) {
            return Err(IkError::Settings(format!(
                "tol_dedupe must be finite and > 0, got {}",
                self.tol_dedupe
            )));
        }
        if self.max_copies == 0 {
            return Err(IkError::Settings("max_copies must be >= 1, got 0".to_string()));
        }
        Ok(())
    }
}

/// What the IK is asked to reach, in the world frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Target {
    /// A tool position (m), for position tasks.
    Position(Vector3<f64>),
    /// A tool pose, for pose tasks.
    Pose(Frame),
}

impl Target {
    /// The target of the robot's task reached by the configuration `q` (rad): its tool
    /// position for position tasks, its tool pose for pose tasks.
    ///
    /// # Panics
    /// When `q` has fewer than `robot.dof()` entries; [`Target::try_from_q`] returns an error.
    #[track_caller]
    pub fn from_q(robot: &Robot, q: &[f64]) -> Target {
        let tool = kinematics::fk(robot, q);
        match robot.task {
            Task::Position => Target::Position(tool.pos),
            Task::Pose => Target::Pose(tool),
        }
    }

    /// [`Target::from_q`] for untrusted input.
    ///
    /// # Errors
    /// [`IkError::SizeMismatch`] unless `q` has `robot.dof()` entries, [`IkError::NonFinite`]
    /// for a NaN or infinite entry.
    pub fn try_from_q(robot: &Robot, q: &[f64]) -> Result<Target, IkError> {
        check_q(robot, q, "q")?;
        Ok(Target::from_q(robot, q))
    }

    /// `"position"` or `"pose"`.
    pub fn kind(&self) -> &'static str {
        match self {
            Target::Position(_) => "position",
            Target::Pose(_) => "pose",
        }
    }

    /// Whether every number of the target is finite.
    pub fn is_finite(&self) -> bool {
        match self {
            Target::Position(p) => p.iter().all(|x| x.is_finite()),
            Target::Pose(f) => f.pos.iter().all(|x| x.is_finite()) && f.rot.iter().all(|x| x.is_finite()),
        }
    }
}

/// Misuse of the IK: wrong target kind, non-finite input, unsupported robot, bad settings.
/// An unreachable target is not an error (see [`IkResult::reason`]).
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum IkError {
    /// The target kind does not fit the robot's task.
    #[error("robot `{robot}` has a {task} task and needs a {expected} target, got a {got} target")]
    WrongTarget {
        /// Robot name.
        robot: String,
        /// The robot's task (`position` or `pose`).
        task: &'static str,
        /// The target kind the task needs.
        expected: &'static str,
        /// The target kind given.
        got: &'static str,
    },
    /// A NaN or infinite number in the input.
    #[error("non-finite number in the {what}")]
    NonFinite {
        /// Which input (`target`, `q0`).
        what: &'static str,
    },
    /// The rotation of a pose target is not a rotation matrix.
    #[error(
        "the target rotation is not orthonormal with det +1 (|R^T R - I| = {orth_err:.3e}, det = {det:.6})"
    )]
    NotARotation {
        /// Frobenius norm of `R^T R - I`.
        orth_err: f64,
        /// Determinant of `R`.
        det: f64,
    },
    /// The robot is neither a 3-joint position robot nor a 6-joint pose robot.
    #[error("robot `{robot}` ({dof} joints, {task} task) is not supported: the IK needs 3 joints for a position task or 6 for a pose task")]
    Unsupported {
        /// Robot name.
        robot: String,
        /// Number of joints.
        dof: usize,
        /// Task.
        task: &'static str,
    },
    /// A configuration of the wrong length.
    #[error("configuration has {got} values, robot `{robot}` has {dof} joints")]
    SizeMismatch {
        /// Robot name.
        robot: String,
        /// Joints of the robot.
        dof: usize,
        /// Values given.
        got: usize,
    },
    /// `q0` is exactly singular, so `sign(det J(q0))` is undefined.
    #[error("q0 is singular (det J = 0): the sign of det J is undefined")]
    SingularStart,
    /// Invalid settings.
    #[error("invalid IK settings: {0}")]
    Settings(String),
    /// The joint limits give more configurations `q + 2 pi k` than [`IkSettings::max_copies`].
    #[error(
        "robot `{robot}`: the joint limits give {count} configurations (IK solutions and their copies q + 2 pi k), more than max_copies = {max} (about {mb:.0} MB); narrow the joint limits, raise IkSettings::max_copies, or list the solutions without copies (`ik --no-copies`)"
    )]
    TooManyCopies {
        /// Robot name.
        robot: String,
        /// Configurations the limits give (saturating at `u128::MAX`).
        count: u128,
        /// The limit.
        max: usize,
        /// Their estimated memory (MB, [`COPY_BYTES`] each).
        mb: f64,
    },
    /// The candidate set `R(z0, zT)` has more pairs than [`IkSettings::max_copies`].
    #[error(
        "robot `{robot}`: {count} candidate pairs (IK solutions and copies of both targets), more than max_copies = {max}; narrow the joint limits or raise IkSettings::max_copies"
    )]
    TooManyPairs {
        /// Robot name.
        robot: String,
        /// Pairs.
        count: u128,
        /// The limit.
        max: usize,
    },
}

/// Size and finiteness of a configuration.
fn check_q(robot: &Robot, q: &[f64], what: &'static str) -> Result<(), IkError> {
    if q.len() != robot.dof() {
        return Err(IkError::SizeMismatch { robot: robot.name.clone(), dof: robot.dof(), got: q.len() });
    }
    if q.iter().any(|x| !x.is_finite()) {
        return Err(IkError::NonFinite { what });
    }
    Ok(())
}

/// One inverse-kinematic solution with its kinematic labels.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct IkSolution {
    /// Joint values (rad). Wrapped to `(-pi, pi]` for the solutions of [`solve`]; a copy
    /// `q + 2 pi k` for the copies of [`with_copies`].
    pub q: Vec<f64>,
    /// Residual of the target (m for position, max of m and rad for pose; see
    /// [`newton::residual`]).
    pub residual: f64,
    /// `det J` (m^3; `Jv` for position tasks, the 6x6 `J` for pose tasks).
    pub det_j: f64,
    /// `sign(det J)`: +1, -1, or 0 when exactly singular.
    pub sign: i8,
    /// Manipulability `mu = |det(D J)|` (paper eq. 6).
    pub mu: f64,
    /// For a copy made by [`with_copies`]: the index of the solution it copies in the slice
    /// given to [`with_copies`] (the [`IkResult::solutions`] index). `None` for the solutions
    /// themselves.
    pub copies_of: Option<usize>,
    /// Whether `q` lies inside the robot's joint limits.
    pub within_limits: bool,
    /// Multiplicity of the root: 1 for a simple (isolated, Newton-quadratic) solution; 2 (3,
    /// at a cusp) for a double (triple) root whose roots double precision cannot tell apart,
    /// reported once (3R: [`three_r::ThreeRSolutions::multiplicity`]). The 6R solver reports 1.
    pub multiplicity: u8,
}

impl IkSolution {
    /// Label a configuration `q` (rad) for `target`: residual, `det J`, sign, `mu`, limits.
    ///
    /// # Panics
    /// When `q` has fewer than `robot.dof()` entries (see [`crate::kinematics`], `# Sizes`).
    #[track_caller]
    pub fn new(robot: &Robot, target: &Target, q: Vec<f64>) -> IkSolution {
        let ev = kinematics::evaluate(robot, &q);
        let residual = match target {
            Target::Position(p) => (ev.tool.pos - p).norm(),
            Target::Pose(f) => {
                let (dp, da) = ev.tool.distance(f);
                dp.max(da)
            }
        };
        let within_limits = robot.within_limits(&q);
        IkSolution {
            residual,
            det_j: ev.det_j,
            sign: sign_of(ev.det_j),
            mu: ev.mu,
            copies_of: None,
            within_limits,
            multiplicity: 1,
            q,
        }
    }
}

fn sign_of(x: f64) -> i8 {
    if x > 0.0 {
        1
    } else if x < 0.0 {
        -1
    } else {
        0
    }
}

/// The solutions of one target.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct IkResult {
    /// Distinct solutions (mod 2 pi at [`IkSettings::tol_dedupe`]), wrapped to `(-pi, pi]`,
    /// sorted lexicographically by `q`, each with residual at most [`IkSettings::tol_residual`].
    pub solutions: Vec<IkSolution>,
    /// Why the list is empty (`unreachable: ...`), or that a joint is free and the target has
    /// infinitely many solutions (`self-motion: ...`, the list then holds representatives), or
    /// that the 6R target has a positive-dimensional component (`continuum: ...`).
    pub reason: Option<String>,
    /// Positive-dimensional components of the solution set (6R pose targets); `solutions`
    /// then holds only the isolated solutions beside them.
    pub continuum: Vec<continuum::Continuum>,
}

fn task_name(t: Task) -> &'static str {
    match t {
        Task::Position => "position",
        Task::Pose => "pose",
    }
}

/// Check the target against the robot: finite, of the task's kind, a proper rotation.
fn check_target(robot: &Robot, target: &Target) -> Result<(), IkError> {
    if !target.is_finite() {
        return Err(IkError::NonFinite { what: "target" });
    }
    let expected = task_name(robot.task);
    if expected != target.kind() {
        return Err(IkError::WrongTarget {
            robot: robot.name.clone(),
            task: expected,
            expected,
            got: target.kind(),
        });
    }
    if let Target::Pose(f) = target {
        let orth_err = (f.rot.transpose() * f.rot - nalgebra::Matrix3::identity()).norm();
        let det = f.rot.determinant();
        if orth_err > 1e-6 || det <= 0.0 {
            return Err(IkError::NotARotation { orth_err, det });
        }
    }
    Ok(())
}

/// Every inverse-kinematic solution of `target`.
///
/// # Behavior
/// Dispatches on the task: 3-joint position robots use [`three_r::solve_3r`], 6-joint pose
/// robots [`general6r::solve_general_6r`]. Solutions are wrapped to `(-pi, pi]`, deduplicated
/// on the torus at `settings.tol_dedupe`, and labelled with `det J`, its sign, `mu` and the
/// residual. Joint limits are not applied here: see [`with_copies`].
///
/// # Errors
/// [`IkError`] for a target of the wrong kind, a non-finite target, a pose whose rotation is not
/// orthonormal, an unsupported robot, or invalid settings. An unreachable target is not an
/// error: the result is empty with a `reason`.
///
/// # Example
/// ```
/// use cuspidal::ik::{solve, IkSettings, Target};
/// let r = cuspidal::robot::bundled("orth3r").unwrap();
/// let t = Target::from_q(&r, &[0.3, -1.2, 2.0]);
/// let res = solve(&r, &t, &IkSettings::default()).unwrap();
/// assert!(res.solutions.iter().all(|s| s.residual <= 1e-10));
/// assert!(res.solutions.len() == 2 || res.solutions.len() == 4);
/// ```
pub fn solve(robot: &Robot, target: &Target, settings: &IkSettings) -> Result<IkResult, IkError> {
    settings.validate()?;
    check_target(robot, target)?;
    let mut reason = None;
    // The 3R solver returns each root once: two resolved roots of a near double root can be
    // closer than `tol_dedupe` (with opposite det J signs) and are not merged here.
    let dedupe = robot.dof() != 3;
    let raw: Vec<(Vec<f64>, u8)> = match (robot.task, robot.dof(), target) {
        (Task::Position, 3, Target::Position(p)) => {
            let s = three_r::solve_3r(robot, p, settings);
            reason = match s.note {
                None => None,
                Some(three_r::Note::Unreachable) => {
                    Some("unreachable: no real solution, the target is outside the workspace".to_string())
                }
                Some(three_r::Note::SelfMotion(m)) => Some(format!("self-motion: {m}")),
            };
            s.q.iter().zip(&s.multiplicity).map(|(q, &m)| (q.to_vec(), m)).collect()
        }
        (Task::Pose, 6, Target::Pose(f)) => {
            solve_6r(robot, f, settings).into_iter().map(|q| (q.to_vec(), 1)).collect()
        }
        _ => {
            return Err(IkError::Unsupported {
                robot: robot.name.clone(),
                dof: robot.dof(),
                task: task_name(robot.task),
            })
        }
    };
    let mut sols: Vec<IkSolution> = Vec::with_capacity(raw.len());
    for (mut q, multiplicity) in raw {
        q.iter_mut().for_each(|x| *x = wrap_to_pi(*x));
        if dedupe && sols.iter().any(|s| torus_distance(&s.q, &q) <= settings.tol_dedupe) {
            continue;
        }
        let s = IkSolution { multiplicity, ..IkSolution::new(robot, target, q) };
        if s.residual <= settings.tol_residual {
            sols.push(s);
        }
    }
    sols.sort_by(|a, b| {
        a.q.iter()
            .zip(&b.q)
            .map(|(x, y)| x.total_cmp(y))
            .find(|o| o.is_ne())
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    // A 6R pose whose elimination degenerates (no solution, more than 16) or with a singular
    // solution is checked for positive-dimensional components; their samples are not isolated
    // solutions.
    let mut continua = Vec::new();
    if let (Task::Pose, 6) = (robot.task, robot.dof()) {
        if sols.is_empty() || sols.len() > 16 || sols.iter().any(|s| continuum::is_singular(robot, &s.q)) {
            let seeds: Vec<Vec<f64>> = sols.iter().map(|s| s.q.clone()).collect();
            let (found, reference) = continuum::find_continua(robot, target, &seeds, settings);
            continua = found;
            sols.retain(|s| !continua.iter().any(|c| c.contains(&s.q)));
            // Next to a continuum pose (e.g. 1e-9 off it) the residual is tiny all along the
            // nearby curve: points there pass `tol_residual` without being roots. A root polishes
            // to the rounding floor; the others are dropped, the survivors deduplicated.
            let before = sols.len();
            sols = continuum::roots_only(robot, target, sols, settings);
            if before > 0 && sols.is_empty() {
                reason = Some(format!(
                    "singular pose: {before} candidate(s) passed tol_residual but none polishes to the rounding floor"
                ));
            }
            if sols.is_empty() && continua.is_empty() && !reference.is_empty() {
                // The elimination degenerated at a singular pose and no component was verified:
                // the multi-start Newton solutions, labelled as such (maybe incomplete).
                // Newton points within 1e-3 rad of each other converged, slowly, to one multiple
                // root: it is reported once (lowest residual), with multiplicity 2 (at least).
                for q in reference {
                    let s = IkSolution::new(robot, target, q);
                    if s.residual > settings.tol_residual {
                        continue;
                    }
                    match sols.iter().position(|o| torus_distance(&o.q, &s.q) <= 1e-3) {
                        Some(i) => {
                            let keep = if s.residual < sols[i].residual { s } else { sols[i].clone() };
                            sols[i] = IkSolution { multiplicity: 2, ..keep };
                        }
                        None => sols.push(s),
                    }
                }
                if !sols.is_empty() {
                    reason = Some(format!(
                        "singular pose: the 6R elimination degenerated; {} solution(s) found by multi-start \
                         Newton (48 starts, multiplicity 2 where several runs met), possibly incomplete",
                        sols.len()
                    ));
                }
            }
            if !continua.is_empty() {
                let what: Vec<String> = continua
                    .iter()
                    .map(|c| c.relation.clone().unwrap_or_else(|| format!("joints {:?} move", c.joints)))
                    .collect();
                reason = Some(format!(
                    "continuum: {} positive-dimensional component(s) of solutions ({}), {} isolated solution(s) beside",
                    continua.len(),
                    what.join("; "),
                    sols.len()
                ));
            }
        }
    }
    if sols.is_empty() && reason.is_none() {
        reason = Some("unreachable: no solution with residual within tolerance".to_string());
    }
    Ok(IkResult { solutions: sols, reason, continuum: continua })
}

/// The 6R dispatch.
fn solve_6r(robot: &Robot, target: &Frame, settings: &IkSettings) -> Vec<[f64; 6]> {
    general6r::solve_general_6r(robot, target, settings)
}

/// The values `q + 2 pi k` (rad) of one joint inside its limits; only `q` itself for
/// continuous joints. Sorted increasingly.
fn joint_copies(robot: &Robot, i: usize, q: f64) -> Vec<f64> {
    let l = &robot.joints[i].limits;
    if l.continuous {
        return vec![q];
    }
    let two_pi = 2.0 * PI;
    let k_lo = ((l.q_min - q) / two_pi).ceil() as i64;
    let k_hi = ((l.q_max - q) / two_pi).floor() as i64;
    (k_lo..=k_hi).map(|k| q + two_pi * k as f64).filter(|x| l.contains(*x)).collect()
}

/// Number of values `q + 2 pi k` of joint `i` inside its limits (what [`joint_copies`]
/// returns), without enumerating them.
fn joint_copy_count(robot: &Robot, i: usize, q: f64) -> u128 {
    let l = &robot.joints[i].limits;
    if l.continuous {
        return 1;
    }
    let two_pi = 2.0 * PI;
    let (lo, hi) = (((l.q_min - q) / two_pi).ceil(), ((l.q_max - q) / two_pi).floor());
    if !(lo.is_finite() && hi.is_finite()) {
        return u128::MAX;
    }
    if hi < lo {
        return 0;
    }
    // the ends may fall outside by rounding; check them as joint_copies does
    let mut n = ((hi - lo) as u128).saturating_add(1);
    if !l.contains(q + two_pi * lo) {
        n -= 1;
    }
    if hi > lo && !l.contains(q + two_pi * hi) {
        n -= 1;
    }
    n
}

/// How many entries [`with_copies`] would return for `sols` (saturating), computed from the
/// limits without allocating: the solutions themselves plus, per solution, the product over
/// the joints of its values inside the limits, minus one when the solution itself is inside.
pub fn count_copies(robot: &Robot, sols: &[IkSolution]) -> u128 {
    let n = robot.dof();
    let mut total = sols.len() as u128;
    for s in sols {
        if s.q.len() != n {
            continue;
        }
        let per = (0..n).map(|j| joint_copy_count(robot, j, s.q[j])).fold(1u128, |a, c| a.saturating_mul(c));
        let own = u128::from(per > 0 && robot.within_limits(&s.q));
        total = total.saturating_add(per - own.min(per));
    }
    total
}

/// [`with_copies`] with a memory guard: refuses before allocating when the copies exceed
/// `settings.max_copies`.
///
/// # Errors
/// [`IkError::TooManyCopies`] with the count and its memory estimate when
/// [`count_copies`] exceeds [`IkSettings::max_copies`]; [`IkError::Settings`] for invalid
/// settings.
///
/// # Example
/// ```
/// use cuspidal::ik::{self, IkSettings, Target};
/// let r = cuspidal::robot::bundled("orth3r").unwrap();
/// let res = ik::solve(&r, &Target::from_q(&r, &[0.3, -1.2, 2.0]), &IkSettings::default()).unwrap();
/// let tight = IkSettings { max_copies: 1, ..IkSettings::default() };
/// assert!(matches!(ik::try_with_copies(&r, &res.solutions, &tight), Err(ik::IkError::TooManyCopies { .. })));
/// ```
pub fn try_with_copies(
    robot: &Robot,
    sols: &[IkSolution],
    settings: &IkSettings,
) -> Result<Vec<IkSolution>, IkError> {
    settings.validate()?;
    let count = count_copies(robot, sols);
    if count > settings.max_copies as u128 {
        return Err(IkError::TooManyCopies {
            robot: robot.name.clone(),
            count,
            max: settings.max_copies,
            mb: count as f64 * COPY_BYTES as f64 / 1e6,
        });
    }
    Ok(enumerate_copies(robot, sols))
}

/// Joint-limit copies of IK solutions (paper Sec. II-B).
///
/// # Behavior
/// The output starts with every input solution, unchanged (index `i` is input `i`, `copies_of =
/// None`, `within_limits` recomputed). Then, for each input solution `i` in order, every
/// configuration `q + 2 pi k` (`k` an integer vector, not all zero) whose joints all lie inside
/// the limits, in lexicographic order of the joint values, with `copies_of = Some(i)`. Limits may
/// span more than `2 pi` (e.g. `+-2 pi`, two or three values per joint); a continuous joint keeps
/// its wrapped value only. `det J`, its sign, `mu` and the residual are those of the solution
/// copied (`det J` is `2 pi`-periodic in every joint).
///
/// So the configurations inside the limits are the output entries with `within_limits`; an input
/// solution outside the limits (e.g. `q2 = -1` for limits `[0.82, 5.46]`) stays at its index with
/// `within_limits = false`, and its copy inside (`q2 = -1 + 2 pi`) follows.
///
/// # Memory guard
/// At most [`DEFAULT_MAX_COPIES`] entries are returned: when the limits give more (see
/// [`count_copies`]; `+-1000 rad` limits give about `318^n` per solution), the list holds the
/// solutions only, each with `within_limits` as above. Use [`try_with_copies`] to get
/// [`IkError::TooManyCopies`] instead, with the count and the setting to change.
pub fn with_copies(robot: &Robot, sols: &[IkSolution]) -> Vec<IkSolution> {
    match try_with_copies(robot, sols, &IkSettings::default()) {
        Ok(v) => v,
        Err(_) => sols
            .iter()
            .map(|s| IkSolution { copies_of: None, within_limits: robot.within_limits(&s.q), ..s.clone() })
            .collect(),
    }
}

/// The enumeration behind [`with_copies`] (no guard).
fn enumerate_copies(robot: &Robot, sols: &[IkSolution]) -> Vec<IkSolution> {
    let n = robot.dof();
    let mut out: Vec<IkSolution> = sols
        .iter()
        .map(|s| IkSolution { copies_of: None, within_limits: robot.within_limits(&s.q), ..s.clone() })
        .collect();
    for (i, s) in sols.iter().enumerate() {
        if s.q.len() != n {
            continue;
        }
        let per: Vec<Vec<f64>> = (0..n).map(|j| joint_copies(robot, j, s.q[j])).collect();
        if per.iter().any(|v| v.is_empty()) {
            continue;
        }
        let mut idx = vec![0usize; n];
        loop {
            let q: Vec<f64> = (0..n).map(|j| per[j][idx[j]]).collect();
            if q.iter().zip(&s.q).any(|(a, b)| a != b) {
                out.push(IkSolution { q, copies_of: Some(i), within_limits: true, ..s.clone() });
            }
            // Odometer over the per-joint lists, last joint fastest.
            let mut j = n;
            loop {
                if j == 0 {
                    break;
                }
                j -= 1;
                idx[j] += 1;
                if idx[j] < per[j].len() {
                    break;
                }
                idx[j] = 0;
                if j == 0 {
                    j = usize::MAX;
                    break;
                }
            }
            if j == usize::MAX {
                break;
            }
        }
    }
    out
}

/// The configurations of `target` inside the joint limits, copies included, each with the
/// index (in `solve()`) of the solution it is or copies.
fn admissible(
    robot: &Robot,
    target: &Target,
    settings: &IkSettings,
) -> Result<Vec<(usize, IkSolution)>, IkError> {
    let res = solve(robot, target, settings)?;
    Ok(try_with_copies(robot, &res.solutions, settings)?
        .into_iter()
        .enumerate()
        .map(|(k, s)| (s.copies_of.unwrap_or(k), s))
        .filter(|(_, s)| s.within_limits)
        .collect())
}

/// The candidate set `R(q0, z)` of paper eq. (2): every solution of `target` (copies `q + 2 pi
/// k` included, see [`with_copies`]) inside the joint limits whose `sign(det J)` equals
/// `sign(det J(q0))`.
///
/// Uses [`IkSettings::default`]. `q0` itself (or a copy of it) is in the set when it is a
/// solution of `target`; callers looking for an assembly-mode change drop it.
///
/// # Errors
/// Those of [`solve`], [`IkError::SizeMismatch`] / [`IkError::NonFinite`] for a bad `q0`, and
/// [`IkError::SingularStart`] when `det J(q0) = 0` exactly, [`IkError::TooManyCopies`] when the
/// limits give more than [`IkSettings::max_copies`] configurations.
pub fn candidates_q0(robot: &Robot, q0: &[f64], target: &Target) -> Result<Vec<IkSolution>, IkError> {
    check_q(robot, q0, "q0")?;
    let s0 = sign_of(kinematics::det_j(robot, q0));
    if s0 == 0 {
        return Err(IkError::SingularStart);
    }
    let all = admissible(robot, target, &IkSettings::default())?;
    Ok(all.into_iter().map(|(_, s)| s).filter(|s| s.sign == s0).collect())
}

/// The set of candidate pairs `R(z0, zT)` of paper eq. (3): every `(q0, qT)` with `q0` a
/// solution of `z0` and `qT` a solution of `zT`, both inside the joint limits (copies
/// included, see [`with_copies`]), with equal nonzero `sign(det J)`.
///
/// # Order and the unordered convention
/// Pairs are listed with `q0` in the order of `with_copies(solve(z0))` (restricted to the limits)
/// and `qT` in the order of `with_copies(solve(zT))`. When `z0 == zT` (an assembly-mode change;
/// positions and rotations equal to 1e-12 m / rad) the set is treated as unordered, as in the
/// paper's Algorithm 1: each unordered pair `{a, b}` is listed once, as `(a, b)` with `a` before
/// `b` in that order; pairs of a configuration with itself or with one of its own copies (the
/// same solution mod 2 pi, which is no change of assembly mode) are left out.
///
/// Uses [`IkSettings::default`].
///
/// # Errors
/// Those of [`solve`] for either target, and [`IkError::TooManyCopies`] (see
/// [`try_with_copies`]).
pub fn candidate_pairs(
    robot: &Robot,
    z0: &Target,
    z_t: &Target,
) -> Result<Vec<(IkSolution, IkSolution)>, IkError> {
    let settings = IkSettings::default();
    let a = admissible(robot, z0, &settings)?;
    let same = same_target(z0, z_t);
    let b = if same { a.clone() } else { admissible(robot, z_t, &settings)? };
    // count before allocating: the pairs are up to |a| |b|
    let mut count = 0u128;
    let bound = (a.len() as u128) * (b.len() as u128);
    for (i, (ka, s)) in a.iter().enumerate().filter(|_| bound > settings.max_copies as u128) {
        let start = if same { i + 1 } else { 0 };
        if s.sign != 0 {
            count += b.iter().skip(start).filter(|(kb, t)| t.sign == s.sign && !(same && ka == kb)).count()
                as u128;
        }
    }
    if count > settings.max_copies as u128 {
        return Err(IkError::TooManyPairs { robot: robot.name.clone(), count, max: settings.max_copies });
    }
    let mut out = Vec::new();
    for (i, (ka, s)) in a.iter().enumerate() {
        if s.sign == 0 {
            continue;
        }
        let start = if same { i + 1 } else { 0 };
        for (kb, t) in b.iter().skip(start) {
            if t.sign != s.sign || (same && ka == kb) {
                continue;
            }
            out.push((s.clone(), t.clone()));
        }
    }
    Ok(out)
}

/// Whether two targets are the same (1e-12 m / rad).
fn same_target(a: &Target, b: &Target) -> bool {
    const TOL: f64 = 1e-12;
    match (a, b) {
        (Target::Position(p), Target::Position(q)) => (p - q).norm() <= TOL,
        (Target::Pose(f), Target::Pose(g)) => {
            let (dp, da) = f.distance(g);
            dp <= TOL && da <= TOL
        }
        _ => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::bundled;

    #[test]
    fn errors_are_typed() {
        let r = bundled("orth3r").unwrap();
        let s = IkSettings::default();
        let e = solve(&r, &Target::Pose(Frame::identity()), &s).unwrap_err();
        assert!(matches!(e, IkError::WrongTarget { .. }), "{e}");
        let e = solve(&r, &Target::Position(Vector3::new(f64::NAN, 0.0, 0.0)), &s).unwrap_err();
        assert_eq!(e, IkError::NonFinite { what: "target" });
        let bad = IkSettings { tol_residual: -1.0, ..IkSettings::default() };
        assert!(matches!(solve(&r, &Target::Position(Vector3::zeros()), &bad), Err(IkError::Settings(_))));
        let c = bundled("crx10ial").unwrap();
        let e = solve(&c, &Target::Position(Vector3::zeros()), &s).unwrap_err();
        assert!(matches!(e, IkError::WrongTarget { .. }));
        let mut f = Frame::identity();
        f.rot[(0, 0)] = 2.0;
        assert!(matches!(solve(&c, &Target::Pose(f), &s), Err(IkError::NotARotation { .. })));
        assert!(matches!(
            candidates_q0(&r, &[0.0, 0.1], &Target::Position(Vector3::zeros())),
            Err(IkError::SizeMismatch { .. })
        ));
    }

    #[test]
    fn unreachable_is_empty_with_reason() {
        let r = bundled("orth3r").unwrap();
        let res = solve(&r, &Target::Position(Vector3::new(10.0, 0.0, 0.0)), &IkSettings::default()).unwrap();
        assert!(res.solutions.is_empty());
        assert!(res.reason.unwrap().starts_with("unreachable"));
    }

    #[test]
    fn copies_inside_limits() {
        // orth3r: limits [-2 pi, 2 pi] on every joint, so each wrapped solution has exactly
        // 2^3 configurations inside (one extra value per joint), i.e. 7 copies.
        let r = bundled("orth3r").unwrap();
        let t = Target::from_q(&r, &[0.3, -1.2, 2.0]);
        let res = solve(&r, &t, &IkSettings::default()).unwrap();
        let m = res.solutions.len();
        let all = with_copies(&r, &res.solutions);
        assert_eq!(all.len(), 8 * m);
        for (i, s) in all.iter().enumerate() {
            assert!(s.within_limits);
            match s.copies_of {
                None => assert!(i < m && s.q == res.solutions[i].q),
                Some(k) => {
                    assert!(i >= m);
                    assert!(torus_distance(&s.q, &res.solutions[k].q) < 1e-12);
                    assert_eq!(s.sign, res.solutions[k].sign);
                }
            }
        }
        // Copies are distinct configurations.
        for i in 0..all.len() {
            for j in 0..i {
                assert!(all[i].q.iter().zip(&all[j].q).any(|(a, b)| (a - b).abs() > 1.0));
            }
        }
    }

    #[test]
    fn copies_respect_narrow_and_continuous_limits() {
        let mut r = bundled("orth3r").unwrap();
        // Joint 1 continuous, joint 2 in [0.82, 5.46] (Jaco-like), joint 3 in [-pi, pi].
        r.joints[0].limits.continuous = true;
        r.joints[0].limits.q_min = f64::NEG_INFINITY;
        r.joints[0].limits.q_max = f64::INFINITY;
        r.joints[1].limits.q_min = 0.82;
        r.joints[1].limits.q_max = 5.46;
        r.joints[2].limits.q_min = -PI;
        r.joints[2].limits.q_max = PI;
        let sol = IkSolution {
            q: vec![0.5, -1.0, 2.0],
            residual: 0.0,
            det_j: 1.0,
            sign: 1,
            mu: 1.0,
            copies_of: None,
            within_limits: false,
            multiplicity: 1,
        };
        let all = with_copies(&r, std::slice::from_ref(&sol));
        assert_eq!(all.len(), 2);
        assert!(!all[0].within_limits);
        assert_eq!(all[1].copies_of, Some(0));
        assert!((all[1].q[1] - (-1.0 + 2.0 * PI)).abs() < 1e-15);
        assert_eq!(all[1].q[0], 0.5);
        assert_eq!(all[1].q[2], 2.0);
    }
}
