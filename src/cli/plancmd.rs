//! `cuspidal plan pair|ptp|amc`: time-optimal singularity-free trajectories.

use super::common::*;
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use cuspidal::aspects;
use cuspidal::ik::Target;
use cuspidal::ocp::{self, Connection, OcpResult, OcpSettings, OcpStatus};
use cuspidal::plan;
use cuspidal::plot::trajectory::{jerk_torque, JerkTorqueFigure};
use cuspidal::robot::{Robot, Task};
use serde_json::json;
use std::path::Path;
use std::process::ExitCode;

#[derive(Subcommand, Debug)]
pub enum PlanCmd {
    /// One OCP between two configurations (rest to rest), verified by dense re-integration.
    Pair(PairArgs),
    /// Algorithm 1: the fastest singularity-free motion between two poses over every
    /// candidate pair of IK solutions (2 pi copies inside the limits included).
    Ptp(PtpArgs),
    /// Problem 2: the fastest assembly-mode change from q0 at its own pose.
    Amc(AmcArgs),
}

/// Aspect-map options of `ptp` / `amc`.
#[derive(Args, Debug, Clone)]
pub struct MapOpts {
    /// Build an aspect map (grid over the joint limits, eps of the OCP) to skip pairs in
    /// different components and seed the OCPs with its paths: `auto` (= on), `on`, `off`
    /// (straight-line seeds, no connectivity test).
    #[arg(long, default_value = "auto")]
    pub map: String,
    /// Grid resolution per relevant joint of the aspect map. Default 256 for position (3R)
    /// robots, 40 for pose robots (a 6R arm's det J depends on 4 joints: 40^4 cells, a few
    /// seconds and about 100 MB).
    #[arg(long)]
    pub map_resolution: Option<usize>,
    /// Scene file (TOML: obstacles and margin). Turns the aspect map on, as a collision-checked
    /// roadmap over all joints: pairs it cannot join are skipped and the OCPs start from its
    /// collision-free paths.
    #[arg(long)]
    pub scene: Option<std::path::PathBuf>,
    /// Roadmap samples of the collision-checked map (with --scene).
    #[arg(long, default_value_t = 20000)]
    pub map_samples: usize,
    /// Skip pairs whose duration lower bound (slowest joint alone) exceeds the best time found
    /// (reported `pruned`; the winner is unchanged).
    #[arg(long)]
    pub prune: bool,
    /// Solve every 2 pi copy of a pair separately instead of shifting the solved one's result.
    #[arg(long)]
    pub no_copy_reuse: bool,
    /// No progress bar (there is none either when stderr is not a terminal).
    #[arg(long)]
    pub quiet: bool,
}

impl MapOpts {
    fn plan_options(&self) -> plan::PlanOptions {
        plan::PlanOptions { prune: self.prune, reuse_copies: !self.no_copy_reuse, ..Default::default() }
    }
}

#[derive(Args, Debug)]
pub struct PtpArgs {
    /// Robot file (.toml or .urdf) or bundled name.
    pub robot: String,
    /// Start pose: x,y,z (m) for position robots, x,y,z,roll,pitch,yaw for pose robots.
    #[arg(long, allow_hyphen_values = true)]
    pub from: Option<String>,
    /// Goal pose (same format as --from).
    #[arg(long, allow_hyphen_values = true)]
    pub to: Option<String>,
    /// Start pose given as the FK of this configuration instead of --from.
    #[arg(long, allow_hyphen_values = true)]
    pub from_q: Option<String>,
    /// Goal pose given as the FK of this configuration instead of --to.
    #[arg(long, allow_hyphen_values = true)]
    pub to_q: Option<String>,
    /// Angles (rpy and configurations) in degrees.
    #[arg(long)]
    pub deg: bool,
    #[command(flatten)]
    pub map: MapOpts,
    #[command(flatten)]
    pub opts: OcpOpts,
}

#[derive(Args, Debug)]
pub struct AmcArgs {
    /// Robot file (.toml or .urdf) or bundled name.
    pub robot: String,
    /// The fixed start configuration (rad unless --deg).
    #[arg(long, allow_hyphen_values = true)]
    pub q0: String,
    /// Angles in degrees.
    #[arg(long)]
    pub deg: bool,
    #[command(flatten)]
    pub map: MapOpts,
    #[command(flatten)]
    pub opts: OcpOpts,
}

