//! Running an experiment: every job as a child process, results committed atomically.
//!
//! # What `run` guarantees
//! - **One run per results directory.** An advisory lock on `results/.<name>.lock` is held for
//!   the whole run; a second run of the same experiment fails at once with a clear message
//!   ([`RunOptions::wait`] makes it wait instead).
//! - **All or nothing.** Jobs write into a staging directory `results/.<name>.staging/`. Only
//!   when every job ended with its expected exit code are the results committed: the old
//!   `results/<name>/` is renamed to `results/.<name>.old/`, the staging directory renamed to
//!   `results/<name>/`, and the backup removed. A failed run (a job that failed, a full disk)
//!   leaves the old results untouched and keeps its own output in `results/.<name>.failed/`
//!   for inspection, unless [`RunOptions::replace_on_failure`] asks to commit anyway.
//! - **Crash recovery.** A run killed between the two renames leaves the backup; the next run
//!   restores it before doing anything else, and never deletes it before new results are in
//!   place.
//! - **`--only`** reruns the named jobs and keeps every other job's previous results (copied
//!   into the staging directory before the jobs run), so the committed directory is always a
//!   complete experiment.
//! - **Jobs die with the run.** Each job runs in its own process group and is killed when the
//!   run dies (also by SIGKILL, on Linux).
//! - **Timings apart.** Wall-clock fields (JSON keys ending in `_ms` or `_seconds`, or named
//!   `seconds`) are moved out of every job's JSON output into `results/<name>/timings.json`, so a
//!   rerun that reproduces the results rewrites identical files.
//!
//! A hand-written `results/<name>/README.md` is carried over into every new results directory.

use super::config::{ExperimentConfig, Job};
use crate::files::{self, FileError};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Why an experiment could not be run (as opposed to jobs that failed, which is a report).
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum RunError {
    /// The experiment file is invalid.
    #[error(transparent)]
    Config(#[from] super::config::ExperimentError),
    /// A job's command line is invalid (checked before any job runs).
    #[error("{file}: field `jobs[{index}].command` (job `{job}`): {reason}")]
    Job {
        /// Experiment file.
        file: String,
        /// Job index.
        index: usize,
        /// Job name.
        job: String,
        /// What is wrong.
        reason: String,
    },
    /// `--only` names no job of the file.
    #[error("{file}: {reason}")]
    Select {
        /// Experiment file.
        file: String,
        /// What is wrong.
        reason: String,
    },
    /// Another run holds the results directory.
    #[error("{dir} is being written by another `cuspidal run` ({holder}); wait for it, or pass --wait")]
    Locked {
        /// Results directory.
        dir: String,
        /// What the lock file says about its holder.
        holder: String,
    },
    /// Reading or writing the results tree failed.
    #[error(transparent)]
    File(#[from] FileError),
}

/// How to run an experiment.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// The `cuspidal` executable that runs the jobs.
    pub exe: PathBuf,
    /// Results root (`results`): the experiment writes `<root>/<name>/`.
    pub results_root: PathBuf,
    /// Comma-separated job names to rerun (the others keep their previous results); `None`
    /// runs every job.
    pub only: Option<String>,
    /// Commit the new results even when some job failed (default false: keep the old ones).
    pub replace_on_failure: bool,
    /// Wait for another run of the same experiment instead of failing (default false).
    pub wait: bool,
}

/// One job's outcome, as listed in `summary.json`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct JobReport {
    /// Job name (its directory under `results/<name>/`).
    pub name: String,
    /// The command line as run, with the final results paths.
    pub command: String,
    /// Exit code (-1: killed by a signal or not started).
    pub exit_code: i32,
    /// Expected exit code.
    pub expect_exit: i32,
    /// `exit_code == expect_exit`.
    pub ok: bool,
    /// The job's stdout when it is JSON (timing fields removed), else `None`.
    pub result: Option<serde_json::Value>,
    /// Every file the job wrote, relative to `results/<name>/`, sorted.
    pub files: Vec<String>,
    /// The last lines of its stderr (at most 5).
    pub stderr_tail: Vec<String>,
    /// Kept from a previous run (`--only` named other jobs).
    #[serde(default)]
    pub kept: bool,
}

