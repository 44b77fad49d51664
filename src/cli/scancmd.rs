//! `cuspidal scan`, `cuspidal sweep` and `cuspidal merge`.

use super::common::*;
use super::plancmd::{exit_for, load_settings, write_outputs, OcpOpts};
use anyhow::{Context, Result};
use clap::Args;
use cuspidal::aspects::Domain;
use cuspidal::files::write_json_atomic;
use cuspidal::ocp::{OcpResult, OcpSettings};
use cuspidal::robot::Robot;
use cuspidal::scan::family::Family;
use cuspidal::scan::robot_scan::{plan_witness, scan_robot, scan_robot_with, ScanReport, ScanSettings};
use cuspidal::scan::sweep::{self, sweep_row, Row, Shard, SWEEP_COLUMNS};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Options shared by `scan` and `sweep`.
#[derive(Args, Debug, Clone)]
pub struct ScanOpts {
    /// Domain: `limits` (inside the joint limits, default) or `torus` (joints unlimited).
    #[arg(long)]
    pub domain: Option<Domain>,
    /// Threshold on mu (default 1e-3).
    #[arg(long)]
    pub eps: Option<f64>,
    /// Sampled poses per robot (default 2000 for scan, 300 for sweep); 3R scans add
    /// `cusp_samples` (default 40) around each cusp, so the reported count can be larger.
    #[arg(long)]
    pub poses: Option<usize>,
    /// Seed of the pose sampling (default 1).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Grid cells per relevant joint (default 256 for 3R, 24 for 6R).
    #[arg(long)]
    pub resolution: Option<usize>,
    /// Certified aspect map (every labelled cell proven).
    #[arg(long)]
    pub certified: bool,
    /// Scan settings file (TOML, fields of `ScanSettings`); flags override it.
    #[arg(long)]
    pub settings: Option<PathBuf>,
    /// Scene file (TOML: obstacles and margin), `scan` only: the map becomes a
    /// collision-checked roadmap over all joints.
    #[arg(long)]
    pub scene: Option<PathBuf>,
}

impl ScanOpts {
    fn build(&self, robot: &Robot, default_poses: usize) -> Result<ScanSettings> {
        // The command's defaults (poses; 256 cells per joint for 3R, 24 for 6R) also apply to the
        // fields a settings file leaves out (before, an empty file gave a 6R robot a 256-cell
        // grid, which fails as too large, and a sweep 2000 poses per robot).
        let default_resolution = vec![if robot.dof() == 3 { 256 } else { 24 }];
        let mut s = match &self.settings {
            Some(p) => {
                let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
                let mut s: ScanSettings =
                    toml::from_str(&text).with_context(|| format!("{}", p.display()))?;
                let table: toml::Table = toml::from_str(&text).with_context(|| format!("{}", p.display()))?;
                if !table.contains_key("poses") {
                    s.poses = default_poses;
                }
                if !table
                    .get("aspects")
                    .and_then(|a| a.as_table())
                    .is_some_and(|a| a.contains_key("resolution"))
                {
                    s.aspects.resolution = default_resolution;
                }
                s
            }
            None => {
                let mut s = ScanSettings { poses: default_poses, ..ScanSettings::default() };
                s.aspects.resolution = default_resolution;
                s
            }
        };
        if let Some(d) = self.domain {
            s.aspects.domain = d;
        }
        if let Some(e) = self.eps {
            anyhow::ensure!(e.is_finite() && e >= 0.0, "--eps must be a finite number >= 0");
            s.aspects.eps = e;
        }
        if let Some(p) = self.poses {
            s.poses = p;
        }
        if let Some(seed) = self.seed {
            s.seed = seed;
        }
        if let Some(r) = self.resolution {
            s.aspects.resolution = vec![r];
        }
        if self.certified {
            s.aspects.certified = true;
        }
        Ok(s)
    }
}