/// Options shared by the planning commands.
#[derive(Args, Debug, Clone)]
pub struct OcpOpts {
    /// OCP settings file (TOML, keys of `OcpSettings`; every key optional).
    #[arg(long)]
    pub settings: Option<String>,
    /// Singularity threshold eps (overrides the settings file).
    #[arg(long)]
    pub eps: Option<f64>,
    /// Number of intervals N (overrides the settings file).
    #[arg(long)]
    pub nodes: Option<usize>,
    /// Interior points per interval for the singularity constraint (overrides the settings).
    #[arg(long)]
    pub interior_points: Option<usize>,
    /// Print one line per SQP iteration to stderr.
    #[arg(long)]
    pub verbose: bool,
    /// Machine-readable output.
    #[arg(long)]
    pub json: bool,
    /// Write summary.json, trajectory.csv and plots into this directory.
    #[arg(long)]
    pub out: Option<String>,
}

#[derive(Args, Debug)]
pub struct PairArgs {
    /// Robot file (.toml or .urdf) or bundled name.
    pub robot: String,
    /// Start configuration, comma-separated (rad unless --deg).
    #[arg(long, allow_hyphen_values = true)]
    pub q0: String,
    /// Goal configuration, comma-separated (rad unless --deg).
    #[arg(long = "qT", alias = "qt", allow_hyphen_values = true)]
    pub qt: String,
    /// Read angles in degrees.
    #[arg(long)]
    pub deg: bool,
    /// Write the complete OCP instance (robot model, bounds, settings, initial guess, our
    /// result) as JSON to this file, for `experiments/casadi_reference.py`.
    #[arg(long)]
    pub export: Option<String>,
    /// Scene file (TOML: obstacles and margin): the OCP carries the signed-distance rows of
    /// every link/obstacle (and self-collision) pair, and `optimal` requires the trajectory to
    /// be collision-free at and between the verification substeps (exit 1 otherwise).
    #[arg(long)]
    pub scene: Option<std::path::PathBuf>,
    /// Draw the aspect map in the plane of two joints (`--map-axes`), the other joints at q0,
    /// to this PNG (position robots): configurations in collision with `--scene` shaded dark
    /// grey, this trajectory and the `--map-path` ones projected, each with its duration.
    #[arg(long)]
    pub map_png: Option<std::path::PathBuf>,
    /// The two joints (1-based) of the `--map-png` plane.
    #[arg(long, default_value = "1,2")]
    pub map_axes: String,
    /// Another trajectory to draw on `--map-png`: `LABEL=FILE`, FILE a trajectory.csv written
    /// by `plan --out` (`_` in LABEL shows as a space); repeatable.
    #[arg(long)]
    pub map_path: Vec<String>,
    #[command(flatten)]
    pub opts: OcpOpts,
}

pub fn plan(cmd: PlanCmd) -> Result<ExitCode> {
    match cmd {
        PlanCmd::Pair(a) => pair(a),
        PlanCmd::Ptp(a) => ptp_cmd(a),
        PlanCmd::Amc(a) => amc_cmd(a),
    }
}

/// Settings from the file and the overrides.
pub fn load_settings(o: &OcpOpts) -> Result<OcpSettings> {
    let mut s = match &o.settings {
        Some(f) => {
            let text =
                std::fs::read_to_string(f).with_context(|| format!("--settings: cannot read `{f}`"))?;
            OcpSettings::from_toml(&text).with_context(|| format!("--settings `{f}`"))?
        }
        None => OcpSettings::default(),
    };
    if let Some(e) = o.eps {
        s.eps = e;
    }
    if let Some(n) = o.nodes {
        s.nodes = n;
    }
    if let Some(m) = o.interior_points {
        s.interior_points = m;
    }
    if o.verbose {
        s.verbose = true;
    }
    s.validate()?;
    Ok(s)
}

/// JSON summary of one result.
pub fn result_json(r: &OcpResult) -> serde_json::Value {
    let mut v = serde_json::to_value(r).unwrap_or(serde_json::Value::Null);
    if let Some(obj) = v.as_object_mut() {
        obj.insert("status".into(), json!(r.status.as_str()));
    }
    v
}

