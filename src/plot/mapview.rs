//! The aspect-map picture shared by `aspects --png`, `connect --png`, `plan --out` and
//! `scan --plan --out`: which two joints a picture of a [`GridMap`] draws (a slice when the map
//! has more than two relevant joints), how configurations map to figure points (periodic
//! joints wrapped), the legend, the caption and the trace strip under a sliced picture.
//! All angles are in rad.

use super::figures::{self, AspectFigure, LegendEntry, MapRaster, Marker, PathTrace, Polyline, TraceStrip};
use super::PlotError;
use crate::aspects::grid::GridMap;
use crate::aspects::unionfind::NONE;
use crate::aspects::workspace::{self, singular_curves};
use crate::aspects::{AspectMap, AspectSettings, Component, Sampler};
use crate::robot::Robot;
use std::f64::consts::PI;

/// The name of joint `j` (0-based) in figures and tables: `q1`, `q2`, ...
pub fn joint_name(j: usize) -> String {
    format!("q{}", j + 1)
}

/// The joints among `axes` along which component `c` wraps, as `q1 q4` (`none` when it wraps along none).
pub fn wraps_str(c: &Component, axes: &[usize]) -> String {
    let w: Vec<String> = axes.iter().zip(&c.wraps).filter(|(_, &w)| w).map(|(&j, _)| joint_name(j)).collect();
    if w.is_empty() {
        "none".into()
    } else {
        w.join(" ")
    }
}

/// The range of map axis `a` for pictures.
pub fn axis_range(map: &GridMap, a: usize) -> (f64, f64) {
    let ax = map.axes()[a];
    (ax.lo, ax.lo + ax.h * ax.n as f64)
}

fn parse_slice(s: &str, robot: &Robot) -> Result<Vec<(usize, f64)>, PlotError> {
    let mut out = Vec::new();
    for tok in s.split(',') {
        let (name, val) = tok
            .split_once('=')
            .ok_or_else(|| PlotError::Slice(format!("--slice: `{tok}` is not `qN=value`")))?;
        let name = name.trim();
        let j: usize = name
            .strip_prefix('q')
            .and_then(|d| d.parse().ok())
            .filter(|&j: &usize| j >= 1 && j <= robot.dof())
            .ok_or_else(|| {
                PlotError::Slice(format!("--slice: `{name}` is not a joint q1..q{}", robot.dof()))
            })?;
        let v = crate::math::parse_number(val).map_err(|why| PlotError::Slice(format!("--slice: {why}")))?;
        out.push((j - 1, v));
    }
    Ok(out)
}

/// The two joints a grid-map picture draws (`picture_axes(..).ax`), with their ranges and
/// periodicity: maps configurations to figure points.
pub struct MapView {
    /// Joint index drawn along x.
    pub j0: usize,
    /// Joint index drawn along y.
    pub j1: usize,
    xr: (f64, f64),
    yr: (f64, f64),
    px: bool,
    py: bool,
}

impl MapView {
    /// The view of map axes `ax` (indices into `g.axes()`).
    pub fn new(g: &GridMap, ax: (usize, usize)) -> Self {
        let (a0, a1) = ax;
        let axes = g.axes();
        MapView {
            j0: axes[a0].joint,
            j1: axes[a1].joint,
            xr: axis_range(g, a0),
            yr: axis_range(g, a1),
            px: axes[a0].periodic,
            py: axes[a1].periodic,
        }
    }

    /// The figure point (rad) of configuration `q`, wrapped into the figure's ranges.
    pub fn point(&self, q: &[f64]) -> (f64, f64) {
        (wrap_into(q[self.j0], self.xr, self.px), wrap_into(q[self.j1], self.yr, self.py))
    }

    /// A joint path as figure polylines, split where a periodic coordinate wraps.
    pub fn pieces<'a>(&self, qs: impl Iterator<Item = &'a [f64]>) -> Vec<Vec<(f64, f64)>> {
        let pts: Vec<(f64, f64)> = qs.map(|q| (q[self.j0], q[self.j1])).collect();
        wrap_pieces(&pts, self.xr, self.yr, self.px, self.py)
    }
}

/// `v` mapped into the range `r` when periodic (period 2 pi), else unchanged.
fn wrap_into(v: f64, r: (f64, f64), periodic: bool) -> f64 {
    if periodic {
        r.0 + (v - r.0).rem_euclid(2.0 * PI)
    } else {
        v
    }
}