#[derive(Args, Debug)]
pub struct ScanArgs {
    /// Robot file or bundled name.
    pub robot: String,
    #[command(flatten)]
    pub opts: ScanOpts,
    /// Machine-readable output.
    #[arg(long)]
    pub json: bool,
    /// Write summary.json (and, for 3R robots, workspace.png) into this directory.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Workspace-section PNG (3R robots): regions coloured by IKS count, darker where two or
    /// more IKS share an aspect of the scan's final map; the witness pose marked.
    #[arg(long)]
    pub png: Option<PathBuf>,
    /// 6R `--png`: half-width (m) of the slice through the witness pose (or the pose at q = 0),
    /// spanned by the world x and z axes at that pose's orientation.
    #[arg(long, default_value_t = 0.4)]
    pub slice_half: f64,
    /// 6R `--png`: pixels per side of the slice (one IK per pixel).
    #[arg(long, default_value_t = 60)]
    pub slice_pixels: usize,
    /// When cuspidal: solve the time-optimal assembly-mode change between the witness's two
    /// IKS (same pose), seeded with its verified path, at the scan's eps. Reported under
    /// `witness.plan` in the JSON; with `--out`, also trajectory.csv and jerk_torque.png.
    /// Exit code 1 when the plan is not `optimal`.
    #[arg(long)]
    pub plan: bool,
    /// `--plan`: OCP settings file (TOML, keys of `OcpSettings`; its `eps` is replaced by
    /// the scan's eps).
    #[arg(long, value_name = "FILE")]
    pub plan_settings: Option<String>,
    /// `--plan`: number of intervals N of the OCP (overrides the settings file).
    #[arg(long)]
    pub nodes: Option<usize>,
}

/// Draw a task-space slice of a 6R scan: pixels coloured by IKS count and IKS per aspect.
fn slice_png(
    robot: &Robot,
    s: &ScanSettings,
    rep: &ScanReport,
    png: &Path,
    half: f64,
    n: usize,
) -> Result<()> {
    use cuspidal::aspects::Evidence;
    use cuspidal::plot::slice::{task_slice, SliceFigure};
    anyhow::ensure!(half > 0.0 && (2..=400).contains(&n), "--slice-half > 0 and --slice-pixels in 2..=400");
    let mut a = s.aspects.clone();
    a.resolution = rep.resolution.clone();
    a.certified = rep.mode == Evidence::Certified;
    let map = cuspidal::aspects::build(robot, &a)?;
    let q0 = rep.witness.as_ref().map(|w| w.sample.clone()).unwrap_or_else(|| vec![0.0; robot.dof()]);
    let centre = cuspidal::kinematics::fk(robot, &q0);
    let (counts, same) = cuspidal::scan::robot_scan::task_slice(robot, map.as_map(), &centre, half, n, s);
    let shared = same.iter().filter(|&&v| v >= 2).count();
    let rpy = centre.rpy();
    let fig = SliceFigure {
        title: format!("Scan of {}: IKS per aspect, slice y = {:.3} m", robot.name, centre.pos.y),
        x: ("x [m]", centre.pos.x - half, centre.pos.x + half),
        y: ("z [m]", centre.pos.z - half, centre.pos.z + half),
        n,
        counts: &counts,
        same_aspect: &same,
        marker: rep.witness.as_ref().map(|_| (centre.pos.x, centre.pos.z, "witness".to_string())),
        note: vec![
            format!("robot {}, {} domain", robot.name, rep.domain),
            format!("orientation rpy {:.3}, {:.3}, {:.3} rad", rpy[0], rpy[1], rpy[2]),
            format!("{} map, {:?} cells, eps = {:e}", rep.mode, rep.resolution, rep.eps),
            format!("{shared} of {} pixels: >= 2 IKS in one aspect", n * n),
        ],
    };
    task_slice(png, &fig)?;
    eprintln!("slice: {shared} of {} pixels have >= 2 IKS in one aspect; {}", n * n, png.display());
    Ok(())
}