fn pair(a: PairArgs) -> Result<ExitCode> {
    let robot = load_robot(&a.robot)?;
    let q0 = parse_q_flag(&robot, &a.q0, "--q0", a.deg)?;
    let qt = parse_q_flag(&robot, &a.qt, "--qT", a.deg)?;
    let s = load_settings(&a.opts)?;
    let cm = load_collision(&robot, a.scene.as_deref())?;
    let r = ocp::solve_pair_with_collision(&robot, &q0, &qt, Connection::Straight, &s, cm.as_deref())?;
    let mut summary = result_json(&r);
    let collision = r.collision.clone();
    if let (Some(m), Some(obj)) = (&cm, summary.as_object_mut()) {
        obj.insert("scene".into(), json!(m.scene_name));
    }
    if let Some(obj) = summary.as_object_mut() {
        obj.insert("robot".into(), json!(robot.name));
        obj.insert("q0".into(), json!(q0));
        obj.insert("qT".into(), json!(qt));
        obj.insert("settings".into(), serde_json::to_value(&s)?);
        obj.insert("version".into(), json!(env!("CARGO_PKG_VERSION")));
    }
    if let Some(dir) = &a.opts.out {
        write_outputs(Path::new(dir), &robot, &r, &summary, &s, "pair")?;
    }
    if let Some(png) = &a.map_png {
        let view = SliceView { axes: &a.map_axes, paths: &a.map_path, png };
        collision_map_png(&robot, &q0, &qt, &r, cm.as_deref(), &s, &view)?;
    }
    if let Some(f) = &a.export {
        let (p, z0) = ocp::build(&robot, &q0, &qt, None, &s);
        let v = super::ocpexport::problem_json(&p, &z0, &s, Some(&r));
        write_atomic(Path::new(f), serde_json::to_string(&v)?.as_bytes())?;
    }
    if a.opts.json {
        print_json(&summary)?;
    } else {
        print_human(&r);
        if let Some(c) = &collision {
            match &c.blocking_pair {
                None => println!(
                    "collision check passed: min distance {:.4} m at t = {:.3} s",
                    c.min_distance, c.min_distance_t
                ),
                Some(p) => println!("COLLISION: {p} at t = {:.3} s", c.blocking_t.unwrap_or(f64::NAN)),
            }
        }
    }
    if collision.as_ref().is_some_and(|c| !c.passed) {
        return Ok(ExitCode::from(1));
    }
    Ok(exit_for(r.status))
}

/// Exit code: 0 for optimal, 1 for any other status (a job that did not succeed).
pub fn exit_for(s: OcpStatus) -> ExitCode {
    if s == OcpStatus::Optimal {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    }
}

fn print_human(r: &OcpResult) {
    println!("status      {}", r.status.as_str());
    if let Some(t) = r.t {
        println!("T           {t:.6} s (initial guess {:.6} s)", r.t_guess.unwrap_or(f64::NAN));
        if let Some(tt) = r.t_transcription {
            println!(
                "T_transcription {tt:.6} s (the untightened problem's optimum), {} tightening round(s)",
                r.tightening_rounds
            );
        }
    }
    println!("iterations  {} QPs, {} accepted steps", r.iterations, r.accepted_steps);
    println!("solve time  {:.1} ms ({:.1} ms in clarabel)", r.solve_ms, r.qp_ms);
    if let Some(w) = &r.reason {
        println!("reason      {w}");
    }
    for b in &r.boundary {
        println!("boundary    {b}");
    }
    for v in &r.violated {
        println!("violated    {v}");
    }
    if let Some(v) = &r.verification {
        println!(
            "verification {} (substeps {}): q {:.2e} rad, qd {:.2e} rad/s, qdd {:.2e} rad/s^2, jerk {:.2e}, torque {:.2e} N m, sing {:.2e}, terminal {:.2e}; min mu {:.4e}, sign kept {}",
            if v.passed { "passed" } else { "FAILED" },
            v.substeps,
            v.q,
            v.qd,
            v.qdd,
            v.jerk,
            v.torque,
            v.singularity,
            v.terminal,
            v.min_mu,
            v.sign_kept
        );
        if !v.failed.is_empty() {
            println!("             failed: {}", v.failed.join(", "));
        }
    }
}

/// Write `bytes` to `path` atomically (temporary name, then rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    Ok(cuspidal::files::write_atomic(path, bytes)?)
}