/// Split a polyline (map coordinates) where a periodic coordinate wraps, after mapping it into
/// the figure's ranges.
fn wrap_pieces(
    pts: &[(f64, f64)],
    xr: (f64, f64),
    yr: (f64, f64),
    px: bool,
    py: bool,
) -> Vec<Vec<(f64, f64)>> {
    let mut pieces: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
    let mut prev: Option<(f64, f64)> = None;
    for &(x, y) in pts {
        let w = (wrap_into(x, xr, px), wrap_into(y, yr, py));
        if let Some(p) = prev {
            // Densify so the wrap point is found within a small step.
            let steps = (((x - p.0).abs().max((y - p.1).abs())) / 0.02).ceil().max(1.0) as usize;
            for s in 1..=steps {
                let t = s as f64 / steps as f64;
                let (xx, yy) = (p.0 + t * (x - p.0), p.1 + t * (y - p.1));
                let ww = (wrap_into(xx, xr, px), wrap_into(yy, yr, py));
                let last = *pieces.last().unwrap().last().unwrap();
                if (ww.0 - last.0).abs() > PI || (ww.1 - last.1).abs() > PI {
                    pieces.push(Vec::new());
                }
                pieces.last_mut().unwrap().push(ww);
            }
        } else {
            pieces.last_mut().unwrap().push(w);
        }
        prev = Some((x, y));
    }
    pieces.retain(|p| p.len() >= 2);
    pieces
}

/// Components listed in a picture: every one with a pixel in the raster, largest first, at most
/// [`figures::COLORS_PER_SIGN`] of each sign (each gets a colour of its own; the rest are grey
/// and the caption says how many were listed).
fn legend_for(comps: &[Component], ids: &[u32], axes: &[usize], max: usize) -> Vec<LegendEntry> {
    let mut px = vec![0usize; comps.len()];
    for &id in ids {
        if id != NONE && (id as usize) < comps.len() {
            px[id as usize] += 1;
        }
    }
    let mut order: Vec<usize> = (0..comps.len()).filter(|&c| px[c] > 0).collect();
    order.sort_by_key(|&c| std::cmp::Reverse(px[c]));
    // At most `COLORS_PER_SIGN` of each sign: each listed component has a colour of its own.
    let (mut np, mut nn) = (0, 0);
    order.retain(|&c| {
        let k = if comps[c].sign > 0 { &mut np } else { &mut nn };
        *k += 1;
        *k <= figures::COLORS_PER_SIGN
    });
    let total_vol: f64 = comps.iter().map(|c| c.volume).sum::<f64>().max(1e-300);
    order
        .into_iter()
        .take(max)
        .map(|c| {
            let cc = &comps[c];
            LegendEntry {
                id: cc.id,
                sign: cc.sign,
                label: format!(
                    "#{} det J {} 0, {}, {}",
                    cc.id,
                    if cc.sign > 0 { ">" } else { "<" },
                    {
                        let f = 100.0 * cc.volume / total_vol;
                        if f >= 0.1 {
                            format!("{f:.1} %")
                        } else {
                            format!("{f:.2} %")
                        }
                    },
                    if cc.wraps.iter().any(|&w| w) {
                        format!("wraps {}", wraps_str(cc, axes))
                    } else {
                        "no wrap".to_string()
                    }
                ),
            }
        })
        .collect()
}

/// What a map picture draws: the two free map axes and the values (rad) of every other joint.
pub struct Picture {
    /// The two map axes drawn (indices into `GridMap::axes()`), x then y.
    pub ax: (usize, usize),
    /// The configuration (rad) whose other joints the picture's plane holds.
    pub base: Vec<f64>,
    /// Caption lines about the slice.
    pub note: Vec<String>,
    /// The relevant joints the picture fixes (a slice), with their values (rad).
    pub fixed: Vec<(usize, f64)>,
    /// Fraction of the slice where `mu >= eps` (sampled on a 32 x 32 grid).
    pub nonsingular: f64,
}

impl Picture {
    /// `slice at q4 = 1.000, q5 = 1.300` (empty for a picture of the whole map).
    pub fn slice_text(&self) -> String {
        if self.fixed.is_empty() {
            return String::new();
        }
        let parts: Vec<String> =
            self.fixed.iter().map(|&(j, v)| format!("{} = {:.3}", joint_name(j), v)).collect();
        format!("slice at {}", parts.join(", "))
    }
}

/// Values tried, in order, for the relevant joints a default slice fixes (rad): generic
/// values, away from the multiples of `pi/2` where wrists and elbows line up.
const SLICE_CANDIDATES: [f64; 6] = [1.0, -1.1, 0.6, 2.2, -2.0, 0.35];

/// Fraction of a 32 x 32 sample of the slice (axes `ax` free, the others at `base`) where
/// `mu >= eps`.
fn nonsingular_fraction(map: &GridMap, ax: (usize, usize), base: &[f64], eps: f64) -> f64 {
    let robot = map.robot();
    let (xr, yr) = (axis_range(map, ax.0), axis_range(map, ax.1));
    let (j0, j1) = (map.axes()[ax.0].joint, map.axes()[ax.1].joint);
    let n = 32;
    let mut q = base.to_vec();
    let mut ok = 0;
    for iy in 0..n {
        for ix in 0..n {
            q[j0] = xr.0 + (ix as f64 + 0.5) * (xr.1 - xr.0) / n as f64;
            q[j1] = yr.0 + (iy as f64 + 0.5) * (yr.1 - yr.0) / n as f64;
            if crate::kinematics::manipulability(robot, &q) >= eps {
                ok += 1;
            }
        }
    }
    ok as f64 / (n * n) as f64
}