/// Draw the scan's workspace section (3R): the map is rebuilt with the settings of the pass
/// the verdict came from.
fn scan_png(robot: &Robot, s: &ScanSettings, rep: &ScanReport, png: &Path) -> Result<()> {
    use cuspidal::aspects::{grid::GridMap, workspace, AspectMap, Evidence};
    use cuspidal::plot::figures::{self, Marker, WorkspaceFigure};
    let mut a = s.aspects.clone();
    a.resolution = rep.resolution.clone();
    a.certified = rep.mode == Evidence::Certified;
    let map = GridMap::build(robot, &a)?;
    let mut sec = workspace::workspace_section(robot, Some(&map), rep.resolution[0].min(512), 500)?;
    workspace::count_by_ik(&mut sec, robot, Some(&map))?;
    let markers = rep
        .witness
        .iter()
        .map(|w| {
            let (x, y) = sec.project(&nalgebra::Vector3::new(w.position[0], w.position[1], w.position[2]));
            Marker { x, y, label: "witness".into(), filled: true }
        })
        .collect();
    let note = vec![
        format!("robot {}", robot.name),
        format!("{} map, {:?} cells, eps = {:e}", rep.mode, rep.resolution, rep.eps),
        format!(
            "{} + {} aspects",
            map.components().iter().filter(|c| c.sign > 0).count(),
            map.components().iter().filter(|c| c.sign < 0).count()
        ),
        format!("verdict: {}", if rep.cuspidal { "cuspidal" } else { "no nonsingular change" }),
        format!(
            "eps -> 0: {}{}",
            rep.verdict,
            rep.margin.map(|m| format!(", margin {m:.2e}")).unwrap_or_default()
        ),
    ];
    let fig = WorkspaceFigure {
        title: format!("Scan of {}: IKS per aspect", robot.name),
        section: &sec,
        markers,
        note,
    };
    figures::workspace(png, &fig)?;
    Ok(())
}

fn print_report(r: &ScanReport) {
    println!("robot            {}", r.robot);
    println!("domain / eps     {} / {:e} ({} map)", r.domain, r.eps, r.mode);
    println!("components       {} positive, {} negative", r.components_pos, r.components_neg);
    println!(
        "poses            {} sampled, {} admit a nonsingular change ({:.1} %)",
        r.poses,
        r.poses_with_change,
        100.0 * r.change_fraction
    );
    println!(
        "IKS              up to {} per pose, up to {} in one aspect; histogram {:?}",
        r.max_iks, r.max_iks_per_aspect, r.iks_histogram
    );
    println!(
        "verdict (map)    {} at eps {:e}",
        if r.cuspidal { "CUSPIDAL" } else { "no nonsingular change found" },
        r.eps
    );
    println!(
        "verdict (eps->0) {}{}; {}",
        r.verdict.to_string().to_uppercase(),
        r.margin.map(|m| format!(", margin {m:.3e}")).unwrap_or_default(),
        r.verdict_reason
    );
    let tried: Vec<String> = r.margin_eps_tried.iter().map(|e| format!("{e:e}")).collect();
    println!("margin search    eps tried {}", tried.join(", "));
    if let Some(w) = &r.witness {
        println!(
            "witness          pose at {}, IKS {} and {} in component {}",
            fmt_list(&w.position, 4),
            fmt_list(&w.q_a, 4),
            fmt_list(&w.q_b, 4),
            w.component
        );
        println!(
            "                 path of {} waypoints, length {:.3} rad, min mu {:.3e}",
            w.path.len(),
            w.path_length,
            w.min_mu
        );
    }
    if let Some(c) = &r.cusp {
        println!(
            "verdict (cusps)  {} cusp point(s) -> {}{}",
            c.cusps.len(),
            if c.cuspidal { "cuspidal" } else { "non-cuspidal" },
            if c.genericity.is_generic() {
                String::new()
            } else {
                format!(" (NON-GENERIC robot: {:?}; the cusp criterion does not apply)", c.genericity)
            }
        );
    }
    if r.refinements > 0 {
        println!(
            "refinement       {} pass(es); verdict from a {} map at {:?} cells; {} candidate path(s) failed the re-check",
            r.refinements, r.mode, r.resolution, r.rejected_candidates
        );
    }
    if r.disagreement == Some(true) {
        println!("WARNING          the map verdict and the cusp verdict disagree");
    }
    for n in &r.notes {
        println!("note             {n}");
    }
    println!("time             {:.3} s", r.seconds);
}

