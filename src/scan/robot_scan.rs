//! Workspace-wide cuspidality scan of one robot.
//!
//! One aspect map, then poses sampled through the FK of configurations drawn uniformly and
//! densely near the component boundaries (where the regions with more IKS are thinnest, next to
//! the cusps), every IKS of each pose located in the map. The robot is cuspidal (at this `eps`,
//! in this domain) when some pose has two IKS in one component; the witness pair is then joined
//! by a densely re-checked path. For 3R robots the independent cusp verdict
//! ([`super::cusps`]) is reported beside it, and disagreement is flagged.
//!
//! # Cuspidality margin
//! Being cuspidal is a property of the robot, not of `eps`: a robot whose regions with more IKS
//! are thin wedges (an orthogonal 3R just above the C1 boundary) has verified witnesses only
//! below some `eps`. When no witness exists at the user's `eps`, the scan is repeated at
//! decreasing `eps` (the ladder of [`ScanSettings::margin_ladder`]); the **margin** is the best
//! min `s det(D J)` along a verified witness path at the largest `eps` of the ladder where one
//! exists, and the [`Verdict`] is `cuspidal`, `non-cuspidal` or `undecided` (see
//! [`ScanReport::verdict`]). [`ScanReport::cuspidal`] still answers "is there an assembly-mode
//! change with margin >= the user's `eps`".

use super::cusps::{find_cusps, CuspSettings, CuspVerdict};
use crate::aspects::{self, AspectError, AspectMap, AspectSettings, Domain, Evidence, PathSettings};
use crate::ik::{self, IkSettings, Target};
use crate::kinematics::{self, det_j_gradient};
use crate::robot::{Robot, Task};
use rand::{Rng, SeedableRng};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Settings of a scan. Every field has a documented default.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct ScanSettings {
    /// Aspect-map settings (domain, eps, resolution, certified, ...). Default: the
    /// [`AspectSettings`] defaults (domain `limits`, eps 1e-3, 256 cells per joint).
    pub aspects: AspectSettings,
    /// Number of sampled poses. Default 2000.
    pub poses: usize,
    /// Fraction of the poses drawn next to a component boundary. Default 0.5.
    pub boundary_fraction: f64,
    /// Seed of every random choice. Default 1.
    pub seed: u64,
    /// Stop sampling after this many poses admitting a change have been found (0 = never;
    /// the fraction is then over the poses actually sampled). Default 0.
    pub stop_after: usize,
    /// Compute the cusp verdict for 3R robots. Default true.
    pub cusp_verdict: bool,
    /// Extra poses sampled around each cusp configuration (3R, when the cusp verdict is on).
    /// Default 40.
    pub cusp_samples: usize,
    /// Cusp-search settings.
    pub cusps: CuspSettings,
    /// IK settings.
    pub ik: IkSettings,
    /// Path settings for the witness.
    pub path: PathSettings,
    /// Refinement passes when the first map is inconclusive (0 = none). Default 3. See
    /// [`scan_robot`] for when a pass runs and what it changes.
    pub refine: usize,
    /// Witness candidates (pairs of IKS in one component) whose path is tried per pass.
    /// Default 20.
    pub witness_tries: usize,
    /// Smallest `eps` of the margin search, in the units of `aspects.eps` (m^3 for position
    /// tasks, dimensionless for pose tasks). When no verified witness exists at `aspects.eps`,
    /// the scan is repeated at `aspects.eps * margin_factor^k`, k = 1, 2, ..., down to this
    /// value (see [`ScanSettings::margin_ladder`]); `margin_eps_min >= aspects.eps` turns the
    /// search off. Default 1e-6.
    pub margin_eps_min: f64,
    /// Ratio between consecutive `eps` of the margin search, in (0, 1). Default 0.1 (one
    /// decade per step: 1e-3, 1e-4, 1e-5, 1e-6 from the default `eps`).
    pub margin_factor: f64,
    /// Verified witness paths compared for the margin in the pass that finds the first one
    /// (among the [`ScanSettings::witness_tries`] candidates): the margin is the best of their
    /// min `s det(D J)`. 1 = the first witness only. Default 3.
    pub margin_paths: usize,
}

impl Default for ScanSettings {
    fn default() -> Self {
        ScanSettings {
            aspects: AspectSettings::default(),
            poses: 2000,
            boundary_fraction: 0.5,
            seed: 1,
            stop_after: 0,
            cusp_verdict: true,
            cusp_samples: 40,
            cusps: CuspSettings::default(),
            ik: IkSettings::default(),
            path: PathSettings::default(),
            refine: 3,
            witness_tries: 20,
            margin_eps_min: 1e-6,
            margin_factor: 0.1,
            margin_paths: 3,
        }
    }
}

/// Largest accepted [`ScanSettings::poses`] and [`ScanSettings::cusp_samples`] (refinement passes
/// double them up to [`ScanSettings::refine`] times): bounds the sample memory.
pub const MAX_POSES: usize = 1_000_000;

/// Largest accepted [`ScanSettings::refine`] (each pass may double the cells and the poses).
pub const MAX_REFINE: usize = 6;

/// Largest number of `eps` values of the margin search ([`ScanSettings::margin_ladder`]): each
/// one may cost a whole scan.
pub const MAX_MARGIN_RUNGS: usize = 12;

/// Largest accepted [`ScanSettings::margin_paths`].
pub const MAX_MARGIN_PATHS: usize = 100;

