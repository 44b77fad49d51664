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
//! `optimal` requires this check to pass. The rows are point-wise: when an obstacle blocks every
//! way, the SQP can stretch `T` until a link jumps over the obstacle between two constrained
//! points; this check then fails (`verification_failed`, naming the pair) rather than the solve
//! reporting `infeasible`. A conservative per-interval motion bound (as in
//! [`CollisionModel::check_segment`]) would close that gap; it is not implemented yet.

use super::verify::Sample;
use crate::collision::CollisionModel;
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
    };
    for (i, s) in samples.iter().enumerate() {
        if let Ok((d, _)) = cm.clearance(&s.q) {
            if d < out.min_distance {
                out.min_distance = d;
                out.min_distance_t = s.t;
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
    out
}
