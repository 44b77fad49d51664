//! The grid sampler over the relevant joints.
//!
//! # Geometry
//! Axis `a` (relevant joint `j_a`, ascending) has `n_a` cells of width `h_a`; node `c` is the
//! centre `lo_a + (c + 1/2) h_a` of cell `c`. A periodic axis covers `[-pi, pi)` with
//! `h = 2 pi / n` and wraps (node `n - 1` neighbours node 0); a non-periodic axis covers its
//! limits `[q_min, q_max]` with `h = (q_max - q_min) / n`, so every node and every cell lies
//! inside the limits. Nodes are numbered row-major, axis 0 outermost.
//!
//! # Labels (one byte per node)
//! Bits 0-1: 0 blocked, 1 `det(DJ) >= eps`, 2 `det(DJ) <= -eps`, 3 subdivided (certified mode).
//! Grid mode, bit `2 + a`: the interior check points of the edge to the `+1` neighbour along
//! axis `a` have the node's label. An edge joins two nodes when both have the same label and
//! the lower node's bit is set.
//!
//! # Certified mode
//! Nodes stand for their cells. A cell is labelled only when [`certified::classify_box`]
//! proves its sign and `mu >= eps` on the whole cell; an inconclusive cell is split in halves
//! per axis up to `subdivision_levels` times. A cell that is partly proven keeps its proven
//! subcells (at the finest level) as extra graph nodes; two proven boxes of one sign that share
//! a face are joined (the straight segment between their centres stays inside the two boxes).
//! A certified component is therefore a union of proven boxes, connected through faces.
//!
//! # Components
//! Union-find in parallel over slabs of axis 0, merged at the seams, then over the subcells;
//! winding offsets detect components that wrap around a periodic axis.

use super::certified::{self, BoxVerdict, DetBound};
use super::eval::RowModel;
use super::path::{self, PathResult, PathSettings, PathStatus, SearchGraph, SegmentChecker, SegmentStatus};
use super::unionfind::{compact, UnionFind, Winding, NONE};
use super::{
    check_q, fixed_configuration, AspectError, AspectMap, AspectSettings, Component, Domain, Evidence,
    Location, MapStats, MAX_GRID_NODES,
};
use crate::kinematics;
use crate::robot::{Robot, MAX_JOINTS};
use rayon::prelude::*;
use std::f64::consts::PI;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::OnceLock;
use std::time::Instant;

const TWO_PI: f64 = 2.0 * PI;
/// Label: blocked.
pub const BLOCKED: u8 = 0;
/// Label: `det(D J) >= eps`.
pub const POS: u8 = 1;
/// Label: `det(D J) <= -eps`.
pub const NEG: u8 = 2;
/// Label: subdivided cell (certified mode).
pub const MIXED: u8 = 3;

/// One axis of the grid.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Axis {
    /// Joint index (0-based).
    pub joint: usize,
    /// Lower end of the axis (rad).
    pub lo: f64,
    /// Cell width (rad).
    pub h: f64,
    /// Number of cells (nodes).
    pub n: usize,
    /// Whether the axis wraps (period `2 pi`).
    pub periodic: bool,
}

impl Axis {
    /// Node coordinate (rad) of cell `c`.
    #[inline]
    pub fn center(&self, c: usize) -> f64 {
        self.lo + (c as f64 + 0.5) * self.h
    }

    /// Position of `x` (rad) in cell units from `lo` (wrapped into `[0, n)` when periodic).
    #[inline]
    pub fn units(&self, x: f64) -> f64 {
        if self.periodic {
            (x - self.lo).rem_euclid(TWO_PI) / self.h
        } else {
            (x - self.lo) / self.h
        }
    }

    /// The cell containing `x`, clamped to the axis.
    #[inline]
    pub fn cell_of(&self, x: f64) -> usize {
        let u = self.units(x).floor();
        if u < 0.0 {
            0
        } else {
            (u as usize).min(self.n - 1)
        }
    }
}

#[inline]
fn label_of(f: f64, eps: f64) -> u8 {
    if f > 0.0 && f >= eps {
        POS
    } else if f < 0.0 && f <= -eps {
        NEG
    } else {
        BLOCKED
    }
}

/// A labelled grid over the relevant joints with its components.
pub struct GridMap {
    robot: Robot,
    settings: AspectSettings,
    axes: Vec<Axis>,
    strides: Vec<usize>,
    n_cells: usize,
    fixed: Vec<f64>,
    labels: Vec<u8>,
    comp: Vec<u32>,
    components: Vec<Component>,
    /// Subcells per axis in a subdivided cell (`2^levels` in certified mode, else 1).
    m: usize,
    /// `m^k`.
    mk: usize,
    sub_strides: Vec<usize>,
    /// Subdivided cells (ascending cell index).
    mixed: Vec<u32>,
    /// Labels of their subcells, `mk` per cell.
    sub_labels: Vec<u8>,
    bound: OnceLock<Option<DetBound>>,
    stats: MapStats,
}

/// Bytes per node of a grid build, without the union-find offsets: the label (1) and the
/// union-find parent, later the component id (4). Measured: `peak_build_bytes` of the CRX at
/// resolution 40 is 5 bytes per node on the joint-limit box, 13 on the torus (4 periodic axes).
pub const BUILD_BYTES_PER_NODE: u128 = 5;

/// Estimated peak memory (bytes) of building a grid of `nodes` nodes with `periodic` periodic
/// axes: [`BUILD_BYTES_PER_NODE`] plus a 2-byte wrap offset per periodic axis, per node.
pub fn build_bytes(nodes: u128, periodic: usize) -> u128 {
    nodes.saturating_mul(BUILD_BYTES_PER_NODE + 2 * periodic as u128)
}