/// The `--plan` result: the OCP of the witness and the settings it ran with.
struct WitnessPlan {
    settings: OcpSettings,
    result: OcpResult,
    q0: Vec<f64>,
    qt: Vec<f64>,
}

/// JSON of the `--plan` result: the fields of `plan pair`'s summary plus the pair and `nodes`.
fn plan_json(p: &WitnessPlan) -> serde_json::Value {
    let mut v = super::plancmd::result_json(&p.result);
    if let Some(obj) = v.as_object_mut() {
        obj.insert("q0".into(), serde_json::json!(p.q0));
        obj.insert("qT".into(), serde_json::json!(p.qt));
        obj.insert("eps".into(), serde_json::json!(p.settings.eps));
        obj.insert("nodes".into(), serde_json::json!(p.settings.nodes));
        obj.insert("seed".into(), serde_json::json!("witness path"));
    }
    v
}

/// The `--plan` trajectory on the scan's aspect map (3R, grid map), drawn as `plan --out` does.
fn plan_on_map(robot: &Robot, s: &ScanSettings, rep: &ScanReport, p: &WitnessPlan, png: &Path) -> Result<()> {
    use cuspidal::aspects::{grid::GridMap, Evidence};
    let Some(traj) = &p.result.trajectory else { return Ok(()) };
    let mut a = s.aspects.clone();
    a.resolution = rep.resolution.clone();
    a.certified = rep.mode == Evidence::Certified;
    let map = GridMap::build(robot, &a)?;
    let outcome = cuspidal::plan::PairOutcome {
        index: 0,
        q0: p.q0.clone(),
        qt: p.qt.clone(),
        connected: Some(true),
        path_points: rep.witness.as_ref().map(|w| w.path.len()).unwrap_or(0),
        lower_bound: cuspidal::plan::duration_lower_bound(robot, &p.q0, &p.qt),
        copy_of: None,
        pruned: false,
        result: p.result.clone(),
    };
    super::plancmd::path_on_map(&map, robot, &outcome, traj, &p.settings, "AMC of the witness", png)
}

fn print_plan(plan: Option<&WitnessPlan>) {
    let Some(p) = plan else {
        println!("plan             nothing to plan: no nonsingular assembly-mode change was found");
        return;
    };
    let r = &p.result;
    println!(
        "plan (AMC)       {}: T = {} s (T_transcription {} s, {} rounds; guess {} s), {} QPs, {:.1} ms, N = {}, eps = {:e}",
        r.status.as_str(),
        r.t.map(|t| format!("{t:.4}")).unwrap_or_else(|| "-".into()),
        r.t_transcription.map(|t| format!("{t:.4}")).unwrap_or_else(|| "-".into()),
        r.tightening_rounds,
        r.t_guess.map(|t| format!("{t:.4}")).unwrap_or_else(|| "-".into()),
        r.iterations,
        r.solve_ms,
        p.settings.nodes,
        p.settings.eps
    );
    if let Some(v) = &r.verification {
        println!(
            "                 verification {}: min mu {:.4e}, det J sign kept {}{}",
            if v.passed { "passed" } else { "FAILED" },
            v.min_mu,
            v.sign_kept,
            if v.failed.is_empty() { String::new() } else { format!("; failed: {}", v.failed.join(", ")) }
        );
    }
    for b in &r.boundary {
        println!("                 boundary {b}");
    }
}

