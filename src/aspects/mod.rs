//! Aspect maps: which configurations can be joined without crossing a singularity.
//!
//! An *aspect* is a connected component of the admissible set
//! `{ q : s * det(D J(q)) >= eps }` for one sign `s = +1` or `-1` (paper eq. 6). This module
//! samples that set and answers connectivity queries:
//!
//! - [`grid::GridMap`]: a grid over the *relevant* joints (those `det J` depends on, see
//!   [`kinematics::relevant_joints`]); the other joints are free inside their limits. Nodes are
//!   labelled `+1`, `-1` or blocked; neighbouring nodes of one label are joined when the edge
//!   between them passes an interior check (grid mode) or when both cells are *proven* by a
//!   bound of `det(D J)` over the cell (certified mode, [`certified`]). Components come from a
//!   union-find run in parallel over slabs (rayon) and merged at the seams ([`unionfind`]).
//! - [`roadmap::Roadmap`]: a seeded PRM over all joints with k-nearest neighbours and lazily
//!   validated edges, for spaces where the grid is too big, and for collision bodies
//!   ([`build_with_collision`]): samples in collision are dropped and every edge passes a
//!   conservative distance-based check ([`crate::collision`]) at build time.
//!
//! Both implement [`AspectMap`]: `locate(q)`, `connected(qa, qb)` and `path(qa, qb)` (A* inside
//! the component, shortcutting, lifting to all joints, and a dense re-check of
//! `s * det(D J) >= eps` along the whole path, [`path`]).
//!
//! # Domains
//! - [`Domain::Torus`]: every joint unlimited and periodic (the aspects of the literature).
//! - [`Domain::Limits`]: the box of the joint limits, periodic only for continuous joints.
//!   Limits of `+-2 pi` span two periods, so one torus aspect can appear as several components
//!   and an island (a component that does not wrap) as four.
//!
//! # Verdicts
//! Every answer names the [`Evidence`] behind it. A grid-mode component is evidence (edges are
//! checked at interior points only); a certified component is a proof that a path with
//! `s * det(D J) >= eps` exists between any two of its points (up to floating-point rounding
//! of the `det J` evaluation, covered by a relative margin of `1e-10`, see [`certified`]).
//! A returned path is always re-checked densely; its [`PathResult::proven`] flag says whether
//! the re-check was itself a proof.
//!
//! [`kinematics::relevant_joints`]: crate::kinematics::relevant_joints

#![allow(clippy::needless_range_loop)] // index-heavy numeric code over joints and axes

pub mod certified;
pub(crate) mod eval;
pub mod grid;
pub mod path;
pub mod roadmap;
pub mod unionfind;
pub mod workspace;

use crate::robot::Robot;
use serde::{Deserialize, Serialize};
use std::fmt;

pub use grid::GridMap;
pub use path::{PathResult, PathSettings, PathStatus, SegmentCheck, SegmentStatus};
pub use roadmap::Roadmap;

/// The joint space an aspect map covers.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Domain {
    /// All joints unlimited and periodic (`2 pi`): the aspects of the literature.
    Torus,
    /// The joint-limit box, periodic only for continuous joints.
    #[default]
    Limits,
}

impl fmt::Display for Domain {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Domain::Torus => write!(f, "torus"),
            Domain::Limits => write!(f, "limits"),
        }
    }
}

impl std::str::FromStr for Domain {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "torus" => Ok(Domain::Torus),
            "limits" | "box" => Ok(Domain::Limits),
            _ => Err(format!("unknown domain `{s}` (expected `torus` or `limits`)")),
        }
    }
}

/// Which sampler builds the map.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Sampler {
    /// A grid over the relevant joints ([`GridMap`]).
    #[default]
    Grid,
    /// A probabilistic roadmap over all joints ([`Roadmap`]).
    Roadmap,
}

/// What kind of evidence a verdict rests on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Evidence {
    /// Grid with interior (midpoint) edge checks: evidence, not proof.
    Grid,
    /// Certified grid: every cell of a component is proven to satisfy `s det(DJ) >= eps`.
    Certified,
    /// Sampling-based roadmap: evidence, not proof; "not connected" may be a sampling gap.
    Roadmap,
}

impl fmt::Display for Evidence {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Evidence::Grid => write!(f, "grid"),
            Evidence::Certified => write!(f, "certified"),
            Evidence::Roadmap => write!(f, "roadmap"),
        }
    }
}