/// `summary.json` of a run: the experiment, its settings and every job's outcome. Wall-clock
/// times are in `timings.json` beside it.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct RunReport {
    /// Experiment name.
    pub experiment: String,
    /// Its description.
    pub description: String,
    /// The experiment file as given.
    pub file: String,
    /// The parsed experiment.
    pub config: ExperimentConfig,
    /// `cuspidal` version.
    pub tool_version: String,
    /// Every job, in file order.
    pub jobs: Vec<JobReport>,
    /// Number of jobs (run in this invocation) that failed.
    pub failed: usize,
    /// Whether `results/<name>/` now holds these results (false: a failed run kept the old
    /// ones; the new output is in `results/.<name>.failed/`).
    #[serde(default = "yes")]
    pub committed: bool,
    /// Where the results are.
    #[serde(default)]
    pub results_dir: String,
}

fn yes() -> bool {
    true
}

/// `timings.json`: wall-clock times of a run (not committed; `.gitignore` lists it).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Timings {
    /// Whole run (s).
    pub seconds: f64,
    /// Per job: its wall time (s) and the timing fields removed from its JSON files, keyed by
    /// file (relative to the job directory) and JSON pointer.
    pub jobs: BTreeMap<String, JobTimings>,
}

/// Timings of one job.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct JobTimings {
    /// Wall time (s).
    pub seconds: f64,
    /// File -> (JSON pointer -> value) of the removed timing fields.
    pub fields: BTreeMap<String, BTreeMap<String, serde_json::Value>>,
}

/// Whether a JSON key holds a wall-clock time (and so is kept out of committed results).
pub fn is_timing_key(k: &str) -> bool {
    k == "seconds" || k.ends_with("_ms") || k.ends_with("_seconds")
}

/// Remove every timing field (see [`is_timing_key`]) from `v`, returning them by JSON pointer.
pub fn strip_timings(v: &mut serde_json::Value) -> BTreeMap<String, serde_json::Value> {
    fn walk(v: &mut serde_json::Value, at: &str, out: &mut BTreeMap<String, serde_json::Value>) {
        match v {
            serde_json::Value::Object(m) => {
                let keys: Vec<String> = m.keys().filter(|k| is_timing_key(k)).cloned().collect();
                for k in keys {
                    if let Some(x) = m.remove(&k) {
                        out.insert(format!("{at}/{k}"), x);
                    }
                }
                for (k, x) in m.iter_mut() {
                    walk(x, &format!("{at}/{k}"), out);
                }
            }
            serde_json::Value::Array(a) => {
                for (i, x) in a.iter_mut().enumerate() {
                    walk(x, &format!("{at}/{i}"), out);
                }
            }
            _ => {}
        }
    }
    let mut out = BTreeMap::new();
    walk(v, "", &mut out);
    out
}

/// Test hook: abort the process at the named point when the environment variable
/// `CUSPIDAL_FAULT` equals it (`after-backup`, `after-commit`, `before-commit`). Used by the
/// fault tests to check that a crash at each point loses nothing.
fn fault_point(name: &str) {
    if std::env::var("CUSPIDAL_FAULT").is_ok_and(|v| v == name) {
        eprintln!("cuspidal: CUSPIDAL_FAULT={name}: aborting");
        std::process::abort();
    }
}

/// The directories of one experiment under the results root.
struct Dirs {
    root: PathBuf,
    final_dir: PathBuf,
    staging: PathBuf,
    old: PathBuf,
    failed: PathBuf,
    lock: PathBuf,
}

impl Dirs {
    fn new(root: &Path, name: &str) -> Dirs {
        Dirs {
            root: root.to_path_buf(),
            final_dir: root.join(name),
            staging: root.join(format!(".{name}.staging")),
            old: root.join(format!(".{name}.old")),
            failed: root.join(format!(".{name}.failed")),
            lock: root.join(format!(".{name}.lock")),
        }
    }
}

fn wr(p: &Path) -> impl Fn(std::io::Error) -> FileError + '_ {
    move |cause| FileError::Write { file: p.display().to_string(), cause }
}

fn remove_dir_if_exists(p: &Path) -> Result<(), FileError> {
    match std::fs::remove_dir_all(p) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(wr(p)(e)),
    }
}