/// Choose the two axes of the picture and the slice values of the other relevant joints.
pub fn picture_axes(map: &GridMap, slice: Option<&str>, q0: Option<&[f64]>) -> Result<Picture, PlotError> {
    let robot = map.robot();
    let axes: Vec<usize> = map.axes().iter().map(|a| a.joint).collect();
    let mut base = vec![0.0; robot.dof()];
    if let Some(q) = q0 {
        base.copy_from_slice(q);
    }
    let mut fixed: Vec<usize> = Vec::new();
    if let Some(s) = slice {
        for (j, v) in parse_slice(s, robot)? {
            if !axes.contains(&j) {
                return Err(PlotError::Slice(format!(
                    "--slice: {} is not a relevant joint (det J does not depend on it)",
                    joint_name(j)
                )));
            }
            base[j] = v;
            fixed.push(j);
        }
    }
    let free: Vec<usize> = (0..axes.len()).filter(|&a| !fixed.contains(&axes[a])).collect();
    let (a0, a1) = match free.len() {
        0 | 1 => return Err(PlotError::Slice("--slice leaves fewer than two relevant joints free".into())),
        2 => (free[0], free[1]),
        _ => (free[0], free[1]),
    };
    let others: Vec<usize> = (0..axes.len()).filter(|&a| a != a0 && a != a1).collect();
    let eps = map.settings().eps;
    // Joints neither a configuration nor --slice sets: a generic value each, the first of
    // the candidates whose slice is mostly nonsingular (q4 = q5 = 0 of a 6R arm is a wrist
    // singularity: det J vanishes on the whole slice there).
    let unset: Vec<usize> =
        others.iter().copied().filter(|&a| q0.is_none() && !fixed.contains(&axes[a])).collect();
    let mut default_note = None;
    if !unset.is_empty() {
        let mut best: Option<(f64, Vec<f64>)> = None;
        for c in 0..SLICE_CANDIDATES.len() {
            let mut b = base.clone();
            for (k, &a) in unset.iter().enumerate() {
                let v = SLICE_CANDIDATES[(c + k) % SLICE_CANDIDATES.len()];
                let (lo, hi) = axis_range(map, a);
                b[axes[a]] = if v > lo && v < hi { v } else { lo + 0.37 * (hi - lo) };
            }
            let f = nonsingular_fraction(map, (a0, a1), &b, eps);
            if best.as_ref().is_none_or(|(bf, _)| f > *bf) {
                best = Some((f, b));
            }
            if f >= 0.5 {
                break;
            }
        }
        if let Some((_, b)) = best {
            base = b;
        }
        default_note = Some("(default slice: --slice to choose)".to_string());
    }
    let fixed_vals: Vec<(usize, f64)> = others.iter().map(|&a| (axes[a], base[axes[a]])).collect();
    let nonsingular = if others.is_empty() { 1.0 } else { nonsingular_fraction(map, (a0, a1), &base, eps) };
    let mut pic = Picture { ax: (a0, a1), base, note: Vec::new(), fixed: fixed_vals, nonsingular };
    if !pic.fixed.is_empty() {
        pic.note.push(pic.slice_text());
        pic.note.push(format!("mu >= eps on {:.0} % of the slice", 100.0 * pic.nonsingular));
        pic.note.extend(default_note);
    }
    Ok(pic)
}

/// The map's construction mode: `roadmap`, `certified` or `grid`.
pub fn mode_name(s: &AspectSettings) -> &'static str {
    match (s.sampler, s.certified) {
        (Sampler::Roadmap, _) => "roadmap",
        (_, true) => "certified",
        _ => "grid",
    }
}

/// The small print of a map picture, from the settings of the map that was drawn (`map`:
/// domain, sampler, eps, grid) — never from defaults — and what else made the picture
/// (`path_eps` when the paths were checked with another eps, `extra` lines such as the scene).
pub fn map_caption(
    robot: &str,
    map: &AspectSettings,
    grid: &[usize],
    n_components: usize,
    path_eps: Option<f64>,
    extra: &[String],
) -> Vec<String> {
    let mut note = vec![
        format!("robot {robot}"),
        format!("domain {}, {} mode", map.domain, mode_name(map)),
        format!("eps = {:e}", map.eps),
    ];
    if let Some(e) = path_eps.filter(|e| *e != map.eps) {
        note.push(format!("path checked with eps = {e:e}"));
    }
    note.push(format!("grid {}", grid.iter().map(|n| n.to_string()).collect::<Vec<_>>().join(" x ")));
    note.push(format!("{n_components} components in the map"));
    note.extend(extra.iter().cloned());
    note
}

/// The extra small print of a `connect --scene` picture: what the paths and verdicts rest on
/// (the roadmap with the scene, `evidence`) and what the background is (the collision-free
/// grid map: the obstacles are not drawn in it).
pub fn scene_caption(scene: &str, evidence: &str) -> Vec<String> {
    vec![
        format!("paths and verdicts: roadmap over all joints with scene {scene} ({evidence} evidence)"),
        "background: the grid map of the relevant joints; collisions drawn in this plane only (the roadmap's paths also move the other joints)".into(),
    ]
}