/// Settings of the aspect-map samplers. Every field has a documented default.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct AspectSettings {
    /// Domain. Default [`Domain::Limits`] (the answer for a real robot; paper aspect counts
    /// use [`Domain::Torus`]).
    pub domain: Domain,
    /// Threshold `eps` on `mu = |det(D J)|` (m^3 for position tasks, dimensionless for pose
    /// tasks). Default `1e-3` (the paper's value).
    pub eps: f64,
    /// Grid nodes (cells) per relevant joint axis over that axis's range (`2 pi` for periodic
    /// axes, `q_max - q_min` otherwise): one entry for all axes, or one per relevant joint, or
    /// empty for automatic: [`auto_resolution`] of the number of relevant joints (256 for a 3R
    /// position robot's 2 relevant joints, 24 for a 6R arm's 4). Default empty (automatic), so
    /// that the default settings work for every robot.
    pub resolution: Vec<usize>,
    /// Sampler. Default [`Sampler::Grid`].
    pub sampler: Sampler,
    /// Certified mode (grid sampler only): label a cell only when a bound of `det(D J)` over it
    /// proves its sign and `mu >= eps`. Default `false`.
    pub certified: bool,
    /// Certified mode: a cell whose bound is inconclusive is split in halves per axis, at most
    /// this many times (smallest cell `h / 2^levels`). Default 3.
    pub subdivision_levels: u32,
    /// Grid mode: interior points checked on each edge (1 = the midpoint; at most 7).
    /// Default 1.
    pub edge_checks: usize,
    /// Roadmap: number of samples drawn inside the domain. Default 20000.
    pub roadmap_samples: usize,
    /// Roadmap: neighbours per sample. Default 12.
    pub roadmap_k: usize,
    /// Roadmap: random seed (ChaCha8). Default 0.
    pub seed: u64,
    /// Largest number of grid nodes (plus subcells in certified mode) accepted, a memory guard
    /// checked before anything is allocated: building a grid takes about
    /// [`grid::BUILD_BYTES_PER_NODE`] bytes per node plus 2 per periodic axis (13 on a 4-axis
    /// torus), so the default `2^28` (268 435 456 nodes) is about 3.5 GB at most (the CRX
    /// certified map at resolution 16, about 1.75 GiB, fits). At most [`MAX_GRID_NODES`] (the
    /// `u32` node ids). The refusal ([`AspectError::TooLarge`]) gives the node count, the memory
    /// estimate, and the settings to change.
    pub max_nodes: usize,
}

/// Upper limit of [`AspectSettings::max_nodes`]: grid node ids are `u32`, with the top half
/// reserved.
pub const MAX_GRID_NODES: usize = (u32::MAX / 2) as usize - 1;

/// Upper limit of [`AspectSettings::roadmap_samples`] (about 0.8 GB for a 6R at `roadmap_k` =
/// 12; see [`roadmap_bytes`]).
pub const MAX_ROADMAP_SAMPLES: usize = 2_000_000;

/// Upper limit of [`AspectSettings::roadmap_k`].
pub const MAX_ROADMAP_K: usize = 64;

/// Approximate memory (bytes) of a roadmap of `samples` samples over `dof` joints with `k`
/// neighbours each: the samples (`8 dof`), a sign, and per neighbour the edge, its order, state
/// and two adjacency entries (about 30 bytes).
pub fn roadmap_bytes(samples: usize, dof: usize, k: usize) -> u128 {
    samples as u128 * (8 * dof as u128 + 1 + 30 * k as u128)
}

/// `bytes` in a short human unit (`"3.4 GB"`, `"120 MB"`).
pub(crate) fn human_bytes(bytes: u128) -> String {
    let b = bytes as f64;
    if b >= 1e9 {
        format!("{:.1} GB", b / 1e9)
    } else {
        format!("{:.0} MB", (b / 1e6).max(1.0))
    }
}

impl Default for AspectSettings {
    fn default() -> Self {
        AspectSettings {
            domain: Domain::Limits,
            eps: 1e-3,
            resolution: Vec::new(),
            sampler: Sampler::Grid,
            certified: false,
            subdivision_levels: 3,
            edge_checks: 1,
            roadmap_samples: 20000,
            roadmap_k: 12,
            seed: 0,
            max_nodes: 1 << 28,
        }
    }
}

