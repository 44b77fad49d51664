//! `cuspidal aspects`, `cuspidal workspace` and `cuspidal connect`.

use super::common::*;
use anyhow::{bail, Context, Result};
use clap::Args;
use cuspidal::aspects::grid::GridMap;
use cuspidal::aspects::unionfind::NONE;
use cuspidal::aspects::workspace::{self, singular_curves};
use cuspidal::aspects::{
    self, AspectMap, AspectSettings, Aspects, Component, Domain, Location, PathResult, PathSettings, Sampler,
};
use cuspidal::ik::{self, IkSettings, Target};
use cuspidal::math::Frame;
use cuspidal::plot::figures::{
    self, AspectFigure, LegendEntry, MapRaster, Marker, PathTrace, Polyline, TraceStrip, WorkspaceFigure,
};
use cuspidal::robot::Robot;
use serde_json::json;
use std::f64::consts::PI;
use std::path::PathBuf;
use std::process::ExitCode;

/// Options shared by the map-building commands.
#[derive(Args, Debug, Clone)]
pub struct MapArgs {
    /// Threshold eps on mu = |det(D J)| (m^3 for 3R robots, dimensionless for 6R).
    #[arg(long, default_value_t = 1e-3)]
    pub eps: f64,
    /// Grid nodes per relevant joint: one number for all axes or one per relevant joint
    /// (`24,24,32,24`). Default: 512 for two relevant joints, 96 for three, 24 for four.
    #[arg(long)]
    pub resolution: Option<String>,
    /// Certified mode: label only cells whose sign and mu >= eps are proven by a bound.
    #[arg(long)]
    pub certified: bool,
    /// Certified mode: at most this many halvings of an inconclusive cell.
    #[arg(long, default_value_t = 3)]
    pub levels: u32,
    /// Use the roadmap (PRM over all joints) instead of the grid.
    #[arg(long)]
    pub roadmap: bool,
    /// Roadmap samples.
    #[arg(long, default_value_t = 20000)]
    pub samples: usize,
    /// Roadmap seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Scene file (TOML: obstacles and margin). With a scene the map is a roadmap over all
    /// joints whose samples and edges are collision-checked (links, obstacles, self-collision).
    #[arg(long)]
    pub scene: Option<PathBuf>,
}

impl MapArgs {
    fn settings(&self, robot: &Robot, domain: Domain) -> Result<AspectSettings> {
        let k = cuspidal::kinematics::relevant_joints(robot).iter().filter(|&&r| r).count();
        let resolution = match &self.resolution {
            Some(s) => s
                .split(',')
                .map(|t| {
                    t.trim().parse::<usize>().with_context(|| format!("--resolution: `{t}` is not a count"))
                })
                .collect::<Result<Vec<_>>>()?,
            None => vec![match k {
                0..=2 => 512,
                3 => 96,
                _ => 24,
            }],
        };
        let s = AspectSettings {
            domain,
            eps: self.eps,
            resolution,
            sampler: if self.roadmap { Sampler::Roadmap } else { Sampler::Grid },
            certified: self.certified,
            subdivision_levels: self.levels,
            roadmap_samples: self.samples,
            seed: self.seed,
            ..AspectSettings::default()
        };
        s.validate(if self.roadmap || self.scene.is_some() { robot.dof() } else { k })?;
        Ok(s)
    }
}

