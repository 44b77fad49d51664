//! The robot model: an immutable serial chain of revolute joints.
//!
//! Every supported description (standard DH, modified DH, URDF) is turned into one canonical
//! form: the world pose of the tool is
//!
//! ```text
//! T(q) = base * P_1 * Rz(theta_1) * P_2 * Rz(theta_2) * ... * P_n * Rz(theta_n) * flange * tool
//! theta_i = sign_i * q_i + offset_i
//! ```
//!
//! where `P_i` is the constant transform from the previous joint frame (after its rotation) to
//! the frame of joint `i`, whose z axis is the joint axis. Link `i` is rigidly attached to the
//! rotated frame of joint `i`; its inertial data live in the *link frame*
//! `link_frame_i` (constant, relative to that rotated joint frame), which for DH robots is the
//! DH frame `i` and for URDF robots the URDF child link frame.

use crate::math::Frame;
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// Largest supported number of joints.
pub const MAX_JOINTS: usize = 6;

/// What the end effector controls.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Task {
    /// The position of the tool point only (3R positioning robots, 3 joints). `J = Jv`, 3x3.
    Position,
    /// The full pose (6R robots, 6 joints). `J = [Jv; Jw]`, 6x6.
    Pose,
}

impl Task {
    /// Number of joints a non-redundant robot with this task has.
    pub fn dof(self) -> usize {
        match self {
            Task::Position => 3,
            Task::Pose => 6,
        }
    }
}

/// Denavit–Hartenberg convention a robot file is written in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Convention {
    /// Standard (distal) DH: `A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)`.
    Dh,
    /// Modified DH (Craig, Khalil–Kleinfinger): `A_i = Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i) Tz(d_i)`;
    /// the file's `a`, `alpha` of joint `i` are `a_{i-1}`, `alpha_{i-1}`.
    Mdh,
}

/// One row of a DH table as written in the robot file (m, rad).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DhRow {
    /// Link length `a` (m).
    pub a: f64,
    /// Link twist `alpha` (rad).
    pub alpha: f64,
    /// Link offset `d` (m).
    pub d: f64,
    /// Joint angle offset (rad).
    pub offset: f64,
}

/// Kinematic and dynamic limits of one joint.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct JointLimits {
    /// Lower position limit (rad); `-inf` for continuous joints.
    pub q_min: f64,
    /// Upper position limit (rad); `+inf` for continuous joints.
    pub q_max: f64,
    /// The joint has no stops and its coordinate is periodic.
    pub continuous: bool,
    /// Velocity limit (rad/s), symmetric.
    pub qd_max: f64,
    /// Acceleration limit (rad/s^2), symmetric.
    pub qdd_max: f64,
    /// Jerk limit (rad/s^3), symmetric.
    pub jerk_max: f64,
    /// Torque limit (N m), symmetric.
    pub tau_max: f64,
}

impl JointLimits {
    /// Whether `q` (rad) lies inside the position limits (always true for continuous joints).
    pub fn contains(&self, q: f64) -> bool {
        self.continuous || (q >= self.q_min && q <= self.q_max)
    }
}

/// Mass properties of one link, in its link frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Inertial {
    /// Mass (kg).
    pub mass: f64,
    /// Centre of mass in the link frame (m).
    pub com: Vector3<f64>,
    /// Inertia tensor about the centre of mass, link-frame axes (kg m^2).
    pub inertia: Matrix3<f64>,
}

/// Joint friction: `tau_f = viscous * qd + coulomb * tanh(qd / smoothing)`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Friction {
    /// Viscous coefficient (N m s/rad).
    pub viscous: f64,
    /// Coulomb level (N m).
    pub coulomb: f64,
    /// Smoothing velocity of the Coulomb term (rad/s).
    pub smoothing: f64,
}

/// One revolute joint and the link it moves.
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    /// Joint name.
    pub name: String,
    /// Constant transform from the previous rotated joint frame (or the base) to this joint's
    /// frame; its z axis is the joint axis.
    pub pre: Frame,
    /// `theta = sign * q + offset`: sign (+1 or -1).
    pub sign: f64,
    /// `theta = sign * q + offset`: offset (rad).
    pub offset: f64,
    /// Limits.
    pub limits: JointLimits,
    /// Link frame relative to the rotated joint frame (where `inertial` is expressed).
    pub link_frame: Frame,
    /// Mass properties of the link moved by this joint.
    pub inertial: Inertial,
    /// Friction of this joint.
    pub friction: Friction,
}

/// An immutable serial robot. Cheap to share across threads (`Sync`).
#[derive(Clone, Debug, PartialEq)]
pub struct Robot {
    /// Robot name.
    pub name: String,
    /// Where the robot was loaded from (file path or `bundled:NAME`), for messages.
    pub source: String,
    /// Controlled task.
    pub task: Task,
    /// The joints, base to tip.
    pub joints: Vec<Joint>,
    /// World pose of the base.
    pub base: Frame,
    /// Constant transform from the last rotated joint frame to the flange.
    pub flange: Frame,
    /// Tool frame relative to the flange; the tool point is its origin.
    pub tool: Frame,
    /// Characteristic length `L` (m) scaling the linear rows of the Jacobian in
    /// `mu = |det(D J)|`, `D = diag(1/L, 1/L, 1/L, 1, 1, 1)`. Unused for position tasks.
    pub char_length: f64,
    /// Gravity vector in the world frame (m/s^2).
    pub gravity: Vector3<f64>,
    /// The DH table as written in the file, if the robot came from one.
    pub dh: Option<(Convention, Vec<DhRow>)>,
    /// Collision bodies of the links ([`super::shapes`]).
    pub collision: super::shapes::CollisionSpec,
}

impl Robot {
    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// Lower position limits (rad), `-inf` for continuous joints.
    pub fn q_min(&self) -> Vec<f64> {
        self.joints.iter().map(|j| j.limits.q_min).collect()
    }

    /// Upper position limits (rad), `+inf` for continuous joints.
    pub fn q_max(&self) -> Vec<f64> {
        self.joints.iter().map(|j| j.limits.q_max).collect()
    }

    /// Whether every joint of `q` (rad) lies inside its position limits.
    pub fn within_limits(&self, q: &[f64]) -> bool {
        q.len() == self.dof() && self.joints.iter().zip(q).all(|(j, &x)| j.limits.contains(x))
    }

    /// The sampling range of joint `i` (rad): its limits, or `(-pi, pi]` for continuous joints.
    pub fn sampling_range(&self, i: usize) -> (f64, f64) {
        let l = &self.joints[i].limits;
        if l.continuous {
            (-std::f64::consts::PI, std::f64::consts::PI)
        } else {
            (l.q_min, l.q_max)
        }
    }

    /// Joint axes at `q = 0` as lines `(point, unit direction)` in the world frame. The
    /// direction includes the joint sign, so a positive `q_i` turns right-handed about it.
    pub fn axis_lines_at_zero(&self) -> Vec<(Vector3<f64>, Vector3<f64>)> {
        let mut t = self.base;
        let mut out = Vec::with_capacity(self.dof());
        for j in &self.joints {
            t = t.mul(&j.pre).mul_rot_z(j.offset);
            let z: Vector3<f64> = t.rot.column(2).into_owned() * j.sign;
            out.push((t.pos, z));
        }
        out
    }
}
