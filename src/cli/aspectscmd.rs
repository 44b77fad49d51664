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
    self, AspectFigure, LegendEntry, MapRaster, Marker, Polyline, WorkspaceFigure,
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
        let v =
            cuspidal::math::parse_expr(val).with_context(|| format!("--slice: `{val}` is not a number"))?;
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

/// Components listed in a picture: those covering at least 0.05 % of the raster, largest first.
fn legend_for(comps: &[Component], ids: &[u32], axes: &[usize], max: usize) -> Vec<LegendEntry> {
    let mut px = vec![0usize; comps.len()];
    for &id in ids {
        if id != NONE {
            px[id as usize] += 1;
        }
    }
    let mut order: Vec<usize> = (0..comps.len()).filter(|&c| px[c] * 2000 >= ids.len()).collect();
    order.sort_by_key(|&c| std::cmp::Reverse(px[c]));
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
                    "#{} det J {} 0, {:.1} %, {}",
                    cc.id,
                    if cc.sign > 0 { ">" } else { "<" },
                    100.0 * cc.volume / total_vol,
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
    let mut note = Vec::new();
    let others: Vec<String> = (0..axes.len())
        .filter(|&a| a != a0 && a != a1)
        .map(|a| format!("{} = {:.3}", joint_name(axes[a]), base[axes[a]]))
        .collect();
    if !others.is_empty() {
        note.push(format!("slice at {}", others.join(", ")));
    }
    Ok(Picture { ax: (a0, a1), base, note })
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
    let map =
        aspects::build_with_collision(&robot, &settings, load_collision(&robot, a.map.scene.as_deref())?)?;
    let comps = map.components();
    let st = map.stats();
    let total_vol: f64 = comps.iter().map(|c| c.volume).sum::<f64>().max(1e-300);
    let npos = comps.iter().filter(|c| c.sign > 0).count();
    let nneg = comps.len() - npos;
    let mut sorted: Vec<&Component> = comps.iter().collect();
    sorted.sort_by_key(|c| std::cmp::Reverse(c.nodes));
    if let Some(png) = &a.png {
        let Aspects::Grid(g) = &map else {
            bail!("--png needs the grid sampler");
        };
        let pic = picture_axes(g, a.slice.as_deref(), None)?;
        draw_map(g, &pic, png, &robot, &settings, Vec::new(), Vec::new(), "")?;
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
        if let Some(p) = &a.png {
            println!("wrote {}", p.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}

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
    let (a0, a1) = pic.ax;
    let axes = g.axes();
    let (j0, j1) = (axes[a0].joint, axes[a1].joint);
    let xr = axis_range(g, a0);
    let yr = axis_range(g, a1);
    let at: Vec<f64> = axes.iter().map(|ax| pic.base[ax.joint]).collect();
    let (nx, ny) = (800, 800);
    let ids = g.slice(a0, a1, &at, nx, ny);
    let comps = g.components();
    let axis_joints: Vec<usize> = axes.iter().map(|a| a.joint).collect();
    let legend = legend_for(&comps, &ids, &axis_joints, 14);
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
    let mut note = vec![
        format!("robot {}", robot.name),
        format!("domain {}, {} mode", settings.domain, mode_name(settings)),
        format!("eps = {:e}", settings.eps),
        format!("grid {}", axes.iter().map(|a| a.n.to_string()).collect::<Vec<_>>().join(" x ")),
        format!("{} components in the map", comps.len()),
    ];
    note.extend(pic.note.iter().cloned());
    let fig = AspectFigure {
        title: format!("Aspects of {}{}", robot.name, title_extra),
        x_label: format!("{} [rad]", joint_name(j0)),
        y_label: format!("{} [rad]", joint_name(j1)),
        raster: MapRaster { x_range: xr, y_range: yr, nx, ny, ids: &ids },
        components: legend,
        curves: &curves,
        markers,
        paths,
        note,
    };
    figures::aspect_map(png, &fig)?;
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
        let mut markers = vec![Marker { x: x0, y: y0, label, filled: true }];
        for (i, s) in sols.iter().enumerate() {
            if Some(i) == start_iks {
                continue;
            }
            let loc_s = map.locate(&s.q)?;
            let same = l0.component().is_some() && loc_s.component() == l0.component();
            let tag = if matches!(loc_s, Location::Collision { .. }) { " (in collision)" } else { "" };
            let (x, y) = view.point(&s.q);
            // Copies that differ only in other joints coincide in the picture: one marker.
            if let Some(m) = markers.iter_mut().find(|m| (m.x - x).abs() < 1e-6 && (m.y - y).abs() < 1e-6) {
                m.label.push_str(&format!(",{}{tag}", i + 1));
                m.filled |= same;
                continue;
            }
            markers.push(Marker { x, y, label: format!("{}{tag}", i + 1), filled: same });
        }
        let paths: Vec<Polyline> = results
            .iter()
            .filter(|(_, p)| p.waypoints.len() >= 2 && p.length > 1e-6)
            .map(|(i, p)| Polyline {
                pieces: view.pieces(p.waypoints.iter().map(|w| w.as_slice())),
                label: format!("path q0 -> IKS {} ({:.2} rad)", i + 1, p.length),
            })
            .collect();
        draw_map(g, &pic, png, &robot, &pic_settings, markers, paths, " with IKS")?;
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