fn too_large(axes: &[Axis], total: u128, settings: &AspectSettings, subcells: bool) -> AspectError {
    let mut shape = axes.iter().map(|a| a.n.to_string()).collect::<Vec<_>>().join(" x ");
    if subcells {
        shape = format!("{shape} cells plus subcells");
    }
    let periodic = axes.iter().filter(|a| a.periodic).count();
    AspectError::TooLarge {
        shape,
        nodes: total,
        max: settings.max_nodes,
        bytes: build_bytes(total, periodic),
        certified: settings.certified,
    }
}

impl GridMap {
    /// Build the map: label the grid and find its components.
    ///
    /// # Errors
    /// Invalid settings, a grid above `max_nodes`, a robot whose `det J` depends on no joint,
    /// or certified mode on a robot [`certified::degree_bounds`] does not cover.
    pub fn build(robot: &Robot, settings: &AspectSettings) -> Result<GridMap, AspectError> {
        let t0 = Instant::now();
        let rel = kinematics::relevant_joints(robot);
        let joints: Vec<usize> = (0..robot.dof()).filter(|&i| rel[i]).collect();
        if joints.is_empty() {
            return Err(AspectError::NoRelevantJoints(robot.name.clone()));
        }
        let k = joints.len();
        settings.validate(k)?;
        let axes: Vec<Axis> = joints
            .iter()
            .enumerate()
            .map(|(a, &j)| {
                let n = settings.resolution_of(a, k);
                let lim = &robot.joints[j].limits;
                let periodic = settings.domain == Domain::Torus || lim.continuous;
                if periodic {
                    Axis { joint: j, lo: -PI, h: TWO_PI / n as f64, n, periodic }
                } else {
                    Axis { joint: j, lo: lim.q_min, h: (lim.q_max - lim.q_min) / n as f64, n, periodic }
                }
            })
            .collect();
        let total: u128 = axes.iter().map(|a| a.n as u128).product();
        if total > settings.max_nodes as u128 || total > MAX_GRID_NODES as u128 {
            return Err(too_large(&axes, total, settings, false));
        }
        let n_cells = total as usize;
        let mut strides = vec![1usize; k];
        for a in (0..k - 1).rev() {
            strides[a] = strides[a + 1] * axes[a + 1].n;
        }
        let m = if settings.certified { 1usize << settings.subdivision_levels } else { 1 };
        let mk = m.pow(k as u32);
        // certified mode: even one subdivided cell must fit (levels 8 on 4 axes: 2^32 subcells)
        let one_mixed = total + if settings.certified { mk as u128 } else { 0 };
        if one_mixed > settings.max_nodes as u128 || one_mixed > MAX_GRID_NODES as u128 {
            return Err(too_large(&axes, one_mixed, settings, true));
        }
        let mut sub_strides = vec![1usize; k];
        for a in (0..k - 1).rev() {
            sub_strides[a] = sub_strides[a + 1] * m;
        }
        let fixed = fixed_configuration(robot);
        let mut g = GridMap {
            robot: robot.clone(),
            settings: settings.clone(),
            axes,
            strides,
            n_cells,
            fixed,
            labels: Vec::new(),
            comp: Vec::new(),
            components: Vec::new(),
            m,
            mk,
            sub_strides,
            mixed: Vec::new(),
            sub_labels: Vec::new(),
            bound: OnceLock::new(),
            stats: MapStats::default(),
        };
        if settings.certified {
            let b = DetBound::compute(robot, &joints, &g.fixed).ok_or_else(|| {
                AspectError::Unsupported(format!(
                    "certified mode needs a 3-joint position or 6-joint pose robot (robot `{}`: {:?}, {} joints)",
                    robot.name,
                    robot.task,
                    robot.dof()
                ))
            })?;
            let _ = g.bound.set(Some(b));
        }
        let t1 = Instant::now();
        let evals = if settings.certified { g.label_certified()? } else { g.label_grid() };
        let t2 = Instant::now();
        let peak = g.find_components();
        let t3 = Instant::now();
        let sub_count = g.mixed.len() * g.mk;
        g.stats = MapStats {
            axes: joints,
            resolution: g.axes.iter().map(|a| a.n).collect(),
            nodes: g.comp.len() as u64,
            grid_nodes: n_cells as u64,
            mixed_cells: g.mixed.len() as u64,
            subcells: sub_count as u64,
            evaluations: evals,
            edges: 0,
            label_seconds: (t2 - t1).as_secs_f64(),
            component_seconds: (t3 - t2).as_secs_f64(),
            total_seconds: (t3 - t0).as_secs_f64(),
            memory_bytes: g.memory_bytes(),
            peak_build_bytes: peak.max(g.memory_bytes()),
            threads: rayon::current_num_threads(),
        };
        Ok(g)
    }

    /// Bytes held by the arrays.
    pub fn memory_bytes(&self) -> u64 {
        (self.labels.capacity()
            + 4 * self.comp.capacity()
            + self.sub_labels.capacity()
            + 4 * self.mixed.capacity()
            + self.components.capacity() * std::mem::size_of::<Component>()) as u64
    }

    /// The axes.
    pub fn axes(&self) -> &[Axis] {
        &self.axes
    }

    /// Number of grid nodes (cells).
    pub fn cell_count(&self) -> usize {
        self.n_cells
    }

    /// Label bits 0-1 of cell `c`: [`BLOCKED`], [`POS`], [`NEG`] or [`MIXED`].
    pub fn label(&self, c: usize) -> u8 {
        self.labels[c] & 3
    }

