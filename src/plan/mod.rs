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
//!
//! # Collision bodies
//! With [`PlanOptions::collision`] every OCP carries the signed-distance rows of the model and
//! is `optimal` only when collision-free at and between the verification substeps (a goal in
//! collision is `infeasible` before solving, naming the pair). Pass an aspect map built with
//! the same model ([`crate::aspects::build_with_collision`]) so that pairs the obstacles
//! separate are `not_connected` and the seeds are collision-free paths.

use crate::aspects::{AspectMap, PathSettings, PathStatus};
use crate::collision::CollisionModel;
use crate::ik::{self, IkError, Target};
use crate::ocp::{self, Connection, OcpError, OcpResult, OcpSettings, OcpStatus};
use crate::robot::Robot;
use rayon::prelude::*;
use serde::Serialize;
use std::sync::Arc;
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
    /// The aspect map was built at another `eps` than the OCPs are solved at: its components
    /// and paths would decide connectivity for a different problem (a map at 1e-3 could veto
    /// OCPs solved at 0.03).
    #[error(
        "the aspect map was built at eps = {map_eps:e} but the OCPs are solved at eps = {ocp_eps:e}; build the map at the OCP's eps"
    )]
    EpsMismatch {
        /// eps of the map.
        map_eps: f64,
        /// eps of the OCP settings.
        ocp_eps: f64,
    },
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
    /// Lower bound on the duration (s): the slowest joint's time-optimal rest-to-rest motion
    /// under its own velocity, acceleration and jerk limits alone.
    pub lower_bound: f64,
    /// The pair is a common `2 pi k` shift of pair `copy_of` (same OCP up to the joint-limit
    /// bounds, which neither trajectory comes near), whose result was shifted instead of
    /// solving again.
    pub copy_of: Option<usize>,
    /// Not solved: its lower bound already exceeds the best optimal time found (`prune`).
    pub pruned: bool,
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
    /// Number of OCPs actually solved.
    pub solved: usize,
}

/// Options of Algorithm 1 beyond the OCP settings.
#[derive(Clone, Debug)]
pub struct PlanOptions {
    /// Solve one pair per class of common `2 pi k` shifts (`q0 mod 2 pi`, `qT - q0` equal) and
    /// shift its result to the others when the trajectory keeps `copy_margin` from the joint
    /// limits of both pairs (then both are the same OCP: dynamics, torques and det J are
    /// `2 pi`-periodic). Default true.
    pub reuse_copies: bool,
    /// Margin (rad) from the joint limits required to reuse a copy. Default 1e-3.
    pub copy_margin: f64,
    /// Skip pairs whose [`PairOutcome::lower_bound`] exceeds the best optimal time found so
    /// far (pairs are solved in increasing lower-bound order, in batches of [`PRUNE_BATCH`]
    /// after a first pair alone, each batch pruned against the batches before it, so the
    /// pruned set is the same for every thread count); the winner is unchanged, the
    /// skipped pairs are reported `pruned`. Default false (the paper solves every pair).
    pub prune: bool,
    /// Collision bodies (scene obstacles, self-collision): every OCP carries their
    /// signed-distance rows and `optimal` requires the collision check at and between the
    /// verification substeps ([`ocp::solve_pair_with_collision`]). Default `None`.
    pub collision: Option<Arc<CollisionModel>>,
    /// Progress observer, called with (pairs done, pairs in all) as pairs complete. Default none.
    pub progress: crate::progress::Progress,
}

impl PartialEq for PlanOptions {
    /// Field-wise; two collision models are equal when they are the same shared model.
    fn eq(&self, o: &Self) -> bool {
        self.reuse_copies == o.reuse_copies
            && self.copy_margin == o.copy_margin
            && self.prune == o.prune
            && match (&self.collision, &o.collision) {
                (None, None) => true,
                (Some(a), Some(b)) => Arc::ptr_eq(a, b),
                _ => false,
            }
    }
}

impl Default for PlanOptions {
    fn default() -> Self {
        PlanOptions {
            reuse_copies: true,
            copy_margin: 1e-3,
            prune: false,
            collision: None,
            progress: Default::default(),
        }
    }
}