impl AspectSettings {
    /// Check the settings; `k` is the number of relevant joints.
    pub fn validate(&self, k: usize) -> Result<(), AspectError> {
        let bad = |field: &str, msg: String| Err(AspectError::InvalidSetting { field: field.into(), msg });
        if !(self.eps.is_finite() && self.eps >= 0.0) {
            return bad("eps", format!("must be finite and >= 0, got {}", self.eps));
        }
        if self.resolution.len() > 1 && self.resolution.len() != k {
            return bad(
                "resolution",
                format!(
                    "needs 1 or {k} entries (one per relevant joint), or none for automatic, got {}",
                    self.resolution.len()
                ),
            );
        }
        if let Some(&r) = self.resolution.iter().find(|&&r| !(2..=1 << 20).contains(&r)) {
            return bad("resolution", format!("entries must lie in 2..=1048576, got {r}"));
        }
        if !(1..=7).contains(&self.edge_checks) {
            return bad("edge_checks", format!("must lie in 1..=7, got {}", self.edge_checks));
        }
        if self.subdivision_levels > 8 {
            return bad("subdivision_levels", format!("must be <= 8, got {}", self.subdivision_levels));
        }
        if !(1..=MAX_GRID_NODES).contains(&self.max_nodes) {
            return bad(
                "max_nodes",
                format!(
                    "must lie in 1..={MAX_GRID_NODES} (u32 node ids; {MAX_GRID_NODES} nodes take about {}), got {}",
                    human_bytes(grid::build_bytes(MAX_GRID_NODES as u128, 0)),
                    self.max_nodes
                ),
            );
        }
        if self.sampler == Sampler::Roadmap {
            if self.roadmap_samples < 2 {
                return bad("roadmap_samples", format!("must be >= 2, got {}", self.roadmap_samples));
            }
            if self.roadmap_samples > MAX_ROADMAP_SAMPLES {
                return bad(
                    "roadmap_samples",
                    format!(
                        "at most {MAX_ROADMAP_SAMPLES} (about {} for 6 joints at roadmap_k = {}), got {} (about {}); lower it (CLI --samples, --map-samples)",
                        human_bytes(roadmap_bytes(MAX_ROADMAP_SAMPLES, 6, self.roadmap_k)),
                        self.roadmap_k,
                        self.roadmap_samples,
                        human_bytes(roadmap_bytes(self.roadmap_samples, 6, self.roadmap_k))
                    ),
                );
            }
            if !(1..=MAX_ROADMAP_K).contains(&self.roadmap_k) {
                return bad("roadmap_k", format!("must lie in 1..={MAX_ROADMAP_K}, got {}", self.roadmap_k));
            }
            if self.certified {
                return bad("certified", "certified mode needs the grid sampler".into());
            }
        }
        Ok(())
    }

    /// Resolution of relevant axis `a` of `k` relevant axes ([`auto_resolution`] when
    /// `resolution` is empty).
    pub fn resolution_of(&self, a: usize, k: usize) -> usize {
        match self.resolution.len() {
            0 => auto_resolution(k),
            1 => self.resolution[0],
            _ => self.resolution[a],
        }
    }

    /// The resolution list with the automatic choice made explicit for `k` relevant axes.
    pub fn resolved_resolution(&self, k: usize) -> Vec<usize> {
        if self.resolution.is_empty() {
            vec![auto_resolution(k)]
        } else {
            self.resolution.clone()
        }
    }
}

/// The automatic grid resolution (cells per relevant axis) for `k` relevant joints: 256 for up
/// to 3 (a 3R position robot has 2: 65,536 cells), 24 for more (a 6R arm has 4: 331,776 cells,
/// well inside the default `max_nodes`).
pub fn auto_resolution(k: usize) -> usize {
    if k <= 3 {
        256
    } else {
        24
    }
}

/// Errors: bad input or settings. "Not connected" is a status, not an error.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum AspectError {
    /// A setting is out of range.
    #[error("invalid aspect setting `{field}`: {msg}")]
    InvalidSetting {
        /// Field name.
        field: String,
        /// What is wrong.
        msg: String,
    },
    /// The grid would exceed `max_nodes` (checked before allocating).
    #[error(
        "grid too large: {shape} = {nodes} nodes (about {} to build) exceed max_nodes = {max}; lower the resolution (setting `resolution`, CLI --resolution / --map-resolution{}) or raise `max_nodes` (at most {MAX_GRID_NODES})",
        human_bytes(*bytes),
        if *certified { ", or certified `subdivision_levels`, CLI --levels" } else { "" }
    )]
    TooLarge {
        /// The grid's nodes per axis, e.g. `512 x 512 x 512 x 512` (plus subcells in certified
        /// mode).
        shape: String,
        /// Requested nodes.
        nodes: u128,
        /// Limit.
        max: usize,
        /// Estimated peak memory of the build (bytes, [`grid::build_bytes`]).
        bytes: u128,
        /// Whether the subcells of certified mode are counted.
        certified: bool,
    },
    /// `det J` depends on no joint (degenerate robot).
    #[error("det J of robot `{0}` depends on no joint: nothing to map")]
    NoRelevantJoints(String),
    /// A configuration has the wrong length.
    #[error("configuration has {got} values, robot has {expected} joints")]
    SizeMismatch {
        /// Values given.
        got: usize,
        /// Joints of the robot.
        expected: usize,
    },
    /// A configuration contains NaN or infinity.
    #[error("configuration contains a non-finite value")]
    NonFinite,
    /// The operation is not supported for this robot.
    #[error("unsupported: {0}")]
    Unsupported(String),
}

