//! `cuspidal aspects`, `cuspidal workspace` and `cuspidal connect`.

use super::common::*;
use anyhow::{bail, Context, Result};
use clap::Args;
use cuspidal::aspects::grid::GridMap;
use cuspidal::aspects::workspace;
use cuspidal::aspects::{
    self, AspectMap, AspectSettings, Aspects, Component, Domain, Location, PathResult, PathSettings, Sampler,
};
use cuspidal::ik::{self, IkSettings, Target};
use cuspidal::math::Frame;
use cuspidal::plot::figures::{self, Marker, Polyline, TraceStrip, WorkspaceFigure};
use cuspidal::plot::mapview::{
    arc_length, densify, draw_map, joint_name, map_figure_with, mode_name, path_trace, picture_axes,
    scene_caption, wraps_str, MapView,
};
use cuspidal::robot::Robot;
use serde_json::json;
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

fn build_grid(robot: &Robot, settings: &AspectSettings) -> Result<GridMap> {
    Ok(GridMap::build(robot, settings)?)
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

fn sign_str(s: i8) -> &'static str {
    if s > 0 {
        "+"
    } else {
        "-"
    }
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
