//! # cuspidal
//!
//! A toolkit for research on cuspidal robot manipulators: robots that can change inverse-kinematic
//! solution (assembly mode) without crossing a singularity, such as the FANUC CRX series and the
//! Kinova Jaco Gen2.
//!
//! The pipeline is `robot file -> kinematics -> all IK solutions -> aspect map -> connectivity ->
//! time-optimal OCP -> verified result`. Modules are layered; each depends only on those before
//! it in this list:
//!
//! - [`files`]: the one input-file error type and the one atomic writer
//! - [`math`]: frames, rotations, angle wrapping, finite differences
//! - [`robot`]: the immutable robot model and its TOML / URDF loaders, bundled robots
//! - [`kinematics`]: FK, geometric Jacobian, `det J`, manipulability, `grad det J`
//! - [`collision`]: link bodies placed by FK, scene obstacles, self-collision, signed distances,
//!   their joint-space gradient and conservative segment checks (parry)
//!
//! Units are SI throughout: m, rad, s, kg, N m.
#![warn(missing_docs)]

pub mod aspects;
pub mod collision;
pub mod dynamics;
pub mod experiment;
pub mod files;
pub mod ik;
pub mod kinematics;
pub mod math;
pub mod ocp;
pub mod plan;
pub mod plot;
pub mod progress;
pub mod robot;
pub mod scan;