impl ScanSettings {
    /// Check the scan's own fields (`poses` in 1..=[`MAX_POSES`], `cusp_samples <= MAX_POSES`,
    /// `refine <= MAX_REFINE`, `cusps.grid` in 1..=4096, positive cusp tolerances,
    /// `boundary_fraction` in [0, 1]); the aspect settings are checked when the map is built.
    /// Callers that write files (sweeps) call this first, so that a bad setting fails before
    /// anything is written.
    ///
    /// # Errors
    /// [`ScanError::Settings`] naming the field.
    pub fn validate(&self) -> Result<(), ScanError> {
        if self.poses == 0 || self.poses > MAX_POSES {
            return Err(ScanError::Settings(format!("poses must be in 1..={MAX_POSES}, got {}", self.poses)));
        }
        if !(1..=4096).contains(&self.cusps.grid) {
            return Err(ScanError::Settings(format!(
                "cusps.grid must be in 1..=4096, got {}",
                self.cusps.grid
            )));
        }
        let positive = |x: f64| x > 0.0 && x.is_finite();
        if !positive(self.cusps.tol) || !positive(self.cusps.tol_dedupe) {
            return Err(ScanError::Settings("cusps.tol and cusps.tol_dedupe must be finite and > 0".into()));
        }
        if self.refine > MAX_REFINE {
            return Err(ScanError::Settings(format!("refine must be <= {MAX_REFINE}, got {}", self.refine)));
        }
        if self.cusp_samples > MAX_POSES {
            return Err(ScanError::Settings(format!(
                "cusp_samples must be <= {MAX_POSES}, got {}",
                self.cusp_samples
            )));
        }
        if !(0.0..=1.0).contains(&self.boundary_fraction) {
            return Err(ScanError::Settings("boundary_fraction must be in [0, 1]".into()));
        }
        if !positive(self.margin_eps_min) {
            return Err(ScanError::Settings(format!(
                "margin_eps_min must be finite and > 0, got {}",
                self.margin_eps_min
            )));
        }
        if !(self.margin_factor > 0.0 && self.margin_factor < 1.0) {
            return Err(ScanError::Settings(format!(
                "margin_factor must be in (0, 1), got {}",
                self.margin_factor
            )));
        }
        if !(1..=MAX_MARGIN_PATHS).contains(&self.margin_paths) {
            return Err(ScanError::Settings(format!(
                "margin_paths must be in 1..={MAX_MARGIN_PATHS}, got {}",
                self.margin_paths
            )));
        }
        let eps = self.aspects.eps;
        if eps.is_finite() && eps > self.margin_eps_min {
            let rungs = 1.0 + (eps / self.margin_eps_min).ln() / (1.0 / self.margin_factor).ln();
            if rungs > MAX_MARGIN_RUNGS as f64 + 1e-6 {
                return Err(ScanError::Settings(format!(
                    "margin_factor {} and margin_eps_min {:e} give {} eps values from eps = {eps:e}, \
                     more than {MAX_MARGIN_RUNGS}",
                    self.margin_factor,
                    self.margin_eps_min,
                    rungs.floor()
                )));
            }
        }
        Ok(())
    }

    /// The `eps` values of the margin search, largest first: `aspects.eps`, then
    /// `aspects.eps * margin_factor^k` for k = 1, 2, ... while `>= margin_eps_min` (within a
    /// relative 1e-9, each rounded to 12 significant digits so that decades print as `1e-5`).
    /// Just `[aspects.eps]` when `aspects.eps <= margin_eps_min`.
    pub fn margin_ladder(&self) -> Vec<f64> {
        let mut v = vec![self.aspects.eps];
        let mut e = self.aspects.eps;
        while v.len() < MAX_MARGIN_RUNGS {
            e *= self.margin_factor;
            if !(e >= self.margin_eps_min * (1.0 - 1e-9)) {
                break;
            }
            v.push(format!("{e:.11e}").parse().unwrap_or(e));
        }
        v
    }
}

/// A verified nonsingular assembly-mode change.
#[derive(Clone, Debug, Serialize)]
pub struct Witness {
    /// The sampled configuration whose pose was used.
    pub sample: Vec<f64>,
    /// Tool position (m).
    pub position: [f64; 3],
    /// Tool roll-pitch-yaw (rad), pose tasks.
    pub rpy: Option<[f64; 3]>,
    /// First IKS.
    pub q_a: Vec<f64>,
    /// Second IKS, same component.
    pub q_b: Vec<f64>,
    /// Their component.
    pub component: u32,
    /// The verified path (waypoints, rad).
    pub path: Vec<Vec<f64>>,
    /// Path length (rad, Euclidean in joint space).
    pub path_length: f64,
    /// Minimum `s det(D J)` (`s` the sign at `q_a`; units of eps) over the dense re-check
    /// samples along the path (spacing [`PathSettings::check_step`]). Between samples the
    /// re-check verifies `s det(D J) >= eps` of the map the path was found in (the margin
    /// search's [`ScanReport::margin_eps`] for the margin witness).
    pub min_mu: f64,
}

/// The verdict of the margin search (`eps -> 0`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Verdict {
    /// A verified witness exists at some `eps` of the ladder: the robot is cuspidal, with
    /// [`ScanReport::margin`].
    Cuspidal,
    /// No verified witness down to the smallest `eps` tried, and (3R robots) no cusp point.
    NonCuspidal,
    /// No verified witness down to the smallest `eps` tried, but the cusp verdict finds cusp
    /// points (cuspidal for a generic 3R robot): [`ScanReport::verdict_reason`] says why.
    Undecided,
}

impl std::fmt::Display for Verdict {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Verdict::Cuspidal => "cuspidal",
            Verdict::NonCuspidal => "non-cuspidal",
            Verdict::Undecided => "undecided",
        })
    }
}

