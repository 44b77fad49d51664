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
//! The nearest-neighbour search is a parallel brute-force scan, `O(N^2)`: fine up to a few
//! ten thousand samples.

use super::certified::DetBound;
use super::path::{self, PathResult, PathSettings, PathStatus, SearchGraph, SegmentChecker, SegmentStatus};
use super::unionfind::{compact, UnionFind, NONE};
use super::{
    check_q, fixed_configuration, AspectError, AspectMap, AspectSettings, Component, Domain, Evidence,
    Location, MapStats,
};
use crate::kinematics;
use crate::math::wrap_to_pi;
use crate::robot::{Robot, MAX_JOINTS};
use rand::{Rng, SeedableRng};
use rayon::prelude::*;
use std::f64::consts::PI;
use std::sync::atomic::{AtomicU64, AtomicU8, Ordering};
use std::sync::{Mutex, OnceLock};
use std::time::Instant;

const UNKNOWN: u8 = 0;
const VALID: u8 = 1;
const INVALID: u8 = 2;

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
        let t0 = Instant::now();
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
        let vals: Vec<f64> = raw.par_chunks(n).map(|q| kinematics::scaled_det(robot, q)).collect();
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
        // k nearest neighbours of the same sign.
        let knn: Vec<Vec<u32>> = (0..nodes)
            .into_par_iter()
            .map(|i| {
                let a = &samples[i * n..(i + 1) * n];
                let mut best: Vec<(f64, u32)> = Vec::with_capacity(kk + 1);
                let mut d = [0.0; MAX_JOINTS];
                for j in 0..nodes {
                    if j == i || signs[j] != signs[i] {
                        continue;
                    }
                    let d2 = shortest(&periodic, a, &samples[j * n..(j + 1) * n], &mut d[..n]);
                    if best.len() < kk || d2 < best[best.len() - 1].0 {
                        let pos = best.partition_point(|e| e.0 <= d2);
                        best.insert(pos, (d2, j as u32));
                        if best.len() > kk {
                            best.pop();
                        }
                    }
                }
                best.into_iter().map(|e| e.1).collect()
            })
            .collect();
        let mut edges: Vec<(u32, u32)> = knn
            .iter()
            .enumerate()
            .flat_map(|(i, nb)| nb.iter().map(move |&j| ((i as u32).min(j), (i as u32).max(j))))
            .collect();
        edges.par_sort_unstable();
        edges.dedup();
        // Midpoint pre-check.
        let state: Vec<AtomicU8> = edges
            .par_iter()
            .map(|&(a, b)| {
                let qa = &samples[a as usize * n..(a as usize + 1) * n];
                let qb = &samples[b as usize * n..(b as usize + 1) * n];
                let mut d = [0.0; MAX_JOINTS];
                shortest(&periodic, qa, qb, &mut d[..n]);
                let mut qm = [0.0; MAX_JOINTS];
                for j in 0..n {
                    qm[j] = qa[j] + 0.5 * d[j];
                }
                let f = kinematics::scaled_det(robot, &qm[..n]) * signs[a as usize] as f64;
                AtomicU8::new(if f >= eps && f > 0.0 { UNKNOWN } else { INVALID })
            })
            .collect();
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
            state,
            adj_start,
            adj,
            generation: AtomicU64::new(0),
            cache: Mutex::new(Cache { generation: u64::MAX, comp: Vec::new(), components: Vec::new() }),
            bound: OnceLock::new(),
            domain_volume,
            drawn,
            stats: MapStats::default(),
        };
        rm.refresh();
        let t2 = Instant::now();
        let mem = (rm.samples.capacity() * 8
            + rm.signs.capacity()
            + rm.edges.capacity() * 8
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
            let mut d = [0.0; MAX_JOINTS];
            for (e, &(a, b)) in self.edges.iter().enumerate() {
                if self.state[e].load(Ordering::Relaxed) == INVALID {
                    continue;
                }
                let qa = self.node(a);
                let qb = self.node(b);
                shortest(&self.periodic, qa, qb, &mut d[..n]);
                let mut delta = [0i32; MAX_JOINTS];
                for j in 0..n {
                    if self.periodic[j] {
                        delta[slot[j]] = ((qa[j] + d[j] - qb[j]) / (2.0 * PI)).round() as i32;
                    }
                }
                let mask = uf.union(a, b, &delta);
                if mask != 0 {
                    events.push((a, mask));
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
        *cache = Cache { generation: gen, comp: parent, components };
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
            if !ok && old != INVALID {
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