pub fn scan(a: ScanArgs) -> Result<ExitCode> {
    let robot = load_robot(&a.robot)?;
    let s = a.opts.build(&robot, 2000)?;
    let ocp_settings = if a.plan {
        let o = OcpOpts {
            settings: a.plan_settings.clone(),
            eps: Some(s.aspects.eps),
            nodes: a.nodes,
            interior_points: None,
            verbose: false,
            json: false,
            out: None,
        };
        Some(load_settings(&o).context("--plan")?)
    } else {
        anyhow::ensure!(
            a.plan_settings.is_none() && a.nodes.is_none(),
            "--plan-settings and --nodes need --plan"
        );
        None
    };
    if a.png.is_some() && robot.dof() != 3 {
        anyhow::ensure!(
            a.slice_half > 0.0 && (2..=400).contains(&a.slice_pixels),
            "--slice-half > 0 and --slice-pixels in 2..=400"
        );
    }
    let cm = load_collision(&robot, a.opts.scene.as_deref())?;
    let rep = scan_robot_with(&robot, &s, cm.clone())?;
    let plan = match (&ocp_settings, &rep.witness) {
        (Some(os), Some(w)) => {
            let result = plan_witness(&robot, w, rep.eps, os, cm.as_deref())
                .context("--plan: the OCP of the witness")?;
            let settings = OcpSettings { eps: rep.eps, ..os.clone() };
            let qt = w.path.last().cloned().unwrap_or_else(|| w.q_b.clone());
            Some(WitnessPlan { settings, result, q0: w.q_a.clone(), qt })
        }
        _ => None,
    };
    let mut report = serde_json::to_value(&rep)?;
    if a.plan {
        match (&plan, report.get_mut("witness").and_then(|w| w.as_object_mut())) {
            (Some(p), Some(w)) => {
                w.insert("plan".into(), plan_json(p));
            }
            _ => {
                if let Some(obj) = report.as_object_mut() {
                    obj.insert(
                        "plan".into(),
                        serde_json::json!({
                            "status": "nothing_to_plan",
                            "reason": "no nonsingular assembly-mode change was found",
                        }),
                    );
                }
            }
        }
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_report(&rep);
        if a.plan {
            print_plan(plan.as_ref());
        }
    }
    if let Some(dir) = a.out.as_ref() {
        let summary = serde_json::json!({
            "tool": "cuspidal scan",
            "version": env!("CARGO_PKG_VERSION"),
            "robot": robot.name,
            "settings": s,
            "plan_settings": plan.as_ref().map(|p| &p.settings),
            "report": report,
        });
        match &plan {
            // summary.json, trajectory.csv and jerk_torque.png, as `plan --out` writes them.
            Some(p) => {
                write_outputs(dir, &robot, &p.result, &summary, &p.settings, "AMC of the witness")?;
                if robot.dof() == 3 && a.opts.scene.is_none() {
                    plan_on_map(&robot, &s, &rep, p, &dir.join("path_on_aspects.png"))?;
                }
            }
            None => write_json_atomic(&dir.join("summary.json"), &summary)?,
        }
        if robot.dof() == 3 && a.png.is_none() {
            scan_png(&robot, &s, &rep, &dir.join("workspace.png"))?;
        }
    }
    if let Some(png) = &a.png {
        if robot.dof() == 3 {
            scan_png(&robot, &s, &rep, png)?;
        } else {
            slice_png(&robot, &s, &rep, png, a.slice_half, a.slice_pixels)?;
        }
    }
    match &plan {
        Some(p) => Ok(exit_for(p.result.status)),
        None => Ok(ExitCode::SUCCESS),
    }
}

