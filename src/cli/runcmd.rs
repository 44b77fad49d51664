//! `cuspidal run EXPERIMENT.toml`: run every job of an experiment file and collect the results
//! under `results/<name>/`.
//!
//! Every job's command line is validated by the CLI parser before anything runs. Jobs run as
//! child processes of this executable (a failing or crashing job cannot take the others down),
//! each writing into its own directory (`{out}`) inside a staging directory
//! `results/.<name>.staging/`, with its stdout and stderr captured. When all jobs have run, the
//! staging directory replaces `results/<name>/` in one rename, so a crash never leaves a
//! half-written results tree. A hand-written `README.md` of the old results directory is kept.
//! A job fails when its exit code differs from its `expect_exit` (default 0). Exit code 1 when
//! any job failed.

use anyhow::{Context, Result};
use clap::{Args, Parser};
use cuspidal::experiment::config::ExperimentConfig;
use cuspidal::files::{write_atomic, write_json_atomic};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Args, Debug)]
pub struct RunArgs {
    /// Experiment file (TOML).
    pub experiment: PathBuf,
    /// Results root (default `results`).
    #[arg(long, default_value = "results")]
    pub results: PathBuf,
    /// Run only the jobs whose name contains this text.
    #[arg(long)]
    pub only: Option<String>,
}

pub fn run(a: RunArgs) -> Result<ExitCode> {
    let cfg = ExperimentConfig::load(&a.experiment)?;
    // Validate every command line before running anything.
    for (k, j) in cfg.jobs.iter().enumerate() {
        let words = cfg.expand(j, "OUT").map_err(|e| anyhow::anyhow!("jobs[{k}].command: {e}"))?;
        let argv = std::iter::once("cuspidal".to_string()).chain(words);
        super::Cli::try_parse_from(argv).map_err(|e| {
            anyhow::anyhow!(
                "{}: field `jobs[{k}].command` (job `{}`): {}",
                a.experiment.display(),
                j.name,
                e.to_string().trim()
            )
        })?;
    }
    let exe = std::env::current_exe().context("locating the cuspidal executable")?;
    let final_dir = a.results.join(&cfg.name);
    let staging = a.results.join(format!(".{}.staging", cfg.name));
    if staging.exists() {
        std::fs::remove_dir_all(&staging).with_context(|| format!("removing {}", staging.display()))?;
    }
    std::fs::create_dir_all(&staging).with_context(|| format!("creating {}", staging.display()))?;
    let t0 = std::time::Instant::now();
    let mut jobs = Vec::new();
    let mut failed = 0;
    for j in &cfg.jobs {
        if let Some(f) = &a.only {
            if !j.name.contains(f.as_str()) {
                continue;
            }
        }
        let out = staging.join(&j.name);
        std::fs::create_dir_all(&out)?;
        let words = cfg.expand(j, &out.display().to_string()).map_err(anyhow::Error::msg)?;
        eprintln!("[{}] {} ...", j.name, words.join(" "));
        let t = std::time::Instant::now();
        let res = std::process::Command::new(&exe).args(&words).output();
        let secs = t.elapsed().as_secs_f64();
        let (code, stdout, stderr) = match res {
            Ok(o) => (o.status.code().unwrap_or(-1), o.stdout, o.stderr),
            Err(e) => (-1, Vec::new(), e.to_string().into_bytes()),
        };
        write_atomic(&out.join("stdout.txt"), &stdout)?;
        write_atomic(&out.join("stderr.txt"), &stderr)?;
        let ok = code == j.expect_exit;
        if !ok {
            failed += 1;
        }
        eprintln!(
            "[{}] {} in {:.1} s",
            j.name,
            if ok {
                format!("ok (exit {code})")
            } else {
                format!("FAILED (exit {code}, expected {})", j.expect_exit)
            },
            secs
        );
        let stdout_json: Option<serde_json::Value> = serde_json::from_slice(&stdout).ok();
        let files = output_files(&out);
        jobs.push(serde_json::json!({
            "name": j.name,
            "command": words.join(" ").replace(&staging.display().to_string(), &final_dir.display().to_string()),
            "exit_code": code,
            "expect_exit": j.expect_exit,
            "ok": ok,
            "seconds": secs,
            "result": stdout_json,
            "files": files,
            "stderr_tail": String::from_utf8_lossy(&stderr).lines().rev().take(5).collect::<Vec<_>>().into_iter().rev().collect::<Vec<_>>(),
        }));
    }
    let summary = serde_json::json!({
        "experiment": cfg.name,
        "description": cfg.description,
        "file": a.experiment.display().to_string(),
        "config": cfg,
        "tool_version": env!("CARGO_PKG_VERSION"),
        "jobs": jobs,
        "failed": failed,
        "seconds": t0.elapsed().as_secs_f64(),
    });
    write_json_atomic(&staging.join("summary.json"), &summary)?;
    // Paths inside job outputs that mention the staging directory are left as they are; the
    // summary records the final paths.
    if final_dir.exists() {
        let readme = final_dir.join("README.md");
        if readme.is_file() && !staging.join("README.md").exists() {
            std::fs::copy(&readme, staging.join("README.md"))
                .with_context(|| format!("keeping {}", readme.display()))?;
        }
        let old = a.results.join(format!(".{}.old", cfg.name));
        if old.exists() {
            std::fs::remove_dir_all(&old)?;
        }
        std::fs::rename(&final_dir, &old)?;
        std::fs::rename(&staging, &final_dir)?;
        std::fs::remove_dir_all(&old)?;
    } else {
        std::fs::rename(&staging, &final_dir)?;
    }
    eprintln!(
        "experiment {}: {} job(s), {failed} failed, {:.1} s; results in {}",
        cfg.name,
        jobs.len(),
        t0.elapsed().as_secs_f64(),
        final_dir.display()
    );
    Ok(if failed > 0 { ExitCode::from(1) } else { ExitCode::SUCCESS })
}

/// The files a job wrote into its directory (paths relative to `results/<name>/`, sorted):
/// figures (PNG), tables (CSV) and summaries, so that `summary.json` lists every output.
fn output_files(dir: &std::path::Path) -> Vec<String> {
    fn walk(d: &std::path::Path, prefix: &str, out: &mut Vec<String>) {
        let Ok(rd) = std::fs::read_dir(d) else { return };
        for e in rd.flatten() {
            let name = format!("{prefix}/{}", e.file_name().to_string_lossy());
            match e.file_type() {
                Ok(t) if t.is_dir() => walk(&e.path(), &name, out),
                Ok(_) => out.push(name),
                Err(_) => {}
            }
        }
    }
    let mut out = Vec::new();
    let job = dir.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
    walk(dir, &job, &mut out);
    out.sort();
    out
}