    /// Component of graph node `v` ([`NONE`] if blocked).
    pub fn component_of(&self, v: u32) -> u32 {
        self.comp[v as usize]
    }

    /// Cell index of per-axis cell coordinates.
    pub fn cell_index(&self, coords: &[usize]) -> usize {
        coords.iter().zip(&self.strides).map(|(c, s)| c * s).sum()
    }

    /// Per-axis coordinates of cell `c`.
    pub fn cell_coords(&self, c: usize, out: &mut [usize]) {
        let mut rem = c;
        for a in 0..self.axes.len() {
            out[a] = rem / self.strides[a];
            rem %= self.strides[a];
        }
    }

    /// The component that covers the point with map coordinates `x` (one per axis, rad):
    /// the containing cell's, or, for a subdivided cell, the containing subcell's.
    pub fn component_at(&self, x: &[f64]) -> u32 {
        let mut c = [0usize; MAX_JOINTS];
        for (a, ax) in self.axes.iter().enumerate() {
            c[a] = ax.cell_of(x[a]);
        }
        let ci = self.cell_index(&c[..self.axes.len()]);
        if self.labels[ci] & 3 == MIXED {
            self.subcell_at(ci, &c, x).map(|v| self.comp[v as usize]).unwrap_or(NONE)
        } else {
            self.comp[ci]
        }
    }

    fn subcell_at(&self, ci: usize, c: &[usize], x: &[f64]) -> Option<u32> {
        let slot = self.mixed.binary_search(&(ci as u32)).ok()?;
        let mut local = 0;
        for (a, ax) in self.axes.iter().enumerate() {
            let u = ax.units(x[a]) - c[a] as f64;
            let s = ((u * self.m as f64).floor().max(0.0) as usize).min(self.m - 1);
            local += s * self.sub_strides[a];
        }
        Some((self.n_cells + slot * self.mk + local) as u32)
    }

    /// A full configuration at the node coordinates `x` (one per axis).
    fn config_at(&self, x: &[f64]) -> [f64; MAX_JOINTS] {
        let mut q = [0.0; MAX_JOINTS];
        q[..self.fixed.len()].copy_from_slice(&self.fixed);
        for (a, ax) in self.axes.iter().enumerate() {
            q[ax.joint] = x[a];
        }
        q
    }

    fn has_next(&self, a: usize, c: usize) -> bool {
        self.axes[a].periodic || c + 1 < self.axes[a].n
    }

    /// Grid mode labelling, in parallel over rows. Returns the number of evaluations.
    fn label_grid(&mut self) -> u64 {
        let k = self.axes.len();
        let inner = k - 1;
        let ni = self.axes[inner].n;
        let model = RowModel::new(&self.robot, self.axes[inner].joint, &self.fixed);
        let checks = self.settings.edge_checks;
        let eps = self.settings.eps;
        let mut ts = [0.0; 7];
        for (t, v) in ts.iter_mut().enumerate().take(checks) {
            *v = (t + 1) as f64 / (checks + 1) as f64;
        }
        let evals = AtomicU64::new(0);
        let mut labels = vec![0u8; self.n_cells];
        let this = &*self;
        let n = this.robot.dof();
        // sin/cos of the inner angle at the nodes and the interior check points, shared by
        // every row: column 0 the node, columns 1..=checks the check points.
        let ax_in = &self.axes[inner];
        let sc: Vec<(f64, f64)> = (0..ni)
            .flat_map(|j| {
                let th = ax_in.center(j);
                std::iter::once(th)
                    .chain(ts.iter().take(checks).map(move |t| th + t * ax_in.h))
                    .collect::<Vec<_>>()
            })
            .map(|th| model.angle(th).sin_cos())
            .collect();
        let w = checks + 1;
        labels.par_chunks_mut(ni).enumerate().for_each(|(row, out)| {
            let mut idx = [0usize; MAX_JOINTS];
            let mut rem = row;
            for a in (0..inner).rev() {
                idx[a] = rem % this.axes[a].n;
                rem /= this.axes[a].n;
            }
            let mut x = [0.0; MAX_JOINTS];
            for a in 0..inner {
                x[a] = this.axes[a].center(idx[a]);
            }
            let q = this.config_at(&x[..k]);
            let base = model.row(&this.robot, &q[..n]);
            let mut sh = [[base; 7]; MAX_JOINTS - 1];
            let mut local = 0u64;
            for a in 0..inner {
                if !this.has_next(a, idx[a]) {
                    continue;
                }
                for t in 0..checks {
                    let mut qs = q;
                    qs[this.axes[a].joint] += ts[t] * this.axes[a].h;
                    sh[a][t] = model.row(&this.robot, &qs[..n]);
                }
            }
            for (j, o) in out.iter_mut().enumerate() {
                let (sj, cj) = sc[j * w];
                let lab = label_of(base.eval_sc(sj, cj), eps);
                local += 1;
                let mut byte = lab;
                if lab != BLOCKED {
                    for (a, sha) in sh.iter().enumerate().take(inner) {
                        if !this.has_next(a, idx[a]) {
                            continue;
                        }
                        let mut ok = true;
                        for ev in sha.iter().take(checks) {
                            local += 1;
                            if label_of(ev.eval_sc(sj, cj), eps) != lab {
                                ok = false;
                                break;
                            }
                        }
                        if ok {
                            byte |= 4 << a;
                        }
                    }
                    if this.has_next(inner, j) {
                        let mut ok = true;
                        for t in 0..checks {
                            local += 1;
                            let (st, ct) = sc[j * w + 1 + t];
                            if label_of(base.eval_sc(st, ct), eps) != lab {
                                ok = false;
                                break;
                            }
                        }
                        if ok {
                            byte |= 4 << inner;
                        }
                    }
                }
                *o = byte;
            }
            evals.fetch_add(local, Ordering::Relaxed);
        });
        self.labels = labels;
        evals.into_inner()
    }