fn copy_dir(from: &Path, to: &Path) -> Result<(), FileError> {
    std::fs::create_dir_all(to).map_err(wr(to))?;
    for e in std::fs::read_dir(from).map_err(wr(from))? {
        let e = e.map_err(wr(from))?;
        let (src, dst) = (e.path(), to.join(e.file_name()));
        if e.file_type().map_err(wr(&src))?.is_dir() {
            copy_dir(&src, &dst)?;
        } else {
            std::fs::copy(&src, &dst).map_err(wr(&dst))?;
        }
    }
    Ok(())
}

/// Take the experiment's lock (held until the returned file is dropped).
fn lock(d: &Dirs, wait: bool) -> Result<File, RunError> {
    std::fs::create_dir_all(&d.root).map_err(wr(&d.root))?;
    let f = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&d.lock)
        .map_err(wr(&d.lock))?;
    if wait {
        f.lock().map_err(wr(&d.lock))?;
    } else if let Err(e) = f.try_lock() {
        return match e {
            std::fs::TryLockError::WouldBlock => Err(RunError::Locked {
                dir: d.final_dir.display().to_string(),
                holder: std::fs::read_to_string(&d.lock)
                    .ok()
                    .filter(|s| !s.trim().is_empty())
                    .map(|s| s.trim().to_string())
                    .unwrap_or_else(|| "unknown process".into()),
            }),
            std::fs::TryLockError::Error(e) => Err(wr(&d.lock)(e).into()),
        };
    }
    // Who holds it, for the message of a second run (advisory: the lock is the flock itself).
    let _ = f.set_len(0);
    let _ = std::fs::write(&d.lock, format!("pid {}", std::process::id()));
    Ok(f)
}

/// Bring the results tree into a consistent state after a crash (called under the lock):
/// a backup without results is restored; a backup beside results is stale (the swap finished)
/// and removed; a staging directory is an unfinished run and removed.
fn recover(d: &Dirs) -> Result<(), FileError> {
    if d.old.exists() {
        if d.final_dir.exists() {
            remove_dir_if_exists(&d.old)?;
        } else {
            eprintln!(
                "restoring {} from its backup {} (a previous run was interrupted)",
                d.final_dir.display(),
                d.old.display()
            );
            std::fs::rename(&d.old, &d.final_dir).map_err(wr(&d.final_dir))?;
        }
    }
    remove_dir_if_exists(&d.staging)
}

/// Replace `results/<name>/` by the staging directory, keeping the hand-written README.
fn commit(d: &Dirs) -> Result<(), FileError> {
    if d.final_dir.exists() {
        let readme = d.final_dir.join("README.md");
        if readme.is_file() && !d.staging.join("README.md").exists() {
            std::fs::copy(&readme, d.staging.join("README.md")).map_err(wr(&readme))?;
        }
        fault_point("before-commit");
        std::fs::rename(&d.final_dir, &d.old).map_err(wr(&d.old))?;
        fault_point("after-backup");
        std::fs::rename(&d.staging, &d.final_dir).map_err(wr(&d.final_dir))?;
        fault_point("after-commit");
        remove_dir_if_exists(&d.old)
    } else {
        std::fs::rename(&d.staging, &d.final_dir).map_err(wr(&d.final_dir))
    }
}

