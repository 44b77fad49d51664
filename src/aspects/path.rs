//! Paths inside a component: A*, shortcutting, lifting to all joints, dense re-check.
//!
//! 1. A* over the map's graph from the node `qa` is joined to, to the node of `qb`
//!    (edge cost and heuristic: Euclidean distance in the map coordinates, periodic axes by
//!    their shortest difference).
//! 2. The node sequence is *lifted*: periodic coordinates are unwrapped along the path, so the
//!    path is continuous in joint space; the end is `qb + 2 pi K` with `K` reported in
//!    [`PathResult::end_shift`] (always 0 for joints with limits). Joints that are not map
//!    axes are interpolated linearly (by arc length of the map coordinates) from `qa` to `qb`;
//!    inside the limits box this stays inside the limits.
//! 3. Shortcutting by bisection: a stretch is replaced by its chord when the chord passes the
//!    segment check; otherwise it is split in the middle. A single graph edge that fails its
//!    check is forbidden and A* runs again (at most `max_replans` times).
//! 4. The final polyline is re-checked segment by segment ([`SegmentChecker`]): samples at
//!    most `check_step` apart, each with `s det(D J) >= eps`, and, when the robot has a
//!    [`DetBound`], a proof that `s det(D J) >= eps` holds *between* the samples too.
//!    A path whose re-check fails is never returned as connected.

use super::certified::DetBound;
use super::unionfind::NONE;
use super::{AspectError, Domain, Evidence, Location};
use crate::collision::CollisionModel;
use crate::kinematics;
use crate::math::wrap_to_pi;
use crate::robot::{Robot, MAX_JOINTS};
use serde::{Deserialize, Serialize};
use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashSet};
use std::f64::consts::PI;

/// Settings of path queries.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct PathSettings {
    /// Largest spacing of the re-check samples along a segment (rad, Euclidean norm over all
    /// joints). Default 0.01.
    pub check_step: f64,
    /// Smallest subinterval (rad) the proof between samples subdivides to before it gives up
    /// (the segment then counts as sampled, not proven). Default 1e-5.
    pub min_step: f64,
    /// Re-runs of A* after a graph edge failed its check. Default 20.
    pub max_replans: usize,
    /// Shortcut the A* path. Default true.
    pub shortcut: bool,
}

impl Default for PathSettings {
    fn default() -> Self {
        PathSettings { check_step: 0.01, min_step: 1e-5, max_replans: 20, shortcut: true }
    }
}

impl PathSettings {
    /// Check the settings.
    pub fn validate(&self) -> Result<(), AspectError> {
        if !(self.check_step.is_finite() && self.check_step > 0.0) {
            return Err(AspectError::InvalidSetting {
                field: "check_step".into(),
                msg: format!("must be > 0, got {}", self.check_step),
            });
        }
        if !(self.min_step.is_finite() && self.min_step > 0.0 && self.min_step <= self.check_step) {
            return Err(AspectError::InvalidSetting {
                field: "min_step".into(),
                msg: format!("must lie in (0, check_step], got {}", self.min_step),
            });
        }
        Ok(())
    }
}

/// Outcome of a path query.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PathStatus {
    /// A path was found and passed its dense re-check.
    Connected,
    /// The ends lie in different components.
    NotConnected,
    /// An end is singular, blocked or outside the limits.
    NotLocated,
    /// No path inside the component passed the re-check within `max_replans`.
    RecheckFailed,
}