/// Lower bound on the duration of any motion from `q0` to `qt` at rest (s).
pub fn duration_lower_bound(robot: &Robot, q0: &[f64], qt: &[f64]) -> f64 {
    robot
        .joints
        .iter()
        .enumerate()
        .map(|(i, j)| {
            let l = &j.limits;
            ocp::guess::rest_to_rest((qt[i] - q0[i]).abs(), l.qd_max, l.qdd_max, l.jerk_max).duration()
        })
        .fold(0.0, f64::max)
}

/// Key of the class of common `2 pi k` shifts of a pair (1e-6 rad resolution).
fn copy_key(q0: &[f64], qt: &[f64]) -> Vec<i64> {
    let r = |x: f64| (x * 1e6).round() as i64;
    q0.iter()
        .map(|&a| r(crate::math::wrap_to_pi(a)))
        .chain(q0.iter().zip(qt).map(|(&a, &b)| r(b - a)))
        .collect()
}

/// Range `(min, max)` of every joint over the densely re-integrated trajectory.
fn q_range(robot: &Robot, traj: &ocp::Trajectory) -> Vec<(f64, f64)> {
    let mut out = vec![(f64::INFINITY, f64::NEG_INFINITY); robot.dof()];
    for sm in traj.resample(robot, 20) {
        for (i, o) in out.iter_mut().enumerate() {
            o.0 = o.0.min(sm.q[i]);
            o.1 = o.1.max(sm.q[i]);
        }
    }
    out
}

/// The result of `rep` shifted by `shift` (rad per joint), if the trajectory keeps `margin`
/// from the limits both before and after the shift.
fn shifted(robot: &Robot, rep: &OcpResult, shift: &[f64], margin: f64) -> Option<OcpResult> {
    let traj = rep.trajectory.as_ref()?;
    let range = q_range(robot, traj);
    for (i, j) in robot.joints.iter().enumerate() {
        let l = &j.limits;
        if l.continuous {
            continue;
        }
        let (lo, hi) = range[i];
        for d in [0.0, shift[i]] {
            if lo + d < l.q_min + margin || hi + d > l.q_max - margin {
                return None;
            }
        }
    }
    let mut r = rep.clone();
    let mut t = traj.clone();
    let n = robot.dof();
    for i in 0..n {
        t.q0[i] += shift[i];
        for x in &mut t.nodes {
            x[i] += shift[i];
        }
    }
    r.trajectory = Some(t);
    r.solve_ms = 0.0;
    r.qp_ms = 0.0;
    Some(r)
}

/// Solve every pair (in parallel) and pick the fastest optimal one, with the default
/// [`PlanOptions`].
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
    plan_pairs_with(robot, pairs, map, path_settings, s, &PlanOptions::default())
}

/// Pairs per batch when pruning (after a first batch of one pair): each batch prunes against
/// the best optimal time of the batches before it (see [`PlanOptions::prune`]).
pub const PRUNE_BATCH: usize = 4;