#[derive(Args, Debug)]
pub struct AspectsArgs {
    /// Robot file (.toml or .urdf) or bundled name.
    pub robot: String,
    /// No progress spinner (there is none either when stderr is not a terminal).
    #[arg(long)]
    pub quiet: bool,
    /// `torus` (every joint periodic: the aspects of the literature) or `limits` (the joint-limit box).
    #[arg(long, default_value = "torus")]
    pub domain: Domain,
    #[command(flatten)]
    pub map: MapArgs,
    /// Write a PNG of the aspect map (two relevant joints, or a slice, see --slice).
    #[arg(long)]
    pub png: Option<PathBuf>,
    /// For more than two relevant joints: fix the others for the PNG, e.g. `q4=0.3,q5=-1` (rad;
    /// unlisted ones are 0).
    #[arg(long, allow_hyphen_values = true)]
    pub slice: Option<String>,
    /// Machine-readable output.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct WorkspaceArgs {
    /// A 3R positioning robot (file or bundled name).
    pub robot: String,
    /// Output PNG.
    #[arg(long)]
    pub png: PathBuf,
    /// Grid cells per joint over (q2, q3) on the torus.
    #[arg(long, default_value_t = 512)]
    pub resolution: usize,
    /// Pixels along rho.
    #[arg(long, default_value_t = 700)]
    pub width: usize,
    /// Threshold eps on mu for the aspect map.
    #[arg(long, default_value_t = 1e-3)]
    pub eps: f64,
    /// Count IKS per pixel with the IK solver (`ik`) or by rasterising the grid's image (`raster`).
    #[arg(long, default_value = "ik")]
    pub count: String,
    /// Machine-readable summary.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct ConnectArgs {
    /// Robot file (.toml or .urdf) or bundled name.
    pub robot: String,
    /// Start configuration, comma-separated (rad unless --deg).
    #[arg(long, allow_hyphen_values = true)]
    pub q0: String,
    /// Target position x,y,z (m), for position tasks.
    #[arg(long, allow_hyphen_values = true, conflicts_with_all = ["pose", "same_pose"])]
    pub position: Option<String>,
    /// Target pose x,y,z,roll,pitch,yaw (m, rad unless --deg; R = Rz(yaw) Ry(pitch) Rx(roll)).
    #[arg(long, allow_hyphen_values = true, conflicts_with = "same_pose")]
    pub pose: Option<String>,
    /// The target is the pose of q0 (assembly-mode change).
    #[arg(long)]
    pub same_pose: bool,
    /// Angles in degrees.
    #[arg(long)]
    pub deg: bool,
    /// `limits` (default: the joint-limit box, IKS copies q + 2 pi k inside it listed) or `torus`.
    #[arg(long, default_value = "limits")]
    pub domain: Domain,
    #[command(flatten)]
    pub map: MapArgs,
    /// Write a PNG of the IKS and paths on the aspect map.
    #[arg(long)]
    pub png: Option<PathBuf>,
    /// Machine-readable output.
    #[arg(long)]
    pub json: bool,
}

fn joint_name(j: usize) -> String {
    format!("q{}", j + 1)
}

fn sign_str(s: i8) -> &'static str {
    if s > 0 {
        "+"
    } else {
        "-"
    }
}

fn wraps_str(c: &Component, axes: &[usize]) -> String {
    let w: Vec<String> = axes.iter().zip(&c.wraps).filter(|(_, &w)| w).map(|(&j, _)| joint_name(j)).collect();
    if w.is_empty() {
        "none".into()
    } else {
        w.join(" ")
    }
}

/// The range of map axis `a` for pictures.
pub(super) fn axis_range(map: &GridMap, a: usize) -> (f64, f64) {
    let ax = map.axes()[a];
    (ax.lo, ax.lo + ax.h * ax.n as f64)
}

fn parse_slice(s: &str, robot: &Robot) -> Result<Vec<(usize, f64)>> {
    let mut out = Vec::new();
    for tok in s.split(',') {
        let (name, val) =
            tok.split_once('=').with_context(|| format!("--slice: `{tok}` is not `qN=value`"))?;
        let name = name.trim();
        let j: usize = name
            .strip_prefix('q')
            .and_then(|d| d.parse().ok())
            .filter(|&j: &usize| j >= 1 && j <= robot.dof())
            .with_context(|| format!("--slice: `{name}` is not a joint q1..q{}", robot.dof()))?;
        let v = cuspidal::math::parse_number(val).map_err(|why| anyhow::anyhow!("--slice: {why}"))?;
        out.push((j - 1, v));
    }
    Ok(out)
}

