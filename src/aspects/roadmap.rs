//! A probabilistic roadmap over all joints (PRM with k nearest neighbours, lazy edges).
//!
//! For spaces where a grid over the relevant joints is too big or invalid (e.g. once collision
//! bodies make every joint matter). Seeded samples (ChaCha8) are drawn uniformly inside the
//! domain; samples with `mu >= eps` become nodes labelled by the sign of `det J`. Each node is
//! joined to its `k` nearest nodes of the same label (Euclidean distance, periodic joints by
//! their shortest difference). At build time an edge only has to pass its midpoint; the dense
//! check runs lazily when a path query uses the edge ([`AspectMap::path`]): a failing edge is
//! removed for good, the components are recomputed and A* runs again.
//!
//! With collision bodies, every edge that joins components has passed the conservative
//! collision check ([`CollisionModel::check_segment`]) before it counts. The check runs in a
//! Kruskal-style pass over the edges by increasing length, only on the edges that would join
//! two components (or make a component wrap round one more periodic joint): the components are those
//! of checking every edge, at a fraction of the checks (the other edges are checked only if a
//! path query uses them, or if an invalidation makes them needed for the components).
//!
//! Nearest neighbours come from a kd-tree with minimum-image distances on periodic joints
//! (bounding boxes are compared with the query and its images shifted by `2 pi`).