/// [`plan_pairs`] with explicit [`PlanOptions`].
///
/// Order of work: the aspect-map connectivity of all pairs (parallel; each solved pair asks
/// the map for its seed path just before its solve); then the representatives of
/// the copy classes, then the remaining copies (each copy reuses its representative's shifted
/// result when allowed, else is solved), each phase in increasing lower-bound order on a
/// pool of rayon workers.
pub fn plan_pairs_with(
    robot: &Robot,
    pairs: &[(Vec<f64>, Vec<f64>)],
    map: Option<&dyn AspectMap>,
    path_settings: &PathSettings,
    s: &OcpSettings,
    opts: &PlanOptions,
) -> Result<PlanReport, PlanError> {
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::sync::Mutex;
    s.validate().map_err(OcpError::from)?;
    if let Some(m) = map {
        let map_eps = m.settings().eps;
        if map_eps != s.eps {
            return Err(PlanError::EpsMismatch { map_eps, ocp_eps: s.eps });
        }
    }
    let t0 = std::time::Instant::now();
    // 1. aspect-map connectivity of all pairs (parallel; cheap: two cell look-ups each). The
    //    paths, which cost a search and a dense re-check each, are asked only for the pairs
    //    that are actually solved (after pruning and copy reuse).
    let conns: Vec<Option<bool>> = pairs
        .par_iter()
        // A failed query is not a "no": the pair is solved from a straight line.
        .map(|(q0, qt)| map.map(|m| m.connected(q0, qt).map(|c| c.same_component).unwrap_or(true)))
        .collect();
    let lb: Vec<f64> = pairs.iter().map(|(a, b)| duration_lower_bound(robot, a, b)).collect();
    // 2. copy classes among the pairs that will be solved
    let mut rep_of: Vec<Option<usize>> = vec![None; pairs.len()];
    if opts.reuse_copies {
        let mut first: std::collections::HashMap<Vec<i64>, usize> = std::collections::HashMap::new();
        for (i, (q0, qt)) in pairs.iter().enumerate() {
            if conns[i] == Some(false) {
                continue;
            }
            match first.entry(copy_key(q0, qt)) {
                std::collections::hash_map::Entry::Occupied(e) => rep_of[i] = Some(*e.get()),
                std::collections::hash_map::Entry::Vacant(e) => {
                    e.insert(i);
                }
            }
        }
    }
    let slots: Vec<Mutex<Option<Result<PairOutcome, OcpError>>>> =
        pairs.iter().map(|_| Mutex::new(None)).collect();
    let best_t = Mutex::new(f64::INFINITY);
    let solved = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let run_one = |index: usize, bound: f64| {
        let (q0, qt) = &pairs[index];
        let connected = &conns[index];
        let mk = |result: OcpResult, copy_of: Option<usize>, pruned: bool, path_points: usize| PairOutcome {
            index,
            q0: q0.clone(),
            qt: qt.clone(),
            connected: *connected,
            path_points,
            lower_bound: lb[index],
            copy_of,
            pruned,
            result,
        };
        if *connected == Some(false) {
            let r =
                ocp::solve_pair(robot, q0, qt, Connection::NotConnected, s).map(|r| mk(r, None, false, 0));
            *slots[index].lock().unwrap() = Some(r);
            return;
        }
        if let Some(rep) = rep_of[index] {
            let reuse = slots[rep].lock().unwrap().as_ref().and_then(|o| match o {
                Ok(o) if !o.pruned => {
                    let shift: Vec<f64> = q0.iter().zip(&pairs[rep].0).map(|(a, b)| a - b).collect();
                    shifted(robot, &o.result, &shift, opts.copy_margin)
                }
                _ => None,
            });
            if let Some(r) = reuse {
                let out = mk(r, Some(rep), false, 0);
                if out.result.status == OcpStatus::Optimal {
                    let mut b = best_t.lock().unwrap();
                    *b = b.min(out.result.t.unwrap_or(f64::INFINITY));
                }
                *slots[index].lock().unwrap() = Some(Ok(out));
                return;
            }
        }
        if opts.prune && lb[index] > bound {
            let mut r = ocp::solve_pair(robot, q0, qt, Connection::NotConnected, s);
            if let Ok(r) = r.as_mut() {
                r.status = OcpStatus::Pruned;
            }
            *slots[index].lock().unwrap() = Some(r.map(|r| mk(r, None, true, 0)));
            return;
        }
        // The map's path seeds the OCP; a straight line when the path query fails. A path
        // search that finds the two apart (same component label, no path) makes the pair
        // `not_connected`, unsolved.
        let mut path: Option<Vec<Vec<f64>>> = None;
        if let Some(m) = map {
            match m.path(q0, qt, path_settings) {
                Ok(p) if p.status == PathStatus::Connected => path = Some(p.waypoints),
                Ok(p) if matches!(p.status, PathStatus::NotConnected | PathStatus::NotLocated) => {
                    let r = ocp::solve_pair(robot, q0, qt, Connection::NotConnected, s)
                        .map(|r| PairOutcome { connected: Some(false), ..mk(r, None, false, 0) });
                    *slots[index].lock().unwrap() = Some(r);
                    return;
                }
                _ => {}
            }
        }
        let path_points = path.as_ref().map(|p| p.len()).unwrap_or(0);
        let conn = match &path {
            Some(p) => Connection::Path(p),
            None => Connection::Straight,
        };
        solved.fetch_add(1, Ordering::Relaxed);
        let r = ocp::solve_pair_with_collision(robot, q0, qt, conn, s, opts.collision.as_deref())
            .map(|r| mk(r, None, false, path_points));
        if let Ok(o) = &r {
            if o.result.status == OcpStatus::Optimal {
                let mut b = best_t.lock().unwrap();
                *b = b.min(o.result.t.unwrap_or(f64::INFINITY));
            }
        }
        *slots[index].lock().unwrap() = Some(r);
    };
    // 3. representatives, then copies, each in increasing lower-bound order
    let mut order: Vec<usize> = (0..pairs.len()).collect();
    order.sort_by(|&a, &b| lb[a].total_cmp(&lb[b]));
    let phase_a: Vec<usize> = order.iter().copied().filter(|&i| rep_of[i].is_none()).collect();
    let phase_b: Vec<usize> = order.iter().copied().filter(|&i| rep_of[i].is_some()).collect();
    for phase in [phase_a, phase_b] {
        // With `prune`, the pairs run in batches of fixed size (the first alone) and each
        // batch prunes against the best time of the batches before it: which pairs are pruned
        // then depends on the pairs and the order, never on the number of threads or on
        // which solve finishes first.
        let batches: Vec<&[usize]> = if opts.prune {
            let (first, rest) = phase.split_at(phase.len().min(1));
            std::iter::once(first).chain(rest.chunks(PRUNE_BATCH)).filter(|b| !b.is_empty()).collect()
        } else {
            vec![&phase[..]]
        };
        for batch in batches {
            let bound = *best_t.lock().unwrap();
            let next = AtomicUsize::new(0);
            let workers = rayon::current_num_threads().max(1).min(batch.len().max(1));
            rayon::scope(|sc| {
                for _ in 0..workers {
                    sc.spawn(|_| loop {
                        let k = next.fetch_add(1, Ordering::Relaxed);
                        if k >= batch.len() {
                            break;
                        }
                        run_one(batch[k], bound);
                        opts.progress.report(done.fetch_add(1, Ordering::Relaxed) + 1, pairs.len());
                    });
                }
            });
        }
    }
    let mut out = Vec::with_capacity(pairs.len());
    for sl in slots {
        out.push(sl.into_inner().unwrap().expect("every pair is processed")?);
    }
    let best = out
        .iter()
        .enumerate()
        .filter(|(_, p)| p.result.status == OcpStatus::Optimal)
        .min_by(|a, b| {
            a.1.result.t.unwrap_or(f64::INFINITY).total_cmp(&b.1.result.t.unwrap_or(f64::INFINITY))
        })
        .map(|(i, _)| i);
    Ok(PlanReport {
        pairs: out,
        best,
        total_ms: t0.elapsed().as_secs_f64() * 1e3,
        solved: solved.into_inner(),
    })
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
    ptp_with(robot, z0, zt, map, path_settings, s, &PlanOptions::default())
}