/// summary.json, trajectory.csv (nodes and fine grid) and the jerk / torque plot.
pub fn write_outputs(
    dir: &Path,
    robot: &Robot,
    r: &OcpResult,
    summary: &serde_json::Value,
    s: &OcpSettings,
    job: &str,
) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("--out: cannot create `{}`", dir.display()))?;
    write_atomic(&dir.join("summary.json"), serde_json::to_string_pretty(summary)?.as_bytes())?;
    let Some(traj) = &r.trajectory else { return Ok(()) };
    let samples = traj.resample(robot, s.verify_substeps);
    write_atomic(&dir.join("trajectory.csv"), trajectory_csv(robot, &samples).as_bytes())?;
    let n = robot.dof();
    let fig = JerkTorqueFigure {
        title: format!(
            "{} {job}: T = {:.4} s ({}), eps = {:e}",
            robot.name,
            traj.duration(),
            r.status.as_str(),
            s.eps
        ),
        t: samples.iter().map(|x| x.t).collect(),
        jerk: (0..n)
            .map(|i| samples.iter().map(|x| x.jerk[i] / robot.joints[i].limits.jerk_max).collect())
            .collect(),
        torque: (0..n)
            .map(|i| samples.iter().map(|x| x.tau[i] / robot.joints[i].limits.tau_max).collect())
            .collect(),
    };
    jerk_torque(&dir.join("jerk_torque.png"), &fig).context("writing jerk_torque.png")?;
    Ok(())
}

/// CSV with a header: `t, node, q_i..., qd_i..., qdd_i..., jerk_i..., tau_i..., det`.
pub fn trajectory_csv(robot: &Robot, samples: &[ocp::Sample]) -> String {
    let n = robot.dof();
    let mut out = String::from("t,node");
    for pre in ["q", "qd", "qdd", "jerk", "tau"] {
        for i in 1..=n {
            out.push_str(&format!(",{pre}{i}"));
        }
    }
    out.push_str(",det\n");
    for sm in samples {
        out.push_str(&format!("{:.9},{}", sm.t, u8::from(sm.node)));
        for v in [&sm.q, &sm.qd, &sm.qdd, &sm.jerk, &sm.tau] {
            for x in v.iter() {
                out.push_str(&format!(",{x:.9e}"));
            }
        }
        out.push_str(&format!(",{:.9e}\n", sm.det));
    }
    out
}

fn parse_pose(
    robot: &Robot,
    pose: Option<&String>,
    q: Option<&String>,
    what: &str,
    deg: bool,
) -> Result<Target> {
    if let Some(qs) = q {
        let q = parse_q_flag(robot, qs, &format!("--{what}-q"), deg)?;
        return Ok(Target::from_q(robot, &q));
    }
    let Some(p) = pose else { bail!("--{what}: give a pose or a configuration (--{what}-q)") };
    parse_task_target(robot, p, &format!("--{what}"), deg)
}

/// The aspect map (and the collision model of `--scene`, which every OCP of the plan then
/// carries).
fn build_map(
    robot: &Robot,
    m: &MapOpts,
    eps: f64,
) -> Result<(Option<aspects::Aspects>, Option<std::sync::Arc<cuspidal::collision::CollisionModel>>)> {
    let on = match m.map.as_str() {
        "on" => true,
        "off" => false,
        "auto" => true,
        other => bail!("--map: `{other}` is not one of auto, on, off"),
    };
    if let Some(cm) = load_collision(robot, m.scene.as_deref())? {
        anyhow::ensure!(on, "--scene needs the aspect map (drop --map off)");
        let settings = aspects::AspectSettings {
            eps,
            sampler: aspects::Sampler::Roadmap,
            roadmap_samples: m.map_samples,
            ..aspects::AspectSettings::default()
        };
        let map = aspects::build_with_collision(robot, &settings, Some(cm.clone()))
            .context("building the aspect map")?;
        return Ok((Some(map), Some(cm)));
    }
    if !on {
        return Ok((None, None));
    }
    let settings = aspects::AspectSettings {
        eps,
        resolution: vec![m.map_resolution.unwrap_or(if robot.task == Task::Position { 256 } else { 40 })],
        ..aspects::AspectSettings::default()
    };
    Ok((Some(aspects::build(robot, &settings).context("building the aspect map")?), None))
}

