//! `cuspidal run EXPERIMENT.toml`: run every job of an experiment file and commit the results
//! under `results/<name>/` ([`cuspidal::experiment::runner`] has the guarantees).

use anyhow::{Context, Result};
use clap::Args;
use cuspidal::experiment::config::ExperimentConfig;
use cuspidal::experiment::runner::{self, JobReport, RunOptions, RunReport};
use std::path::{Component, Path, PathBuf};
use std::process::ExitCode;

#[derive(Args, Debug)]
pub struct RunArgs {
    /// Experiment file (TOML).
    pub experiment: PathBuf,
    /// Results root: the experiment writes `<results>/<name>/`.
    #[arg(long, default_value = "results")]
    pub results: PathBuf,
    /// Rerun only these jobs (comma-separated names); every other job keeps its previous
    /// results. An unknown name is an error before anything runs.
    #[arg(long)]
    pub only: Option<String>,
    /// Replace the old results even when some job failed (default: a failed run keeps the old
    /// results and leaves its own output in `<results>/.<name>.failed/`).
    #[arg(long)]
    pub replace_on_failure: bool,
    /// Wait for another run of the same experiment to finish instead of failing.
    #[arg(long)]
    pub wait: bool,
    /// Print the run summary (`summary.json`) as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

/// `path` with `.` and `..` resolved lexically against the current directory.
fn normalise(path: &Path) -> PathBuf {
    let abs = if path.is_absolute() {
        path.to_path_buf()
    } else {
        std::env::current_dir().unwrap_or_default().join(path)
    };
    let mut out = PathBuf::new();
    for c in abs.components() {
        match c {
            Component::ParentDir => {
                out.pop();
            }
            Component::CurDir => {}
            c => out.push(c),
        }
    }
    out
}

/// Argument ids of output files and directories (besides any argument whose value name starts
/// with `OUT`): every such value of a job must lie inside its `{out}` directory.
const OUTPUT_IDS: [&str; 8] = ["out", "png", "map_png", "export", "gif", "apng", "frames", "frames_dir"];

/// Argument ids of configurations: each must have one value per joint of the job's robot.
const CONFIG_IDS: [&str; 6] = ["q", "q0", "qt", "qT", "from_q", "to_q"];

/// The innermost subcommand's definition and matches of a job's argument list.
fn innermost(words: &[String]) -> Result<(clap::Command, clap::ArgMatches), String> {
    let argv = std::iter::once("cuspidal".to_string()).chain(words.iter().cloned());
    let matches =
        super::command().try_get_matches_from(argv).map_err(|e| e.to_string().trim().to_string())?;
    let mut cmd = super::command();
    let mut m = matches;
    while let Some((name, sub)) = m.subcommand() {
        let next = cmd.find_subcommand(name).cloned().expect("clap returned a known subcommand");
        let sub = sub.clone();
        cmd = next;
        m = sub;
    }
    Ok((cmd, m))
}

/// The raw values of argument `id`, if given.
fn values<'m>(m: &'m clap::ArgMatches, id: &str) -> Vec<&'m str> {
    match m.try_get_raw(id) {
        Ok(Some(v)) => v.filter_map(|x| x.to_str()).collect(),
        _ => Vec::new(),
    }
}