/// Result of a scan.
#[derive(Clone, Debug, Serialize)]
pub struct ScanReport {
    /// Robot name.
    pub robot: String,
    /// Domain of the map.
    pub domain: Domain,
    /// Threshold on mu.
    pub eps: f64,
    /// Evidence the map verdict rests on (grid, certified, roadmap).
    pub mode: Evidence,
    /// Some sampled pose has two IKS in one component, joined by a verified path, at the
    /// user's `eps`: an assembly-mode change with margin >= `eps` exists. See [`Self::verdict`]
    /// for the answer as `eps -> 0`.
    pub cuspidal: bool,
    /// Verdict of the margin search: `cuspidal` when a verified witness exists at some `eps`
    /// of [`Self::margin_eps_tried`], `non-cuspidal` when none exists down to the smallest and
    /// (3R) the cusp search finds no cusp point, `undecided` when none exists but cusp points
    /// do. Never `non-cuspidal` against cusp points.
    pub verdict: Verdict,
    /// Why the verdict (which `eps` gave the witness, or what is missing).
    pub verdict_reason: String,
    /// Cuspidality margin: the best min `s det(D J)` along a verified witness path (units of
    /// eps: m^3 for position tasks, dimensionless for pose tasks), found at the largest `eps`
    /// of the ladder where a witness exists. A verified lower bound of the largest `eps` at
    /// which an assembly-mode change exists (`>= margin_eps`). `None` when no witness exists
    /// at any `eps` tried.
    pub margin: Option<f64>,
    /// The `eps` of the map in which the margin's witness was found (units of eps).
    pub margin_eps: Option<f64>,
    /// The `eps` values searched, largest first (the user's `eps` first; the search stops at
    /// the first with a witness).
    pub margin_eps_tried: Vec<f64>,
    /// The witness whose path gives the margin (min `s det(D J)` along it = `margin`).
    pub margin_witness: Option<Witness>,
    /// The witness, when cuspidal.
    pub witness: Option<Witness>,
    /// Poses sampled.
    pub poses: usize,
    /// Poses with at least two IKS in one component.
    pub poses_with_change: usize,
    /// `poses_with_change / poses`.
    pub change_fraction: f64,
    /// Largest number of IKS of one sampled pose sharing one component.
    pub max_iks_per_aspect: usize,
    /// Largest number of distinct IKS (mod 2 pi) of a sampled pose.
    pub max_iks: usize,
    /// Components with sign +1.
    pub components_pos: usize,
    /// Components with sign -1.
    pub components_neg: usize,
    /// Histogram: poses by number of distinct IKS (index = count).
    pub iks_histogram: Vec<usize>,
    /// The cusp verdict (3R robots).
    pub cusp: Option<CuspVerdict>,
    /// Map verdict and cusp verdict disagree (3R, generic robots only).
    pub disagreement: Option<bool>,
    /// Refinement passes run after the first map (see [`ScanSettings::refine`]).
    pub refinements: usize,
    /// Grid cells per relevant joint of the map the verdict comes from.
    pub resolution: Vec<usize>,
    /// Witness candidates whose path failed its dense re-check before the first verified one,
    /// over all passes at the user's `eps` (a grid "leak": the coarse map joined two regions
    /// that a singularity separates).
    pub rejected_candidates: usize,
    /// Wall time (s).
    pub seconds: f64,
    /// Notes (e.g. witness candidates whose path failed its re-check).
    pub notes: Vec<String>,
}

/// Errors of a scan.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ScanError {
    /// The aspect map could not be built.
    /// (Not a `source`: the message already holds the cause, and `{:#}` would repeat it.)
    #[error("aspect map: {0}")]
    Aspects(AspectError),
    /// Bad settings.
    #[error("scan settings: {0}")]
    Settings(String),
}

impl From<AspectError> for ScanError {
    fn from(e: AspectError) -> Self {
        ScanError::Aspects(e)
    }
}

/// Draw one configuration uniformly in the domain.
fn uniform(robot: &Robot, domain: Domain, rng: &mut impl Rng) -> Vec<f64> {
    (0..robot.dof())
        .map(|i| {
            let (lo, hi) = match domain {
                Domain::Torus => (-std::f64::consts::PI, std::f64::consts::PI),
                Domain::Limits => robot.sampling_range(i),
            };
            rng.random_range(lo..hi)
        })
        .collect()
}

/// Move `q` onto `det J = 0` by Newton along the gradient, then step off by a random signed
/// offset of 1e-3 .. 0.05 rad along the gradient: a configuration next to a boundary.
fn near_boundary(robot: &Robot, mut q: Vec<f64>, rng: &mut impl Rng) -> Option<Vec<f64>> {
    for _ in 0..30 {
        let (d, g) = det_j_gradient(robot, &q);
        let gn2: f64 = g.iter().take(robot.dof()).map(|x| x * x).sum();
        if gn2 < 1e-24 {
            return None;
        }
        let step = d / gn2;
        let mut big = 0.0f64;
        for i in 0..robot.dof() {
            q[i] -= step * g[i];
            big = big.max((step * g[i]).abs());
        }
        if big > 1.0 {
            return None;
        }
        if d.abs() < 1e-12 {
            break;
        }
    }
    let (_, g) = det_j_gradient(robot, &q);
    let gn = g.iter().take(robot.dof()).map(|x| x * x).sum::<f64>().sqrt();
    let off = rng.random_range(1e-3..0.05) * if rng.random_bool(0.5) { 1.0 } else { -1.0 };
    for i in 0..robot.dof() {
        q[i] += off * g[i] / gn;
    }
    Some(q)
}

/// Per-pose outcome in one map.
struct PoseOutcome {
    sample: Vec<f64>,
    distinct: usize,
    max_share: usize,
    pair: Option<(Vec<f64>, Vec<f64>, u32)>,
}