fn ptp_cmd(a: PtpArgs) -> Result<ExitCode> {
    let robot = load_robot(&a.robot)?;
    let z0 = parse_pose(&robot, a.from.as_ref(), a.from_q.as_ref(), "from", a.deg)?;
    let zt = parse_pose(&robot, a.to.as_ref(), a.to_q.as_ref(), "to", a.deg)?;
    let s = load_settings(&a.opts)?;
    let (map, cm) = build_map(&robot, &a.map, s.eps)?;
    let bar = progress_bar("pairs", a.map.quiet);
    let opts = plan::PlanOptions { collision: cm, progress: bar_progress(&bar), ..a.map.plan_options() };
    let rep = plan::ptp_with(
        &robot,
        &z0,
        &zt,
        map.as_ref().map(|m| m.as_map()),
        &aspects::PathSettings::default(),
        &s,
        &opts,
    )?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    report_plan(&robot, &rep, &a.opts, &s, map.as_ref(), "PtP")
}

fn amc_cmd(a: AmcArgs) -> Result<ExitCode> {
    let robot = load_robot(&a.robot)?;
    let q0 = parse_q_flag(&robot, &a.q0, "--q0", a.deg)?;
    let s = load_settings(&a.opts)?;
    let (map, cm) = build_map(&robot, &a.map, s.eps)?;
    let bar = progress_bar("pairs", a.map.quiet);
    let opts = plan::PlanOptions { collision: cm, progress: bar_progress(&bar), ..a.map.plan_options() };
    let rep = plan::amc_with(
        &robot,
        &q0,
        map.as_ref().map(|m| m.as_map()),
        &aspects::PathSettings::default(),
        &s,
        &opts,
    )?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    report_plan(&robot, &rep, &a.opts, &s, map.as_ref(), "AMC")
}

fn report_plan(
    robot: &Robot,
    rep: &plan::PlanReport,
    o: &OcpOpts,
    s: &OcpSettings,
    map: Option<&aspects::Aspects>,
    job: &str,
) -> Result<ExitCode> {
    let with_map = map.is_some();
    let rows: Vec<serde_json::Value> = rep
        .pairs
        .iter()
        .map(|p| {
            json!({
                "index": p.index, "q0": p.q0, "qT": p.qt, "connected": p.connected,
                "path_points": p.path_points, "status": p.result.status.as_str(), "T": p.result.t,
                "iterations": p.result.iterations, "solve_ms": p.result.solve_ms,
                "T_transcription": p.result.t_transcription, "tightening_rounds": p.result.tightening_rounds,
                "verification_passed": p.result.verification.as_ref().map(|v| v.passed),
                "verification_failed": p.result.verification.as_ref().map(|v| v.failed.clone()),
                "violated": p.result.violated.iter().map(|v| format!("{:?}", v.family)).collect::<Vec<_>>(),
                "lower_bound": p.lower_bound, "copy_of": p.copy_of, "ipm_iterations": p.result.ipm_iterations,
                "verify_retries": p.result.verify_retries,
                "violated_pairs": p.result.violated.iter().flat_map(|v| v.pairs.clone()).collect::<Vec<_>>(),
                "boundary_pairs": p.result.boundary.iter().filter_map(|b| b.pair.clone()).collect::<Vec<_>>(),
                "collision": p.result.collision.as_ref().map(|c| json!({
                    "passed": c.passed, "min_distance": c.min_distance, "blocking_pair": c.blocking_pair,
                })),
            })
        })
        .collect();
    let summary = json!({
        "robot": robot.name, "pairs": rows, "best": rep.best.map(|b| rep.pairs[b].index),
        "best_T": rep.best.and_then(|b| rep.pairs[b].result.t), "total_ms": rep.total_ms,
        "solved": rep.solved, "aspect_map": with_map, "settings": serde_json::to_value(s)?, "version": env!("CARGO_PKG_VERSION"),
    });
    if let Some(dir) = &o.out {
        let dir = Path::new(dir);
        match rep.best {
            Some(b) => {
                let best = &rep.pairs[b];
                let mut bs = result_json(&best.result);
                if let Some(obj) = bs.as_object_mut() {
                    obj.insert("plan".into(), summary.clone());
                }
                write_outputs(dir, robot, &best.result, &bs, s, job)?;
                if let (Some(aspects::Aspects::Grid(g)), Some(traj)) = (map, &best.result.trajectory) {
                    path_on_map(g, robot, best, traj, s, job, &dir.join("path_on_aspects.png"))?;
                }
            }
            None => {
                std::fs::create_dir_all(dir)
                    .with_context(|| format!("--out: cannot create `{}`", dir.display()))?;
                write_atomic(&dir.join("summary.json"), serde_json::to_string_pretty(&summary)?.as_bytes())?;
            }
        }
    }
    if o.json {
        print_json(&summary)?;
    } else {
        println!("{:>3}  {:<20} {:>9} {:>5} {:>9}  q0 -> qT", "#", "status", "T (s)", "QPs", "ms");
        for p in &rep.pairs {
            println!(
                "{:>3}  {:<20} {:>9} {:>5} {:>9.1}  {} -> {}",
                p.index,
                p.result.status.as_str(),
                p.result.t.map(|t| format!("{t:.4}")).unwrap_or_else(|| "-".into()),
                p.result.iterations,
                p.result.solve_ms,
                fmt_list(&p.q0, 3),
                fmt_list(&p.qt, 3)
            );
        }
        if rep.pairs.is_empty() {
            println!(
                "{}",
                if job == "AMC" {
                    "no candidate pairs: every other IK solution of q0's pose inside the joint limits \
                     (2 pi copies included) has the opposite det J sign, or is q0 itself mod 2 pi, so \
                     no singularity-free assembly-mode change exists from q0"
                } else {
                    "no candidate pairs: no IK solution of the start pose and one of the goal pose \
                     inside the joint limits share a det J sign, so no singularity-free motion exists"
                }
            );
        }
        match rep.best {
            Some(b) => println!(
                "best: pair {} with T = {:.6} s",
                rep.pairs[b].index,
                rep.pairs[b].result.t.unwrap_or(f64::NAN)
            ),
            None => println!("best: none (no pair is optimal)"),
        }
        println!("total {:.1} ms over {} pairs ({} OCPs solved)", rep.total_ms, rep.pairs.len(), rep.solved);
        println!("{}", status_counts(rep));
    }
    Ok(if rep.best.is_some() { ExitCode::SUCCESS } else { ExitCode::from(1) })
}