/// The two joints a grid-map picture draws (`picture_axes(..).ax`), with their ranges and
/// periodicity: maps configurations to figure points.
pub(super) struct MapView {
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
    pub(super) fn new(g: &GridMap, ax: (usize, usize)) -> Self {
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
    pub(super) fn point(&self, q: &[f64]) -> (f64, f64) {
        (wrap_into(q[self.j0], self.xr, self.px), wrap_into(q[self.j1], self.yr, self.py))
    }

    /// A joint path as figure polylines, split where a periodic coordinate wraps.
    pub(super) fn pieces<'a>(&self, qs: impl Iterator<Item = &'a [f64]>) -> Vec<Vec<(f64, f64)>> {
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

pub(super) struct Picture {
    pub(super) ax: (usize, usize),
    base: Vec<f64>,
    note: Vec<String>,
    /// The relevant joints the picture fixes (a slice), with their values (rad).
    pub(super) fixed: Vec<(usize, f64)>,
    /// Fraction of the slice where `mu >= eps` (sampled on a 32 x 32 grid).
    pub(super) nonsingular: f64,
}

impl Picture {
    /// `slice at q4 = 1.000, q5 = 1.300` (empty for a picture of the whole map).
    pub(super) fn slice_text(&self) -> String {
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
            if cuspidal::kinematics::manipulability(robot, &q) >= eps {
                ok += 1;
            }
        }
    }
    ok as f64 / (n * n) as f64
}

/// Choose the two axes of the picture and the slice values of the other relevant joints.
pub(super) fn picture_axes(map: &GridMap, slice: Option<&str>, q0: Option<&[f64]>) -> Result<Picture> {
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
                bail!("--slice: {} is not a relevant joint (det J does not depend on it)", joint_name(j));
            }
            base[j] = v;
            fixed.push(j);
        }
    }
    let free: Vec<usize> = (0..axes.len()).filter(|&a| !fixed.contains(&axes[a])).collect();
    let (a0, a1) = match free.len() {
        0 | 1 => bail!("--slice leaves fewer than two relevant joints free"),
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

fn build_grid(robot: &Robot, settings: &AspectSettings) -> Result<GridMap> {
    Ok(GridMap::build(robot, settings)?)
}

fn mode_name(s: &AspectSettings) -> &'static str {
    match (s.sampler, s.certified) {
        (Sampler::Roadmap, _) => "roadmap",
        (_, true) => "certified",
        _ => "grid",
    }
}