use super::certified::DetBound;
use super::path::{self, PathResult, PathSettings, PathStatus, SearchGraph, SegmentChecker, SegmentStatus};
use super::unionfind::{compact, UnionFind, Winding, NONE};
use super::{
    check_q, fixed_configuration, AspectError, AspectMap, AspectSettings, Component, Domain, Evidence,
    Location, MapStats,
};
use crate::collision::CollisionModel;
use crate::kinematics;
use crate::math::wrap_to_pi;
use crate::robot::{Robot, MAX_JOINTS};
use rand::{Rng, SeedableRng};
use rayon::prelude::*;
use std::f64::consts::PI;
use std::sync::atomic::{AtomicU64, AtomicU8, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::Instant;

/// Midpoint passed (and, with collision bodies, the conservative collision check too); the
/// dense singularity check is still to come (lazily, when a path uses the edge).
const UNKNOWN: u8 = 0;
/// Passed the dense check of a path query.
const VALID: u8 = 1;
/// Failed a check: removed from the graph.
const INVALID: u8 = 2;
/// Collision bodies only: the midpoint passed, the collision check has not run yet. The edge
/// is usable by A* (the path check includes the collision check) but does not join
/// components until it is checked; [`Roadmap::union_pass`] checks exactly the edges that
/// would change the components.
const UNCHECKED: u8 = 3;

/// Edges checked in parallel per batch of [`Roadmap::union_pass`] (fixed, so the result does
/// not depend on the thread count).
const BATCH: usize = 1024;

struct Cache {
    generation: u64,
    comp: Vec<u32>,
    components: Vec<Component>,
}

/// A PRM over all joints.
pub struct Roadmap {
    robot: Robot,
    settings: AspectSettings,
    n: usize,
    periodic: Vec<bool>,
    /// Node configurations, `n` values per node.
    samples: Vec<f64>,
    /// Node signs (+1 / -1).
    signs: Vec<i8>,
    edges: Vec<(u32, u32)>,
    /// Edge indices by increasing length (ties by index): the order of [`Roadmap::union_pass`].
    order: Vec<u32>,
    state: Vec<AtomicU8>,
    adj_start: Vec<u32>,
    /// (neighbour, edge index).
    adj: Vec<(u32, u32)>,
    generation: AtomicU64,
    cache: Mutex<Cache>,
    bound: OnceLock<Option<DetBound>>,
    domain_volume: f64,
    drawn: usize,
    stats: MapStats,
    /// Collision bodies: samples in collision are dropped and every edge is checked
    /// conservatively at build time.
    collision: Option<Arc<CollisionModel>>,
}

fn shortest(periodic: &[bool], a: &[f64], b: &[f64], out: &mut [f64]) -> f64 {
    let mut d2 = 0.0;
    for j in 0..a.len() {
        let mut d = b[j] - a[j];
        if periodic[j] {
            d = wrap_to_pi(d);
        }
        out[j] = d;
        d2 += d * d;
    }
    d2
}

impl Roadmap {
    /// Sample, connect and find components.
    pub fn build(robot: &Robot, settings: &AspectSettings) -> Result<Roadmap, AspectError> {
        Self::build_with(robot, settings, None)
    }

    /// Sample, connect and find components, with collision bodies when `collision` is given
    /// (built for the same robot): samples in collision are dropped, and every edge must pass
    /// [`CollisionModel::check_segment`] at build time (a conservative distance-based step that
    /// cannot tunnel through a thin obstacle), so the components respect the obstacles.
    pub fn build_with(
        robot: &Robot,
        settings: &AspectSettings,
        collision: Option<Arc<CollisionModel>>,
    ) -> Result<Roadmap, AspectError> {
        let t0 = Instant::now();
        if let Some(c) = &collision {
            if c.robot().dof() != robot.dof() {
                return Err(AspectError::SizeMismatch { got: c.robot().dof(), expected: robot.dof() });
            }
        }
        let n = robot.dof();
        settings.validate(n)?;
        let rel = kinematics::relevant_joints(robot);
        if !rel.iter().any(|&r| r) {
            return Err(AspectError::NoRelevantJoints(robot.name.clone()));
        }
        let periodic: Vec<bool> =
            (0..n).map(|j| settings.domain == Domain::Torus || robot.joints[j].limits.continuous).collect();
        let ranges: Vec<(f64, f64)> =
            (0..n).map(|j| if periodic[j] { (-PI, PI) } else { robot.sampling_range(j) }).collect();
        let domain_volume: f64 = ranges.iter().map(|(a, b)| b - a).product();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(settings.seed);
        let drawn = settings.roadmap_samples;
        let raw: Vec<f64> = (0..drawn * n)
            .map(|i| {
                let (lo, hi) = ranges[i % n];
                rng.random_range(lo..hi)
            })
            .collect();
        let eps = settings.eps;
        let cm = collision.as_deref();
        let vals: Vec<f64> = raw
            .par_chunks(n)
            .map(|q| {
                let f = kinematics::scaled_det(robot, q);
                if f.abs() >= eps && cm.is_some_and(|c| !c.is_free(q)) {
                    f64::NAN // in collision: dropped like a singular sample
                } else {
                    f
                }
            })
            .collect();
        let mut samples = Vec::new();
        let mut signs = Vec::new();
        for (i, &f) in vals.iter().enumerate() {
            if f.abs() >= eps && f != 0.0 && f.is_finite() {
                samples.extend_from_slice(&raw[i * n..(i + 1) * n]);
                signs.push(if f > 0.0 { 1i8 } else { -1 });
            }
        }
        let nodes = signs.len();
        let kk = settings.roadmap_k.min(nodes.saturating_sub(1));
        // k nearest neighbours of the same sign (one kd-tree per sign).
        let mut knn: Vec<Vec<u32>> = vec![Vec::new(); nodes];
        for sign in [1i8, -1] {
            let ids: Vec<u32> = (0..nodes as u32).filter(|&v| signs[v as usize] == sign).collect();
            if ids.len() < 2 {
                continue;
            }
            let tree = KdTree::build(&samples, n, &periodic, ids.clone());
            let found: Vec<Vec<u32>> = ids
                .par_iter()
                .map(|&v| tree.nearest(&samples, &samples[v as usize * n..(v as usize + 1) * n], kk, v))
                .collect();
            for (&v, f) in ids.iter().zip(found) {
                knn[v as usize] = f;
            }
        }
        let mut edges: Vec<(u32, u32)> = knn
            .iter()
            .enumerate()
            .flat_map(|(i, nb)| nb.iter().map(move |&j| ((i as u32).min(j), (i as u32).max(j))))
            .collect();
        edges.par_sort_unstable();
        edges.dedup();
        // Midpoint pre-check (singularity). With collision bodies the conservative collision
        // check is deferred to the union pass, which runs it only on the edges that would
        // change the components (the others stay `UNCHECKED` until a path query uses them).
        let pre: Vec<(f64, u8)> = edges
            .par_iter()
            .map(|&(a, b)| {
                let qa = &samples[a as usize * n..(a as usize + 1) * n];
                let qb = &samples[b as usize * n..(b as usize + 1) * n];
                let mut d = [0.0; MAX_JOINTS];
                let d2 = shortest(&periodic, qa, qb, &mut d[..n]);
                let mut qm = [0.0; MAX_JOINTS];
                for j in 0..n {
                    qm[j] = qa[j] + 0.5 * d[j];
                }
                let f = kinematics::scaled_det(robot, &qm[..n]) * signs[a as usize] as f64;
                let ok = f >= eps && f > 0.0;
                (
                    d2,
                    if !ok {
                        INVALID
                    } else if cm.is_some() {
                        UNCHECKED
                    } else {
                        UNKNOWN
                    },
                )
            })
            .collect();
        let mut order: Vec<u32> = (0..edges.len() as u32).collect();
        order.par_sort_unstable_by(|&x, &y| pre[x as usize].0.total_cmp(&pre[y as usize].0).then(x.cmp(&y)));
        let state: Vec<AtomicU8> = pre.iter().map(|&(_, st)| AtomicU8::new(st)).collect();
        // Adjacency (CSR).
        let mut deg = vec![0u32; nodes + 1];
        for &(a, b) in &edges {
            deg[a as usize] += 1;
            deg[b as usize] += 1;
        }
        let mut adj_start = vec![0u32; nodes + 1];
        for i in 0..nodes {
            adj_start[i + 1] = adj_start[i] + deg[i];
        }
        let mut fill = adj_start.clone();
        let mut adj = vec![(0u32, 0u32); adj_start[nodes] as usize];
        for (e, &(a, b)) in edges.iter().enumerate() {
            adj[fill[a as usize] as usize] = (b, e as u32);
            fill[a as usize] += 1;
            adj[fill[b as usize] as usize] = (a, e as u32);
            fill[b as usize] += 1;
        }
        let t1 = Instant::now();
        let mut rm = Roadmap {
            robot: robot.clone(),
            settings: settings.clone(),
            n,
            periodic,
            samples,
            signs,
            edges,
            order,
            state,
            adj_start,
            adj,
            generation: AtomicU64::new(0),
            cache: Mutex::new(Cache { generation: u64::MAX, comp: Vec::new(), components: Vec::new() }),
            bound: OnceLock::new(),
            domain_volume,
            drawn,
            stats: MapStats::default(),
            collision,
        };
        // First components: the union pass checks the collision of the edges that join
        // components, in parallel batches (no lock is held here).
        let (comp, components) = rm.union_pass(true);
        *rm.cache.get_mut().expect("roadmap cache") = Cache { generation: 0, comp, components };
        let t2 = Instant::now();
        let mem = (rm.samples.capacity() * 8
            + rm.signs.capacity()
            + rm.edges.capacity() * 8
            + rm.order.capacity() * 4
            + rm.state.capacity()
            + rm.adj_start.capacity() * 4
            + rm.adj.capacity() * 8
            + nodes * 4) as u64;
        rm.stats = MapStats {
            axes: (0..n).collect(),
            resolution: vec![drawn],
            nodes: nodes as u64,
            grid_nodes: drawn as u64,
            mixed_cells: 0,
            subcells: 0,
            evaluations: (drawn + rm.edges.len()) as u64,
            edges: rm.edges.len() as u64,
            label_seconds: (t1 - t0).as_secs_f64(),
            component_seconds: (t2 - t1).as_secs_f64(),
            total_seconds: (t2 - t0).as_secs_f64(),
            memory_bytes: mem,
            peak_build_bytes: mem + (drawn * n * 8 + drawn * 8) as u64,
            threads: rayon::current_num_threads(),
        };
        Ok(rm)
    }

    fn node(&self, v: u32) -> &[f64] {
        &self.samples[v as usize * self.n..(v as usize + 1) * self.n]
    }

    /// Recompute the components if an edge was invalidated since the last time.
    fn refresh(&self) {
        let gen = self.generation.load(Ordering::Acquire);
        let mut cache = self.cache.lock().expect("roadmap cache");
        if cache.generation == gen {
            return;
        }
        // Sequential: this may run inside a rayon task, under the cache lock.
        let (comp, components) = self.union_pass(false);
        *cache = Cache { generation: gen, comp, components };
    }

    /// Winding (in periods, per periodic joint slot) of edge `a -> b` taken the short way.
    fn winding(&self, a: u32, b: u32, slot: &[usize; MAX_JOINTS]) -> Winding {
        let n = self.n;
        let (qa, qb) = (self.node(a), self.node(b));
        let mut d = [0.0; MAX_JOINTS];
        shortest(&self.periodic, qa, qb, &mut d[..n]);
        let mut delta = [0i32; MAX_JOINTS];
        for j in 0..n {
            if self.periodic[j] {
                delta[slot[j]] = ((qa[j] + d[j] - qb[j]) / (2.0 * PI)).round() as i32;
            }
        }
        delta
    }

    /// The conservative collision check of edge `e` (the short way round periodic joints).
    fn edge_collision_free(&self, e: usize) -> bool {
        let Some(c) = self.collision.as_deref() else { return true };
        let n = self.n;
        let (a, b) = self.edges[e];
        let qa = self.node(a);
        let mut d = [0.0; MAX_JOINTS];
        shortest(&self.periodic, qa, self.node(b), &mut d[..n]);
        let mut qb = [0.0; MAX_JOINTS];
        for j in 0..n {
            qb[j] = qa[j] + d[j];
        }
        c.check_segment(qa, &qb[..n]).free
    }

    /// Components from the edges that are not `INVALID`, Kruskal-style in [`Roadmap::order`]
    /// (shortest first): an `UNCHECKED` edge is collision-checked only when it would join two
    /// components or close a cycle winding round a periodic joint that its component does not
    /// wrap yet (then it becomes `UNKNOWN` or `INVALID`); any other `UNCHECKED` edge cannot
    /// change the partition or the wraps (the forest is the same as with every edge checked,
    /// so is the winding of every cycle) and is left for the path queries. The result
    /// is exactly the partition (and wraps) of checking every edge. Batches of [`BATCH`]
    /// edges: candidates are chosen against the union-find before the batch, checked (in
    /// parallel when `parallel`), then joined in order.
    fn union_pass(&self, parallel: bool) -> (Vec<u32>, Vec<Component>) {
        let nodes = self.signs.len();
        let n = self.n;
        let np = self.periodic.iter().filter(|&&p| p).count();
        let mut slot = [usize::MAX; MAX_JOINTS];
        let mut c = 0;
        for j in 0..n {
            if self.periodic[j] {
                slot[j] = c;
                c += 1;
            }
        }
        let mut parent: Vec<u32> = (0..nodes as u32).collect();
        let mut off = vec![0i16; nodes * np];
        let mut events = Vec::new();
        {
            let mut uf = UnionFind::new(&mut parent, &mut off, np, 0);
            let mut cand: Vec<usize> = Vec::with_capacity(BATCH);
            // Wrap mask of each root (periodic slots with a winding cycle so far).
            let mut wm = vec![0u8; if np > 0 { nodes } else { 0 }];
            for batch in self.order.chunks(BATCH) {
                cand.clear();
                for &e in batch {
                    let e = e as usize;
                    if self.state[e].load(Ordering::Relaxed) != UNCHECKED {
                        continue;
                    }
                    let (a, b) = self.edges[e];
                    let (ra, da) = uf.find(a);
                    let (rb, db) = uf.find(b);
                    let needed = ra != rb
                        || np > 0 && {
                            // Same component: only a cycle winding round a joint the component
                            // does not wrap yet can change the wraps.
                            let delta = self.winding(a, b, &slot);
                            let mut m = 0u8;
                            for k in 0..np {
                                if (da[k].wrapping_add(delta[k]).wrapping_sub(db[k])) as i16 != 0 {
                                    m |= 1 << k;
                                }
                            }
                            m & !wm[ra as usize] != 0
                        };
                    if needed {
                        cand.push(e);
                    }
                }
                let free: Vec<bool> = if parallel {
                    cand.par_iter().map(|&e| self.edge_collision_free(e)).collect()
                } else {
                    cand.iter().map(|&e| self.edge_collision_free(e)).collect()
                };
                for (&e, ok) in cand.iter().zip(free) {
                    // Only from UNCHECKED: a path query may have decided the edge meanwhile.
                    let new = if ok { UNKNOWN } else { INVALID };
                    let _ =
                        self.state[e].compare_exchange(UNCHECKED, new, Ordering::AcqRel, Ordering::Relaxed);
                }
                for &e in batch {
                    let e = e as usize;
                    let st = self.state[e].load(Ordering::Relaxed);
                    if st == INVALID || st == UNCHECKED {
                        continue;
                    }
                    let (a, b) = self.edges[e];
                    let delta = self.winding(a, b, &slot);
                    if np == 0 {
                        uf.union(a, b, &delta);
                        continue;
                    }
                    let (ra, rb) = (uf.find(a).0, uf.find(b).0);
                    let mask = uf.union(a, b, &delta);
                    if mask != 0 {
                        events.push((a, mask));
                    }
                    let r = if ra == rb { ra } else { uf.find(a).0 };
                    wm[r as usize] = wm[ra as usize] | wm[rb as usize] | mask;
                }
            }
        }
        let count = compact(&mut parent, |_| true) as usize;
        let mut sizes = vec![0u64; count];
        let mut rep = vec![NONE; count];
        for (i, &cid) in parent.iter().enumerate() {
            sizes[cid as usize] += 1;
            if rep[cid as usize] == NONE {
                rep[cid as usize] = i as u32;
            }
        }
        let mut wraps = vec![0u8; count];
        for (v, mask) in events {
            wraps[parent[v as usize] as usize] |= mask;
        }
        let components = (0..count)
            .map(|c| Component {
                id: c as u32,
                sign: self.signs[rep[c] as usize],
                nodes: sizes[c],
                volume: sizes[c] as f64 / self.drawn as f64 * self.domain_volume,
                wraps: (0..n).map(|j| self.periodic[j] && (wraps[c] >> slot[j]) & 1 == 1).collect(),
                representative: self.node(rep[c]).to_vec(),
            })
            .collect();
        (parent, components)
    }

    fn det_bound(&self) -> Option<&DetBound> {
        self.bound
            .get_or_init(|| {
                let rel = kinematics::relevant_joints(&self.robot);
                let axes: Vec<usize> = (0..self.n).filter(|&j| rel[j]).collect();
                DetBound::compute(&self.robot, &axes, &fixed_configuration(&self.robot))
            })
            .as_ref()
    }

    fn checker(&self, ps: &PathSettings) -> SegmentChecker<'_> {
        SegmentChecker {
            robot: &self.robot,
            eps: self.settings.eps,
            bound: self.det_bound(),
            check_step: ps.check_step,
            min_step: ps.min_step,
            collision: self.collision.as_deref(),
        }
    }

    fn comp_of(&self, v: u32) -> u32 {
        self.refresh();
        self.cache.lock().expect("roadmap cache").comp[v as usize]
    }

    fn locate_with(&self, q: &[f64], ps: &PathSettings) -> Result<Location, AspectError> {
        check_q(&self.robot, q)?;
        let f = kinematics::scaled_det(&self.robot, q);
        let mu = f.abs();
        if self.settings.domain == Domain::Limits && !self.robot.within_limits(q) {
            return Ok(Location::OutsideLimits);
        }
        if !(mu >= self.settings.eps && f != 0.0) {
            return Ok(Location::Singular { mu });
        }
        if let Some(c) = &self.collision {
            if let Some(p) = c.first_collision(q) {
                return Ok(Location::Collision { mu, pair: c.pair_name(p) });
            }
        }
        let s: i8 = if f > 0.0 { 1 } else { -1 };
        let n = self.n;
        let mut d = [0.0; MAX_JOINTS];
        let mut cands: Vec<(f64, u32)> = (0..self.signs.len())
            .filter(|&v| self.signs[v] == s)
            .map(|v| (shortest(&self.periodic, q, self.node(v as u32), &mut d[..n]), v as u32))
            .collect();
        let take = 16.min(cands.len());
        if take == 0 {
            return Ok(Location::Blocked { mu });
        }
        cands.select_nth_unstable_by(take - 1, |a, b| a.0.total_cmp(&b.0));
        cands.truncate(take);
        cands.sort_by(|a, b| a.0.total_cmp(&b.0));
        let checker = self.checker(ps);
        for &(_, v) in &cands {
            let node = self.node(v);
            shortest(&self.periodic, q, node, &mut d[..n]);
            let mut target = [0.0; MAX_JOINTS];
            for j in 0..n {
                target[j] = q[j] + d[j];
            }
            let c = checker.check(q, &target[..n], s as f64);
            if c.status != SegmentStatus::Failed {
                return Ok(Location::Component { id: self.comp_of(v), sign: s, node: v, mu, proven: false });
            }
        }
        Ok(Location::Blocked { mu })
    }
}