/// The IK of one sampled pose, independent of the map (and so of `eps`): the margin search
/// locates the same solutions in the map of every `eps` it tries.
struct SolvedPose {
    sample: Vec<f64>,
    /// Distinct IKS (mod 2 pi).
    distinct: usize,
    /// The IKS, with their copies inside the limits in the `limits` domain.
    all: Vec<ik::IkSolution>,
}

fn solve_pose(
    robot: &Robot,
    domain: Domain,
    sample: Vec<f64>,
    settings: &ScanSettings,
) -> Option<SolvedPose> {
    let t = kinematics::fk(robot, &sample);
    let target = match robot.task {
        Task::Position => Target::Position(t.pos),
        Task::Pose => Target::Pose(t),
    };
    let (distinct, all) = solve_target(robot, domain, &target, settings)?;
    Some(SolvedPose { sample, distinct, all })
}

/// All IKS of one target: (distinct IKS, the IKS with their copies inside the limits in the
/// `limits` domain).
fn solve_target(
    robot: &Robot,
    domain: Domain,
    target: &Target,
    settings: &ScanSettings,
) -> Option<(usize, Vec<ik::IkSolution>)> {
    let res = ik::solve(robot, target, &settings.ik).ok()?;
    let distinct = res.solutions.len();
    let all = match domain {
        Domain::Torus => res.solutions,
        Domain::Limits => ik::with_copies(robot, &res.solutions),
    };
    Some((distinct, all))
}

/// Every IKS located in `map`: (largest number of distinct IKS in one component, a pair of
/// distinct IKS in one component if any).
fn share_components(
    map: &dyn AspectMap,
    all: &[ik::IkSolution],
) -> (usize, Option<(Vec<f64>, Vec<f64>, u32)>) {
    // Ordered by component id: the pair (and so the witness) does not depend on hashing.
    let mut by_comp: BTreeMap<u32, Vec<usize>> = BTreeMap::new();
    for (k, s) in all.iter().enumerate() {
        if let Ok(loc) = map.locate(&s.q) {
            if let Some(c) = loc.component() {
                by_comp.entry(c).or_default().push(k);
            }
        }
    }
    let mut max_share = 0;
    let mut pair = None;
    for (c, ks) in &by_comp {
        // Count distinct IKS (mod 2 pi) in the component: copies of one IKS do not count twice.
        let mut bases: Vec<usize> = ks.iter().map(|&k| all[k].copies_of.unwrap_or(k)).collect();
        bases.sort_unstable();
        bases.dedup();
        if bases.len() > max_share {
            max_share = bases.len();
        }
        if bases.len() >= 2 && pair.is_none() {
            // Two IKS that are different solutions (not 2 pi copies of one).
            let a = ks[0];
            let base_a = all[a].copies_of.unwrap_or(a);
            if let Some(&b) = ks.iter().find(|&&k| all[k].copies_of.unwrap_or(k) != base_a) {
                pair = Some((all[a].q.clone(), all[b].q.clone(), *c));
            }
        }
    }
    (max_share, pair)
}

/// IK of one target, every IKS located in `map`: (distinct IKS, largest number of distinct IKS
/// in one component, a pair of distinct IKS in one component if any).
pub(crate) fn analyse_target(
    robot: &Robot,
    map: &dyn AspectMap,
    target: &Target,
    settings: &ScanSettings,
) -> Option<(usize, usize, Option<(Vec<f64>, Vec<f64>, u32)>)> {
    let (distinct, all) = solve_target(robot, map.domain(), target, settings)?;
    let (max_share, pair) = share_components(map, &all);
    Some((distinct, max_share, pair))
}

/// A planar slice of the task space for the scan picture: `n x n` positions in the plane through
/// `centre` spanned by the world x and z axes (`half` m either side), at `centre`'s orientation
/// for pose tasks. Returns, per pixel (row-major, row 0 at the lowest z), the number of distinct
/// IKS and the largest number of them sharing one component of `map`.
pub fn task_slice(
    robot: &Robot,
    map: &dyn AspectMap,
    centre: &crate::math::Frame,
    half: f64,
    n: usize,
    settings: &ScanSettings,
) -> (Vec<u16>, Vec<u16>) {
    let px: Vec<(u16, u16)> = (0..n * n)
        .into_par_iter()
        .map(|k| {
            let (iy, ix) = (k / n, k % n);
            let mut f = *centre;
            f.pos.x += -half + 2.0 * half * (ix as f64 + 0.5) / n as f64;
            f.pos.z += -half + 2.0 * half * (iy as f64 + 0.5) / n as f64;
            let target = match robot.task {
                Task::Position => Target::Position(f.pos),
                Task::Pose => Target::Pose(f),
            };
            analyse_target(robot, map, &target, settings)
                .map(|(d, m, _)| (d as u16, m as u16))
                .unwrap_or((0, 0))
        })
        .collect();
    px.into_iter().unzip()
}