/// The trace of a joint path (configurations `qs` at parameters `t`) for the strip under a
/// sliced picture: `s det(D J)` (`s` the sign at the first sample) and the distance from the
/// slice `pic` draws.
pub fn path_trace(g: &GridMap, pic: &Picture, label: &str, t: &[f64], qs: &[&[f64]]) -> PathTrace {
    let robot = g.robot();
    let s0 = qs.first().map(|q| crate::kinematics::scaled_det(robot, q).signum()).unwrap_or(1.0);
    let periodic = |j: usize| g.axes().iter().find(|a| a.joint == j).map(|a| a.periodic).unwrap_or(false);
    let dist = |q: &[f64]| {
        pic.fixed
            .iter()
            .map(|&(j, v)| {
                let d = q[j] - v;
                if periodic(j) { (d + PI).rem_euclid(2.0 * PI) - PI } else { d }.abs()
            })
            .fold(0.0, f64::max)
    };
    PathTrace {
        label: label.to_string(),
        t: t.to_vec(),
        sdet: qs.iter().map(|q| s0 * crate::kinematics::scaled_det(robot, q)).collect(),
        slice_distance: qs.iter().map(|q| dist(q)).collect(),
    }
}

/// The polyline through `waypoints` with extra points so that no step is longer than `step`
/// (rad, joint-space norm): a trace sampled only at the waypoints would miss what happens
/// between them.
pub fn densify(waypoints: &[Vec<f64>], step: f64) -> Vec<Vec<f64>> {
    let mut out: Vec<Vec<f64>> = Vec::new();
    for (k, w) in waypoints.iter().enumerate() {
        if k > 0 {
            let p = &waypoints[k - 1];
            let len = w.iter().zip(p).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt();
            let n = ((len / step).ceil() as usize).clamp(1, 10_000);
            for i in 1..n {
                let t = i as f64 / n as f64;
                out.push(p.iter().zip(w).map(|(a, b)| a + t * (b - a)).collect());
            }
        }
        out.push(w.clone());
    }
    out
}

/// Cumulative joint-space length (rad) of a polyline of configurations: the parameter of a
/// trace whose path has no times.
pub fn arc_length(qs: &[&[f64]]) -> Vec<f64> {
    let mut out = Vec::with_capacity(qs.len());
    let mut l = 0.0;
    for (k, q) in qs.iter().enumerate() {
        if k > 0 {
            l += q.iter().zip(qs[k - 1]).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt();
        }
        out.push(l);
    }
    out
}

/// Draw the map picture: the slice `pic` of `g` with markers and paths. The caption comes
/// from `g`'s own settings; `path_eps` is the eps the paths were checked with (shown when it
/// differs from the map's).
#[allow(clippy::too_many_arguments)]
pub fn draw_map(
    g: &GridMap,
    pic: &Picture,
    png: &std::path::Path,
    robot: &Robot,
    settings: &AspectSettings,
    markers: Vec<Marker>,
    paths: Vec<Polyline>,
    title_extra: &str,
) -> Result<(), PlotError> {
    let fig = map_figure(g, pic, robot, Some(settings.eps), markers, paths, title_extra, &[])?;
    figures::aspect_map(png, &fig.figure())?;
    Ok(())
}

/// The parts of an aspect figure (it borrows them).
pub struct MapFigure {
    title: String,
    x_label: String,
    y_label: String,
    xr: (f64, f64),
    yr: (f64, f64),
    n: usize,
    ids: Vec<u32>,
    legend: Vec<LegendEntry>,
    curves: Vec<workspace::Segment>,
    markers: Vec<Marker>,
    paths: Vec<Polyline>,
    /// The caption lines.
    pub note: Vec<String>,
}

impl MapFigure {
    /// The figure to draw (borrowing the parts).
    pub fn figure(&self) -> AspectFigure<'_> {
        AspectFigure {
            title: self.title.clone(),
            x_label: self.x_label.clone(),
            y_label: self.y_label.clone(),
            raster: MapRaster { x_range: self.xr, y_range: self.yr, nx: self.n, ny: self.n, ids: &self.ids },
            components: self.legend.clone(),
            curves: &self.curves,
            markers: self.markers.clone(),
            paths: self.paths.clone(),
            note: self.note.clone(),
        }
    }
}

/// The parts of the aspect figure of slice `pic` of `g` with `markers` and `paths`; the caption
/// comes from `g`'s settings, with `path_eps` when it differs and the `extra` lines.
#[allow(clippy::too_many_arguments)]
pub fn map_figure(
    g: &GridMap,
    pic: &Picture,
    robot: &Robot,
    path_eps: Option<f64>,
    markers: Vec<Marker>,
    paths: Vec<Polyline>,
    title_extra: &str,
    extra: &[String],
) -> Result<MapFigure, PlotError> {
    map_figure_with(g, pic, robot, path_eps, markers, paths, title_extra, extra, None)
}

/// Id of the "in collision" region of a picture.
const COLL: u32 = u32::MAX - 1;