impl SearchGraph for Roadmap {
    fn robot(&self) -> &Robot {
        &self.robot
    }
    fn dims(&self) -> usize {
        self.n
    }
    fn axis_joint(&self, a: usize) -> usize {
        a
    }
    fn periodic(&self, a: usize) -> bool {
        self.periodic[a]
    }
    fn node_count(&self) -> usize {
        self.signs.len()
    }
    fn position(&self, v: u32, out: &mut [f64]) {
        out[..self.n].copy_from_slice(self.node(v));
    }
    fn neighbors(&self, v: u32, out: &mut Vec<u32>) {
        out.clear();
        let (s, e) = (self.adj_start[v as usize] as usize, self.adj_start[v as usize + 1] as usize);
        for &(w, ei) in &self.adj[s..e] {
            if self.state[ei as usize].load(Ordering::Relaxed) != INVALID {
                out.push(w);
            }
        }
    }
    fn edge_checked(&self, a: u32, b: u32, ok: bool) {
        if let Ok(e) = self.edges.binary_search(&(a.min(b), a.max(b))) {
            let new = if ok { VALID } else { INVALID };
            let old = self.state[e].swap(new, Ordering::AcqRel);
            // Only an edge that counted in the components changes them.
            if !ok && (old == UNKNOWN || old == VALID) {
                self.generation.fetch_add(1, Ordering::AcqRel);
            }
        }
    }
    fn edge_known_valid(&self, a: u32, b: u32) -> bool {
        self.edges
            .binary_search(&(a.min(b), a.max(b)))
            .map(|e| self.state[e].load(Ordering::Relaxed) == VALID)
            .unwrap_or(false)
    }
}