/// One line counting the pairs by status, e.g. `pairs by status: optimal 6, not_connected 2`.
fn status_counts(rep: &plan::PlanReport) -> String {
    let mut counts: std::collections::BTreeMap<&str, usize> = Default::default();
    for p in &rep.pairs {
        *counts.entry(p.result.status.as_str()).or_default() += 1;
    }
    let parts: Vec<String> = counts.iter().map(|(k, n)| format!("{k} {n}")).collect();
    format!("pairs by status: {}", if parts.is_empty() { "none".to_string() } else { parts.join(", ") })
}

/// The joint path of the winner (dense re-integration) on the aspect map in the plane of the
/// first two relevant joints, sliced at `q0` (3R robots: the whole map), with the start, the
/// goal and the aspect-path seed.
pub(crate) fn path_on_map(
    g: &aspects::grid::GridMap,
    robot: &Robot,
    best: &plan::PairOutcome,
    traj: &ocp::Trajectory,
    s: &OcpSettings,
    job: &str,
    png: &Path,
) -> Result<()> {
    let samples = traj.resample(robot, 10);
    let t: Vec<f64> = samples.iter().map(|x| x.t).collect();
    let qs: Vec<Vec<f64>> = samples.into_iter().map(|x| x.q).collect();
    let label = format!("time-optimal path, T = {:.4} s", traj.duration());
    super::aspectscmd::path_picture(g, robot, &best.q0, &best.qt, &t, &qs, &label, job, s.eps, png)
}

/// What `plan pair --map-png` draws.
struct SliceView<'a> {
    axes: &'a str,
    paths: &'a [String],
    png: &'a Path,
}