/// Draw the pose-sampling configurations of one pass: `poses` configurations (the first
/// `boundary_fraction` of them next to a `det J = 0` boundary), then `cusp_samples` around each
/// cusp configuration. `pass` changes the seeds so that a refinement pass adds new samples.
fn draw_samples(
    robot: &Robot,
    domain: Domain,
    settings: &ScanSettings,
    cusp: Option<&CuspVerdict>,
    poses: usize,
    cusp_samples: usize,
    pass: u64,
) -> Vec<Vec<f64>> {
    let n_boundary = (poses as f64 * settings.boundary_fraction).round() as usize;
    let base = settings.seed.wrapping_add(pass.wrapping_mul(0x5851_F42D_4C95_7F2D));
    // Deterministic per index (a seed per sample): results do not depend on the thread count.
    let mut samples: Vec<Vec<f64>> = (0..poses)
        .map(|k| {
            let mut rng =
                rand_chacha::ChaCha8Rng::seed_from_u64(base.wrapping_mul(0x9E37_79B9).wrapping_add(k as u64));
            let q = uniform(robot, domain, &mut rng);
            if k < n_boundary {
                near_boundary(robot, q.clone(), &mut rng).unwrap_or(q)
            } else {
                q
            }
        })
        .collect();
    // For 3R robots, also sample around the cusp configurations: the regions where IKS share
    // an aspect are thinnest there. (The verdict still rests on the map and a verified path.)
    if let Some(c) = cusp {
        for (k, cq) in c.cusps.iter().enumerate() {
            for m in 0..cusp_samples {
                let mut rng =
                    rand_chacha::ChaCha8Rng::seed_from_u64(base ^ (0xC05F_0000 + (k * 100_000 + m) as u64));
                let r = 10f64.powf(rng.random_range(-3.5..-1.0));
                let a = rng.random_range(0.0..std::f64::consts::TAU);
                samples.push(vec![rng.random_range(-3.0..3.0), cq[0] + r * a.cos(), cq[1] + r * a.sin()]);
            }
        }
    }
    samples
}

/// Outcome of one pass (one map, one set of samples).
struct Pass {
    outcomes: Vec<PoseOutcome>,
    /// The first candidate whose path passed the re-check.
    witness: Option<Witness>,
    /// The verified witness with the largest min `s det(D J)` among the first
    /// [`ScanSettings::margin_paths`] verified ones.
    best: Option<Witness>,
    /// Candidates rejected before the first verified one.
    rejected: usize,
    notes: Vec<String>,
}

fn run_pass(robot: &Robot, map: &dyn AspectMap, solved: &[SolvedPose], settings: &ScanSettings) -> Pass {
    let outcomes: Vec<PoseOutcome> = solved
        .par_iter()
        .map(|s| {
            let (max_share, pair) = share_components(map, &s.all);
            PoseOutcome { sample: s.sample.clone(), distinct: s.distinct, max_share, pair }
        })
        .collect();
    // Witness: the first candidate pair whose path passes the dense re-check; then up to
    // `margin_paths - 1` more verified candidates for the margin.
    let mut witness: Option<Witness> = None;
    let mut best: Option<Witness> = None;
    let mut verified = 0;
    let mut rejected = 0;
    let mut notes = Vec::new();
    for o in outcomes.iter().filter(|o| o.pair.is_some()).take(settings.witness_tries.max(1)) {
        let (qa, qb, c) = o.pair.clone().unwrap();
        match map.path(&qa, &qb, &settings.path) {
            Ok(p) if p.connected() => {
                let t = kinematics::fk(robot, &o.sample);
                let w = Witness {
                    sample: o.sample.clone(),
                    position: [t.pos.x, t.pos.y, t.pos.z],
                    rpy: (robot.task == Task::Pose).then(|| t.rpy()),
                    q_a: qa,
                    q_b: qb,
                    component: c,
                    path: p.waypoints.clone(),
                    path_length: p.length,
                    min_mu: p.min_mu,
                };
                if best.as_ref().is_none_or(|b| w.min_mu > b.min_mu) {
                    best = Some(w.clone());
                }
                if witness.is_none() {
                    witness = Some(w);
                }
                verified += 1;
                if verified >= settings.margin_paths {
                    break;
                }
            }
            Ok(p) if witness.is_none() => {
                rejected += 1;
                if rejected <= 3 {
                    notes.push(format!("witness candidate rejected: {}", p.reason));
                }
            }
            Err(e) if witness.is_none() => {
                rejected += 1;
                if rejected <= 3 {
                    notes.push(format!("witness candidate rejected: {e}"));
                }
            }
            _ => {}
        }
    }
    Pass { outcomes, witness, best, rejected, notes }
}

/// The scan at one `eps`: the passes of [`scan_robot`]'s refinement, ending with the map and
/// the pass the verdict comes from.
struct Rung {
    map: aspects::Aspects,
    pass: Pass,
    refinements: usize,
    rejected: usize,
    notes: Vec<String>,
}

/// Inputs shared by every `eps` of one scan.
struct ScanContext<'a> {
    robot: &'a Robot,
    settings: &'a ScanSettings,
    cusp: Option<&'a CuspVerdict>,
    cusp_says: Option<bool>,
    collision: Option<std::sync::Arc<crate::collision::CollisionModel>>,
}

/// The IK of the samples of pass `k`, solved once and reused at every `eps` (the samples do
/// not depend on `eps`).
type SolvedCache = Vec<Option<Vec<SolvedPose>>>;

