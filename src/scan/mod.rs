//! Cuspidality scans of one robot and sweeps over robot families.
//!
//! - [`cusps`]: the independent cusp-point verdict for 3R positioning robots.
//! - [`family`]: family files (DH parameter grids or lists).
//! - [`robot_scan`]: the workspace-wide scan of one robot.
//! - [`sweep`]: resumable, shardable sweeps writing CSV rows, and their merge.

pub mod cusps;
pub mod family;
pub mod robot_scan;
pub mod sweep;