/// [`map_figure`] with, when `collision` is given, the configurations of the picture's plane
/// (the other joints at `pic`'s base) in collision shaded dark grey and listed with `collision`'s
/// legend text.
#[allow(clippy::too_many_arguments)]
pub fn map_figure_with(
    g: &GridMap,
    pic: &Picture,
    robot: &Robot,
    path_eps: Option<f64>,
    markers: Vec<Marker>,
    paths: Vec<Polyline>,
    title_extra: &str,
    extra: &[String],
    collision: Option<(&crate::collision::CollisionModel, String)>,
) -> Result<MapFigure, PlotError> {
    let (a0, a1) = pic.ax;
    let axes = g.axes();
    let (j0, j1) = (axes[a0].joint, axes[a1].joint);
    let xr = axis_range(g, a0);
    let yr = axis_range(g, a1);
    let at: Vec<f64> = axes.iter().map(|ax| pic.base[ax.joint]).collect();
    let n = 800;
    let mut ids = g.slice(a0, a1, &at, n, n);
    let (mut coll_entry, mut coll_note) = (None, None);
    if let Some((cm, text)) = &collision {
        use rayon::prelude::*;
        // Checked on a 400 x 400 raster (each check covers 2 x 2 picture samples).
        let m = n / 2;
        let hit: Vec<bool> = (0..m * m)
            .into_par_iter()
            .map(|p| {
                let (iy, ix) = (p / m, p % m);
                let mut q = pic.base.clone();
                q[j0] = xr.0 + (ix as f64 + 0.5) * (xr.1 - xr.0) / m as f64;
                q[j1] = yr.0 + (iy as f64 + 0.5) * (yr.1 - yr.0) / m as f64;
                cm.first_collision(&q).is_some()
            })
            .collect();
        for (k, id) in ids.iter_mut().enumerate() {
            let (iy, ix) = (k / n, k % n);
            if hit[(iy / 2) * m + ix / 2] {
                *id = COLL;
            }
        }
        if hit.iter().any(|&h| h) {
            coll_entry = Some(LegendEntry { id: COLL, sign: 0, label: text.clone() });
        } else {
            coll_note = Some(format!("nothing {text}"));
        }
    }
    let comps = g.components();
    let axis_joints: Vec<usize> = axes.iter().map(|a| a.joint).collect();
    let mut legend = legend_for(&comps, &ids, &axis_joints, 2 * figures::COLORS_PER_SIGN);
    legend.extend(coll_entry);
    // Sample the curves slightly beyond periodic ranges so a curve on the border is drawn.
    let pad =
        |r: (f64, f64), p: bool| if p { (r.0 - 0.01 * (r.1 - r.0), r.1 + 0.01 * (r.1 - r.0)) } else { r };
    let curves = singular_curves(
        robot,
        j0,
        j1,
        &pic.base,
        pad(xr, axes[a0].periodic),
        pad(yr, axes[a1].periodic),
        707,
        707,
    );
    let mut in_pic: Vec<u32> = ids.iter().copied().filter(|&i| i != NONE && i != COLL).collect();
    in_pic.sort_unstable();
    in_pic.dedup();
    let mut extra_lines: Vec<String> = extra.to_vec();
    extra_lines.extend(coll_note);
    let listed = legend.iter().filter(|e| e.id != COLL).count();
    if listed < in_pic.len() {
        extra_lines.push(format!(
            "{listed} of the {} components in this picture listed (others grey)",
            in_pic.len()
        ));
    }
    extra_lines.extend(pic.note.iter().cloned());
    let grid: Vec<usize> = axes.iter().map(|a| a.n).collect();
    let note = map_caption(&robot.name, g.settings(), &grid, comps.len(), path_eps, &extra_lines);
    let title = if pic.fixed.is_empty() {
        format!("Aspects of {}{}", robot.name, title_extra)
    } else {
        format!("Aspects of {}, {}-{} slice{}", robot.name, joint_name(j0), joint_name(j1), title_extra)
    };
    Ok(MapFigure {
        title,
        x_label: format!("{} [rad]", joint_name(j0)),
        y_label: format!("{} [rad]", joint_name(j1)),
        xr,
        yr,
        n,
        ids,
        legend,
        curves,
        markers,
        paths,
        note,
    })
}

