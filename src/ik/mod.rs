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

pub mod general6r;
pub mod newton;
pub mod three_r;

use crate::math::Frame;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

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
}

impl Default for IkSettings {
    fn default() -> Self {
        IkSettings {
            tol_residual: 1e-10,
            tol_dedupe: 1e-6,
            max_polish_iter: 30,
        }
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