fn scan_at(ctx: &ScanContext, eps: f64, cache: &mut SolvedCache, label: &str) -> Result<Rung, ScanError> {
    let settings = ctx.settings;
    let mut aspects_settings = AspectSettings { eps, ..settings.aspects.clone() };
    let (mut poses, mut cusp_samples) = (settings.poses, settings.cusp_samples);
    let mut notes = Vec::new();
    let mut rejected = 0;
    let mut refinements = 0;
    loop {
        let map = aspects::build_with_collision(ctx.robot, &aspects_settings, ctx.collision.clone())?;
        if cache.len() <= refinements {
            cache.resize_with(refinements + 1, || None);
        }
        let solved = cache[refinements].get_or_insert_with(|| {
            let samples = draw_samples(
                ctx.robot,
                map.domain(),
                settings,
                ctx.cusp,
                poses,
                cusp_samples,
                refinements as u64,
            );
            samples.into_par_iter().filter_map(|q| solve_pose(ctx.robot, map.domain(), q, settings)).collect()
        });
        let pass = run_pass(ctx.robot, map.as_map(), solved, settings);
        rejected += pass.rejected;
        let leak = pass.rejected > 0;
        let again = pass.witness.is_none() && (leak || ctx.cusp_says == Some(true));
        if !again || refinements >= settings.refine {
            return Ok(Rung { map, pass, refinements, rejected, notes });
        }
        refinements += 1;
        let k = crate::kinematics::relevant_joints(ctx.robot).iter().filter(|&&r| r).count();
        let res: Vec<usize> =
            aspects_settings.resolved_resolution(k).iter().map(|r| (r * 2).min(4096)).collect();
        if leak && !aspects_settings.certified {
            aspects_settings.certified = true;
            notes.push(format!("{label}pass {refinements}: leak, certified map"));
        } else if leak {
            aspects_settings.resolution = res;
            notes.push(format!(
                "{label}pass {refinements}: leak, certified map at {:?}",
                aspects_settings.resolution
            ));
        } else {
            aspects_settings.resolution = res;
            poses *= 2;
            cusp_samples *= 2;
            notes.push(format!(
                "{label}pass {refinements}: no witness, {:?} cells and {poses} poses",
                aspects_settings.resolution
            ));
        }
    }
}

/// Scan one robot.
///
/// # Refinement
/// A pass builds the map, samples poses, and tries to verify a witness. When a pass ends
/// without a witness and either (a) some candidate pair's path failed its dense re-check (the
/// grid joined regions a singularity separates: a "leak"), or (b) the robot is a generic 3R
/// whose cusp verdict says cuspidal, another pass runs (at most [`ScanSettings::refine`]):
/// after a leak, the same grid in certified mode (no leaks: a certified component is a proof),
/// or twice the resolution if already certified; otherwise twice the resolution and twice the
/// poses and cusp samples (new seeds). The map verdict stays independent of the cusp verdict
/// in what it asserts: "cuspidal" always rests on a verified path in the final map; the cusp
/// verdict only decides whether more effort is spent. The report's statistics are those of
/// the last pass at the user's `eps`. When the map finds a witness and the cusp search found
/// no cusp, the cusp search is repeated on a grid twice as fine.
///
/// # Margin
/// When no witness exists at the user's `eps`, the same passes (same samples, whose IK is
/// solved once) run at each smaller `eps` of [`ScanSettings::margin_ladder`] until one gives a
/// witness. The margin is the best min `s det(D J)` of the verified paths of that pass (up to
/// [`ScanSettings::margin_paths`] of them); at the user's `eps` it is at least `eps`, and
/// the verdict follows [`ScanReport::verdict`].
pub fn scan_robot(robot: &Robot, settings: &ScanSettings) -> Result<ScanReport, ScanError> {
    scan_robot_with(robot, settings, None)
}

/// [`scan_robot`] with collision bodies: the aspect map is the collision-checked roadmap of
/// [`aspects::build_with_collision`], so IKS are counted per collision-free component.
pub fn scan_robot_with(
    robot: &Robot,
    settings: &ScanSettings,
    collision: Option<std::sync::Arc<crate::collision::CollisionModel>>,
) -> Result<ScanReport, ScanError> {
    let t0 = std::time::Instant::now();
    settings.validate()?;
    let mut cusp = if settings.cusp_verdict && robot.task == Task::Position {
        find_cusps(robot, &settings.cusps)
    } else {
        None
    };
    let cusp_says = cusp.as_ref().filter(|c| c.genericity.is_generic()).map(|c| c.cuspidal);
    let ladder = settings.margin_ladder();
    let ctx = ScanContext { robot, settings, cusp: cusp.as_ref(), cusp_says, collision };
    let mut cache: SolvedCache = Vec::new();
    let Rung { map, pass, refinements, rejected, mut notes } = scan_at(&ctx, ladder[0], &mut cache, "")?;
    let Pass { outcomes, witness, best, notes: pass_notes, .. } = pass;
    notes.extend(pass_notes);
    let comps = map.components();
    let components_pos = comps.iter().filter(|c| c.sign > 0).count();
    let components_neg = comps.iter().filter(|c| c.sign < 0).count();
    let (domain, mode, resolution) = (map.domain(), map.evidence(), map.stats().resolution);
    drop(map);
    let mut hist = vec![0usize; 17];
    let mut with_change = 0;
    let mut max_share = 0;
    let mut max_iks = 0;
    for o in &outcomes {
        let d = o.distinct.min(16);
        hist[d] += 1;
        max_iks = max_iks.max(o.distinct);
        max_share = max_share.max(o.max_share);
        if o.pair.is_some() {
            with_change += 1;
        }
    }
    while hist.len() > 1 && *hist.last().unwrap() == 0 {
        hist.pop();
    }
    let cuspidal = witness.is_some();
    // The margin search: smaller eps until a witness is verified.
    let mut margin_witness = best.map(|w| (ladder[0], w));
    let mut tried = vec![ladder[0]];
    for &eps in &ladder[1..] {
        if margin_witness.is_some() {
            break;
        }
        tried.push(eps);
        let rung = scan_at(&ctx, eps, &mut cache, &format!("eps {eps:e}, "))?;
        notes.extend(rung.notes);
        if let Some(w) = rung.pass.best {
            notes.push(format!(
                "margin search: verified witness at eps {eps:e} ({} refinement(s))",
                rung.refinements
            ));
            margin_witness = Some((eps, w));
        }
    }
    if margin_witness.is_some() && cusp.as_ref().is_some_and(|c| !c.cuspidal) {
        let finer =
            CuspSettings { grid: settings.cusps.grid * 2, exhaustive: true, ..settings.cusps.clone() };
        if let Some(c) = find_cusps(robot, &finer) {
            if c.cuspidal {
                notes.push(format!("cusp search repeated on a {}^2 grid", finer.grid));
            }
            cusp = Some(c);
        }
    }
    let smallest = *tried.last().unwrap();
    let (verdict, verdict_reason) = match (&margin_witness, cusp.as_ref()) {
        (Some((e, w)), _) => (
            Verdict::Cuspidal,
            format!("verified witness at eps {e:e}, min s det(D J) {:.3e} along its path", w.min_mu),
        ),
        (None, Some(c)) if c.cuspidal => (
            Verdict::Undecided,
            format!(
                "the cusp verdict finds {} cusp point(s){} but no verified witness exists down to eps {smallest:e}",
                c.cusps.len(),
                if c.genericity.is_generic() { "" } else { " (non-generic robot)" }
            ),
        ),
        (None, Some(_)) => (
            Verdict::NonCuspidal,
            format!("no verified witness down to eps {smallest:e} and no cusp point"),
        ),
        (None, None) if robot.task == Task::Position && robot.dof() == 3 => (
            Verdict::NonCuspidal,
            format!("no verified witness down to eps {smallest:e} (cusp verdict not computed)"),
        ),
        (None, None) => (Verdict::NonCuspidal, format!("no verified witness down to eps {smallest:e}")),
    };
    let disagreement = cusp.as_ref().filter(|c| c.genericity.is_generic()).map(|c| c.cuspidal != cuspidal);
    let poses = outcomes.len();
    Ok(ScanReport {
        robot: robot.name.clone(),
        domain,
        eps: settings.aspects.eps,
        mode,
        cuspidal,
        verdict,
        verdict_reason,
        margin: margin_witness.as_ref().map(|(_, w)| w.min_mu),
        margin_eps: margin_witness.as_ref().map(|(e, _)| *e),
        margin_eps_tried: tried,
        margin_witness: margin_witness.map(|(_, w)| w),
        witness,
        poses,
        poses_with_change: with_change,
        change_fraction: if poses > 0 { with_change as f64 / poses as f64 } else { 0.0 },
        max_iks_per_aspect: max_share,
        max_iks,
        components_pos,
        components_neg,
        iks_histogram: hist,
        cusp,
        disagreement,
        refinements,
        resolution,
        rejected_candidates: rejected,
        seconds: t0.elapsed().as_secs_f64(),
        notes,
    })
}