/// The picture of one planned motion on the map `g` (`plan --out`, `scan --plan --out`):
/// start and goal, the path (configurations `qs` at times `t`, s), and for a map with more
/// than two relevant joints, where the picture is a slice at `q0`, the trace strip with the
/// true `s det(D J)` along the path and its distance from the slice. `job` names the problem
/// in the title (e.g. `AMC`, `PtP`), `eps` is the eps the path was planned with.
#[allow(clippy::too_many_arguments)]
pub fn path_picture(
    g: &GridMap,
    robot: &Robot,
    q0: &[f64],
    qt: &[f64],
    t: &[f64],
    qs: &[Vec<f64>],
    label: &str,
    job: &str,
    eps: f64,
    png: &std::path::Path,
) -> Result<(), PlotError> {
    let pic = picture_axes(g, None, Some(q0))?;
    let view = MapView::new(g, pic.ax);
    let (x0, y0) = view.point(q0);
    let (x1, y1) = view.point(qt);
    let markers = vec![
        Marker { x: x0, y: y0, label: "q0".into(), filled: true },
        Marker { x: x1, y: y1, label: "qT".into(), filled: true },
    ];
    let refs: Vec<&[f64]> = qs.iter().map(|q| q.as_slice()).collect();
    let paths = vec![Polyline { pieces: view.pieces(refs.iter().copied()), label: label.to_string() }];
    let title_extra = format!(": {job} path (eps {eps:e})");
    let mut extra = Vec::new();
    if !pic.fixed.is_empty() {
        extra.push("path drawn projected onto the slice;".to_string());
        extra.push("the strip below holds along it".to_string());
    }
    let fig = map_figure(g, &pic, robot, Some(eps), markers, paths, &title_extra, &extra)?;
    let strip = (!pic.fixed.is_empty()).then(|| TraceStrip {
        t_label: "t [s]".into(),
        eps,
        traces: vec![path_trace(g, &pic, label, t, &refs)],
    });
    figures::aspect_map_with_traces(png, &fig.figure(), strip.as_ref())?;
    Ok(())
}

/// One path of a [`CollisionSlice`] picture.
pub struct SlicePath {
    /// Its name in the legend and the collision notes (e.g. `q0 -> qT`).
    pub name: String,
    /// Its duration (s), shown in the legend.
    pub duration: f64,
    /// Times (s) and configurations (rad) along it; at least one sample.
    pub samples: Vec<(f64, Vec<f64>)>,
    /// Mark its last configuration (an open marker with its name).
    pub end_marker: bool,
}

/// What `plan pair --map-png` draws: the aspect map `map` of a position robot seen in the
/// plane of joints `axes` (0-based), the other joints at `q0` (rad); configurations in
/// collision with `collision` shaded dark grey; the `paths` projected onto the plane.
pub struct CollisionSlice<'a> {
    /// The grid aspect map (its robot is the robot drawn).
    pub map: &'a GridMap,
    /// Start configuration (rad): the slice and the `q0` marker.
    pub q0: &'a [f64],
    /// Goal configuration (rad): the `qT` marker.
    pub qt: &'a [f64],
    /// The joints along x and y (0-based, distinct, < dof).
    pub axes: (usize, usize),
    /// The collision model whose collisions are shaded, if any.
    pub collision: Option<&'a crate::collision::CollisionModel>,
    /// The status of the `q0 -> qT` solve, in the caption.
    pub status: &'a str,
    /// The eps (the mu threshold) of the solve, in the caption.
    pub eps: f64,
    /// The paths drawn, in legend order.
    pub paths: &'a [SlicePath],
}