/// Check one job as far as possible without running it: it parses; its outputs stay inside
/// `{out}`; the robot, scene, family and settings files it names load; its configurations have
/// one value per joint.
fn check_job(words: &[String], out: &Path) -> Result<(), String> {
    let (cmd, m) = innermost(words)?;
    let out = normalise(out);
    let ids: Vec<(String, Option<String>, bool)> = cmd
        .get_arguments()
        .map(|a| {
            let named_out =
                a.get_value_names().is_some_and(|v| v.iter().any(|n| n.as_str().starts_with("OUT")));
            (a.get_id().to_string(), a.get_long().map(String::from), named_out)
        })
        .collect();
    let flag =
        |id: &str, long: &Option<String>| format!("--{}", long.clone().unwrap_or_else(|| id.to_string()));
    for (id, long, named_out) in &ids {
        if !(*named_out || OUTPUT_IDS.contains(&id.as_str())) {
            continue;
        }
        for v in values(&m, id) {
            if !normalise(Path::new(v)).starts_with(&out) {
                return Err(format!(
                    "{}: `{v}` is outside the job's directory {{out}} ({}): jobs write only inside it",
                    flag(id, long),
                    out.display()
                ));
            }
        }
    }
    let e = |what: String| move |err: &dyn std::fmt::Display| format!("{what}: {err}");
    let robot = match values(&m, "robot").first() {
        Some(r) => Some(cuspidal::robot::load(r).map_err(|x| e("robot".into())(&x))?),
        None => None,
    };
    for s in values(&m, "scene") {
        cuspidal::collision::Scene::load(Path::new(s)).map_err(|x| e("--scene".into())(&x))?;
    }
    for f in values(&m, "family") {
        cuspidal::scan::family::Family::load(Path::new(f)).map_err(|x| e("family".into())(&x))?;
    }
    let ocp_settings: &[&str] = if cmd.get_name() == "scan" { &["plan_settings"] } else { &["settings"] };
    for id in ocp_settings {
        for f in values(&m, id) {
            let text =
                std::fs::read_to_string(f).map_err(|x| e(format!("--{}", id.replace('_', "-")))(&x))?;
            cuspidal::ocp::OcpSettings::from_toml(&text)
                .map_err(|x| e(format!("--{} `{f}`", id.replace('_', "-")))(&x))?;
        }
    }
    if let Some(r) = &robot {
        let deg = m.try_get_one::<bool>("deg").ok().flatten().copied().unwrap_or(false);
        for (id, long, _) in &ids {
            if !CONFIG_IDS.contains(&id.as_str()) {
                continue;
            }
            for v in values(&m, id) {
                let f = flag(id, long);
                let q = super::common::parse_list(v, &f, deg).map_err(|x| format!("{x:#}"))?;
                if q.len() != r.dof() {
                    return Err(format!(
                        "{f}: robot `{}` has {} joints, got {} values",
                        r.name,
                        r.dof(),
                        q.len()
                    ));
                }
            }
        }
    }
    Ok(())
}

fn print_job(job: &str, r: &JobReport) {
    if r.ok {
        eprintln!("[{job}] ok (exit {})", r.exit_code);
    } else {
        let why = r.stderr_tail.last().map(|l| format!(": {l}")).unwrap_or_default();
        eprintln!("[{job}] FAILED (exit {}, expected {}){why}", r.exit_code, r.expect_exit);
    }
}

pub fn run(a: RunArgs) -> Result<ExitCode> {
    let cfg = ExperimentConfig::load(&a.experiment)?;
    let opts = RunOptions {
        exe: std::env::current_exe().context("locating the cuspidal executable")?,
        results_root: a.results.clone(),
        only: a.only.clone(),
        replace_on_failure: a.replace_on_failure,
        wait: a.wait,
    };
    let t0 = std::time::Instant::now();
    let file = a.experiment.display().to_string();
    let report: RunReport = runner::run(&cfg, &file, &opts, &check_job, &mut |j, words, done| match done {
        None => eprintln!("[{}] {} ...", j.name, words.join(" ")),
        Some(r) => print_job(&j.name, r),
    })?;
    let ran = report.jobs.iter().filter(|j| !j.kept).count();
    eprintln!(
        "experiment {}: {ran} job(s) run, {} failed, {:.1} s; {}",
        cfg.name,
        report.failed,
        t0.elapsed().as_secs_f64(),
        if report.committed {
            format!("results in {}", report.results_dir)
        } else {
            format!(
                "old results kept in {}; this run's output is in {} (--replace-on-failure commits it anyway)",
                a.results.join(&cfg.name).display(),
                report.results_dir
            )
        }
    );
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    }
    Ok(if report.failed > 0 { ExitCode::from(1) } else { ExitCode::SUCCESS })
}