/// The files under `dir` (paths relative to `dir`'s parent, sorted).
fn output_files(dir: &Path) -> Vec<String> {
    fn walk(d: &Path, prefix: &str, out: &mut Vec<String>) {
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

/// Start `exe args` in its own process group, killed when this process dies (Linux).
fn spawn(exe: &Path, args: &[String]) -> std::io::Result<std::process::Output> {
    let mut cmd = std::process::Command::new(exe);
    cmd.args(args);
    #[cfg(unix)]
    {
        use std::os::unix::process::CommandExt;
        cmd.process_group(0);
        #[cfg(target_os = "linux")]
        {
            let parent = std::process::id() as libc::pid_t;
            // SAFETY: only async-signal-safe calls (prctl, getppid, _exit) between fork and exec.
            unsafe {
                cmd.pre_exec(move || {
                    if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                        return Err(std::io::Error::last_os_error());
                    }
                    // The parent may have died before the prctl took effect.
                    if libc::getppid() != parent {
                        libc::_exit(137);
                    }
                    Ok(())
                });
            }
        }
    }
    cmd.stdin(std::process::Stdio::null()).output()
}

/// Move the timing fields of every JSON file under `dir` (and of `stdout` when it is JSON)
/// into `t`; returns stdout as rewritten and its parsed value.
fn separate_timings(
    dir: &Path,
    stdout: &[u8],
    t: &mut JobTimings,
) -> Result<(Vec<u8>, Option<serde_json::Value>), FileError> {
    fn json_files(d: &Path, out: &mut Vec<PathBuf>) {
        let Ok(rd) = std::fs::read_dir(d) else { return };
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                json_files(&p, out);
            } else if p.extension().is_some_and(|x| x == "json") {
                out.push(p);
            }
        }
    }
    let mut files = Vec::new();
    json_files(dir, &mut files);
    files.sort();
    for p in files {
        let Ok(text) = std::fs::read_to_string(&p) else { continue };
        let Ok(mut v) = serde_json::from_str::<serde_json::Value>(&text) else { continue };
        let removed = strip_timings(&mut v);
        if !removed.is_empty() {
            let rel = p.strip_prefix(dir).unwrap_or(&p).display().to_string();
            t.fields.insert(rel, removed);
            files::write_json_atomic(&p, &v)?;
        }
    }
    match serde_json::from_slice::<serde_json::Value>(stdout) {
        Ok(mut v) => {
            let removed = strip_timings(&mut v);
            if !removed.is_empty() {
                t.fields.insert("stdout.txt".into(), removed);
            }
            let mut text = serde_json::to_string_pretty(&v).unwrap_or_default().into_bytes();
            text.push(b'\n');
            Ok((text, Some(v)))
        }
        Err(_) => Ok((stdout.to_vec(), None)),
    }
}

