//! Algorithm 1 (time-optimal PtP over all candidate pairs) and Problem 2 (assembly-mode change).
//!
//! # Algorithm 1
//! For poses `z0`, `zT`: every candidate pair `(q0, qT)` of `R(z0, zT)` (paper eq. 3, the
//! `2 pi` copies inside the limits included, unordered when `z0 = zT`; from
//! [`crate::ik::candidate_pairs`]) is first asked of the aspect map, when one is given: pairs in
//! different components are reported `not_connected` without solving, the others are seeded with
//! the map's path. The OCPs run in parallel (rayon); the fastest `optimal` pair wins.
//!
//! # Problem 2
//! An assembly-mode change from a fixed `q0` at its own pose: the candidates are the solutions
//! of `fk(q0)` with the sign of `det J(q0)` other than `q0` and its own `2 pi` copies.

use crate::aspects::{AspectMap, PathSettings, PathStatus};
use crate::ik::{self, IkError, Target};
use crate::ocp::{self, Connection, OcpError, OcpResult, OcpSettings, OcpStatus};
use crate::robot::Robot;
use rayon::prelude::*;
use serde::Serialize;
use thiserror::Error;

/// Misuse of the planning entry points.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum PlanError {
    /// The IK could not be asked (wrong target kind, non-finite values, ...).
    #[error(transparent)]
    Ik(#[from] IkError),
    /// The OCP inputs or settings are invalid.
    #[error(transparent)]
    Ocp(#[from] OcpError),
}

/// One candidate pair and its outcome.
#[derive(Clone, Debug, Serialize)]
pub struct PairOutcome {
    /// Index in the candidate list.
    pub index: usize,
    /// Start configuration (rad).
    pub q0: Vec<f64>,
    /// Goal configuration (rad).
    pub qt: Vec<f64>,
    /// What the aspect map said (`None` without a map).
    pub connected: Option<bool>,
    /// Number of waypoints of the aspect path used as the seed (0: straight line).
    pub path_points: usize,
    /// The OCP result.
    pub result: OcpResult,
}

/// All pairs and the winner.
#[derive(Clone, Debug, Serialize)]
pub struct PlanReport {
    /// Every candidate pair, in the order of the candidate list.
    pub pairs: Vec<PairOutcome>,
    /// Index (into `pairs`) of the fastest `optimal` pair.
    pub best: Option<usize>,
    /// Wall time of the whole plan (ms).
    pub total_ms: f64,
}

/// Solve every pair (in parallel) and pick the fastest optimal one.
///
/// With `map`, each pair is first located: different components give `not_connected` without
/// solving; otherwise the map's path seeds the OCP (straight line if the path query fails).
pub fn plan_pairs(
    robot: &Robot,
    pairs: &[(Vec<f64>, Vec<f64>)],
    map: Option<&dyn AspectMap>,
    path_settings: &PathSettings,
    s: &OcpSettings,
) -> Result<PlanReport, PlanError> {
    s.validate().map_err(OcpError::from)?;
    let t0 = std::time::Instant::now();
    let outs: Vec<Result<PairOutcome, OcpError>> = pairs
        .par_iter()
        .enumerate()
        .map(|(index, (q0, qt))| {
            let (connected, path) = match map {
                None => (None, None),
                Some(m) => match m.path(q0, qt, path_settings) {
                    Ok(p) if p.status == PathStatus::Connected => (Some(true), Some(p.waypoints)),
                    Ok(p) if p.status == PathStatus::NotConnected || p.status == PathStatus::NotLocated => {
                        (Some(false), None)
                    }
                    _ => (Some(true), None),
                },
            };
            let conn = match (&connected, &path) {
                (Some(false), _) => Connection::NotConnected,
                (_, Some(p)) => Connection::Path(p),
                _ => Connection::Straight,
            };
            let result = ocp::solve_pair(robot, q0, qt, conn, s)?;
            Ok(PairOutcome {
                index,
                q0: q0.clone(),
                qt: qt.clone(),
                connected,
                path_points: path.as_ref().map(|p| p.len()).unwrap_or(0),
                result,
            })
        })
        .collect();
    let mut out = Vec::with_capacity(outs.len());
    for o in outs {
        out.push(o?);
    }
    let best = out
        .iter()
        .enumerate()
        .filter(|(_, p)| p.result.status == OcpStatus::Optimal)
        .min_by(|a, b| {
            a.1.result.t.unwrap_or(f64::INFINITY).total_cmp(&b.1.result.t.unwrap_or(f64::INFINITY))
        })
        .map(|(i, _)| i);
    Ok(PlanReport { pairs: out, best, total_ms: t0.elapsed().as_secs_f64() * 1e3 })
}

/// Algorithm 1: the fastest singularity-free motion from pose `z0` to pose `zt` over every
/// candidate pair of `R(z0, zT)`.
pub fn ptp(
    robot: &Robot,
    z0: &Target,
    zt: &Target,
    map: Option<&dyn AspectMap>,
    path_settings: &PathSettings,
    s: &OcpSettings,
) -> Result<PlanReport, PlanError> {
    let pairs: Vec<(Vec<f64>, Vec<f64>)> =
        ik::candidate_pairs(robot, z0, zt)?.into_iter().map(|(a, b)| (a.q, b.q)).collect();
    plan_pairs(robot, &pairs, map, path_settings, s)
}

/// Problem 2: the fastest assembly-mode change from the fixed `q0` (rad) at its own pose.
pub fn amc(
    robot: &Robot,
    q0: &[f64],
    map: Option<&dyn AspectMap>,
    path_settings: &PathSettings,
    s: &OcpSettings,
) -> Result<PlanReport, PlanError> {
    let z = Target::from_q(robot, q0);
    let cands = ik::candidates_q0(robot, q0, &z)?;
    let same_mod_2pi = |q: &[f64]| q.iter().zip(q0).all(|(a, b)| crate::math::angle_distance(*a, *b) < 1e-6);
    let pairs: Vec<(Vec<f64>, Vec<f64>)> =
        cands.into_iter().filter(|c| !same_mod_2pi(&c.q)).map(|c| (q0.to_vec(), c.q)).collect();
    plan_pairs(robot, &pairs, map, path_settings, s)
}