#[derive(Args, Debug)]
pub struct SweepArgs {
    /// Family file (TOML): a base robot and DH parameter ranges or a list.
    pub family: PathBuf,
    /// Output CSV (default results/sweeps/<family>.csv, or <family>.shard<i>of<n>.csv).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Deterministic slice `i/n` (0-based, e.g. `$SLURM_ARRAY_TASK_ID/$N`).
    #[arg(long, allow_hyphen_values = true)]
    pub shard: Option<String>,
    /// Keep the rows already in the output and compute only the missing ones.
    #[arg(long)]
    pub resume: bool,
    /// Also draw the classification map (PNG) over the last two swept parameters (whole
    /// sweeps only; for shards, merge first and use `plot-sweep`).
    #[arg(long)]
    pub png: Option<PathBuf>,
    #[command(flatten)]
    pub opts: ScanOpts,
    /// Print a final summary object (JSON) on stdout: family, output, counts, failed members.
    #[arg(long)]
    pub json: bool,
}

pub fn sweep_cmd(a: SweepArgs) -> Result<ExitCode> {
    let fam = Family::load(&a.family)?;
    let shard = match &a.shard {
        Some(s) => Shard::parse(s)?,
        None => Shard::ALL,
    };
    let out = a.out.clone().unwrap_or_else(|| {
        let base = if shard == Shard::ALL {
            format!("{}.csv", fam.name)
        } else {
            format!("{}.shard{}of{}.csv", fam.name, shard.index, shard.count)
        };
        Path::new("results/sweeps").join(base)
    });
    // `--png` is checked before the sweep runs.
    let varying: Vec<&String> = fam
        .params
        .iter()
        .enumerate()
        .filter(|(k, _)| fam.members.iter().any(|m| m[*k] != fam.members[0][*k]))
        .map(|(_, p)| p)
        .collect();
    if a.png.is_some() {
        anyhow::ensure!(shard == Shard::ALL, "--png needs the whole sweep (merge shards, then plot-sweep)");
        anyhow::ensure!(
            varying.len() == 2,
            "--png needs exactly two varying parameters, the family has {}",
            varying.len()
        );
    }
    // Settings and their check come from the base robot, whose structure (joint count and
    // types) every member shares: a member that cannot be built or mapped, the first as any
    // other, becomes an `error: ...` row (exit 1), never an abort of the whole sweep.
    let base = fam.base_robot()?;
    let settings = a.opts.build(&base, 300)?;
    anyhow::ensure!(a.opts.scene.is_none(), "--scene applies to `scan` only, not to sweeps");
    // Validate the settings once before starting (a bad setting fails fast, no file written).
    settings.validate()?;
    cuspidal::aspects::build(&base, &settings.aspects)?;
    let verdict = |r: &Robot| -> Row {
        match scan_robot(r, &settings) {
            Ok(rep) => sweep_row(&rep),
            Err(e) => SWEEP_COLUMNS
                .iter()
                .enumerate()
                .map(|(k, c)| (c.to_string(), if k == 0 { format!("error: {e}") } else { String::new() }))
                .collect(),
        }
    };
    let terminal = std::io::stderr().is_terminal();
    let members = (0..fam.len()).filter(|&i| shard.contains(i)).count();
    let bar = if terminal {
        let b = indicatif::ProgressBar::new(members as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} robots  {per_sec}  ETA {eta}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        Some(b)
    } else {
        None
    };
    let t0 = std::time::Instant::now();
    let progress = |done: usize, total: usize| {
        if let Some(b) = &bar {
            b.set_length(total as u64);
            b.set_position(done as u64);
        } else if total > 0 && (done * 20 / total != (done - 1) * 20 / total || done == total) {
            eprintln!("sweep {}: {done}/{total} robots, {:.1} s", fam.name, t0.elapsed().as_secs_f64());
        }
    };
    // The settings' fingerprint goes into the CSV's first line: `--resume` and `merge` then
    // refuse rows computed with other settings.
    let id = sweep::fingerprint(&serde_json::to_string(&settings)?);
    let n =
        sweep::run_sweep_tagged(&fam, SWEEP_COLUMNS, verdict, &out, shard, a.resume, Some(&id), &progress)?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    eprintln!(
        "sweep {}: {n} robots computed in {:.1} s, results in {}",
        fam.name,
        t0.elapsed().as_secs_f64(),
        out.display()
    );
    // Robots whose scan failed have an `error: ...` row (kept, so that the others finish):
    // name them and exit 1, as `run` does for failed jobs.
    let table = sweep::read_table(&out)?;
    let k = table
        .header
        .iter()
        .position(|h| h == SWEEP_COLUMNS[0])
        .context("sweep CSV without a verdict column")?;
    let failed: Vec<usize> = table
        .rows
        .iter()
        .filter(|(_, v)| v.get(k).is_some_and(|c| c.starts_with("error:")))
        .map(|(i, _)| *i)
        .collect();
    if !failed.is_empty() {
        eprintln!(
            "sweep {}: {} robot(s) failed (rows with `error: ...`; `--resume` computes them again), first {:?}",
            fam.name,
            failed.len(),
            &failed[..failed.len().min(10)]
        );
    }
    let mut map = None;
    if let Some(png) = &a.png {
        let (drawn, agree) =
            cuspidal::plot::sweep::classification_map(png, &table, varying[0], varying[1], &[], &fam.name)?;
        eprintln!("classification map of {drawn} robots ({agree} agree) in {}", png.display());
        map = Some(MapSummary { png: png.clone(), drawn, agree });
    }
    if a.json {
        print_json(&serde_json::to_value(SweepSummary {
            family: fam.name.clone(),
            csv: out.clone(),
            members: fam.len(),
            shard: format!("{}/{}", shard.index, shard.count),
            rows: table.rows.len(),
            computed: n,
            failed: failed.clone(),
            settings: id,
            map,
        })?)?;
    }
    Ok(if failed.is_empty() { ExitCode::SUCCESS } else { ExitCode::from(1) })
}

