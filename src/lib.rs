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
//! - [`ik`]: every IK solution of a position (3R, closed form) or a pose (6R, elimination with a
//!   Newton polish), det J signs, `2 pi` copies inside the limits, candidate pairs
//! - [`dynamics`]: inverse dynamics (RNEA) with friction, torques along trajectories
//! - [`aspects`]: aspect maps (grid, certified grid, collision-checked roadmap), components,
//!   connectivity queries and verified singularity-free paths, 3R workspace sections
//! - [`ocp`]: the time-optimal multiple-shooting OCP (paper eq. 7): transcription, SQP with
//!   clarabel QPs, dense verification by re-integration
//! - [`plan`]: Algorithm 1 (PtP over every candidate pair) and Problem 2 (assembly-mode change)
//! - [`scan`]: cuspidality scans of one robot, robot families, resumable sharded sweeps
//! - [`plot`]: the figures (aspect maps, workspace sections, jerk/torque, sweep maps), PNG with an
//!   embedded font
//! - [`progress`]: progress observers of long calls
//! - [`experiment`]: experiment files and the atomic, locked results runner
//!
//! # A walk through the pipeline
//! Load a robot, find every IK solution of a pose, map the aspects, ask which solutions are
//! connected without crossing a singularity, plan the time-optimal assembly-mode change, and
//! scan the robot for cuspidality:
//! ```
//! use cuspidal::aspects::{self, AspectMap, AspectSettings, Domain, PathSettings, PathStatus};
//! use cuspidal::ik::{self, IkSettings, Target};
//! use cuspidal::ocp::{OcpSettings, OcpStatus};
//! use cuspidal::scan::robot_scan::{scan_robot, ScanSettings};
//!
//! // The paper's non-orthogonal 3R (a bundled robot file; a path to a TOML or URDF works too).
//! let robot = cuspidal::robot::load("nonorth3r")?;
//! let q0 = [0.62753, 1.01262, 2.60279];
//!
//! // Every IK solution of q0's tool position, each with its det J sign.
//! let target = Target::from_q(&robot, &q0);
//! let ik = ik::solve(&robot, &target, &IkSettings::default())?;
//! assert_eq!(ik.solutions.len(), 4);
//! assert!(ik.solutions.iter().all(|s| s.residual < 1e-10));
//!
//! // The aspect map inside the joint limits at eps = 1e-3 (256 cells per joint).
//! let settings = AspectSettings { domain: Domain::Limits, eps: 1e-3, ..Default::default() };
//! let map = aspects::build(&robot, &settings)?;
//! let map = map.as_map();
//!
//! // Which of the other solutions share q0's aspect, with a verified path to one of them.
//! let others: Vec<&ik::IkSolution> =
//!     ik.solutions.iter().filter(|s| cuspidal::math::torus_distance(&s.q, &q0) > 1e-6).collect();
//! let same: Vec<&&ik::IkSolution> =
//!     others.iter().filter(|s| map.connected(&q0, &s.q).unwrap().same_component).collect();
//! assert!(!same.is_empty(), "the robot is cuspidal: q0 shares its aspect with another IKS");
//! let path = map.path(&q0, &same[0].q, &PathSettings::default())?;
//! assert_eq!(path.status, PathStatus::Connected);
//! assert!(path.min_mu >= 1e-3, "the path keeps |det J| >= eps");
//!
//! // Problem 2: the time-optimal assembly-mode change from q0, verified by re-integration.
//! let plan = cuspidal::plan::amc(&robot, &q0, Some(map), &PathSettings::default(), &OcpSettings::default())?;
//! let best = &plan.pairs[plan.best.expect("an optimal assembly-mode change")];
//! assert_eq!(best.result.status, OcpStatus::Optimal);
//! assert!(best.result.verification.as_ref().unwrap().passed);
//! let t = best.result.t.unwrap();
//! assert!(t > best.lower_bound && t < 1.5, "T* = {t} s (1.4228 s in results/paper)");
//!
//! // A workspace-wide cuspidality scan on the torus (a verified witness, and the cusp verdict).
//! let mut scan = ScanSettings { poses: 200, ..Default::default() };
//! scan.aspects = AspectSettings { domain: Domain::Torus, resolution: vec![128], ..scan.aspects };
//! let rep = scan_robot(&robot, &scan)?;
//! assert!(rep.cuspidal && rep.witness.is_some());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! `examples/` holds runnable programs (`cargo run --release --example crx_ik`, `nonorth3r_amc`,
//! `family_sweep`).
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
