//! Rigid-body dynamics of the serial chain: recursive Newton–Euler inverse dynamics with
//! gravity and joint friction, the mass matrix, forward dynamics, and the analytic partial
//! derivatives of the joint torques (used at every node of the time-optimal OCP).
//!
//! # Model
//! `tau = M(q) qdd + C(q, qd) qd + g(q) + tau_f(qd)` (N m) with gravity `robot.gravity` (world,
//! m/s^2, default `[0, 0, -9.81]`) and per-joint friction
//! `tau_f = viscous * qd + coulomb * tanh(qd / smoothing)`. Link `i`'s inertial data (mass, COM,
//! inertia about the COM) are expressed in the frame `joint_frame_i * link_frame_i` of the
//! canonical chain (see [`crate::robot::model`]); the axis of joint `i` is the z axis of its
//! rotated joint frame times its `sign`.
//!
//! # Conventions
//! Arguments are slices with at least `robot.dof()` entries (q in rad, qd in rad/s, qdd in
//! rad/s^2; a shorter slice panics with a message naming it and both sizes, checked in release
//! builds too; [`check_sizes`] and [`try_inverse_dynamics`] return a typed error instead); results are fixed-size (`[f64; 6]`, [`nalgebra::Matrix6`])
//! with the first `n = robot.dof()` entries used and the rest zero. Nothing allocates.
//!
//! Internally everything is computed in world-frame spatial algebra ([`spatial`]); the
//! derivative recursions are documented in [`rnea`].

pub mod rnea;
pub mod spatial;

pub use rnea::{
    check_sizes, forward_dynamics, friction_torques, gravity_torques, inverse_dynamics,
    inverse_dynamics_derivatives, mass_matrix, try_inverse_dynamics,
};