/// One connected component of the sampled admissible set.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Component {
    /// Component id (0-based, in order of the lowest node index).
    pub id: u32,
    /// Sign of `det J` on it (+1 or -1).
    pub sign: i8,
    /// Graph nodes in it (grid nodes and, in certified mode, subcells; roadmap samples).
    pub nodes: u64,
    /// Volume in the map's coordinates (rad^k); for the roadmap, the sample fraction times the
    /// domain volume.
    pub volume: f64,
    /// Per map axis ([`MapStats::axes`]): whether the component winds around that joint's
    /// period (a cycle in it has non-zero winding number along that axis). Always `false` for
    /// non-periodic axes.
    pub wraps: Vec<bool>,
    /// A configuration (all joints, rad) inside the component.
    pub representative: Vec<f64>,
}

/// Where a configuration lies in an aspect map.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Location {
    /// Inside component `id`, joined to graph node `node` by a checked segment.
    Component {
        /// Component id.
        id: u32,
        /// Sign of `det J`.
        sign: i8,
        /// Graph node the configuration is joined to.
        node: u32,
        /// `mu` at the configuration.
        mu: f64,
        /// Whether the link to the node (and the node's membership) is proven.
        proven: bool,
    },
    /// `mu(q) < eps`: on or near a singularity.
    Singular {
        /// `mu` at the configuration.
        mu: f64,
    },
    /// Admissible, but no labelled node could be joined to it by a checked segment (it lies
    /// in a sliver the sampler does not resolve, or, in certified mode, an unproven region).
    Blocked {
        /// `mu` at the configuration.
        mu: f64,
    },
    /// Outside the joint limits (limits domain).
    OutsideLimits,
    /// Two bodies (or a body and an obstacle) are closer than the scene's margin.
    Collision {
        /// `mu` at the configuration.
        mu: f64,
        /// The first pair found too close, e.g. ``link 3 capsule 0 / obstacle `wall` ``.
        pair: String,
    },
}

impl Location {
    /// The component id, if located in one.
    pub fn component(&self) -> Option<u32> {
        match self {
            Location::Component { id, .. } => Some(*id),
            _ => None,
        }
    }
}

/// The map's verdict on whether two configurations lie in one component (no path computed).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Connectivity {
    /// Both are located in the same component.
    pub same_component: bool,
    /// Location of the first configuration.
    pub a: Location,
    /// Location of the second configuration.
    pub b: Location,
    /// The evidence behind the verdict.
    pub evidence: Evidence,
}

/// Size, time and memory of a map.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct MapStats {
    /// Joint indices (0-based) of the map axes: the relevant joints (grid) or all (roadmap).
    pub axes: Vec<usize>,
    /// Resolution per axis (grid) or number of samples (roadmap, one entry).
    pub resolution: Vec<usize>,
    /// Graph nodes (grid nodes + subcells, or roadmap samples kept).
    pub nodes: u64,
    /// Grid nodes (cells) or samples drawn.
    pub grid_nodes: u64,
    /// Certified mode: cells subdivided and kept as subcells.
    pub mixed_cells: u64,
    /// Certified mode: subcells stored.
    pub subcells: u64,
    /// Evaluations of `det(D J)` (and of its gradient in certified mode).
    pub evaluations: u64,
    /// Graph edges (roadmap only).
    pub edges: u64,
    /// Seconds spent labelling (and, for the roadmap, connecting).
    pub label_seconds: f64,
    /// Seconds spent in the union-find.
    pub component_seconds: f64,
    /// Total build seconds.
    pub total_seconds: f64,
    /// Bytes held by the map's arrays after the build.
    pub memory_bytes: u64,
    /// Peak bytes of the arrays during the build.
    pub peak_build_bytes: u64,
    /// Rayon threads used.
    pub threads: usize,
}