/// Draw `v` into `png` (500 x 500 raster over the joints' sampling ranges).
pub fn collision_slice_png(png: &std::path::Path, v: &CollisionSlice<'_>) -> Result<(), PlotError> {
    use rayon::prelude::*;
    let g = v.map;
    let robot = g.robot();
    let (q0, qt, cm) = (v.q0, v.qt, v.collision);
    let (ja, jb) = v.axes;
    let n = robot.dof();
    if ja >= n || jb >= n || ja == jb || q0.len() != n || qt.len() != n {
        return Err(PlotError::Input(format!(
            "collision slice: axes ({ja}, {jb}) must be two different joints below {n} and q0, qT have {n} values"
        )));
    }
    if let Some(sp) =
        v.paths.iter().find(|sp| sp.samples.is_empty() || sp.samples.iter().any(|(_, q)| q.len() != n))
    {
        return Err(PlotError::Input(format!(
            "collision slice: path `{}` has no samples or a sample without {n} joints",
            sp.name
        )));
    }
    let (xr, yr) = (robot.sampling_range(ja), robot.sampling_range(jb));
    let (nx, ny) = (500usize, 500usize);
    const COLL: u32 = u32::MAX - 1;
    let axes = g.axes().to_vec();
    let ids: Vec<u32> = (0..nx * ny)
        .into_par_iter()
        .map(|p| {
            let (iy, ix) = (p / nx, p % nx);
            let mut q = q0.to_vec();
            q[ja] = xr.0 + (ix as f64 + 0.5) * (xr.1 - xr.0) / nx as f64;
            q[jb] = yr.0 + (iy as f64 + 0.5) * (yr.1 - yr.0) / ny as f64;
            if cm.is_some_and(|m| !m.is_free(&q)) {
                return COLL;
            }
            let x: Vec<f64> = axes
                .iter()
                .map(|a| {
                    let (lo, span) = (a.lo, a.h * a.n as f64);
                    let x = q[a.joint];
                    if a.periodic {
                        lo + (x - lo).rem_euclid(span)
                    } else {
                        x.clamp(lo, lo + span - 1e-12)
                    }
                })
                .collect();
            g.component_at(&x)
        })
        .collect();
    let comps = g.components();
    let mut count = std::collections::HashMap::<u32, usize>::new();
    for &id in &ids {
        *count.entry(id).or_default() += 1;
    }
    let mut shown: Vec<(u32, usize)> = count
        .iter()
        .filter(|(id, n)| **id != NONE && **id != COLL && **n * 500 >= ids.len())
        .map(|(a, b)| (*a, *b))
        .collect();
    shown.sort_by_key(|&(id, n)| (std::cmp::Reverse(n), id));
    let mut legend: Vec<LegendEntry> = shown
        .iter()
        .take(10)
        .map(|&(id, n)| {
            let c = &comps[id as usize];
            LegendEntry {
                id,
                sign: c.sign,
                label: format!(
                    "#{} det J {} 0 ({:.0} % of picture)",
                    id,
                    if c.sign > 0 { ">" } else { "<" },
                    100.0 * n as f64 / ids.len() as f64
                ),
            }
        })
        .collect();
    if let Some(m) = cm {
        legend.push(LegendEntry {
            id: COLL,
            sign: 0,
            label: format!("in collision (scene `{}`)", m.scene_name),
        });
    }
    let curves = crate::aspects::workspace::singular_curves(robot, ja, jb, q0, xr, yr, 400, 400);
    let proj = |q: &[f64]| (q[ja], q[jb]);
    let mut paths = Vec::new();
    let mut markers = vec![
        Marker { x: q0[ja], y: q0[jb], label: "q0".into(), filled: true },
        Marker { x: qt[ja], y: qt[jb], label: "qT".into(), filled: true },
    ];
    let mut hits = Vec::new();
    let mut collide_note = |name: &str, qs: &[(f64, Vec<f64>)]| -> String {
        let Some(m) = cm else { return String::new() };
        match qs.iter().find_map(|(t, q)| m.first_collision(q).map(|p| (t, p))) {
            Some((t, p)) => {
                hits.push(format!("{name} hits at t = {t:.2} s:"));
                hits.push(format!("  {}", m.pair_name(p)));
                match m.pairs[p].b {
                    crate::collision::Other::Obstacle(o) => format!(" (hits `{}`)", m.obstacles[o].name),
                    crate::collision::Other::Body(_) => " (self-collision)".into(),
                }
            }
            None => " (free)".into(),
        }
    };
    for sp in v.paths {
        if sp.end_marker {
            let end = &sp.samples.last().expect("checked: at least one sample").1;
            markers.push(Marker { x: end[ja], y: end[jb], label: sp.name.clone(), filled: false });
        }
        paths.push(Polyline {
            pieces: vec![sp.samples.iter().map(|(_, q)| proj(q)).collect()],
            label: format!("{}, T = {:.3} s{}", sp.name, sp.duration, collide_note(&sp.name, &sp.samples)),
        });
    }
    let others: Vec<String> = (0..robot.dof())
        .filter(|&j| j != ja && j != jb)
        .map(|j| format!("q{} = {:.3}", j + 1, q0[j]))
        .collect();
    let fig = AspectFigure {
        title: format!("{}: aspects and collisions, q{}-q{} plane", robot.name, ja + 1, jb + 1),
        x_label: format!("q{} [rad]", ja + 1),
        y_label: format!("q{} [rad]", jb + 1),
        raster: MapRaster { x_range: xr, y_range: yr, nx, ny, ids: &ids },
        components: legend,
        curves: &curves,
        markers,
        paths,
        note: [
            vec![
                format!("robot {}", robot.name),
                format!("slice: {} (q0)", others.join(", ")),
                "paths: projections of the".into(),
                "  re-integrated trajectories".into(),
                format!("q0 -> qT: {}", v.status),
                format!("eps = {:e}", v.eps),
            ],
            hits,
        ]
        .concat(),
    };
    figures::aspect_map(png, &fig)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::aspects::Domain;
    use crate::robot;

    fn grid(name: &str, domain: Domain, res: usize) -> GridMap {
        let r = robot::bundled(name).unwrap();
        let s = AspectSettings { domain, resolution: vec![res], ..AspectSettings::default() };
        GridMap::build(&r, &s).unwrap()
    }

    /// Issue 14.10: the CRX picture's default slice is not the wrist singularity q4 = q5 = 0
    /// (where det J vanishes on the whole slice), and most of it has mu >= eps.
    #[test]
    fn default_slice_of_the_crx_is_not_singular() {
        let g = grid("crx10ial", Domain::Limits, 8);
        let pic = picture_axes(&g, None, None).unwrap();
        assert_eq!(pic.fixed.len(), 2, "q4 and q5 are fixed: {:?}", pic.fixed);
        assert!(pic.fixed.iter().all(|&(_, v)| v.abs() > 0.1), "{:?}", pic.fixed);
        assert!(pic.nonsingular > 0.5, "mu >= eps on {} of the default slice", pic.nonsingular);
        // What the old default (every unset joint 0) drew: no cell above eps.
        let zero = vec![0.0; g.robot().dof()];
        assert!(nonsingular_fraction(&g, pic.ax, &zero, g.settings().eps) < 0.01);
        assert!(pic.note.iter().any(|l| l.starts_with("slice at q4 = ")), "{:?}", pic.note);
        // An explicit --slice is kept as given.
        let pic = picture_axes(&g, Some("q4=0.3,q5=0"), None).unwrap();
        assert_eq!(pic.fixed, vec![(3, 0.3), (4, 0.0)]);
    }

    /// Issue 14.11: the caption names the domain and mode of the map that was drawn, not the
    /// defaults of whoever asks for the picture (the planner passes default aspect settings).
    #[test]
    fn caption_comes_from_the_map() {
        let g = grid("orth3r", Domain::Torus, 64);
        let pic = picture_axes(&g, None, None).unwrap();
        let planner_settings = AspectSettings { eps: 2e-3, ..AspectSettings::default() };
        assert_eq!(planner_settings.domain, Domain::Limits);
        let fig =
            map_figure(&g, &pic, g.robot(), Some(planner_settings.eps), Vec::new(), Vec::new(), "", &[])
                .unwrap();
        assert!(fig.note.contains(&"domain torus, grid mode".to_string()), "{:?}", fig.note);
        assert!(!fig.note.iter().any(|l| l.contains("limits")), "{:?}", fig.note);
        assert!(fig.note.contains(&"path checked with eps = 2e-3".to_string()), "{:?}", fig.note);
        assert!(fig.note.contains(&"grid 64 x 64".to_string()), "{:?}", fig.note);
        let c = scene_caption("block.toml", "roadmap");
        assert!(c[0].contains("roadmap") && c[0].contains("block.toml"), "{c:?}");
        assert!(c[1].contains("collisions drawn in this plane only"), "{c:?}");
    }

    /// Issue 14.9: the trace says what holds along the path (s det(DJ) and the distance from
    /// the slice), whatever the slice shows.
    #[test]
    fn path_trace_follows_the_path_not_the_slice() {
        let g = grid("crx10ial", Domain::Limits, 8);
        let q0 = [-0.7135, 3.1168, 0.9131, -1.2181, -2.1943, -1.2099];
        let pic = picture_axes(&g, None, Some(&q0)).unwrap();
        assert_eq!(pic.fixed, vec![(3, q0[3]), (4, q0[4])]);
        // Move q4 and q5 away from the slice, then back.
        let qs: Vec<Vec<f64>> = (0..=10)
            .map(|k| {
                let s = (std::f64::consts::PI * k as f64 / 10.0).sin();
                let mut q = q0.to_vec();
                q[3] += 0.8 * s;
                q[4] += 0.5 * s;
                q
            })
            .collect();
        let refs: Vec<&[f64]> = qs.iter().map(|q| q.as_slice()).collect();
        let t = arc_length(&refs);
        let tr = path_trace(&g, &pic, "test", &t, &refs);
        assert_eq!(tr.sdet.len(), 11);
        assert!(tr.sdet[0] > 0.0, "s det(DJ) starts positive");
        let r = g.robot();
        for (q, v) in refs.iter().zip(&tr.sdet) {
            assert!((v.abs() - crate::kinematics::manipulability(r, q)).abs() < 1e-12);
        }
        assert!(tr.slice_distance[0] < 1e-12 && tr.slice_distance[10] < 1e-9);
        assert!((tr.slice_distance[5] - 0.8).abs() < 1e-9, "{:?}", tr.slice_distance);
        assert!(t.windows(2).all(|w| w[1] >= w[0]));
    }

    /// A bad slice is a typed error naming the token, not a panic.
    #[test]
    fn bad_slice_is_a_typed_error_naming_the_token() {
        let g = grid("crx10ial", Domain::Limits, 8);
        for (s, what) in [("q4", "`q4`"), ("q9=1", "`q9`"), ("q4=abc", "abc"), ("q1=0.5", "q1")] {
            match picture_axes(&g, Some(s), None) {
                Err(PlotError::Slice(m)) => assert!(m.contains(what), "{s}: {m}"),
                Err(e) => panic!("{s}: wrong error {e}"),
                Ok(_) => panic!("{s}: accepted"),
            }
        }
    }

    /// The collision slice picture refuses bad axes and empty paths with a typed error
    /// (it indexed out of bounds before it was a library call).
    #[test]
    fn collision_slice_refuses_bad_axes_and_empty_paths() {
        let g = grid("nonorth3r", Domain::Limits, 16);
        let q = [0.1, 0.2, 0.3];
        let png = std::env::temp_dir().join("cuspidal_mapview_never_written.png");
        let v = |axes, paths| CollisionSlice {
            map: &g,
            q0: &q,
            qt: &q,
            axes,
            collision: None,
            status: "optimal",
            eps: 1e-3,
            paths,
        };
        for axes in [(0, 0), (0, 3)] {
            assert!(matches!(collision_slice_png(&png, &v(axes, &[])), Err(PlotError::Input(_))), "{axes:?}");
        }
        let empty = [SlicePath { name: "x".into(), duration: 1.0, samples: Vec::new(), end_marker: true }];
        match collision_slice_png(&png, &v((0, 1), &empty)) {
            Err(PlotError::Input(m)) => assert!(m.contains("`x`"), "{m}"),
            other => panic!("{:?}", other.err()),
        }
        assert!(!png.exists());
    }
}