/// A trajectory.csv: times and configurations.
fn read_trajectory_csv(robot: &Robot, file: &str) -> Result<Vec<(f64, Vec<f64>)>> {
    let text = std::fs::read_to_string(file).with_context(|| format!("--map-path: cannot read `{file}`"))?;
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |name: &str| -> Result<usize> {
        head.iter()
            .position(|h| h.trim() == name)
            .with_context(|| format!("--map-path `{file}`: no column `{name}`"))
    };
    let it = col("t")?;
    let iq: Vec<usize> = (1..=robot.dof()).map(|i| col(&format!("q{i}"))).collect::<Result<_>>()?;
    let mut out = Vec::new();
    for (k, line) in lines.enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let v: Vec<&str> = line.split(',').collect();
        let num = |i: usize| -> Result<f64> {
            v.get(i).and_then(|x| x.trim().parse::<f64>().ok()).with_context(|| {
                format!("--map-path `{file}`: line {}: column {} is not a number", k + 2, i + 1)
            })
        };
        out.push((num(it)?, iq.iter().map(|&i| num(i)).collect::<Result<Vec<f64>>>()?));
    }
    anyhow::ensure!(out.len() >= 2, "--map-path `{file}`: fewer than two samples");
    Ok(out)
}

/// `--map-png`: the aspect map of the relevant joints seen in the plane of two joints, the
/// others at `q0`; pixels whose configuration collides dark grey; the trajectories projected.
fn collision_map_png(
    robot: &Robot,
    q0: &[f64],
    qt: &[f64],
    r: &OcpResult,
    cm: Option<&cuspidal::collision::CollisionModel>,
    s: &OcpSettings,
    v: &SliceView<'_>,
) -> Result<()> {
    use cuspidal::aspects::unionfind::NONE;
    use cuspidal::aspects::AspectMap;
    use cuspidal::plot::figures::{self, AspectFigure, LegendEntry, MapRaster, Marker, Polyline};
    use rayon::prelude::*;
    anyhow::ensure!(
        robot.task == Task::Position,
        "--map-png needs a position robot (an aspect grid of 3 joints)"
    );
    let ax = parse_list(v.axes, "--map-axes", false)?;
    let (ja, jb) = match ax[..] {
        [a, b]
            if a >= 1.0
                && b >= 1.0
                && a != b
                && a.fract() == 0.0
                && b.fract() == 0.0
                && (a as usize) <= robot.dof()
                && (b as usize) <= robot.dof() =>
        {
            (a as usize - 1, b as usize - 1)
        }
        _ => bail!("--map-axes: two different joint numbers between 1 and {}, got `{}`", robot.dof(), v.axes),
    };
    let settings =
        aspects::AspectSettings { eps: s.eps, resolution: vec![256], ..aspects::AspectSettings::default() };
    let aspects::Aspects::Grid(g) = aspects::build(robot, &settings).context("building the aspect map")?
    else {
        bail!("--map-png: the aspect map is not a grid");
    };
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
    let curves = cuspidal::aspects::workspace::singular_curves(robot, ja, jb, q0, xr, yr, 400, 400);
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
                    cuspidal::collision::Other::Obstacle(o) => format!(" (hits `{}`)", m.obstacles[o].name),
                    cuspidal::collision::Other::Body(_) => " (self-collision)".into(),
                }
            }
            None => " (free)".into(),
        }
    };
    if let Some(traj) = &r.trajectory {
        let smp: Vec<(f64, Vec<f64>)> = traj.resample(robot, 10).into_iter().map(|x| (x.t, x.q)).collect();
        paths.push(Polyline {
            pieces: vec![smp.iter().map(|(_, q)| proj(q)).collect()],
            label: format!("q0 -> qT, T = {:.3} s{}", traj.duration(), collide_note("q0 -> qT", &smp)),
        });
    }
    for spec in v.paths {
        let Some((label, file)) = spec.split_once('=') else {
            bail!("--map-path: expected LABEL=FILE, got `{spec}`");
        };
        let smp = read_trajectory_csv(robot, file)?;
        let t = smp.last().map(|x| x.0).unwrap_or(0.0);
        let end = &smp.last().unwrap().1;
        markers.push(Marker { x: end[ja], y: end[jb], label: label.replace('_', " "), filled: false });
        paths.push(Polyline {
            pieces: vec![smp.iter().map(|(_, q)| proj(q)).collect()],
            label: format!(
                "{}, T = {t:.3} s{}",
                label.replace('_', " "),
                collide_note(&label.replace('_', " "), &smp)
            ),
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
                format!("q0 -> qT: {}", r.status.as_str()),
                format!("eps = {:e}", s.eps),
            ],
            hits,
        ]
        .concat(),
    };
    figures::aspect_map(v.png, &fig).context("writing --map-png")?;
    Ok(())
}