/// A path query's answer.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct PathResult {
    /// Outcome.
    pub status: PathStatus,
    /// Why, for humans.
    pub reason: String,
    /// Waypoints (all joints, rad), `qa` first and `qb + 2 pi end_shift` last; the path is
    /// the polyline through them. Empty unless connected.
    pub waypoints: Vec<Vec<f64>>,
    /// Euclidean length over all joints (rad).
    pub length: f64,
    /// Smallest `s det(D J)` over the re-check samples (`s` the sign at `qa`).
    pub min_mu: f64,
    /// A proven lower bound of `s det(D J)` along the whole polyline, when every segment was
    /// proven.
    pub lower_bound: Option<f64>,
    /// Every segment's re-check is a proof (see [`SegmentChecker`]).
    pub proven: bool,
    /// Evidence of the map that answered.
    pub evidence: Evidence,
    /// Periods added to `qb` to reach the last waypoint, per joint.
    pub end_shift: Vec<i32>,
    /// Graph nodes on the A* path (before shortcutting).
    pub graph_nodes: usize,
    /// A* re-runs after a failed edge.
    pub replans: usize,
    /// `det(D J)` evaluations of the re-check.
    pub samples: usize,
    /// Location of `qa`.
    pub start: Location,
    /// Location of `qb`.
    pub goal: Location,
}

impl PathResult {
    /// A result without a path.
    pub fn failed(
        status: PathStatus,
        reason: String,
        start: Location,
        goal: Location,
        evidence: Evidence,
    ) -> Self {
        PathResult {
            status,
            reason,
            waypoints: Vec::new(),
            length: 0.0,
            min_mu: f64::NAN,
            lower_bound: None,
            proven: false,
            evidence,
            end_shift: Vec::new(),
            graph_nodes: 0,
            replans: 0,
            samples: 0,
            start,
            goal,
        }
    }

    /// Whether a verified path was found.
    pub fn connected(&self) -> bool {
        self.status == PathStatus::Connected
    }
}

/// Verdict of a segment check.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SegmentStatus {
    /// `s det(D J) >= eps` is proven on the whole segment.
    Proven,
    /// Every sample passed, but the proof between samples was not completed.
    Sampled,
    /// A sample has `s det(D J) < eps`.
    Failed,
}

/// Result of a segment check.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SegmentCheck {
    /// Verdict.
    pub status: SegmentStatus,
    /// Smallest `s det(D J)` sampled.
    pub min: f64,
    /// Proven lower bound of `s det(D J)` (`-inf` unless proven).
    pub lower: f64,
    /// Evaluations used.
    pub evals: usize,
}

/// Checks `s det(D J) >= eps` along straight segments in joint space.
///
/// With a [`DetBound`] the segment `a + t (b - a)`, `t in [0, 1]`, is split recursively; on a
/// piece with midpoint `t_m` and half-length `rho` (in `t`) the value is at least
/// `f(t_m) - |f'(t_m)| rho - 1/2 H tau^2 rho^2 - margin`, `tau = sum_j d_j |b_j - a_j|` (see
/// [`super::certified`]). A piece is accepted when this is `>= eps` and it is at most
/// `check_step` long; a piece shorter than `min_step` that is still inconclusive leaves the
/// segment `Sampled`. Without a bound the segment is sampled every `check_step`.
#[derive(Clone, Copy, Debug)]
pub struct SegmentChecker<'a> {
    /// The robot.
    pub robot: &'a Robot,
    /// Threshold on `s det(D J)`.
    pub eps: f64,
    /// Bound constants, if available.
    pub bound: Option<&'a DetBound>,
    /// Largest sample spacing (rad).
    pub check_step: f64,
    /// Smallest proof subinterval (rad).
    pub min_step: f64,
    /// Collision bodies: when present, a segment also has to pass the conservative collision
    /// check of [`CollisionModel::check_segment`] (a blocked segment is `Failed`).
    pub collision: Option<&'a CollisionModel>,
}