pub fn aspects_cmd(a: AspectsArgs) -> Result<ExitCode> {
    let robot = load_robot(&a.robot)?;
    let settings = a.map.settings(&robot, a.domain)?;
    let collision = load_collision(&robot, a.map.scene.as_deref())?;
    // A certified map or a roadmap can take minutes: a spinner with the elapsed time on a
    // terminal (none with --quiet or into a pipe).
    let spinner = progress_spinner(
        &format!("building the {} aspect map of {}", mode_name(&settings), robot.name),
        a.quiet,
    );
    let map = aspects::build_with_collision(&robot, &settings, collision);
    if let Some(sp) = spinner {
        sp.finish_and_clear();
    }
    let map = map?;
    let comps = map.components();
    let st = map.stats();
    let total_vol: f64 = comps.iter().map(|c| c.volume).sum::<f64>().max(1e-300);
    let npos = comps.iter().filter(|c| c.sign > 0).count();
    let nneg = comps.len() - npos;
    let mut sorted: Vec<&Component> = comps.iter().collect();
    sorted.sort_by_key(|c| std::cmp::Reverse(c.nodes));
    let mut slice_line = None;
    if let Some(png) = &a.png {
        let Aspects::Grid(g) = &map else {
            bail!("--png needs the grid sampler");
        };
        let pic = picture_axes(g, a.slice.as_deref(), None)?;
        draw_map(g, &pic, png, &robot, &settings, Vec::new(), Vec::new(), "")?;
        if !pic.fixed.is_empty() {
            slice_line = Some(format!(
                "picture: {} ({}), mu >= eps on {:.0} % of it",
                pic.slice_text(),
                if a.slice.is_some() { "--slice" } else { "default; --slice to choose" },
                100.0 * pic.nonsingular
            ));
        }
    }
    let axes_names: Vec<String> = st.axes.iter().map(|&j| joint_name(j)).collect();
    if a.json {
        let cj: Vec<_> = sorted
            .iter()
            .map(|c| {
                let wraps: serde_json::Map<String, serde_json::Value> =
                    st.axes.iter().zip(&c.wraps).map(|(&j, &w)| (joint_name(j), json!(w))).collect();
                json!({
                    "id": c.id, "sign": c.sign, "nodes": c.nodes, "volume": c.volume,
                    "fraction": c.volume / total_vol, "wraps": wraps, "representative": c.representative,
                })
            })
            .collect();
        print_json(&json!({
            "robot": robot.name,
            "domain": settings.domain.to_string(),
            "mode": mode_name(&settings),
            "evidence": map.evidence().to_string(),
            "eps": settings.eps,
            "axes": axes_names,
            "resolution": st.resolution,
            "count": {"total": comps.len(), "positive": npos, "negative": nneg},
            "components": cj,
            "stats": st,
            "png": a.png.as_ref().map(|p| p.display().to_string()),
            "picture_slice": slice_line,
        }))?;
    } else {
        println!(
            "robot {}  domain {}  mode {}  eps {:e}  axes {}  resolution {:?}",
            robot.name,
            settings.domain,
            mode_name(&settings),
            settings.eps,
            axes_names.join(" "),
            st.resolution
        );
        println!("components: {} ({} with det J > 0, {} with det J < 0)", comps.len(), npos, nneg);
        println!("    id  sign       nodes   volume [rad^k]  fraction  wraps");
        for c in sorted.iter().take(40) {
            println!(
                "  {:>4}  {:>4}  {:>10}  {:>14.5}  {:>7.3} %  {}",
                c.id,
                sign_str(c.sign),
                c.nodes,
                c.volume,
                100.0 * c.volume / total_vol,
                wraps_str(c, &st.axes)
            );
        }
        if sorted.len() > 40 {
            println!("  ... {} more", sorted.len() - 40);
        }
        println!(
            "time: label {:.3} s, components {:.3} s, total {:.3} s ({:.2e} nodes/s, {} threads)",
            st.label_seconds,
            st.component_seconds,
            st.total_seconds,
            st.grid_nodes as f64 / st.total_seconds.max(1e-12),
            st.threads
        );
        println!(
            "memory: {:.1} MiB held, {:.1} MiB peak during the build; {} det evaluations",
            st.memory_bytes as f64 / 1048576.0,
            st.peak_build_bytes as f64 / 1048576.0,
            st.evaluations
        );
        if settings.certified {
            println!(
                "certified: {} cells subdivided, {} subcells; every component is a union of proven cells",
                st.mixed_cells, st.subcells
            );
        }
        if let Some(l) = &slice_line {
            println!("{l}");
        }
        if let Some(p) = &a.png {
            println!("wrote {}", p.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// The small print of a map picture, from the settings of the map that was drawn (`map`:
/// domain, sampler, eps, grid) — never from defaults — and what else made the picture
/// (`path_eps` when the paths were checked with another eps, `extra` lines such as the scene).
pub(super) fn map_caption(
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
pub(super) fn scene_caption(scene: &str, evidence: &str) -> Vec<String> {
    vec![
        format!("paths and verdicts: roadmap over all joints with scene {scene} ({evidence} evidence)"),
        "background: the grid map of the relevant joints; collisions drawn in this plane only (the roadmap's paths also move the other joints)".into(),
    ]
}

/// The trace of a joint path (configurations `qs` at parameters `t`) for the strip under a
/// sliced picture: `s det(D J)` (`s` the sign at the first sample) and the distance from the
/// slice `pic` draws.
pub(super) fn path_trace(g: &GridMap, pic: &Picture, label: &str, t: &[f64], qs: &[&[f64]]) -> PathTrace {
    let robot = g.robot();
    let s0 = qs.first().map(|q| cuspidal::kinematics::scaled_det(robot, q).signum()).unwrap_or(1.0);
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
        sdet: qs.iter().map(|q| s0 * cuspidal::kinematics::scaled_det(robot, q)).collect(),
        slice_distance: qs.iter().map(|q| dist(q)).collect(),
    }
}

/// The polyline through `waypoints` with extra points so that no step is longer than `step`
/// (rad, joint-space norm): a trace sampled only at the waypoints would miss what happens
/// between them.
pub(super) fn densify(waypoints: &[Vec<f64>], step: f64) -> Vec<Vec<f64>> {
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
pub(super) fn arc_length(qs: &[&[f64]]) -> Vec<f64> {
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
pub(super) fn draw_map(
    g: &GridMap,
    pic: &Picture,
    png: &std::path::Path,
    robot: &Robot,
    settings: &AspectSettings,
    markers: Vec<Marker>,
    paths: Vec<Polyline>,
    title_extra: &str,
) -> Result<()> {
    let fig = map_figure(g, pic, robot, Some(settings.eps), markers, paths, title_extra, &[])?;
    figures::aspect_map(png, &fig.figure())?;
    Ok(())
}

/// The parts of an aspect figure (it borrows them).
pub(super) struct MapFigure {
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
    note: Vec<String>,
}

impl MapFigure {
    fn figure(&self) -> AspectFigure<'_> {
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

#[allow(clippy::too_many_arguments)]
fn map_figure(
    g: &GridMap,
    pic: &Picture,
    robot: &Robot,
    path_eps: Option<f64>,
    markers: Vec<Marker>,
    paths: Vec<Polyline>,
    title_extra: &str,
    extra: &[String],
) -> Result<MapFigure> {
    map_figure_with(g, pic, robot, path_eps, markers, paths, title_extra, extra, None)
}

/// Id of the "in collision" region of a picture.
const COLL: u32 = u32::MAX - 1;

/// [`map_figure`] with, when `collision` is given, the configurations of the picture's plane
/// (the other joints at `pic`'s base) in collision shaded dark grey and listed with `collision`'s
/// legend text.
#[allow(clippy::too_many_arguments)]
fn map_figure_with(
    g: &GridMap,
    pic: &Picture,
    robot: &Robot,
    path_eps: Option<f64>,
    markers: Vec<Marker>,
    paths: Vec<Polyline>,
    title_extra: &str,
    extra: &[String],
    collision: Option<(&cuspidal::collision::CollisionModel, String)>,
) -> Result<MapFigure> {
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
// Called by `plancmd::path_on_map` (plan --out and scan --plan --out) once it delegates here.
#[allow(clippy::too_many_arguments, dead_code)]
pub(crate) fn path_picture(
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
) -> Result<()> {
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

pub fn workspace_cmd(a: WorkspaceArgs) -> Result<ExitCode> {
    let robot = load_robot(&a.robot)?;
    // the robot and the sizes first: the map of a 6R would be refused for its size instead
    workspace::check_robot(&robot)?;
    workspace::check_sizes(a.resolution, a.width).context("--width / --resolution")?;
    let settings = AspectSettings {
        domain: Domain::Torus,
        eps: a.eps,
        resolution: vec![a.resolution],
        ..AspectSettings::default()
    };
    let map = build_grid(&robot, &settings)?;
    let mut sec = workspace::workspace_section(&robot, Some(&map), a.resolution, a.width)?;
    let method = match a.count.as_str() {
        "raster" => "raster",
        "ik" => {
            workspace::count_by_ik(&mut sec, &robot, Some(&map))?;
            "ik"
        }
        other => bail!("--count: `{other}` is neither `ik` nor `raster`"),
    };
    let mut hist = std::collections::BTreeMap::new();
    let mut cusp = 0usize;
    for (c, s) in sec.counts.iter().zip(&sec.same_aspect) {
        *hist.entry(*c).or_insert(0usize) += 1;
        if *s >= 2 {
            cusp += 1;
        }
    }
    let inside: usize = hist.iter().filter(|(c, _)| **c > 0).map(|(_, n)| n).sum();
    let note = vec![
        format!("robot {}", robot.name),
        format!("IKS counted by {method}"),
        format!("aspects: torus grid {0} x {0}", a.resolution),
        format!("eps = {:e}", a.eps),
        format!("{} aspects", map.components().len()),
    ];
    let fig = WorkspaceFigure {
        title: format!("Workspace section of {}", robot.name),
        section: &sec,
        markers: Vec::new(),
        note,
    };
    figures::workspace(&a.png, &fig)?;
    if a.json {
        print_json(&json!({
            "robot": robot.name,
            "png": a.png.display().to_string(),
            "count_method": method,
            "rho": [sec.rho.0, sec.rho.1],
            "z": [sec.z.0, sec.z.1],
            "pixels": [sec.nx, sec.ny],
            "iks_histogram": hist.iter().map(|(c, n)| json!({"iks": c, "pixels": n})).collect::<Vec<_>>(),
            "pixels_with_two_iks_in_one_aspect": cusp,
            "aspects": map.components().len(),
        }))?;
    } else {
        println!(
            "robot {}: (rho, z) section {} x {} px, IKS counted by {method}",
            robot.name, sec.nx, sec.ny
        );
        println!("  workspace: {inside} of {} pixels", sec.nx * sec.ny);
        for (c, n) in hist.iter().filter(|(c, _)| **c > 0) {
            println!("  {c} IKS: {:.2} % of the workspace pixels", 100.0 * *n as f64 / inside.max(1) as f64);
        }
        println!(
            "  two or more IKS in one aspect: {:.2} % of the workspace pixels{}",
            100.0 * cusp as f64 / inside.max(1) as f64,
            if cusp > 0 { " (cuspidal)" } else { "" }
        );
        println!("wrote {}", a.png.display());
    }
    Ok(ExitCode::SUCCESS)
}

fn parse_target(robot: &Robot, a: &ConnectArgs, q0: &[f64]) -> Result<Target> {
    if a.same_pose {
        return Ok(Target::from_q(robot, q0));
    }
    if let Some(p) = &a.position {
        let v = parse_list(p, "--position", false)?;
        if v.len() != 3 {
            bail!("--position needs x,y,z (3 values), got {}", v.len());
        }
        return Ok(Target::Position(nalgebra::Vector3::new(v[0], v[1], v[2])));
    }
    if let Some(p) = &a.pose {
        let v = parse_list(p, "--pose", false)?;
        if v.len() != 6 {
            bail!("--pose needs x,y,z,roll,pitch,yaw (6 values), got {}", v.len());
        }
        let ang = |x: f64| if a.deg { x.to_radians() } else { x };
        return Ok(Target::Pose(Frame::from_xyz_rpy([v[0], v[1], v[2]], [ang(v[3]), ang(v[4]), ang(v[5])])));
    }
    bail!("give a target: --position, --pose or --same-pose")
}

pub fn connect_cmd(a: ConnectArgs) -> Result<ExitCode> {
    let robot = load_robot(&a.robot)?;
    let q0 = parse_q_flag(&robot, &a.q0, "--q0", a.deg)?;
    let target = parse_target(&robot, &a, &q0)?;
    let settings = a.map.settings(&robot, a.domain)?;
    let res = ik::solve(&robot, &target, &IkSettings::default())?;
    let sols = match a.domain {
        Domain::Limits => ik::try_with_copies(&robot, &res.solutions, &IkSettings::default())?
            .into_iter()
            .filter(|s| s.within_limits)
            .collect::<Vec<_>>(),
        Domain::Torus => res.solutions.clone(),
    };
    let map =
        aspects::build_with_collision(&robot, &settings, load_collision(&robot, a.map.scene.as_deref())?)?;
    let ps = PathSettings::default();
    let l0 = map.locate(&q0)?;
    let evidence = map.evidence();
    let mut rows = Vec::new();
    let mut results: Vec<(usize, PathResult)> = Vec::new();
    for (i, s) in sols.iter().enumerate() {
        let is_start = s.q.iter().zip(&q0).all(|(x, y)| (x - y).abs() < 1e-6);
        let loc = map.locate(&s.q)?;
        let pr = if l0.component().is_some() && loc.component() == l0.component() {
            Some(map.path(&q0, &s.q, &ps)?)
        } else {
            None
        };
        let connected = pr.as_ref().map(|p| p.connected()).unwrap_or(false);
        rows.push(json!({
            "index": i,
            "q": s.q,
            "sign": s.sign,
            "mu": s.mu,
            "residual": s.residual,
            "copies_of": s.copies_of,
            "is_start": is_start,
            "location": loc,
            "component": loc.component(),
            "connected": connected,
            "path_status": pr.as_ref().map(|p| p.status),
            "path_length": pr.as_ref().filter(|p| p.connected()).map(|p| p.length),
            "min_mu": pr.as_ref().filter(|p| p.connected()).map(|p| p.min_mu),
            "proven": pr.as_ref().map(|p| p.connected() && p.proven).unwrap_or(false),
            "waypoints": pr.as_ref().filter(|p| p.connected()).map(|p| p.waypoints.len()),
        }));
        if let Some(p) = pr {
            if p.connected() {
                results.push((i, p));
            }
        }
    }
    if let Some(png) = &a.png {
        // With a scene the map is a roadmap: draw its paths on the (collision-free) grid map of
        // the relevant joints.
        let background;
        let (g, pic_settings) = match &map {
            Aspects::Grid(g) => (g, settings.clone()),
            Aspects::Roadmap(_) if a.map.scene.is_some() => {
                let s = AspectSettings { sampler: Sampler::Grid, ..settings.clone() };
                background = build_grid(&robot, &s)?;
                (&background, s)
            }
            _ => bail!("--png needs the grid sampler (or --scene)"),
        };
        let pic = picture_axes(g, None, Some(&q0))?;
        let view = MapView::new(g, pic.ax);
        let start_iks = sols.iter().position(|s| s.q.iter().zip(&q0).all(|(x, y)| (x - y).abs() < 1e-6));
        let (x0, y0) = view.point(&q0);
        let label = match start_iks {
            Some(i) => format!("q0 = {}", i + 1),
            None => "q0".into(),
        };
        // Markers: (x, y, IKS numbers free, IKS numbers in collision, filled).
        let mut spots: Vec<(f64, f64, Vec<usize>, Vec<usize>, bool)> = Vec::new();
        for (i, s) in sols.iter().enumerate() {
            if Some(i) == start_iks {
                continue;
            }
            let loc_s = map.locate(&s.q)?;
            let same = l0.component().is_some() && loc_s.component() == l0.component();
            let hit = matches!(loc_s, Location::Collision { .. });
            let (x, y) = view.point(&s.q);
            // Copies that differ only in other joints coincide in the picture: one marker.
            let k = match spots.iter().position(|m| (m.0 - x).abs() < 1e-6 && (m.1 - y).abs() < 1e-6) {
                Some(k) => k,
                None => {
                    spots.push((x, y, Vec::new(), Vec::new(), false));
                    spots.len() - 1
                }
            };
            if hit { &mut spots[k].3 } else { &mut spots[k].2 }.push(i + 1);
            spots[k].4 |= same;
        }
        let mut markers = vec![Marker { x: x0, y: y0, label, filled: true }];
        let join = |v: &[usize]| v.iter().map(|i| i.to_string()).collect::<Vec<_>>().join(",");
        for (x, y, free, hit, filled) in spots {
            let label = match (free.is_empty(), hit.is_empty()) {
                (_, true) => join(&free),
                (true, false) => format!("{} (in collision)", join(&hit)),
                (false, false) => format!("{}; {} in collision", join(&free), join(&hit)),
            };
            markers.push(Marker { x, y, label, filled });
        }
        let drawn: Vec<&(usize, PathResult)> =
            results.iter().filter(|(_, p)| p.waypoints.len() >= 2 && p.length > 1e-6).collect();
        let paths: Vec<Polyline> = drawn
            .iter()
            .map(|(i, p)| Polyline {
                pieces: view.pieces(p.waypoints.iter().map(|w| w.as_slice())),
                label: format!("path q0 -> IKS {} ({:.2} rad)", i + 1, p.length),
            })
            .collect();
        let extra = match &a.map.scene {
            Some(scene) => scene_caption(
                &scene.file_name().map(|f| f.to_string_lossy().to_string()).unwrap_or_default(),
                &evidence.to_string(),
            ),
            None => Vec::new(),
        };
        let cm = match &a.map.scene {
            Some(scene) => load_collision(&robot, Some(scene.as_path()))?,
            None => None,
        };
        let coll = cm.as_deref().map(|m| {
            let fixed: Vec<String> = (0..robot.dof())
                .filter(|&j| j != view.j0 && j != view.j1)
                .map(|j| format!("{} = {:.3}", joint_name(j), q0[j]))
                .collect();
            (m, format!("in collision at {} (q0)", fixed.join(", ")))
        });
        let fig = map_figure_with(g, &pic, &robot, None, markers, paths, " with IKS", &extra, coll)?;
        let strip = (!pic.fixed.is_empty() && !drawn.is_empty()).then(|| TraceStrip {
            t_label: "s [rad] (path length)".into(),
            eps: pic_settings.eps,
            traces: drawn
                .iter()
                .map(|(i, p)| {
                    let dense = densify(&p.waypoints, 0.02);
                    let qs: Vec<&[f64]> = dense.iter().map(|w| w.as_slice()).collect();
                    path_trace(g, &pic, &format!("IKS {}", i + 1), &arc_length(&qs), &qs)
                })
                .collect(),
        });
        figures::aspect_map_with_traces(png, &fig.figure(), strip.as_ref())?;
    }
    if a.json {
        print_json(&json!({
            "robot": robot.name,
            "q0": q0,
            "start": l0,
            "domain": settings.domain.to_string(),
            "mode": if a.map.scene.is_some() { "roadmap" } else { mode_name(&settings) },
            "scene": a.map.scene.as_ref().map(|p| p.display().to_string()),
            "evidence": evidence.to_string(),
            "eps": settings.eps,
            "ik_reason": res.reason,
            "iks": rows,
            "png": a.png.as_ref().map(|p| p.display().to_string()),
        }))?;
    } else {
        println!(
            "robot {}  domain {}  mode {}  eps {:e}",
            robot.name,
            settings.domain,
            mode_name(&settings),
            settings.eps
        );
        println!("q0 {}  {}", fmt_list(&q0, 4), describe(&l0));
        if let Some(r) = &res.reason {
            println!("ik: {r}");
        }
        println!(
            "{} IKS{}:",
            sols.len(),
            if a.domain == Domain::Limits { " inside the limits (copies included)" } else { "" }
        );
        for r in &rows {
            let q: Vec<f64> = serde_json::from_value(r["q"].clone())?;
            let loc: Location = serde_json::from_value(r["location"].clone())?;
            let mut line = format!(
                "  {:>2}  {}  det J {}  {}",
                r["index"].as_u64().unwrap_or(0) + 1,
                fmt_list(&q, 4),
                sign_str(r["sign"].as_i64().unwrap_or(0) as i8),
                describe(&loc)
            );
            if r["is_start"].as_bool() == Some(true) {
                line.push_str("  (q0 itself)");
            }
            if r["connected"].as_bool() == Some(true) {
                line.push_str(&format!(
                    "  CONNECTED: path {:.3} rad, min s*det(DJ) {:.3e}{}",
                    r["path_length"].as_f64().unwrap_or(0.0),
                    r["min_mu"].as_f64().unwrap_or(0.0),
                    if r["proven"].as_bool() == Some(true) { ", proven" } else { ", sampled" }
                ));
            } else if let Some(st) = r["path_status"].as_str() {
                line.push_str(&format!("  same component but path {st}"));
            }
            println!("{line}");
        }
        println!("verdicts rest on {evidence} evidence; paths are re-checked densely");
        if let Some(p) = &a.png {
            println!("wrote {}", p.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn describe(l: &Location) -> String {
    match l {
        Location::Component { id, sign, mu, .. } => {
            format!("component #{id} (det J {}, mu {:.3e})", sign_str(*sign), mu)
        }
        Location::Singular { mu } => format!("singular (mu {mu:.3e} < eps)"),
        Location::Blocked { mu } => format!("blocked: not joined to the map (mu {mu:.3e})"),
        Location::OutsideLimits => "outside the joint limits".into(),
        Location::Collision { pair, .. } => format!("in collision: {pair}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cuspidal::robot;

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
            assert!((v.abs() - cuspidal::kinematics::manipulability(r, q)).abs() < 1e-12);
        }
        assert!(tr.slice_distance[0] < 1e-12 && tr.slice_distance[10] < 1e-9);
        assert!((tr.slice_distance[5] - 0.8).abs() < 1e-9, "{:?}", tr.slice_distance);
        assert!(t.windows(2).all(|w| w[1] >= w[0]));
    }
}