    /// Certified labelling with subdivision, in parallel over rows.
    fn label_certified(&mut self) -> Result<u64, AspectError> {
        let k = self.axes.len();
        let inner = k - 1;
        let ni = self.axes[inner].n;
        let bound = self.bound.get().and_then(|b| b.as_ref()).expect("bound computed").clone();
        let eps = self.settings.eps;
        let m = self.m;
        let mk = self.mk;
        let evals = AtomicU64::new(0);
        // subdivided cells kept so far; labelling stops once they exceed max_nodes
        let kept = AtomicU64::new(0);
        let over = AtomicBool::new(false);
        let limit = (self.settings.max_nodes as u128).min(MAX_GRID_NODES as u128);
        let mut labels = vec![0u8; self.n_cells];
        let this = &*self;
        let n = this.robot.dof();
        let rows: Vec<Vec<(u32, Vec<u8>)>> = labels
            .par_chunks_mut(ni)
            .enumerate()
            .map(|(row, out)| {
                let mut mixed = Vec::new();
                let mut coords = [0usize; MAX_JOINTS];
                let mut rem = row;
                for a in (0..inner).rev() {
                    coords[a] = rem % this.axes[a].n;
                    rem /= this.axes[a].n;
                }
                let mut local = 0u64;
                let mut r = [0.0; MAX_JOINTS];
                for ax in &this.axes {
                    r[ax.joint] = 0.5 * ax.h;
                }
                for (j, o) in out.iter_mut().enumerate() {
                    if over.load(Ordering::Relaxed) {
                        break;
                    }
                    coords[inner] = j;
                    let mut x = [0.0; MAX_JOINTS];
                    for a in 0..k {
                        x[a] = this.axes[a].center(coords[a]);
                    }
                    let q = this.config_at(&x[..k]);
                    local += 1;
                    let v = certified::classify_box(&this.robot, &bound, eps, &q[..n], &r[..n]);
                    *o = match v {
                        BoxVerdict::Positive => POS,
                        BoxVerdict::Negative => NEG,
                        BoxVerdict::Blocked => BLOCKED,
                        BoxVerdict::Unknown if m == 1 => BLOCKED,
                        BoxVerdict::Unknown => {
                            let mut sub = vec![0u8; mk];
                            let s0 = [0usize; MAX_JOINTS];
                            this.subdivide(&bound, &coords[..k], &s0[..k], m, &mut sub, &mut local);
                            let pos = sub.iter().filter(|&&l| l == POS).count();
                            let neg = sub.iter().filter(|&&l| l == NEG).count();
                            if pos == mk {
                                POS
                            } else if neg == mk {
                                NEG
                            } else if pos + neg == 0 {
                                BLOCKED
                            } else {
                                let c = kept.fetch_add(1, Ordering::Relaxed) as u128 + 1;
                                if this.n_cells as u128 + c * mk as u128 > limit {
                                    over.store(true, Ordering::Relaxed);
                                }
                                mixed.push(((row * ni + j) as u32, sub));
                                MIXED
                            }
                        }
                    };
                }
                evals.fetch_add(local, Ordering::Relaxed);
                mixed
            })
            .collect();
        self.labels = labels;
        let count: usize = rows.iter().map(|r| r.len()).sum();
        let total = self.n_cells as u128 + (count as u128) * (mk as u128);
        if over.into_inner() || total > limit {
            // with `over`, labelling stopped early: `total` is a lower bound
            return Err(too_large(&self.axes, total, &self.settings, true));
        }
        self.mixed = Vec::with_capacity(count);
        self.sub_labels = Vec::with_capacity(count * mk);
        for row in rows {
            for (c, sub) in row {
                self.mixed.push(c);
                self.sub_labels.extend_from_slice(&sub);
            }
        }
        Ok(evals.into_inner())
    }

    /// Classify the children of the box of subcells `[s0, s0 + size)` of cell `coords` and fill
    /// `sub` with the proven labels at the finest level.
    #[allow(clippy::too_many_arguments)]
    fn subdivide(
        &self,
        bound: &DetBound,
        coords: &[usize],
        s0: &[usize],
        size: usize,
        sub: &mut [u8],
        evals: &mut u64,
    ) {
        let k = self.axes.len();
        let half = size / 2;
        let n = self.robot.dof();
        for child in 0..(1usize << k) {
            let mut cs = [0usize; MAX_JOINTS];
            let mut x = [0.0; MAX_JOINTS];
            let mut r = [0.0; MAX_JOINTS];
            for a in 0..k {
                let ax = &self.axes[a];
                cs[a] = s0[a] + if child >> (k - 1 - a) & 1 == 1 { half } else { 0 };
                let hs = ax.h / self.m as f64;
                x[a] = ax.lo + coords[a] as f64 * ax.h + (cs[a] as f64 + 0.5 * half as f64) * hs;
                r[ax.joint] = 0.5 * half as f64 * hs;
            }
            let q = self.config_at(&x[..k]);
            *evals += 1;
            let v = certified::classify_box(&self.robot, bound, self.settings.eps, &q[..n], &r[..n]);
            let fill = match v {
                BoxVerdict::Positive => Some(POS),
                BoxVerdict::Negative => Some(NEG),
                BoxVerdict::Blocked => None,
                BoxVerdict::Unknown => {
                    if half > 1 {
                        self.subdivide(bound, coords, &cs[..k], half, sub, evals);
                    }
                    None
                }
            };
            if let Some(l) = fill {
                // Fill the block [cs, cs + half)^k.
                let cnt = half.pow(k as u32);
                for t in 0..cnt {
                    let mut rem = t;
                    let mut idx = 0;
                    for a in (0..k).rev() {
                        let o = rem % half;
                        rem /= half;
                        idx += (cs[a] + o) * self.sub_strides[a];
                    }
                    sub[idx] = l;
                }
            }
        }
    }