impl SegmentChecker<'_> {
    /// Check the segment from `a` to `b` (all joints, rad) for sign `s` (+1 or -1).
    pub fn check(&self, a: &[f64], b: &[f64], s: f64) -> SegmentCheck {
        let n = a.len();
        let mut delta = [0.0; MAX_JOINTS];
        for j in 0..n {
            delta[j] = b[j] - a[j];
        }
        let len = delta[..n].iter().map(|d| d * d).sum::<f64>().sqrt();
        let mut q = [0.0; MAX_JOINTS];
        let at = |t: f64, q: &mut [f64; MAX_JOINTS]| {
            for j in 0..n {
                q[j] = a[j] + t * delta[j];
            }
        };
        let mut out = SegmentCheck {
            status: SegmentStatus::Proven,
            min: f64::INFINITY,
            lower: f64::INFINITY,
            evals: 0,
        };
        // Endpoints.
        for t in [0.0, 1.0] {
            at(t, &mut q);
            let f = s * kinematics::scaled_det(self.robot, &q[..n]);
            out.evals += 1;
            out.min = out.min.min(f);
            if f.is_nan() || f < self.eps {
                out.status = SegmentStatus::Failed;
                out.lower = f64::NEG_INFINITY;
                return out;
            }
        }
        if let Some(cm) = self.collision {
            let c = cm.check_segment(a, b);
            out.evals += c.queries;
            if !c.free {
                out.status = SegmentStatus::Failed;
                out.lower = f64::NEG_INFINITY;
                return out;
            }
        }
        let Some(bound) = self.bound else {
            let steps = ((len / self.check_step).ceil() as usize).max(1);
            for i in 1..steps {
                at(i as f64 / steps as f64, &mut q);
                let f = s * kinematics::scaled_det(self.robot, &q[..n]);
                out.evals += 1;
                out.min = out.min.min(f);
                if f.is_nan() || f < self.eps {
                    out.status = SegmentStatus::Failed;
                    out.lower = f64::NEG_INFINITY;
                    return out;
                }
            }
            out.status = SegmentStatus::Sampled;
            out.lower = f64::NEG_INFINITY;
            return out;
        };
        let tau = bound.segment_type(&delta[..n]);
        let mut stack: Vec<(f64, f64)> = Vec::with_capacity(64);
        stack.push((0.0, 1.0));
        let mut proven = true;
        while let Some((t0, t1)) = stack.pop() {
            let tm = 0.5 * (t0 + t1);
            let rho = 0.5 * (t1 - t0);
            at(tm, &mut q);
            let (f, g) = kinematics::scaled_det_gradient(self.robot, &q[..n]);
            let f = s * f;
            let fp: f64 = s * (0..n).map(|j| g[j] * delta[j]).sum::<f64>();
            out.evals += 1;
            out.min = out.min.min(f);
            if f.is_nan() || f < self.eps {
                out.status = SegmentStatus::Failed;
                out.lower = f64::NEG_INFINITY;
                return out;
            }
            let lower = f - fp.abs() * rho - 0.5 * bound.sup * tau * tau * rho * rho - bound.margin;
            let piece = 2.0 * rho * len;
            if lower >= self.eps && piece <= self.check_step {
                out.lower = out.lower.min(lower);
                continue;
            }
            if piece <= self.min_step || out.evals > 2_000_000 {
                // Inconclusive at the smallest scale: keep sampling density, give up the proof.
                proven = false;
                continue;
            }
            stack.push((tm, t1));
            stack.push((t0, tm));
        }
        if proven {
            out.status = SegmentStatus::Proven;
        } else {
            out.status = SegmentStatus::Sampled;
            out.lower = f64::NEG_INFINITY;
        }
        out
    }
}

/// The graph a path is searched in.
pub(crate) trait SearchGraph: Sync {
    fn robot(&self) -> &Robot;
    /// Number of map coordinates.
    fn dims(&self) -> usize;
    /// Joint of map coordinate `a`.
    fn axis_joint(&self, a: usize) -> usize;
    /// Whether map coordinate `a` is periodic (`2 pi`).
    fn periodic(&self, a: usize) -> bool;
    fn node_count(&self) -> usize;
    /// Map coordinates of node `v`.
    fn position(&self, v: u32, out: &mut [f64]);
    /// Neighbours of `v` joined by an edge (cleared first).
    fn neighbors(&self, v: u32, out: &mut Vec<u32>);
    /// Record the outcome of a dense check of edge `a - b`.
    fn edge_checked(&self, _a: u32, _b: u32, _ok: bool) {}
    /// Whether edge `a - b` is already known to pass.
    fn edge_known_valid(&self, _a: u32, _b: u32) -> bool {
        false
    }
}