/// `sweep --json`: the final summary of a sweep (its rows are in the CSV).
#[derive(serde::Serialize, serde::Deserialize, Debug)]
pub struct SweepSummary {
    /// Family name.
    pub family: String,
    /// The sweep CSV.
    pub csv: PathBuf,
    /// Members of the whole family.
    pub members: usize,
    /// Shard `i/n` this run computed.
    pub shard: String,
    /// Rows now in the CSV (this shard's members, when complete).
    pub rows: usize,
    /// Robots computed by this run (the others were already in the CSV, `--resume`).
    pub computed: usize,
    /// Indices whose row is `error: ...` (exit 1 when any).
    pub failed: Vec<usize>,
    /// Fingerprint of the scan settings (the CSV's `settings=`).
    pub settings: String,
    /// The classification map, with `--png`.
    pub map: Option<MapSummary>,
}

/// A classification map drawn from a sweep CSV.
#[derive(serde::Serialize, serde::Deserialize, Debug)]
pub struct MapSummary {
    /// The PNG written.
    pub png: PathBuf,
    /// Robots drawn.
    pub drawn: usize,
    /// Robots whose map verdict agrees with their cusp verdict.
    pub agree: usize,
}

/// `merge --json`: what was merged.
#[derive(serde::Serialize, serde::Deserialize, Debug)]
pub struct MergeSummary {
    /// Family name.
    pub family: String,
    /// Members of the family (all present in the output).
    pub members: usize,
    /// Rows written.
    pub rows: usize,
    /// Settings fingerprint shared by every input, when they carry one.
    pub settings: Option<String>,
    /// The merged CSV.
    pub out: PathBuf,
}