impl AspectMap for Roadmap {
    fn robot(&self) -> &Robot {
        &self.robot
    }
    fn domain(&self) -> Domain {
        self.settings.domain
    }
    fn evidence(&self) -> Evidence {
        Evidence::Roadmap
    }
    fn settings(&self) -> &AspectSettings {
        &self.settings
    }
    fn components(&self) -> Vec<Component> {
        self.refresh();
        self.cache.lock().expect("roadmap cache").components.clone()
    }
    fn stats(&self) -> MapStats {
        self.stats.clone()
    }
    fn locate(&self, q: &[f64]) -> Result<Location, AspectError> {
        self.locate_with(q, &PathSettings::default())
    }
    fn path(&self, qa: &[f64], qb: &[f64], ps: &PathSettings) -> Result<PathResult, AspectError> {
        ps.validate()?;
        let la = self.locate_with(qa, ps)?;
        let lb = self.locate_with(qb, ps)?;
        let (na, nb, sign) = match (&la, &lb) {
            (
                Location::Component { node: na, sign: sa, .. },
                Location::Component { node: nb, sign: sb, .. },
            ) if sa == sb => (*na, *nb, *sa as f64),
            (Location::Component { .. }, Location::Component { .. }) => {
                return Ok(PathResult::failed(
                    PathStatus::NotConnected,
                    "opposite signs of det J".into(),
                    la.clone(),
                    lb.clone(),
                    Evidence::Roadmap,
                ))
            }
            _ => {
                return Ok(PathResult::failed(
                    PathStatus::NotLocated,
                    "an end is not joined to the roadmap".into(),
                    la.clone(),
                    lb.clone(),
                    Evidence::Roadmap,
                ))
            }
        };
        let checker = self.checker(ps);
        let r = path::plan(
            self,
            &checker,
            qa,
            qb,
            sign,
            na,
            nb,
            self.settings.domain,
            Evidence::Roadmap,
            false,
            ps,
            la,
            lb,
        );
        // Locations may name components that changed after invalidations: refresh them.
        let mut r = r;
        if let Location::Component { id, node, .. } = &mut r.start {
            *id = self.comp_of(*node);
        }
        if let Location::Component { id, node, .. } = &mut r.goal {
            *id = self.comp_of(*node);
        }
        Ok(r)
    }
}