#[derive(Clone, Copy, PartialEq)]
struct Open(f64, u32);
impl Eq for Open {}
impl PartialOrd for Open {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Open {
    fn cmp(&self, o: &Self) -> Ordering {
        o.0.total_cmp(&self.0).then(o.1.cmp(&self.1))
    }
}

fn diff(g: &impl SearchGraph, a: &[f64], b: &[f64], out: &mut [f64]) -> f64 {
    let mut d2 = 0.0;
    for k in 0..g.dims() {
        let mut d = b[k] - a[k];
        if g.periodic(k) {
            d = wrap_to_pi(d);
        }
        out[k] = d;
        d2 += d * d;
    }
    d2.sqrt()
}

/// A* from `start` to `goal`, avoiding `forbidden` edges. Returns the node sequence.
fn astar(g: &impl SearchGraph, start: u32, goal: u32, forbidden: &HashSet<(u32, u32)>) -> Option<Vec<u32>> {
    let n = g.node_count();
    let k = g.dims();
    let mut gs = vec![f64::INFINITY; n];
    let mut from = vec![NONE; n];
    let mut goal_p = [0.0; MAX_JOINTS];
    g.position(goal, &mut goal_p[..k]);
    let mut p = [0.0; MAX_JOINTS];
    let mut pn = [0.0; MAX_JOINTS];
    let mut d = [0.0; MAX_JOINTS];
    let mut heap = BinaryHeap::new();
    let mut nb = Vec::new();
    gs[start as usize] = 0.0;
    g.position(start, &mut p[..k]);
    heap.push(Open(diff(g, &p[..k], &goal_p[..k], &mut d[..k]), start));
    while let Some(Open(fv, v)) = heap.pop() {
        if v == goal {
            let mut path = vec![goal];
            let mut c = goal;
            while c != start {
                c = from[c as usize];
                path.push(c);
            }
            path.reverse();
            return Some(path);
        }
        g.position(v, &mut p[..k]);
        let gv = gs[v as usize];
        let hv = diff(g, &p[..k], &goal_p[..k], &mut d[..k]);
        if fv > (gv + hv) * (1.0 + 1e-12) {
            continue; // stale entry
        }
        g.neighbors(v, &mut nb);
        for &w in &nb {
            if forbidden.contains(&(v.min(w), v.max(w))) {
                continue;
            }
            g.position(w, &mut pn[..k]);
            let c = diff(g, &p[..k], &pn[..k], &mut d[..k]);
            let gw = gv + c;
            if gw < gs[w as usize] * (1.0 - 1e-12) {
                gs[w as usize] = gw;
                from[w as usize] = v;
                let h = diff(g, &pn[..k], &goal_p[..k], &mut d[..k]);
                heap.push(Open(gw + h, w));
            }
        }
    }
    None
}

struct Lifted {
    /// Full configurations: qa, the nodes, qb (lifted).
    points: Vec<Vec<f64>>,
    /// Node of each point (`NONE` for the ends).
    nodes: Vec<u32>,
    end_shift: Vec<i32>,
}

fn lift(g: &impl SearchGraph, domain: Domain, qa: &[f64], qb: &[f64], seq: &[u32]) -> Lifted {
    let k = g.dims();
    let n = qa.len();
    let robot = g.robot();
    let mut on_axis = [false; MAX_JOINTS];
    for a in 0..k {
        on_axis[g.axis_joint(a)] = true;
    }
    // Map coordinates along the path, unwrapped.
    let mut xs: Vec<[f64; MAX_JOINTS]> = Vec::with_capacity(seq.len() + 2);
    let mut xa = [0.0; MAX_JOINTS];
    for a in 0..k {
        xa[a] = qa[g.axis_joint(a)];
    }
    xs.push(xa);
    let mut prev = xa;
    let mut p = [0.0; MAX_JOINTS];
    for &v in seq {
        g.position(v, &mut p[..k]);
        let mut x = [0.0; MAX_JOINTS];
        for a in 0..k {
            x[a] = if g.periodic(a) { prev[a] + wrap_to_pi(p[a] - prev[a]) } else { p[a] };
        }
        xs.push(x);
        prev = x;
    }
    let mut end_shift = vec![0i32; n];
    let mut xb = [0.0; MAX_JOINTS];
    for a in 0..k {
        let j = g.axis_joint(a);
        xb[a] = if g.periodic(a) {
            let t = prev[a] + wrap_to_pi(qb[j] - prev[a]);
            end_shift[j] = ((t - qb[j]) / (2.0 * PI)).round() as i32;
            t
        } else {
            qb[j]
        };
    }
    xs.push(xb);
    // Other joints: linear in the arc length of the map coordinates.
    let mut qb_other = qb.to_vec();
    for j in 0..n {
        if on_axis[j] {
            continue;
        }
        let periodic = domain == Domain::Torus || robot.joints[j].limits.continuous;
        if periodic {
            let t = qa[j] + wrap_to_pi(qb[j] - qa[j]);
            end_shift[j] = ((t - qb[j]) / (2.0 * PI)).round() as i32;
            qb_other[j] = t;
        }
    }
    let mut cum = vec![0.0; xs.len()];
    for i in 1..xs.len() {
        let d: f64 = (0..k).map(|a| (xs[i][a] - xs[i - 1][a]).powi(2)).sum::<f64>().sqrt();
        cum[i] = cum[i - 1] + d;
    }
    let total = *cum.last().unwrap();
    let mut points = Vec::with_capacity(xs.len());
    for (i, x) in xs.iter().enumerate() {
        let s = if total > 0.0 { cum[i] / total } else { i as f64 / (xs.len() - 1).max(1) as f64 };
        let mut q = vec![0.0; n];
        for j in 0..n {
            q[j] = qa[j] + s * (qb_other[j] - qa[j]);
        }
        for a in 0..k {
            q[g.axis_joint(a)] = x[a];
        }
        points.push(q);
    }
    // Exact ends.
    points[0] = qa.to_vec();
    let last = points.len() - 1;
    for j in 0..n {
        points[last][j] = qb[j] + 2.0 * PI * end_shift[j] as f64;
    }
    let mut nodes = vec![NONE; points.len()];
    nodes[1..=seq.len()].copy_from_slice(seq);
    Lifted { points, nodes, end_shift }
}

/// Bisection shortcutting of `pts[lo..=hi]`; returns the kept indices (without `lo`).
#[allow(clippy::too_many_arguments)]
fn shortcut(
    g: &impl SearchGraph,
    checker: &SegmentChecker,
    pts: &[Vec<f64>],
    nodes: &[u32],
    s: f64,
    need_proof: bool,
    enable: bool,
    lo: usize,
    hi: usize,
    out: &mut Vec<usize>,
) -> Result<(), usize> {
    if hi == lo + 1 {
        let (a, b) = (nodes[lo], nodes[hi]);
        if a != NONE && b != NONE && g.edge_known_valid(a, b) {
            out.push(hi);
            return Ok(());
        }
        let c = checker.check(&pts[lo], &pts[hi], s);
        let ok = c.status != SegmentStatus::Failed;
        if a != NONE && b != NONE {
            g.edge_checked(a, b, ok);
        }
        if ok {
            out.push(hi);
            return Ok(());
        }
        return Err(lo);
    }
    if enable {
        let c = checker.check(&pts[lo], &pts[hi], s);
        let ok = match c.status {
            SegmentStatus::Proven => true,
            SegmentStatus::Sampled => !need_proof,
            SegmentStatus::Failed => false,
        };
        if ok {
            out.push(hi);
            return Ok(());
        }
    }
    let mid = (lo + hi) / 2;
    shortcut(g, checker, pts, nodes, s, need_proof, enable, lo, mid, out)?;
    shortcut(g, checker, pts, nodes, s, need_proof, enable, mid, hi, out)
}

/// Plan, lift, shortcut and re-check a path between `qa` (joined to node `na`) and `qb`
/// (node `nb`) of one component with sign `s`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn plan(
    g: &impl SearchGraph,
    checker: &SegmentChecker,
    qa: &[f64],
    qb: &[f64],
    s: f64,
    na: u32,
    nb: u32,
    domain: Domain,
    evidence: Evidence,
    need_proof: bool,
    ps: &PathSettings,
    start: Location,
    goal: Location,
) -> PathResult {
    let mut forbidden: HashSet<(u32, u32)> = HashSet::new();
    let mut replans = 0;
    loop {
        let Some(seq) = astar(g, na, nb, &forbidden) else {
            let reason = if replans == 0 {
                "no graph path between the two nodes".to_string()
            } else {
                format!("no graph path left after {replans} failed edge(s) were removed")
            };
            let status = if replans == 0 { PathStatus::NotConnected } else { PathStatus::RecheckFailed };
            let mut r = PathResult::failed(status, reason, start, goal, evidence);
            r.replans = replans;
            return r;
        };
        let lifted = lift(g, domain, qa, qb, &seq);
        let pts = &lifted.points;
        let last = pts.len() - 1;
        // Shortcut (with a second pass on the reduced polyline).
        let mut kept = vec![0usize];
        match shortcut(g, checker, pts, &lifted.nodes, s, need_proof, ps.shortcut, 0, last, &mut kept) {
            Ok(()) => {}
            Err(i) => {
                let (a, b) = (lifted.nodes[i], lifted.nodes[i + 1]);
                if a == NONE || b == NONE || replans >= ps.max_replans {
                    let mut r = PathResult::failed(
                        PathStatus::RecheckFailed,
                        format!(
                            "segment {i} of the lifted path failed its dense check{}",
                            if a == NONE || b == NONE {
                                " (at an end)"
                            } else {
                                " and the re-plan budget is used up"
                            }
                        ),
                        start,
                        goal,
                        evidence,
                    );
                    r.replans = replans;
                    return r;
                }
                forbidden.insert((a.min(b), a.max(b)));
                replans += 1;
                continue;
            }
        }
        let mut poly: Vec<Vec<f64>> = kept.iter().map(|&i| pts[i].clone()).collect();
        if ps.shortcut && poly.len() > 2 {
            let none = vec![NONE; poly.len()];
            let mut kept2 = vec![0usize];
            if shortcut(g, checker, &poly, &none, s, need_proof, true, 0, poly.len() - 1, &mut kept2).is_ok()
            {
                poly = kept2.iter().map(|&i| poly[i].clone()).collect();
            }
        }
        // Final dense re-check.
        let mut min = f64::INFINITY;
        let mut lower = f64::INFINITY;
        let mut proven = true;
        let mut samples = 0;
        let mut failed = false;
        let mut length = 0.0;
        for w in poly.windows(2) {
            let c = checker.check(&w[0], &w[1], s);
            samples += c.evals;
            min = min.min(c.min);
            length += w[0].iter().zip(&w[1]).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt();
            match c.status {
                SegmentStatus::Proven => lower = lower.min(c.lower),
                SegmentStatus::Sampled => proven = false,
                SegmentStatus::Failed => failed = true,
            }
        }
        if poly.len() == 1 {
            // qa == qb: a single point, already checked by locate.
            min = s * kinematics::scaled_det(g.robot(), &poly[0]);
            lower = min;
        }
        if failed {
            let mut r = PathResult::failed(
                PathStatus::RecheckFailed,
                "the final re-check failed".into(),
                start,
                goal,
                evidence,
            );
            r.replans = replans;
            return r;
        }
        return PathResult {
            status: PathStatus::Connected,
            reason: format!(
                "{} path, {} waypoints, re-checked {}",
                evidence,
                poly.len(),
                if proven { "and proven" } else { "densely (sampled)" }
            ),
            waypoints: poly,
            length,
            min_mu: min,
            lower_bound: if proven { Some(lower) } else { None },
            proven,
            evidence,
            end_shift: lifted.end_shift,
            graph_nodes: seq.len(),
            replans,
            samples,
            start,
            goal,
        };
    }
}
