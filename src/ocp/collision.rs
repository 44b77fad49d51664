//! Collision verification of OCP trajectories.
//!
//! [`verify_collision`] checks a verified trajectory's dense samples (the verification
//! substeps of [`super::verify`]) against a [`CollisionModel`]: every sample must be
//! collision-free (`distance > margin`) and every straight segment between consecutive samples
//! passes the conservative check of [`CollisionModel::check_segment`], so the result also holds
//! *between* the substeps (up to the model's `tolerance`, and up to the chord of the exact cubic
//! between two substeps). A failed check names the blocking pair and the time.
//!
//! With [`super::solve_pair_with_collision`] the SQP also carries the linearised
//! signed-distance rows `d(q) >= d_min` of every pair at the nodes and the interior points
//! ([`super::transcription::CollisionRows`], gradient [`CollisionModel::distance_gradient`]) and
//! `optimal` requires this check to pass.
//!
//! # Why a blocked motion is `infeasible`, not tunnelled
//! Point-wise rows alone are not enough: when an obstacle blocks every way, the SQP can stretch
//! `T` until a link jumps over the obstacle between two constrained points (observed: the thin
//! plate of `tests/collision.rs` at `T` = 44 s). The rows therefore carry a conservative motion
//! bound (setting `collision_motion_bound`, default on, remedy (b) of issue 7): at every
//! constrained point `d_p(q) >= d_min + h b_p`, where `h b_p` bounds how much pair `p`'s distance
//! can change within half the gap to the neighbouring points (`h / (2 (m + 1))`) at the
//! velocity limits (`b_p = sum_j c_pj qd_max_j / (2 (m + 1))`, `c_pj` the lever arms of the
//! segment check). Every instant lies within that half-gap of a constrained point, so any
//! iterate that satisfies the rows (and `|qd| <= qd_max`, which the verification checks) keeps
//! `d >= d_min > 0` *continuously*; a link can only reach the other side of an obstacle by
//! passing through a configuration with `d < d_min`, which violates some row. With no
//! collision-free motion the SQP thus ends at a local minimiser of the violation: `infeasible`,
//! and [`super::Violated::pairs`] names the blocking pairs. This is preferred over refinement
//! rounds (add points where the dense check failed, re-solve), which cost a solve per round and
//! can still end with a jump between the new points after the last round. The price is an
//! extra clearance `h b_p` near obstacles (about 6 cm for the 3R at `h` = 0.04 s, 3 interior
//! points: conservative, as it assumes every joint at full speed). This dense check stays as
//! the certificate of `optimal` (it also covers the rest-to-rest end pieces). A tighter bound
//! with the point's own velocity `|qd_j|` in place of `qd_max_j` was tried: the SQP then ended
//! `max_iter` instead of `infeasible` on the blocked tests (the bound is non-convex in `qd`), so
//! the velocity-limit form is kept.
//!
//! # Pair pruning
//! Pairs that stay far apart along the initial guess are left out of the SQP
//! (`collision_prune`); after the solve they must be inactive at every constrained point of the
//! solution (their rows would have been constant there), else the OCP is solved again with
//! every pair, so pruning never changes the result. This check covers every pair.

use super::verify::Sample;
use crate::collision::CollisionModel;
use crate::kinematics;
use serde::Serialize;

/// Result of [`verify_collision`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CollisionCheck {
    /// Every sample and every segment between samples is collision-free.
    pub passed: bool,
    /// Smallest exact distance over all pairs at the samples (m).
    pub min_distance: f64,
    /// Time of the smallest distance (s).
    pub min_distance_t: f64,
    /// The pair that blocks, e.g. ``link 1 capsule 0 / obstacle `ball` ``, if not passed.
    pub blocking_pair: Option<String>,
    /// Time (s) where the blocking pair was found.
    pub blocking_t: Option<f64>,
    /// Samples checked.
    pub samples: usize,
    /// Every pair's smallest exact distance over the samples, closest first.
    pub pairs: Vec<PairMinDistance>,
}

/// The smallest distance of one pair over the samples of [`verify_collision`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PairMinDistance {
    /// Pair name, e.g. ``link 1 capsule 0 / obstacle `ball` ``.
    pub pair: String,
    /// Smallest exact distance at the samples (m, 0 when touching or penetrating).
    pub min_distance: f64,
    /// Time of that distance (s).
    pub t: f64,
}

/// Check the trajectory samples against the collision model (see the module docs).
pub fn verify_collision(cm: &CollisionModel, samples: &[Sample]) -> CollisionCheck {
    let mut out = CollisionCheck {
        passed: true,
        min_distance: f64::INFINITY,
        min_distance_t: 0.0,
        blocking_pair: None,
        blocking_t: None,
        samples: samples.len(),
        pairs: Vec::new(),
    };
    let np = cm.pairs.len();
    let mut pair_min = vec![(f64::INFINITY, 0.0); np];
    for (i, s) in samples.iter().enumerate() {
        if s.q.len() == cm.robot().dof() {
            let placed = cm.place(&kinematics::forward(cm.robot(), &s.q));
            for (p, m) in pair_min.iter_mut().enumerate() {
                let d = cm.pair_distance(p, &placed);
                if d < m.0 {
                    *m = (d, s.t);
                }
                if d < out.min_distance {
                    out.min_distance = d;
                    out.min_distance_t = s.t;
                }
            }
        }
        if out.passed {
            if let Some(p) = cm.first_collision(&s.q) {
                out.passed = false;
                out.blocking_pair = Some(cm.pair_name(p));
                out.blocking_t = Some(s.t);
                continue;
            }
            if let Some(next) = samples.get(i + 1) {
                let c = cm.check_segment(&s.q, &next.q);
                if !c.free {
                    out.passed = false;
                    out.blocking_pair = c.blocking.map(|p| cm.pair_name(p));
                    out.blocking_t = Some(s.t + c.at * (next.t - s.t));
                }
            }
        }
    }
    let mut order: Vec<usize> = (0..np).collect();
    order.sort_by(|&a, &b| pair_min[a].0.total_cmp(&pair_min[b].0));
    out.pairs = order
        .into_iter()
        .map(|p| PairMinDistance { pair: cm.pair_name(p), min_distance: pair_min[p].0, t: pair_min[p].1 })
        .collect();
    out
}