#[derive(Args, Debug)]
pub struct PlotSweepArgs {
    /// Sweep CSV (from `sweep` or `merge`).
    pub csv: PathBuf,
    /// Parameter on the horizontal axis (a column name, e.g. `a2`).
    #[arg(long)]
    pub x: String,
    /// Parameter on the vertical axis (e.g. `a3`).
    #[arg(long)]
    pub y: String,
    /// Keep only rows with these values of the other parameters, e.g. `--where d2=1.0`
    /// (repeatable).
    #[arg(long = "where", value_name = "PARAM=VALUE")]
    pub filter: Vec<String>,
    /// Output PNG.
    #[arg(long)]
    pub png: PathBuf,
    /// Title (default: the family name).
    #[arg(long)]
    pub title: Option<String>,
    /// Print a summary object (JSON) on stdout: the PNG, robots drawn, agreement.
    #[arg(long)]
    pub json: bool,
    /// Colour by `verdicts` (map and cusp verdicts, disagreements crossed) or by `margin`
    /// (log10 of the cuspidality margin of the cuspidal robots; non-cuspidal and undecided
    /// robots in greys; needs the sweep's `verdict` and `margin` columns).
    #[arg(long, default_value = "verdicts", value_parser = ["verdicts", "margin"])]
    pub color: String,
}

/// `plot-sweep --color margin --json`: what the margin map drew.
#[derive(serde::Serialize, serde::Deserialize, Debug)]
pub struct MarginMapSummary {
    /// The PNG written.
    pub png: PathBuf,
    /// Robots drawn.
    pub drawn: usize,
    /// Robots drawn with a margin (verdict `cuspidal`).
    pub with_margin: usize,
}

pub fn plot_sweep_cmd(a: PlotSweepArgs) -> Result<ExitCode> {
    let table = sweep::read_table(&a.csv)?;
    let mut filter = Vec::new();
    for f in &a.filter {
        let (k, v) = f.split_once('=').with_context(|| format!("--where `{f}`: expected PARAM=VALUE"))?;
        let v = cuspidal::math::parse_number(v).map_err(|why| anyhow::anyhow!("--where `{f}`: {why}"))?;
        filter.push((k.trim().to_string(), v));
    }
    let title = a.title.clone().unwrap_or_else(|| table.family.clone());
    if a.color == "margin" {
        let (drawn, with_margin) =
            cuspidal::plot::sweep::margin_map(&a.png, &table, &a.x, &a.y, &filter, &title)?;
        eprintln!("margin map of {drawn} robots ({with_margin} with a margin) in {}", a.png.display());
        if a.json {
            print_json(&serde_json::to_value(MarginMapSummary { png: a.png.clone(), drawn, with_margin })?)?;
        }
        return Ok(ExitCode::SUCCESS);
    }
    let (drawn, agree) =
        cuspidal::plot::sweep::classification_map(&a.png, &table, &a.x, &a.y, &filter, &title)?;
    eprintln!("classification map of {drawn} robots ({agree} agree) in {}", a.png.display());
    if a.json {
        print_json(&serde_json::to_value(MapSummary { png: a.png.clone(), drawn, agree })?)?;
    }
    Ok(ExitCode::SUCCESS)
}

#[derive(Args, Debug)]
pub struct MergeArgs {
    /// Shard CSV files.
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// Merged CSV.
    #[arg(long)]
    pub out: PathBuf,
    /// Print a summary object (JSON) on stdout.
    #[arg(long)]
    pub json: bool,
}

pub fn merge_cmd(a: MergeArgs) -> Result<ExitCode> {
    let inputs: Vec<&Path> = a.inputs.iter().map(|p| p.as_path()).collect();
    let t = sweep::merge(&inputs, &a.out)?;
    eprintln!("merged {} rows of family {} into {}", t.rows.len(), t.family, a.out.display());
    if a.json {
        print_json(&serde_json::to_value(MergeSummary {
            family: t.family.clone(),
            members: t.members,
            rows: t.rows.len(),
            settings: t.settings.clone(),
            out: a.out.clone(),
        })?)?;
    }
    Ok(ExitCode::SUCCESS)
}