/// A kd-tree over node configurations for k-nearest-neighbour queries with the metric of
/// [`shortest`] (Euclidean, periodic joints by their shortest difference).
struct KdTree<'a> {
    n: usize,
    periodic: &'a [bool],
    /// Node ids, reordered so every tree node owns a contiguous range.
    ids: Vec<u32>,
    /// Tree nodes: (range start, range end, left child, right child, box lo, box hi); leaves
    /// have no children (`usize::MAX`).
    nodes: Vec<KdNode>,
}

struct KdNode {
    start: usize,
    end: usize,
    left: usize,
    right: usize,
    lo: [f64; MAX_JOINTS],
    hi: [f64; MAX_JOINTS],
}

const LEAF: usize = 12;

impl<'a> KdTree<'a> {
    fn build(samples: &[f64], n: usize, periodic: &'a [bool], ids: Vec<u32>) -> KdTree<'a> {
        let mut t = KdTree { n, periodic, ids, nodes: Vec::new() };
        let len = t.ids.len();
        t.split(samples, 0, len);
        t
    }

    fn split(&mut self, samples: &[f64], start: usize, end: usize) -> usize {
        let n = self.n;
        let mut lo = [f64::INFINITY; MAX_JOINTS];
        let mut hi = [f64::NEG_INFINITY; MAX_JOINTS];
        for &v in &self.ids[start..end] {
            for j in 0..n {
                let x = samples[v as usize * n + j];
                lo[j] = lo[j].min(x);
                hi[j] = hi[j].max(x);
            }
        }
        let me = self.nodes.len();
        self.nodes.push(KdNode { start, end, left: usize::MAX, right: usize::MAX, lo, hi });
        if end - start <= LEAF {
            return me;
        }
        let dim = (0..n).max_by(|&a, &b| (hi[a] - lo[a]).total_cmp(&(hi[b] - lo[b]))).unwrap_or(0);
        let mid = (start + end) / 2;
        self.ids[start..end].select_nth_unstable_by(mid - start, |&a, &b| {
            samples[a as usize * n + dim].total_cmp(&samples[b as usize * n + dim])
        });
        let l = self.split(samples, start, mid);
        let r = self.split(samples, mid, end);
        self.nodes[me].left = l;
        self.nodes[me].right = r;
        me
    }

    /// Squared minimum-image distance from `q` to the box of tree node `t`.
    fn box_dist2(&self, t: usize, q: &[f64]) -> f64 {
        let node = &self.nodes[t];
        let mut d2 = 0.0;
        for j in 0..self.n {
            let gap = |x: f64| {
                if x < node.lo[j] {
                    node.lo[j] - x
                } else if x > node.hi[j] {
                    x - node.hi[j]
                } else {
                    0.0
                }
            };
            let mut d = gap(q[j]);
            if self.periodic[j] {
                d = d.min(gap(q[j] + 2.0 * PI)).min(gap(q[j] - 2.0 * PI));
            }
            d2 += d * d;
        }
        d2
    }

    /// The `k` nearest ids to `q`, excluding `skip`, nearest first.
    fn nearest(&self, samples: &[f64], q: &[f64], k: usize, skip: u32) -> Vec<u32> {
        let n = self.n;
        let mut best: Vec<(f64, u32)> = Vec::with_capacity(k + 1);
        let mut stack = vec![0usize];
        let mut d = [0.0; MAX_JOINTS];
        while let Some(t) = stack.pop() {
            let bound = if best.len() < k { f64::INFINITY } else { best[best.len() - 1].0 };
            if self.box_dist2(t, q) >= bound {
                continue;
            }
            let node = &self.nodes[t];
            if node.left == usize::MAX {
                for &v in &self.ids[node.start..node.end] {
                    if v == skip {
                        continue;
                    }
                    let d2 = shortest(
                        self.periodic,
                        q,
                        &samples[v as usize * n..(v as usize + 1) * n],
                        &mut d[..n],
                    );
                    if best.len() < k || d2 < best[best.len() - 1].0 {
                        let pos = best.partition_point(|e| e.0 <= d2);
                        best.insert(pos, (d2, v));
                        best.truncate(k);
                    }
                }
            } else {
                // Visit the nearer child first.
                let (a, b) = (node.left, node.right);
                if self.box_dist2(a, q) <= self.box_dist2(b, q) {
                    stack.push(b);
                    stack.push(a);
                } else {
                    stack.push(a);
                    stack.push(b);
                }
            }
        }
        best.into_iter().map(|e| e.1).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The non-orthogonal 3R with a 2 mm strip that link 1 hits whenever joint 1 crosses
    /// pi/2 (mod 2 pi).
    fn strip_scene() -> (Robot, Arc<CollisionModel>) {
        let r = crate::robot::bundled("nonorth3r").unwrap();
        let scene = crate::collision::Scene::parse(
            "[[obstacles]]\nname = \"strip\"\nshape = \"box\"\nhalf_extents = [0.001, 0.95, 0.1]\nxyz = [0.0, 2.05, 0.0]\n",
            "strip.toml",
        )
        .unwrap();
        let cm = Arc::new(CollisionModel::new(&r, Some(&scene)).unwrap());
        (r, cm)
    }

    /// No edge that survives the build crosses a 2 mm strip that link 1 of the non-orthogonal
    /// 3R must pass whenever joint 1 crosses pi/2 (mod 2 pi): every edge whose joint-1
    /// coordinate crosses pi/2 or -3 pi/2 is invalid (20000 samples, k = 12, seed 2).
    #[test]
    fn no_edge_tunnels_a_thin_strip() {
        let (r, cm) = strip_scene();
        let s = AspectSettings {
            sampler: super::super::Sampler::Roadmap,
            roadmap_samples: 20000,
            seed: 2,
            ..AspectSettings::default()
        };
        let m = Roadmap::build_with(&r, &s, Some(cm.clone())).unwrap();
        let mut crossing = 0;
        for (e, &(a, b)) in m.edges.iter().enumerate() {
            let (x, y) = (m.node(a)[0], m.node(b)[0]);
            let (lo, hi) = (x.min(y), x.max(y));
            if [PI / 2.0, -1.5 * PI].iter().any(|&c| lo < c && c < hi) {
                crossing += 1;
                // Either rejected, or never counted in the components (not yet checked).
                let st = m.state[e].load(Ordering::Relaxed);
                assert!(st == INVALID || st == UNCHECKED, "edge {x} -> {y} tunnels the strip");
                // An unchecked crossing edge fails its check when it is made.
                if st == UNCHECKED {
                    assert!(!m.edge_collision_free(e), "edge {x} -> {y} passes the collision check");
                }
            }
        }
        assert!(crossing > 100, "only {crossing} edges cross the strip");
        // The components respect the strip: joint 1 (limits +-2 pi) is blocked at pi/2 and
        // -3 pi/2, so no component has nodes both inside and outside (-3 pi/2, pi/2).
        let comps = m.cache.lock().unwrap().comp.clone();
        let inside = |v: usize| (-1.5 * PI..PI / 2.0).contains(&m.node(v as u32)[0]);
        let mut side: std::collections::HashMap<u32, bool> = std::collections::HashMap::new();
        for (v, &c) in comps.iter().enumerate() {
            let s = *side.entry(c).or_insert(inside(v));
            assert_eq!(s, inside(v), "component {c} crosses the strip");
        }
    }

    /// The union pass gives the components of checking every edge: on the strip scene (3000
    /// samples, k = 12, seed 3) the partition and the wraps equal those computed after
    /// collision-checking every edge that passed its midpoint, and some edges were skipped.
    #[test]
    fn union_pass_equals_checking_every_edge() {
        let (r, cm) = strip_scene();
        for domain in [Domain::Limits, Domain::Torus] {
            let s = AspectSettings {
                sampler: super::super::Sampler::Roadmap,
                roadmap_samples: 3000,
                seed: 3,
                domain,
                ..AspectSettings::default()
            };
            let m = Roadmap::build_with(&r, &s, Some(cm.clone())).unwrap();
            let lazy = m.components();
            let lazy_comp = m.cache.lock().unwrap().comp.clone();
            let skipped = m.state.iter().filter(|st| st.load(Ordering::Relaxed) == UNCHECKED).count();
            assert!(
                skipped > m.edges.len() / 4,
                "{domain:?}: only {skipped} of {} edges skipped",
                m.edges.len()
            );
            // Check every remaining edge, then recompute.
            for e in 0..m.edges.len() {
                if m.state[e].load(Ordering::Relaxed) == UNCHECKED {
                    let ok = m.edge_collision_free(e);
                    m.state[e].store(if ok { UNKNOWN } else { INVALID }, Ordering::Relaxed);
                }
            }
            if domain == Domain::Torus {
                assert!(lazy.iter().any(|c| c.wraps.iter().any(|&w| w)), "no wrapping component to compare");
            }
            let (eager_comp, eager) = m.union_pass(false);
            assert_eq!(lazy_comp, eager_comp, "{domain:?}: partitions differ");
            assert_eq!(lazy.len(), eager.len());
            for (a, b) in lazy.iter().zip(&eager) {
                assert_eq!((a.sign, a.nodes, &a.wraps), (b.sign, b.nodes, &b.wraps), "{domain:?}");
            }
        }
    }

    /// The kd-tree returns the same neighbours as a brute-force scan (periodic and non-periodic
    /// joints mixed, 2000 points in 4D, seed 9).
    #[test]
    fn kdtree_matches_brute_force() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let n = 4;
        let periodic = vec![true, false, true, false];
        let pts: Vec<f64> = (0..2000 * n).map(|_| rng.random_range(-PI..PI)).collect();
        let tree = KdTree::build(&pts, n, &periodic, (0..2000).collect());
        let mut d = [0.0; MAX_JOINTS];
        for v in (0..2000u32).step_by(37) {
            let q = &pts[v as usize * n..(v as usize + 1) * n];
            let got = tree.nearest(&pts, q, 8, v);
            let mut all: Vec<(f64, u32)> = (0..2000u32)
                .filter(|&w| w != v)
                .map(|w| (shortest(&periodic, q, &pts[w as usize * n..(w as usize + 1) * n], &mut d[..n]), w))
                .collect();
            all.sort_by(|a, b| a.0.total_cmp(&b.0));
            let want: Vec<u32> = all[..8].iter().map(|e| e.1).collect();
            assert_eq!(got, want);
        }
    }
}