/// The common interface of the grid and the roadmap.
pub trait AspectMap: Sync {
    /// The robot.
    fn robot(&self) -> &Robot;
    /// The domain.
    fn domain(&self) -> Domain;
    /// The evidence the map's verdicts rest on.
    fn evidence(&self) -> Evidence;
    /// The settings it was built with.
    fn settings(&self) -> &AspectSettings;
    /// Its components.
    fn components(&self) -> Vec<Component>;
    /// Statistics of the build.
    fn stats(&self) -> MapStats;
    /// Locate a configuration (all joints, rad).
    fn locate(&self, q: &[f64]) -> Result<Location, AspectError>;
    /// Whether two configurations lie in one component (no path computed).
    fn connected(&self, qa: &[f64], qb: &[f64]) -> Result<Connectivity, AspectError> {
        let a = self.locate(qa)?;
        let b = self.locate(qb)?;
        let same = matches!((a.component(), b.component()), (Some(x), Some(y)) if x == y);
        Ok(Connectivity { same_component: same, a, b, evidence: self.evidence() })
    }
    /// A singularity-free path from `qa` to `qb` (all joints), densely re-checked.
    fn path(&self, qa: &[f64], qb: &[f64], settings: &PathSettings) -> Result<PathResult, AspectError>;
}

/// A grid or a roadmap, chosen by [`AspectSettings::sampler`].
#[allow(clippy::large_enum_variant)]
pub enum Aspects {
    /// Grid over the relevant joints.
    Grid(GridMap),
    /// Roadmap over all joints.
    Roadmap(Roadmap),
}

/// Build the map the settings ask for, with collision bodies when `collision` is given.
///
/// Collisions depend on every joint, so the projection onto the relevant joints does not hold
/// for them: with bodies the map is always a [`Roadmap`] over all joints (whatever
/// [`AspectSettings::sampler`] says), whose edges pass a conservative collision check.
pub fn build_with_collision(
    robot: &Robot,
    settings: &AspectSettings,
    collision: Option<std::sync::Arc<crate::collision::CollisionModel>>,
) -> Result<Aspects, AspectError> {
    match collision {
        None => build(robot, settings),
        Some(c) => {
            let mut s = settings.clone();
            s.sampler = Sampler::Roadmap;
            s.certified = false;
            Ok(Aspects::Roadmap(Roadmap::build_with(robot, &s, Some(c))?))
        }
    }
}

/// Build the map the settings ask for.
pub fn build(robot: &Robot, settings: &AspectSettings) -> Result<Aspects, AspectError> {
    match settings.sampler {
        Sampler::Grid => Ok(Aspects::Grid(GridMap::build(robot, settings)?)),
        Sampler::Roadmap => Ok(Aspects::Roadmap(Roadmap::build(robot, settings)?)),
    }
}

impl Aspects {
    /// The map as a trait object.
    pub fn as_map(&self) -> &dyn AspectMap {
        match self {
            Aspects::Grid(g) => g,
            Aspects::Roadmap(r) => r,
        }
    }
}

impl AspectMap for Aspects {
    fn robot(&self) -> &Robot {
        self.as_map().robot()
    }
    fn domain(&self) -> Domain {
        self.as_map().domain()
    }
    fn evidence(&self) -> Evidence {
        self.as_map().evidence()
    }
    fn settings(&self) -> &AspectSettings {
        self.as_map().settings()
    }
    fn components(&self) -> Vec<Component> {
        self.as_map().components()
    }
    fn stats(&self) -> MapStats {
        self.as_map().stats()
    }
    fn locate(&self, q: &[f64]) -> Result<Location, AspectError> {
        self.as_map().locate(q)
    }
    fn path(&self, qa: &[f64], qb: &[f64], settings: &PathSettings) -> Result<PathResult, AspectError> {
        self.as_map().path(qa, qb, settings)
    }
}

/// Check a configuration's length and finiteness.
pub(crate) fn check_q(robot: &Robot, q: &[f64]) -> Result<(), AspectError> {
    if q.len() != robot.dof() {
        return Err(AspectError::SizeMismatch { got: q.len(), expected: robot.dof() });
    }
    if q.iter().any(|x| !x.is_finite()) {
        return Err(AspectError::NonFinite);
    }
    Ok(())
}

/// Values at which the joints *not* on the map's axes are held while labelling: 0 when inside
/// the joint's limits, else the middle of its sampling range. (`det J` does not depend on them.)
pub(crate) fn fixed_configuration(robot: &Robot) -> Vec<f64> {
    (0..robot.dof())
        .map(|i| {
            let l = &robot.joints[i].limits;
            if l.contains(0.0) {
                0.0
            } else {
                let (lo, hi) = robot.sampling_range(i);
                0.5 * (lo + hi)
            }
        })
        .collect()
}