/// The time-optimal assembly-mode change of a witness: the OCP of [`crate::ocp`] from
/// [`Witness::q_a`] to the end of [`Witness::path`] (that is `q_b`, or `q_b + 2 pi K` when the
/// torus path unwraps a joint; the same pose either way), seeded with the witness's verified
/// path, with `s.eps` replaced by the scan's `eps` (the threshold the path was verified at).
/// With `collision`, the OCP carries the signed-distance rows of the model and `optimal` also
/// requires the collision check at the verification substeps.
///
/// # Errors
/// [`crate::ocp::OcpError`] for invalid settings, or when an end of the path lies outside the
/// joint limits (possible only in the torus domain for a robot with finite limits).
pub fn plan_witness(
    robot: &Robot,
    w: &Witness,
    eps: f64,
    s: &crate::ocp::OcpSettings,
    collision: Option<&crate::collision::CollisionModel>,
) -> Result<crate::ocp::OcpResult, crate::ocp::OcpError> {
    let s = crate::ocp::OcpSettings { eps, ..s.clone() };
    let qt = w.path.last().cloned().unwrap_or_else(|| w.q_b.clone());
    crate::ocp::solve_pair_with_collision(
        robot,
        &w.q_a,
        &qt,
        crate::ocp::Connection::Path(&w.path),
        &s,
        collision,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Out-of-range settings are refused with the field named, before any allocation (a huge
    /// `poses` or `cusps.grid` used to abort with a capacity overflow / failed allocation).
    #[test]
    fn validate_names_out_of_range_fields() {
        let ok = ScanSettings::default();
        assert!(ok.validate().is_ok());
        let cases: [(ScanSettings, &str); 6] = [
            (ScanSettings { poses: 0, ..ok.clone() }, "poses"),
            (ScanSettings { poses: usize::MAX, ..ok.clone() }, "poses"),
            (ScanSettings { cusp_samples: MAX_POSES + 1, ..ok.clone() }, "cusp_samples"),
            (ScanSettings { refine: MAX_REFINE + 1, ..ok.clone() }, "refine"),
            (ScanSettings { boundary_fraction: f64::NAN, ..ok.clone() }, "boundary_fraction"),
            (
                ScanSettings {
                    cusps: CuspSettings { grid: 1 << 40, ..CuspSettings::default() },
                    ..ok.clone()
                },
                "cusps.grid",
            ),
        ];
        for (s, field) in cases {
            let e = s.validate().unwrap_err().to_string();
            assert!(e.contains(field), "`{e}` does not name `{field}`");
        }
    }

    /// The margin-search settings: refused out of range with the field named (a factor of 1
    /// or a ladder of millions of eps values would never end), loaded from TOML, and the
    /// ladder goes by decades from the user's eps down to `margin_eps_min`.
    #[test]
    fn margin_settings_validate_load_and_ladder() {
        let ok = ScanSettings::default();
        assert_eq!(ok.margin_ladder(), [1e-3, 1e-4, 1e-5, 1e-6]);
        let cases: [(ScanSettings, &str); 7] = [
            (ScanSettings { margin_factor: 1.0, ..ok.clone() }, "margin_factor"),
            (ScanSettings { margin_factor: 0.0, ..ok.clone() }, "margin_factor"),
            (ScanSettings { margin_factor: f64::NAN, ..ok.clone() }, "margin_factor"),
            (ScanSettings { margin_factor: 0.999, ..ok.clone() }, "margin_factor"),
            (ScanSettings { margin_eps_min: 0.0, ..ok.clone() }, "margin_eps_min"),
            (ScanSettings { margin_eps_min: f64::INFINITY, ..ok.clone() }, "margin_eps_min"),
            (ScanSettings { margin_paths: 0, ..ok.clone() }, "margin_paths"),
        ];
        for (s, field) in cases {
            let e = s.validate().unwrap_err().to_string();
            assert!(e.contains(field), "`{e}` does not name `{field}`");
        }
        let s: ScanSettings =
            toml::from_str("margin_eps_min = 1e-5\nmargin_factor = 0.5\n[aspects]\neps = 1e-4\n").unwrap();
        assert!(s.validate().is_ok());
        assert_eq!(s.margin_ladder(), [1e-4, 5e-5, 2.5e-5, 1.25e-5]);
        // Off: the user's eps alone (also for eps = 0).
        let off = ScanSettings { margin_eps_min: 1e-3, ..ok.clone() };
        assert_eq!(off.margin_ladder(), [1e-3]);
        let mut zero = ok.clone();
        zero.aspects.eps = 0.0;
        assert_eq!(zero.margin_ladder(), [0.0]);
        assert!(toml::from_str::<ScanSettings>("margin_eps = 1e-5\n").is_err(), "unknown field accepted");
    }
    use crate::kinematics::scaled_det;
    use crate::robot::bundled;

    fn settings(domain: Domain, poses: usize) -> ScanSettings {
        let mut s = ScanSettings::default();
        s.aspects.domain = domain;
        s.aspects.resolution = vec![256];
        s.poses = poses;
        s
    }

    #[test]
    fn paper_3r_robots_are_cuspidal_with_verified_witnesses() {
        for name in ["orth3r", "nonorth3r"] {
            let r = bundled(name).unwrap();
            let rep = scan_robot(&r, &settings(Domain::Torus, 60)).unwrap();
            assert!(rep.cuspidal, "{name}: {:?}", rep.notes);
            assert_eq!(rep.disagreement, Some(false), "{name}: map and cusp verdicts disagree");
            let w = rep.witness.as_ref().unwrap();
            assert!(w.min_mu >= rep.eps, "{name}: witness path min mu {} < eps", w.min_mu);
            // The two IKS reach the same tool point and are different solutions.
            let pa = kinematics::fk(&r, &w.q_a).pos;
            let pb = kinematics::fk(&r, &w.q_b).pos;
            assert!((pa - pb).norm() < 1e-9);
            assert!(crate::math::torus_distance(&w.q_a, &w.q_b) > 1e-3);
            // Both ends have the same det J sign, and every waypoint keeps it.
            let s = scaled_det(&r, &w.q_a).signum();
            for q in &w.path {
                assert!(s * scaled_det(&r, q) >= rep.eps * 0.999, "{name}: waypoint leaves the aspect");
            }
            assert!(rep.max_iks_per_aspect >= 2 && rep.max_iks == 4, "{name}: {rep:?}");
        }
    }

    /// The witness's assembly-mode change as a time-optimal OCP (orth3r inside its limits, 60
    /// poses, seed 1): `optimal`, verified, from q_a to the path's end (q_b: the limits domain
    /// never shifts the end), at the scan's eps, keeping the det J sign.
    #[test]
    fn witness_plan_is_optimal_and_keeps_the_aspect() {
        let r = bundled("orth3r").unwrap();
        let rep = scan_robot(&r, &settings(Domain::Limits, 60)).unwrap();
        let w = rep.witness.as_ref().expect("orth3r is cuspidal");
        let s = crate::ocp::OcpSettings { eps: 0.5, ..Default::default() };
        let res = plan_witness(&r, w, rep.eps, &s, None).unwrap();
        assert_eq!(res.status, crate::ocp::OcpStatus::Optimal, "{:?} {:?}", res.violated, res.verification);
        let v = res.verification.as_ref().unwrap();
        assert!(v.passed && v.sign_kept, "{v:?}");
        assert!(v.min_mu >= rep.eps * (1.0 - s.verify_tol_eps), "min mu {}", v.min_mu);
        let traj = res.trajectory.as_ref().unwrap();
        let end = traj.nodes.last().unwrap();
        assert!(end.iter().zip(&w.q_b).all(|(a, b)| (a - b).abs() < 1e-6), "{end:?} vs {:?}", w.q_b);
        assert!(traj.q0.iter().zip(&w.q_a).all(|(a, b)| (a - b).abs() < 1e-12));
    }

    /// Issue 13.3: the default settings work for every bundled robot from Rust (the automatic
    /// grid resolution: 256 cells per axis for the 3R robots, 24 for the 6R arms), and a scan
    /// with `ScanSettings::default()` finds the CRX-10iA/L cuspidal.
    #[test]
    fn default_settings_work_for_every_bundled_robot() {
        for name in crate::robot::bundled_names() {
            let r = crate::robot::bundled(name).unwrap();
            let map = crate::aspects::build(&r, &AspectSettings::default()).unwrap();
            let k = crate::kinematics::relevant_joints(&r).iter().filter(|&&x| x).count();
            let want = vec![if k <= 3 { 256 } else { 24 }; k];
            assert_eq!(map.stats().resolution, want, "{name}");
        }
        let crx = crate::robot::bundled("crx10ial").unwrap();
        let rep = scan_robot(&crx, &ScanSettings::default()).unwrap();
        assert!(rep.cuspidal && rep.witness.is_some(), "{:?}", rep.notes);
    }
}