    /// Neighbour cell of `c` (coordinates `cc`) along axis `a` in direction `dir` (+1 or -1):
    /// its index and the period step (+1 / -1 when the step wraps, else 0).
    #[inline]
    fn neighbor_cell(&self, c: usize, cc: &[usize], a: usize, dir: i32) -> Option<(usize, i32)> {
        let ax = &self.axes[a];
        let s = self.strides[a];
        if dir > 0 {
            if cc[a] + 1 < ax.n {
                Some((c + s, 0))
            } else if ax.periodic {
                Some((c + s - ax.n * s, 1))
            } else {
                None
            }
        } else if cc[a] > 0 {
            Some((c - s, 0))
        } else if ax.periodic {
            Some((c + (ax.n - 1) * s, -1))
        } else {
            None
        }
    }

    fn periodic_slots(&self) -> (usize, [Option<usize>; MAX_JOINTS]) {
        let mut slot = [None; MAX_JOINTS];
        let mut np = 0;
        for (a, ax) in self.axes.iter().enumerate() {
            if ax.periodic {
                slot[a] = Some(np);
                np += 1;
            }
        }
        (np, slot)
    }

    /// Union-find over the grid (parallel slabs + seams), then the subcells. Returns the peak
    /// bytes of the arrays.
    fn find_components(&mut self) -> u64 {
        let k = self.axes.len();
        let n_cells = self.n_cells;
        let total = n_cells + self.mixed.len() * self.mk;
        let (np, slot) = self.periodic_slots();
        let mut parent: Vec<u32> = (0..total as u32).into_par_iter().collect();
        let mut off: Vec<i16> = vec![0; total * np];
        let peak = (self.labels.len() + self.sub_labels.len() + 4 * total + 2 * total * np) as u64;
        let require_mid = !self.settings.certified;
        let n0 = self.axes[0].n;
        let stride0 = self.strides[0];
        let threads = rayon::current_num_threads().max(1);
        let want = (4 * threads).min(n0).max(1);
        let layers_per = n0.div_ceil(want);
        let slabs = n0.div_ceil(layers_per);
        let slab_nodes = layers_per * stride0;
        let labels = &self.labels;
        let this = &*self;
        let edge_ok = |i: usize, j: usize, a: usize| -> bool {
            let l = labels[i] & 3;
            (l == POS || l == NEG) && labels[j] & 3 == l && (!require_mid || labels[i] & (4 << a) != 0)
        };
        let delta_for = |a: usize, step: i32| -> Winding {
            let mut d = [0i32; MAX_JOINTS];
            if step != 0 {
                if let Some(s) = slot[a] {
                    d[s] = step;
                }
            }
            d
        };
        let mut events: Vec<(u32, u8)> = {
            let (pcells, _) = parent.split_at_mut(n_cells);
            let (ocells, _) = off.split_at_mut(n_cells * np);
            let pch: Vec<&mut [u32]> = pcells.chunks_mut(slab_nodes).collect();
            let och: Vec<&mut [i16]> = if np > 0 {
                ocells.chunks_mut(slab_nodes * np).collect()
            } else {
                (0..pch.len()).map(|_| <&mut [i16]>::default()).collect()
            };
            debug_assert_eq!(pch.len(), slabs);
            pch.into_par_iter()
                .zip(och)
                .enumerate()
                .map(|(s, (pc, oc))| {
                    let base = s * slab_nodes;
                    let len = pc.len();
                    let layer_end = ((s + 1) * layers_per).min(n0);
                    let mut uf = UnionFind::new(pc, oc, np, base as u32);
                    let mut ev = Vec::new();
                    let mut cc = [0usize; MAX_JOINTS];
                    this.cell_coords(base, &mut cc);
                    for i in base..base + len {
                        let l = labels[i] & 3;
                        if l == POS || l == NEG {
                            for a in 0..k {
                                let Some((j, step)) = this.neighbor_cell(i, &cc, a, 1) else {
                                    continue;
                                };
                                if a == 0 && (cc[0] + 1 >= layer_end || step != 0) {
                                    continue; // seam
                                }
                                if !edge_ok(i, j, a) {
                                    continue;
                                }
                                let mask = uf.union(i as u32, j as u32, &delta_for(a, step));
                                if mask != 0 {
                                    ev.push((i as u32, mask));
                                }
                            }
                        }
                        // Odometer.
                        for a in (0..k).rev() {
                            cc[a] += 1;
                            if cc[a] < this.axes[a].n {
                                break;
                            }
                            cc[a] = 0;
                        }
                    }
                    ev
                })
                .reduce(Vec::new, |mut a, mut b| {
                    a.append(&mut b);
                    a
                })
        };
        // Seams and subcells, sequentially on the whole array.
        let mut uf = UnionFind::new(&mut parent, &mut off, np, 0);
        for s in 0..slabs {
            let last = ((s + 1) * layers_per).min(n0) - 1;
            let (next, step) = if last + 1 < n0 {
                (last + 1, 0)
            } else if self.axes[0].periodic {
                (0, 1)
            } else {
                continue;
            };
            for r in 0..stride0 {
                let i = last * stride0 + r;
                let j = next * stride0 + r;
                if edge_ok(i, j, 0) {
                    let mask = uf.union(i as u32, j as u32, &delta_for(0, step));
                    if mask != 0 {
                        events.push((i as u32, mask));
                    }
                }
            }
        }
        if !self.mixed.is_empty() {
            let m = self.m;
            let mk = self.mk;
            let mut cc = [0usize; MAX_JOINTS];
            let mut sc = [0usize; MAX_JOINTS];
            for (slotc, &cell) in self.mixed.iter().enumerate() {
                let c = cell as usize;
                self.cell_coords(c, &mut cc);
                for local in 0..mk {
                    let lab = self.sub_labels[slotc * mk + local];
                    if lab == BLOCKED {
                        continue;
                    }
                    let id = (n_cells + slotc * mk + local) as u32;
                    let mut rem = local;
                    for a in 0..k {
                        sc[a] = rem / self.sub_strides[a];
                        rem %= self.sub_strides[a];
                    }
                    for a in 0..k {
                        if sc[a] + 1 < m {
                            let nb = slotc * mk + local + self.sub_strides[a];
                            if self.sub_labels[nb] == lab {
                                uf.union(id, (n_cells + nb) as u32, &[0; MAX_JOINTS]);
                            }
                        } else if let Some((c2, step)) = self.neighbor_cell(c, &cc, a, 1) {
                            let l2 = self.labels[c2] & 3;
                            let d = delta_for(a, step);
                            let mask = if l2 == lab {
                                uf.union(id, c2 as u32, &d)
                            } else if l2 == MIXED {
                                let s2 = self.mixed.binary_search(&(c2 as u32)).expect("mixed cell");
                                let l2local = local - sc[a] * self.sub_strides[a];
                                if self.sub_labels[s2 * mk + l2local] == lab {
                                    uf.union(id, (n_cells + s2 * mk + l2local) as u32, &d)
                                } else {
                                    0
                                }
                            } else {
                                0
                            };
                            if mask != 0 {
                                events.push((id, mask));
                            }
                        }
                        if sc[a] == 0 {
                            if let Some((c2, step)) = self.neighbor_cell(c, &cc, a, -1) {
                                if self.labels[c2] & 3 == lab {
                                    let mask = uf.union(id, c2 as u32, &delta_for(a, step));
                                    if mask != 0 {
                                        events.push((id, mask));
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
        drop(uf);
        drop(off);
        let sub_labels = &self.sub_labels;
        let count = compact(&mut parent, |i| {
            if i < n_cells {
                let l = labels[i] & 3;
                l == POS || l == NEG
            } else {
                sub_labels[i - n_cells] != BLOCKED
            }
        }) as usize;
        // Component statistics.
        let mut nodes = vec![0u64; count];
        let mut vol = vec![0.0f64; count];
        let mut rep = vec![NONE; count];
        let mut sign = vec![0i8; count];
        let cell_vol: f64 = self.axes.iter().map(|a| a.h).product();
        let sub_vol = cell_vol / self.mk as f64;
        for (i, &cid) in parent.iter().enumerate() {
            if cid == NONE {
                continue;
            }
            let c = cid as usize;
            nodes[c] += 1;
            if i < n_cells {
                vol[c] += cell_vol;
            } else {
                vol[c] += sub_vol;
            }
            if rep[c] == NONE {
                rep[c] = i as u32;
                let l = if i < n_cells { labels[i] & 3 } else { sub_labels[i - n_cells] };
                sign[c] = if l == POS { 1 } else { -1 };
            }
        }
        let mut wraps = vec![0u8; count];
        for (node, mask) in events {
            let c = parent[node as usize];
            if c != NONE {
                wraps[c as usize] |= mask;
            }
        }
        let components: Vec<Component> = (0..count)
            .map(|c| {
                let mut x = [0.0; MAX_JOINTS];
                self.node_position(rep[c], &mut x[..k]);
                let q = self.config_at(&x[..k]);
                Component {
                    id: c as u32,
                    sign: sign[c],
                    nodes: nodes[c],
                    volume: vol[c],
                    wraps: (0..k).map(|a| slot[a].map(|s| wraps[c] >> s & 1 == 1).unwrap_or(false)).collect(),
                    representative: q[..self.robot.dof()].to_vec(),
                }
            })
            .collect();
        self.comp = parent;
        self.components = components;
        peak
    }

    /// Map coordinates (rad, one per axis) of graph node `v`: a cell centre or a subcell centre.
    pub fn node_position(&self, v: u32, out: &mut [f64]) {
        let v = v as usize;
        let mut cc = [0usize; MAX_JOINTS];
        if v < self.n_cells {
            self.cell_coords(v, &mut cc);
            for (a, ax) in self.axes.iter().enumerate() {
                out[a] = ax.center(cc[a]);
            }
        } else {
            let slot = (v - self.n_cells) / self.mk;
            let mut local = (v - self.n_cells) % self.mk;
            self.cell_coords(self.mixed[slot] as usize, &mut cc);
            for (a, ax) in self.axes.iter().enumerate() {
                let s = local / self.sub_strides[a];
                local %= self.sub_strides[a];
                let hs = ax.h / self.m as f64;
                out[a] = ax.lo + cc[a] as f64 * ax.h + (s as f64 + 0.5) * hs;
            }
        }
    }

    /// Label of graph node `v` ([`POS`], [`NEG`] or [`BLOCKED`]).
    fn node_label(&self, v: u32) -> u8 {
        let v = v as usize;
        if v < self.n_cells {
            let l = self.labels[v] & 3;
            if l == MIXED {
                BLOCKED
            } else {
                l
            }
        } else {
            self.sub_labels[v - self.n_cells]
        }
    }

    /// The bound used by the path re-check (computed on first use; `None` for robots the
    /// derivation does not cover).
    pub fn det_bound(&self) -> Option<&DetBound> {
        self.bound.get_or_init(|| DetBound::compute(&self.robot, &self.stats.axes, &self.fixed)).as_ref()
    }

    fn checker(&self, ps: &PathSettings) -> SegmentChecker<'_> {
        SegmentChecker {
            robot: &self.robot,
            eps: self.settings.eps,
            bound: self.det_bound(),
            check_step: ps.check_step,
            min_step: ps.min_step,
            collision: None,
        }
    }

    fn locate_with(&self, q: &[f64], ps: &PathSettings) -> Result<Location, AspectError> {
        check_q(&self.robot, q)?;
        let f = kinematics::scaled_det(&self.robot, q);
        let mu = f.abs();
        if self.settings.domain == Domain::Limits && !self.robot.within_limits(q) {
            return Ok(Location::OutsideLimits);
        }
        let lab = label_of(f, self.settings.eps);
        if lab == BLOCKED {
            return Ok(Location::Singular { mu });
        }
        let s = if lab == POS { 1.0 } else { -1.0 };
        let k = self.axes.len();
        let mut x = [0.0; MAX_JOINTS];
        let mut cc = [0usize; MAX_JOINTS];
        for (a, ax) in self.axes.iter().enumerate() {
            x[a] = q[ax.joint];
            cc[a] = ax.cell_of(x[a]);
        }
        let ci = self.cell_index(&cc[..k]);
        let certified = self.settings.certified;
        // Containing box first.
        let containing =
            if self.labels[ci] & 3 == MIXED { self.subcell_at(ci, &cc, &x[..k]) } else { Some(ci as u32) };
        if certified {
            if let Some(v) = containing {
                if self.node_label(v) == lab && self.comp[v as usize] != NONE {
                    return Ok(Location::Component {
                        id: self.comp[v as usize],
                        sign: s as i8,
                        node: v,
                        mu,
                        proven: true,
                    });
                }
            }
        }
        let mut cands: Vec<(f64, u32)> = Vec::new();
        let push = |v: u32, cands: &mut Vec<(f64, u32)>| {
            if self.node_label(v) != lab || self.comp[v as usize] == NONE {
                return;
            }
            let mut p = [0.0; MAX_JOINTS];
            self.node_position(v, &mut p[..k]);
            let mut d2 = 0.0;
            for a in 0..k {
                let mut d = p[a] - x[a];
                if self.axes[a].periodic {
                    d = crate::math::wrap_to_pi(d);
                }
                d2 += d * d;
            }
            cands.push((d2, v));
        };
        let n3 = 3usize.pow(k as u32);
        for t in 0..n3 {
            let mut rem = t;
            let mut nc = [0usize; MAX_JOINTS];
            let mut ok = true;
            let mut centre = true;
            for a in 0..k {
                let o = (rem % 3) as i64 - 1;
                rem /= 3;
                if o != 0 {
                    centre = false;
                }
                let ax = &self.axes[a];
                let mut c = cc[a] as i64 + o;
                if c < 0 || c >= ax.n as i64 {
                    if ax.periodic {
                        c = c.rem_euclid(ax.n as i64);
                    } else {
                        ok = false;
                        break;
                    }
                }
                nc[a] = c as usize;
            }
            if !ok {
                continue;
            }
            let c2 = self.cell_index(&nc[..k]);
            if self.labels[c2] & 3 == MIXED {
                // Subcells: of the containing cell always, of neighbours for k <= 3.
                if centre || k <= 3 {
                    let slot = self.mixed.binary_search(&(c2 as u32)).expect("mixed");
                    for local in 0..self.mk {
                        push((self.n_cells + slot * self.mk + local) as u32, &mut cands);
                    }
                }
            } else {
                push(c2 as u32, &mut cands);
            }
        }
        cands.sort_by(|a, b| a.0.total_cmp(&b.0));
        cands.dedup_by_key(|c| c.1);
        let checker = self.checker(ps);
        for &(_, v) in cands.iter().take(24) {
            let mut p = [0.0; MAX_JOINTS];
            self.node_position(v, &mut p[..k]);
            let mut target = [0.0; MAX_JOINTS];
            target[..q.len()].copy_from_slice(q);
            for (a, ax) in self.axes.iter().enumerate() {
                let mut t = p[a];
                if ax.periodic {
                    t = x[a] + crate::math::wrap_to_pi(t - x[a]);
                }
                target[ax.joint] = t;
            }
            let chk = checker.check(q, &target[..q.len()], s);
            let accept = match chk.status {
                SegmentStatus::Proven => true,
                SegmentStatus::Sampled => !certified,
                SegmentStatus::Failed => false,
            };
            if accept {
                return Ok(Location::Component {
                    id: self.comp[v as usize],
                    sign: s as i8,
                    node: v,
                    mu,
                    proven: certified && chk.status == SegmentStatus::Proven,
                });
            }
        }
        Ok(Location::Blocked { mu })
    }

    /// A 2D slice of component ids for pictures: axes `ax0`, `ax1` (map axis indices), the
    /// other axes at the map coordinates `at` (rad, one per axis; entries of `ax0`, `ax1`
    /// ignored). Returns `(nx, ny, ids)` with `ids[iy * nx + ix]` ([`NONE`] where blocked),
    /// sampled at `nx x ny` points over the two axes' ranges.
    pub fn slice(&self, ax0: usize, ax1: usize, at: &[f64], nx: usize, ny: usize) -> Vec<u32> {
        let k = self.axes.len();
        let (a0, a1) = (&self.axes[ax0], &self.axes[ax1]);
        (0..ny * nx)
            .into_par_iter()
            .map(|p| {
                let (iy, ix) = (p / nx, p % nx);
                let mut x = [0.0; MAX_JOINTS];
                x[..k].copy_from_slice(&at[..k]);
                x[ax0] = a0.lo + (ix as f64 + 0.5) * (a0.h * a0.n as f64) / nx as f64;
                x[ax1] = a1.lo + (iy as f64 + 0.5) * (a1.h * a1.n as f64) / ny as f64;
                self.component_at(&x[..k])
            })
            .collect()
    }
}

impl SearchGraph for GridMap {
    fn robot(&self) -> &Robot {
        &self.robot
    }
    fn dims(&self) -> usize {
        self.axes.len()
    }
    fn axis_joint(&self, a: usize) -> usize {
        self.axes[a].joint
    }
    fn periodic(&self, a: usize) -> bool {
        self.axes[a].periodic
    }
    fn node_count(&self) -> usize {
        self.comp.len()
    }
    fn position(&self, v: u32, out: &mut [f64]) {
        self.node_position(v, out)
    }
    fn neighbors(&self, v: u32, out: &mut Vec<u32>) {
        out.clear();
        let k = self.axes.len();
        let lab = self.node_label(v);
        if lab == BLOCKED {
            return;
        }
        let vi = v as usize;
        let mut cc = [0usize; MAX_JOINTS];
        if vi < self.n_cells {
            self.cell_coords(vi, &mut cc);
            for a in 0..k {
                for dir in [1i32, -1] {
                    let Some((j, _)) = self.neighbor_cell(vi, &cc, a, dir) else {
                        continue;
                    };
                    let lj = self.labels[j] & 3;
                    if lj == lab {
                        let ok = self.settings.certified
                            || if dir > 0 {
                                self.labels[vi] & (4 << a) != 0
                            } else {
                                self.labels[j] & (4 << a) != 0
                            };
                        if ok {
                            out.push(j as u32);
                        }
                    } else if lj == MIXED {
                        // Facing subcells of a subdivided neighbour.
                        let slot = self.mixed.binary_search(&(j as u32)).expect("mixed");
                        let face = if dir > 0 { 0 } else { self.m - 1 };
                        for local in 0..self.mk {
                            if (local / self.sub_strides[a]) % self.m != face {
                                continue;
                            }
                            let w = self.n_cells + slot * self.mk + local;
                            if self.sub_labels[w - self.n_cells] == lab {
                                out.push(w as u32);
                            }
                        }
                    }
                }
            }
        } else {
            let slot = (vi - self.n_cells) / self.mk;
            let local = (vi - self.n_cells) % self.mk;
            let c = self.mixed[slot] as usize;
            self.cell_coords(c, &mut cc);
            for a in 0..k {
                let sa = (local / self.sub_strides[a]) % self.m;
                for dir in [1i32, -1] {
                    let inside = if dir > 0 { sa + 1 < self.m } else { sa > 0 };
                    if inside {
                        let l2 =
                            if dir > 0 { local + self.sub_strides[a] } else { local - self.sub_strides[a] };
                        if self.sub_labels[slot * self.mk + l2] == lab {
                            out.push((self.n_cells + slot * self.mk + l2) as u32);
                        }
                        continue;
                    }
                    let Some((c2, _)) = self.neighbor_cell(c, &cc, a, dir) else {
                        continue;
                    };
                    let l2 = self.labels[c2] & 3;
                    if l2 == lab {
                        out.push(c2 as u32);
                    } else if l2 == MIXED {
                        let s2 = self.mixed.binary_search(&(c2 as u32)).expect("mixed");
                        let face = if dir > 0 { 0 } else { self.m - 1 };
                        let l2local = local - sa * self.sub_strides[a] + face * self.sub_strides[a];
                        if self.sub_labels[s2 * self.mk + l2local] == lab {
                            out.push((self.n_cells + s2 * self.mk + l2local) as u32);
                        }
                    }
                }
            }
        }
    }
}

impl AspectMap for GridMap {
    fn robot(&self) -> &Robot {
        &self.robot
    }
    fn domain(&self) -> Domain {
        self.settings.domain
    }
    fn evidence(&self) -> Evidence {
        if self.settings.certified {
            Evidence::Certified
        } else {
            Evidence::Grid
        }
    }
    fn settings(&self) -> &AspectSettings {
        &self.settings
    }
    fn components(&self) -> Vec<Component> {
        self.components.clone()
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
        let evidence = self.evidence();
        let (na, nb, sign) = match (&la, &lb) {
            (
                Location::Component { id: ia, node: na, sign, .. },
                Location::Component { id: ib, node: nb, .. },
            ) => {
                if ia != ib {
                    return Ok(PathResult::failed(
                        PathStatus::NotConnected,
                        format!("different components ({ia} and {ib}, {evidence} evidence)"),
                        la.clone(),
                        lb.clone(),
                        evidence,
                    ));
                }
                (*na, *nb, *sign as f64)
            }
            _ => {
                return Ok(PathResult::failed(
                    PathStatus::NotLocated,
                    "an end is not inside a component".into(),
                    la.clone(),
                    lb.clone(),
                    evidence,
                ))
            }
        };
        let checker = self.checker(ps);
        let need_proof = self.settings.certified && checker.bound.is_some();
        Ok(path::plan(
            self,
            &checker,
            qa,
            qb,
            sign,
            na,
            nb,
            self.settings.domain,
            evidence,
            need_proof,
            ps,
            la,
            lb,
        ))
    }
}