/// Run the jobs of `cfg` (read from `file`). `check` validates one job's argument list (without
/// the program name) and its output directory `{out}` before anything runs: the CLI passes its
/// own parser and argument checks (output paths inside `{out}`, robots that load), so that a job
/// that would fail on its arguments fails the experiment before any job starts.
/// `on_job` is told of each job as it starts (`None`) and ends (`Some(report)`).
pub fn run(
    cfg: &ExperimentConfig,
    file: &str,
    opts: &RunOptions,
    check: &dyn Fn(&[String], &Path) -> Result<(), String>,
    on_job: &mut dyn FnMut(&Job, &[String], Option<&JobReport>),
) -> Result<RunReport, RunError> {
    let d = Dirs::new(&opts.results_root, &cfg.name);
    let picked =
        cfg.select(opts.only.as_deref()).map_err(|reason| RunError::Select { file: file.into(), reason })?;
    let final_str = d.final_dir.display().to_string();
    for (k, j) in cfg.jobs.iter().enumerate() {
        let bad = |reason: String| RunError::Job { file: file.into(), index: k, job: j.name.clone(), reason };
        let words = cfg.expand(j, &final_str).map_err(bad)?;
        check(&words, &d.final_dir.join(&j.name)).map_err(bad)?;
    }
    let _lock = lock(&d, opts.wait)?;
    recover(&d)?;
    std::fs::create_dir_all(&d.staging).map_err(wr(&d.staging))?;
    let previous: Option<RunReport> = std::fs::read_to_string(d.final_dir.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    let previous_timings: Option<Timings> = std::fs::read_to_string(d.final_dir.join("timings.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    let staging_str = d.staging.display().to_string();
    let t0 = std::time::Instant::now();
    let mut timings = Timings::default();
    let mut jobs = Vec::new();
    let mut failed = 0;
    for (k, j) in cfg.jobs.iter().enumerate() {
        let out = d.staging.join(&j.name);
        if !picked.contains(&k) {
            // Kept from the previous results (a job `--only` did not name).
            let old = d.final_dir.join(&j.name);
            if old.is_dir() {
                copy_dir(&old, &out)?;
            }
            let mut rep =
                previous
                    .as_ref()
                    .and_then(|p| p.jobs.iter().find(|x| x.name == j.name).cloned())
                    .unwrap_or_else(|| JobReport {
                        name: j.name.clone(),
                        command: cfg.expand(j, &final_str).unwrap_or_default().join(" "),
                        exit_code: -1,
                        expect_exit: j.expect_exit,
                        ok: false,
                        result: None,
                        files: Vec::new(),
                        stderr_tail: vec![
                            "not run yet (results kept from an earlier run had no such job)".into()
                        ],
                        kept: true,
                    });
            rep.kept = true;
            rep.files = output_files(&out);
            if let Some(t) = previous_timings.as_ref().and_then(|p| p.jobs.get(&j.name)) {
                timings.jobs.insert(j.name.clone(), t.clone());
            }
            jobs.push(rep);
            continue;
        }
        std::fs::create_dir_all(&out).map_err(wr(&out))?;
        let words = cfg.expand(j, &staging_str).map_err(|reason| RunError::Job {
            file: file.into(),
            index: k,
            job: j.name.clone(),
            reason,
        })?;
        on_job(j, &words, None);
        let t = std::time::Instant::now();
        let (code, stdout, stderr) = match spawn(&opts.exe, &words) {
            Ok(o) => (o.status.code().unwrap_or(-1), o.stdout, o.stderr),
            Err(e) => (-1, Vec::new(), format!("cannot start {}: {e}", opts.exe.display()).into_bytes()),
        };
        let mut jt = JobTimings { seconds: t.elapsed().as_secs_f64(), ..Default::default() };
        // Paths in the job's output name the final results directory, not the staging one.
        let fix = |b: &[u8]| String::from_utf8_lossy(b).replace(&staging_str, &final_str).into_bytes();
        let (stdout, result) = separate_timings(&out, &fix(&stdout), &mut jt)?;
        let stderr = fix(&stderr);
        files::write_atomic(&out.join("stdout.txt"), &stdout)?;
        files::write_atomic(&out.join("stderr.txt"), &stderr)?;
        let ok = code == j.expect_exit;
        failed += usize::from(!ok);
        let text = String::from_utf8_lossy(&stderr);
        let mut tail: Vec<String> =
            text.lines().rev().filter(|l| !l.trim().is_empty()).take(5).map(String::from).collect();
        tail.reverse();
        let rep = JobReport {
            name: j.name.clone(),
            command: words.join(" ").replace(&staging_str, &final_str),
            exit_code: code,
            expect_exit: j.expect_exit,
            ok,
            result,
            files: output_files(&out),
            stderr_tail: tail,
            kept: false,
        };
        on_job(j, &words, Some(&rep));
        timings.jobs.insert(j.name.clone(), jt);
        jobs.push(rep);
    }
    timings.seconds = t0.elapsed().as_secs_f64();
    let committed = failed == 0 || opts.replace_on_failure;
    let mut report = RunReport {
        experiment: cfg.name.clone(),
        description: cfg.description.clone(),
        file: file.to_string(),
        config: cfg.clone(),
        tool_version: env!("CARGO_PKG_VERSION").to_string(),
        jobs,
        failed,
        committed,
        results_dir: if committed { final_str.clone() } else { d.failed.display().to_string() },
    };
    files::write_json_atomic(&d.staging.join("summary.json"), &report)?;
    files::write_json_atomic(&d.staging.join("timings.json"), &timings)?;
    if committed {
        commit(&d)?;
    } else {
        remove_dir_if_exists(&d.failed)?;
        std::fs::rename(&d.staging, &d.failed).map_err(wr(&d.failed))?;
        report.results_dir = d.failed.display().to_string();
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timing_fields_are_separated_by_name() {
        let mut v = serde_json::json!({
            "total_ms": 1.5, "T": 0.97, "seconds": 2,
            "pairs": [{"solve_ms": 3, "iterations": 7, "result": {"qp_ms": 1}}],
            "stats": {"label_seconds": 0.1, "cells": 10}
        });
        let t = strip_timings(&mut v);
        assert_eq!(
            v,
            serde_json::json!({"T": 0.97, "pairs": [{"iterations": 7, "result": {}}], "stats": {"cells": 10}})
        );
        let keys: Vec<&str> = t.keys().map(String::as_str).collect();
        assert_eq!(
            keys,
            ["/pairs/0/result/qp_ms", "/pairs/0/solve_ms", "/seconds", "/stats/label_seconds", "/total_ms"]
        );
    }
}