/// [`ptp`] with explicit [`PlanOptions`].
pub fn ptp_with(
    robot: &Robot,
    z0: &Target,
    zt: &Target,
    map: Option<&dyn AspectMap>,
    path_settings: &PathSettings,
    s: &OcpSettings,
    opts: &PlanOptions,
) -> Result<PlanReport, PlanError> {
    let pairs: Vec<(Vec<f64>, Vec<f64>)> =
        ik::candidate_pairs(robot, z0, zt)?.into_iter().map(|(a, b)| (a.q, b.q)).collect();
    plan_pairs_with(robot, &pairs, map, path_settings, s, opts)
}

/// Problem 2: the fastest assembly-mode change from the fixed `q0` (rad) at its own pose.
pub fn amc(
    robot: &Robot,
    q0: &[f64],
    map: Option<&dyn AspectMap>,
    path_settings: &PathSettings,
    s: &OcpSettings,
) -> Result<PlanReport, PlanError> {
    amc_with(robot, q0, map, path_settings, s, &PlanOptions::default())
}

/// [`amc`] with explicit [`PlanOptions`].
pub fn amc_with(
    robot: &Robot,
    q0: &[f64],
    map: Option<&dyn AspectMap>,
    path_settings: &PathSettings,
    s: &OcpSettings,
    opts: &PlanOptions,
) -> Result<PlanReport, PlanError> {
    let z = Target::from_q(robot, q0);
    let cands = ik::candidates_q0(robot, q0, &z)?;
    let same_mod_2pi = |q: &[f64]| q.iter().zip(q0).all(|(a, b)| crate::math::angle_distance(*a, *b) < 1e-6);
    let pairs: Vec<(Vec<f64>, Vec<f64>)> =
        cands.into_iter().filter(|c| !same_mod_2pi(&c.q)).map(|c| (q0.to_vec(), c.q)).collect();
    plan_pairs_with(robot, &pairs, map, path_settings, s, opts)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// `prune` prunes the same pairs with one thread as with two (issue 15.19): the pruned set,
    /// every status and every T are equal.
    #[test]
    fn pruning_does_not_depend_on_the_thread_count() {
        let r = crate::robot::load("nonorth3r").unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let q0 = vec![0.3, -1.0, 1.0];
        // One short motion (the winner), then long ones whose lower bounds exceed its time:
        // with two threads the old scheme solved the second pair beside the first (nothing
        // to prune against yet), with one thread it pruned it.
        let mut pairs: Vec<(Vec<f64>, Vec<f64>)> = vec![(q0.clone(), vec![0.4, -0.9, 1.1])];
        for _ in 0..7 {
            let qt: Vec<f64> = q0.iter().map(|x| x + 4.0 + rng.random_range(0.0..1.0)).collect();
            pairs.push((q0.clone(), qt));
        }
        let seen = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let log = seen.clone();
        let progress = crate::progress::Progress::new(move |d, t| log.lock().unwrap().push((d, t)));
        let opts = PlanOptions { prune: true, progress, ..Default::default() };
        let s = OcpSettings::default();
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| plan_pairs_with(&r, &pairs, None, &Default::default(), &s, &opts)).unwrap()
        };
        let (a, b) = (run(1), run(2));
        let key = |p: &PlanReport| -> Vec<(OcpStatus, Option<u64>)> {
            p.pairs.iter().map(|o| (o.result.status, o.result.t.map(f64::to_bits))).collect()
        };
        assert_eq!(key(&a), key(&b));
        assert_eq!((a.best, a.solved), (b.best, b.solved));
        let pruned = a.pairs.iter().filter(|o| o.pruned).count();
        assert!(pruned >= 5 && a.best == Some(0), "the long pairs are pruned: {:?}", key(&a));
        // Progress: every pair reported once per run, each with the total.
        let mut seen = seen.lock().unwrap().clone();
        seen.sort_unstable();
        let want: Vec<(usize, usize)> = (1..=pairs.len()).flat_map(|d| [(d, pairs.len()); 2]).collect();
        assert_eq!(seen, want);
    }

    /// Issue 13.4: a map built at another eps than the OCP is refused with a typed error.
    #[test]
    fn a_map_at_another_eps_is_refused() {
        let r = crate::robot::load("nonorth3r").unwrap();
        let map =
            crate::aspects::build(&r, &crate::aspects::AspectSettings { eps: 1e-3, ..Default::default() })
                .unwrap();
        let s = OcpSettings { eps: 0.03, ..Default::default() };
        let pairs = vec![(vec![0.3, -1.0, 1.0], vec![0.8, -0.8, 1.3])];
        let e =
            plan_pairs_with(&r, &pairs, Some(map.as_map()), &Default::default(), &s, &PlanOptions::default())
                .unwrap_err();
        assert!(
            matches!(e, PlanError::EpsMismatch { map_eps, ocp_eps } if map_eps == 1e-3 && ocp_eps == 0.03),
            "{e}"
        );
        assert!(e.to_string().contains("build the map at the OCP's eps"));
    }
}
