//! `cuspidal run`: expected exit codes of jobs and hand-written READMEs kept across re-runs.

use std::path::Path;
use std::process::Command;

/// The blocked return of experiments/collision_amc.toml: the goal is inside the ball, so the
/// command is `infeasible` before solving and exits 1.
const BLOCKED: &str =
    "plan pair nonorth3r --q0 0.3,5.083185,1.9 --qT 0.627529,1.012616,2.602793 --scene SCENE";

/// Run an experiment named `t`; (exit code, the run's summary). A failed run keeps the old
/// results and leaves its own in `results/.t.failed/`.
fn run(dir: &Path, exp: &Path) -> (i32, serde_json::Value) {
    let out = Command::new(env!("CARGO_BIN_EXE_cuspidal"))
        .current_dir(dir)
        .args(["run", exp.to_str().unwrap()])
        .output()
        .unwrap();
    let code = out.status.code().unwrap_or(-1);
    let at = if code == 1 { "results/.t.failed/summary.json" } else { "results/t/summary.json" };
    let summary = std::fs::read_to_string(dir.join(at)).unwrap();
    (code, serde_json::from_str(&summary).unwrap())
}

#[test]
fn expected_exit_codes_decide_success_and_the_readme_survives_a_rerun() {
    let dir = std::env::temp_dir().join(format!("cuspidal_exp_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/scenes/nonorth3r_block.toml");
    let blocked = BLOCKED.replace("SCENE", scene.to_str().unwrap());
    let exp = dir.join("t.toml");
    // 1. a blocked plan expected to exit 1 and an fk job: every job as expected -> exit 0
    std::fs::write(
        &exp,
        format!(
            "name = \"t\"\n[[jobs]]\nname = \"fk\"\ncommand = \"fk orth3r --q 0,0,0\"\n\
             [[jobs]]\nname = \"blocked\"\ncommand = \"{blocked} --json\"\nexpect_exit = 1\n"
        ),
    )
    .unwrap();
    let (code, s) = run(&dir, &exp);
    assert_eq!(code, 0, "{s}");
    assert_eq!(s["failed"], 0);
    let jobs = s["jobs"].as_array().unwrap();
    assert_eq!(jobs[1]["exit_code"], 1);
    assert_eq!(jobs[1]["ok"], true);
    assert_eq!(jobs[1]["result"]["status"], "infeasible", "{}", jobs[1]);
    let files: Vec<&str> = jobs[0]["files"].as_array().unwrap().iter().map(|f| f.as_str().unwrap()).collect();
    assert_eq!(files, ["fk/stderr.txt", "fk/stdout.txt"], "the summary lists every file a job wrote");
    for f in files {
        assert!(dir.join("results/t").join(f).is_file(), "{f} listed but missing");
    }
    // 2. a hand-written README in the results directory survives the re-run; the same blocked
    //    command without expect_exit now fails the experiment (exit 1), the other job still runs
    std::fs::write(dir.join("results/t/README.md"), "notes\n").unwrap();
    std::fs::write(
        &exp,
        format!(
            "name = \"t\"\n[[jobs]]\nname = \"blocked\"\ncommand = \"{blocked}\"\n\
             [[jobs]]\nname = \"fk\"\ncommand = \"fk orth3r --q 0,0,0\"\nexpect_exit = 1\n\
             [[jobs]]\nname = \"fk_ok\"\ncommand = \"fk orth3r --q 0,0,0\"\n"
        ),
    )
    .unwrap();
    let (code, s) = run(&dir, &exp);
    assert_eq!(code, 1, "{s}");
    assert_eq!(s["failed"], 2, "the blocked job (exit 1, expected 0) and fk (exit 0, expected 1)");
    let jobs = s["jobs"].as_array().unwrap();
    assert_eq!(jobs.len(), 3);
    assert_eq!(
        (jobs[0]["ok"].clone(), jobs[1]["ok"].clone(), jobs[2]["ok"].clone()),
        (false.into(), false.into(), true.into())
    );
    assert_eq!(std::fs::read_to_string(dir.join("results/t/README.md")).unwrap(), "notes\n");
    assert_eq!(s["committed"], false, "a failed run keeps the old results");
    // ... and a successful rerun carries the README over into the new results.
    std::fs::write(&exp, "name = \"t\"\n[[jobs]]\nname = \"fk_ok\"\ncommand = \"fk orth3r --q 0,0,0\"\n")
        .unwrap();
    let (code, s) = run(&dir, &exp);
    assert_eq!((code, s["committed"].clone()), (0, true.into()));
    assert_eq!(std::fs::read_to_string(dir.join("results/t/README.md")).unwrap(), "notes\n");
    // 3. a non-integer expect_exit is a named field error (exit 2), nothing is written
    let bad = dir.join("bad.toml");
    std::fs::write(
        &bad,
        "name = \"u\"\n[[jobs]]\nname = \"a\"\ncommand = \"fk orth3r --q 0,0,0\"\nexpect_exit = \"one\"\n",
    )
    .unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_cuspidal"))
        .current_dir(&dir)
        .args(["run", bad.to_str().unwrap()])
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{e}");
    assert!(e.contains("expect_exit"), "{e}");
    assert!(!dir.join("results/u").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// Run `cuspidal run` in `dir` with extra arguments and environment; (exit code, stderr).
fn run_with(dir: &Path, exp: &Path, extra: &[&str], env: &[(&str, &str)]) -> (i32, String) {
    let mut c = Command::new(env!("CARGO_BIN_EXE_cuspidal"));
    c.current_dir(dir).args(["run", exp.to_str().unwrap()]).args(extra);
    for (k, v) in env {
        c.env(k, v);
    }
    let out = c.output().unwrap();
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stderr).into_owned())
}

fn scratch(tag: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("cuspidal_run_{tag}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Two fast jobs: `a` (fk) and `b` (fk with --json).
const TWO_JOBS: &str = "name = \"t\"\n[[jobs]]\nname = \"a\"\ncommand = \"fk orth3r --q 0,0,0\"\n\
    [[jobs]]\nname = \"b\"\ncommand = \"fk orth3r --q 0.1,0.2,0.3 --json\"\n";

fn read(dir: &Path, f: &str) -> String {
    std::fs::read_to_string(dir.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"))
}

#[test]
fn a_second_run_of_a_locked_experiment_fails_clearly_and_writes_nothing() {
    let dir = scratch("lock");
    let exp = dir.join("t.toml");
    std::fs::write(&exp, TWO_JOBS).unwrap();
    std::fs::create_dir_all(dir.join("results")).unwrap();
    let lock = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(dir.join("results/.t.lock"))
        .unwrap();
    lock.lock().unwrap();
    let (code, e) = run_with(&dir, &exp, &[], &[]);
    assert_eq!(code, 2, "{e}");
    assert!(e.contains("being written by another `cuspidal run`") && e.contains("--wait"), "{e}");
    assert!(!dir.join("results/t").exists() && !dir.join("results/.t.staging").exists());
    lock.unlock().unwrap();
    let (code, e) = run_with(&dir, &exp, &[], &[]);
    assert_eq!(code, 0, "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn only_reruns_the_named_jobs_and_keeps_the_others() {
    let dir = scratch("only");
    let exp = dir.join("t.toml");
    std::fs::write(&exp, TWO_JOBS).unwrap();
    assert_eq!(run_with(&dir, &exp, &[], &[]).0, 0);
    let a_before = read(&dir, "results/t/a/stdout.txt");
    std::fs::write(dir.join("results/t/a/marker.txt"), "from the first run").unwrap();
    let (code, e) = run_with(&dir, &exp, &["--only", "b"], &[]);
    assert_eq!(code, 0, "{e}");
    assert_eq!(read(&dir, "results/t/a/stdout.txt"), a_before);
    assert_eq!(read(&dir, "results/t/a/marker.txt"), "from the first run", "job a's files are kept");
    let s: serde_json::Value = serde_json::from_str(&read(&dir, "results/t/summary.json")).unwrap();
    assert_eq!(s["jobs"][0]["kept"], true);
    assert_eq!(s["jobs"][1]["kept"], false);
    assert!(s["jobs"][0]["files"].as_array().unwrap().iter().any(|f| f == "a/marker.txt"));
    // An unknown name is an error before anything runs; the results stay.
    let (code, e) = run_with(&dir, &exp, &["--only", "nomatch"], &[]);
    assert_eq!(code, 2, "{e}");
    assert!(e.contains("no job named `nomatch`") && e.contains("jobs: a, b"), "{e}");
    assert_eq!(read(&dir, "results/t/a/marker.txt"), "from the first run");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_crash_between_the_renames_is_recovered_by_the_next_run() {
    let dir = scratch("crash");
    let exp = dir.join("t.toml");
    std::fs::write(&exp, TWO_JOBS).unwrap();
    assert_eq!(run_with(&dir, &exp, &[], &[]).0, 0);
    std::fs::write(dir.join("results/t/README.md"), "hand-written\n").unwrap();
    for point in ["before-commit", "after-backup", "after-commit"] {
        let (code, _) = run_with(&dir, &exp, &[], &[("CUSPIDAL_FAULT", point)]);
        assert_ne!(code, 0, "{point}: the fault aborts the run");
        let has_results = dir.join("results/t/README.md").is_file();
        let has_backup = dir.join("results/.t.old/README.md").is_file();
        assert!(has_results || has_backup, "{point}: the README is somewhere");
        // A later run (here one whose job fails validation: it must not touch anything) ...
        std::fs::write(
            dir.join("bad.toml"),
            "name = \"t\"\n[[jobs]]\nname = \"a\"\ncommand = \"fk orth3r --q 0,0\"\n",
        )
        .unwrap();
        assert_eq!(run_with(&dir, &dir.join("bad.toml"), &[], &[]).0, 2);
        // ... and a good one restores and completes.
        let (code, e) = run_with(&dir, &exp, &[], &[]);
        assert_eq!(code, 0, "{point}: {e}");
        assert_eq!(read(&dir, "results/t/README.md"), "hand-written\n", "{point}");
        assert!(dir.join("results/t/b/stdout.txt").is_file(), "{point}");
        assert!(!dir.join("results/.t.old").exists() && !dir.join("results/.t.staging").exists(), "{point}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_failed_run_keeps_the_old_results_unless_asked() {
    let dir = scratch("failed");
    let exp = dir.join("t.toml");
    std::fs::write(&exp, TWO_JOBS).unwrap();
    assert_eq!(run_with(&dir, &exp, &[], &[]).0, 0);
    let before = read(&dir, "results/t/summary.json");
    let failing = format!("{TWO_JOBS}expect_exit = 1\n");
    std::fs::write(&exp, &failing).unwrap();
    let (code, e) = run_with(&dir, &exp, &[], &[]);
    assert_eq!(code, 1, "{e}");
    assert!(e.contains("FAILED") && e.contains("old results kept"), "{e}");
    assert_eq!(read(&dir, "results/t/summary.json"), before, "the old results are untouched");
    let f: serde_json::Value = serde_json::from_str(&read(&dir, "results/.t.failed/summary.json")).unwrap();
    assert_eq!((f["committed"].clone(), f["failed"].clone()), (false.into(), 1.into()));
    let (code, _) = run_with(&dir, &exp, &["--replace-on-failure"], &[]);
    assert_eq!(code, 1);
    let s: serde_json::Value = serde_json::from_str(&read(&dir, "results/t/summary.json")).unwrap();
    assert_eq!((s["committed"].clone(), s["failed"].clone()), (true.into(), 1.into()));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn job_arguments_are_checked_before_anything_runs() {
    let dir = scratch("check");
    let cases = [
        ("fk orth3r --q 0,0", "3 joints, got 2"),
        ("aspects orth3r --png /tmp/cuspidal_escape.png", "outside the job's directory"),
        ("aspects orth3r --png {out}/../../../x.png", "outside the job's directory"),
        ("plan pair orth3r --q0 0,0,0 --qT 1,1,1 --out /tmp/elsewhere", "--out"),
        ("fk nosuchrobot --q 0,0,0", "nosuchrobot"),
        ("plan pair orth3r --q0 0,0,0 --qT 1,1 --json", "--qT"),
    ];
    for (cmd, want) in cases {
        let exp = dir.join("c.toml");
        std::fs::write(&exp, format!("name = \"c\"\n[[jobs]]\nname = \"ok\"\ncommand = \"fk orth3r --q 0,0,0\"\n[[jobs]]\nname = \"x\"\ncommand = \"{cmd}\"\n")).unwrap();
        let (code, e) = run_with(&dir, &exp, &[], &[]);
        assert_eq!(code, 2, "{cmd}: {e}");
        assert!(e.contains("jobs[1].command") && e.contains(want), "{cmd}: `{e}` lacks `{want}`");
        assert!(
            !dir.join("results/c").exists() && !dir.join("results/.c.staging").exists(),
            "{cmd}: nothing runs"
        );
    }
    assert!(!Path::new("/tmp/cuspidal_escape.png").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_rerun_that_reproduces_the_results_rewrites_identical_files() {
    let dir = scratch("timings");
    let exp = dir.join("t.toml");
    std::fs::write(
        &exp,
        "name = \"t\"\n[[jobs]]\nname = \"amc\"\ncommand = \"plan amc nonorth3r --q0 0.62753,1.01262,2.60279 --nodes 20 --json --out {out}\"\n\
         [[jobs]]\nname = \"aspects\"\ncommand = \"aspects orth3r --resolution 64 --json\"\n",
    )
    .unwrap();
    let snapshot = |dir: &Path| -> Vec<(String, Vec<u8>)> {
        let mut v = Vec::new();
        for job in ["amc", "aspects"] {
            for e in std::fs::read_dir(dir.join("results/t").join(job)).unwrap().flatten() {
                v.push((
                    format!("{job}/{}", e.file_name().to_string_lossy()),
                    std::fs::read(e.path()).unwrap(),
                ));
            }
        }
        v.push(("summary.json".into(), std::fs::read(dir.join("results/t/summary.json")).unwrap()));
        v.sort();
        v
    };
    assert_eq!(run_with(&dir, &exp, &[], &[]).0, 0);
    let first = snapshot(&dir);
    let t: serde_json::Value = serde_json::from_str(&read(&dir, "results/t/timings.json")).unwrap();
    assert!(t["jobs"]["amc"]["fields"]["stdout.txt"].as_object().is_some_and(|m| !m.is_empty()), "{t}");
    assert!(
        !read(&dir, "results/t/amc/stdout.txt").contains("_ms\""),
        "timing fields stay out of stdout.txt"
    );
    assert!(!read(&dir, "results/t/amc/stdout.txt").contains(".t.staging"), "no staging paths");
    assert_eq!(run_with(&dir, &exp, &[], &[]).0, 0);
    let second = snapshot(&dir);
    assert_eq!(first.len(), second.len());
    for (a, b) in first.iter().zip(&second) {
        assert_eq!(a.0, b.0);
        assert!(a.1 == b.1, "{} differs between two runs", a.0);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_killed_run_takes_its_job_with_it() {
    let dir = scratch("kill");
    let exp = dir.join("t.toml");
    // A job that runs for many seconds: every pair of a CRX PtP without pruning.
    std::fs::write(
        &exp,
        "name = \"t\"\n[[jobs]]\nname = \"slow\"\ncommand = \"plan ptp crx10ial --from-q=1.0031,-1.7281,-2.7316,1.6554,-3.0256,0.415 --to-q=-0.7135,3.1168,0.9131,-1.2181,-2.1943,-1.2099 --map off --json\"\n",
    )
    .unwrap();
    let mut run = Command::new(env!("CARGO_BIN_EXE_cuspidal"))
        .current_dir(&dir)
        .args(["run", exp.to_str().unwrap()])
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let jobs = |ppid: u32| -> Vec<u32> {
        let mut v = Vec::new();
        for e in std::fs::read_dir("/proc").unwrap().flatten() {
            let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else { continue };
            let Ok(stat) = std::fs::read_to_string(e.path().join("stat")) else { continue };
            // Fields after the command name in parentheses: state, ppid, ...
            let after = &stat[stat.rfind(')').map_or(0, |i| i + 1)..];
            let f: Vec<&str> = after.split_whitespace().collect();
            if f.get(1).and_then(|p| p.parse::<u32>().ok()) == Some(ppid) && f.first() != Some(&"Z") {
                v.push(pid);
            }
        }
        v
    };
    let t0 = std::time::Instant::now();
    let child = loop {
        if let Some(&c) = jobs(run.id()).first() {
            break c;
        }
        assert!(t0.elapsed().as_secs() < 30, "the job never started");
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    run.kill().unwrap();
    run.wait().unwrap();
    let t1 = std::time::Instant::now();
    while std::path::Path::new(&format!("/proc/{child}")).exists()
        && !std::fs::read_to_string(format!("/proc/{child}/stat")).unwrap_or_default().contains(") Z")
    {
        assert!(t1.elapsed().as_secs() < 10, "job {child} still runs after its run was killed");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    assert!(!dir.join("results/t").exists(), "nothing committed");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_closed_stdout_pipe_ends_quietly() {
    let mut c = Command::new(env!("CARGO_BIN_EXE_cuspidal"))
        .args(["robot", "list"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(c.stdout.take());
    let out = c.wait_with_output().unwrap();
    assert_ne!(out.status.code(), Some(101), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(
        !String::from_utf8_lossy(&out.stderr).contains("panicked"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Every command takes `--json` (issue 14.5): each leaf command's help lists it.
#[test]
fn every_command_takes_json() {
    use super::common::run_cli;
    let leaves: &[&[&str]] = &[
        &["robot", "show"],
        &["robot", "list"],
        &["fk"],
        &["ik"],
        &["aspects"],
        &["workspace"],
        &["connect"],
        &["plan", "pair"],
        &["plan", "ptp"],
        &["plan", "amc"],
        &["scan"],
        &["sweep"],
        &["merge"],
        &["plot-sweep"],
        &["run"],
    ];
    for leaf in leaves {
        let (c, o, e) = run_cli(&[*leaf, &["--help"]].concat());
        assert_eq!(c, 0, "{leaf:?}: {e}");
        assert!(o.contains("--json"), "`cuspidal {}` has no --json:\n{o}", leaf.join(" "));
    }
    // And the list is complete: every command of `cuspidal --help` is covered.
    let (_, o, _) = run_cli(&["--help"]);
    let listed: Vec<&str> = o
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next())
        .filter(|c| *c != "help")
        .collect();
    assert!(listed.len() >= 12, "{o}");
    for c in listed {
        assert!(leaves.iter().any(|l| l[0] == c), "command `{c}` is not in the --json list");
    }
}

/// `plan amc` ends its table with a count of the pairs by status and the winner, and takes
/// `--quiet` (issue 14.7; the bar itself is drawn only on a terminal).
#[test]
fn plan_table_ends_with_a_status_summary() {
    use super::common::run_cli;
    let (c, o, e) = run_cli(&["plan", "amc", "nonorth3r", "--q0", "0.62753,1.01262,2.60279", "--quiet"]);
    assert_eq!(c, 0, "{e}");
    let last: Vec<&str> = o.lines().rev().take(3).collect();
    assert!(last[0].starts_with("pairs by status: ") && last[0].contains("optimal "), "{o}");
    assert!(o.contains("best: pair 0 with T = 1.42"), "{o}");
    assert!(!e.contains('\u{1b}'), "no bar drawn into a pipe: {e}");
}

/// A negative or malformed value after an option is reported against that option (issue
/// 15.18), never as "unexpected argument".
#[test]
fn bad_option_values_name_their_option() {
    use super::common::run_cli;
    let fam = "experiments/orth3r_family.toml";
    let cases: &[(&[&str], &str)] = &[
        (&["scan", "orth3r", "--eps", "-1"], "--eps"),
        (&["scan", "orth3r", "--seed", "-1"], "--seed"),
        (&["aspects", "orth3r", "--resolution", "-5"], "--resolution"),
        (&["sweep", fam, "--shard", "-1/2"], "shard `-1/2`"),
        (&["plan", "pair", "nonorth3r", "--q0", "1,2", "--qT", "1,2,3"], "--q0"),
        (&["plan", "pair", "nonorth3r", "--q0", "1,2,3", "--qT", "1,2"], "--qT"),
        // Strict numbers (issue 15.17): trailing text is refused, not read as something else.
        (&["fk", "orth3r", "--q", "90degdeg,0,0"], "`90degdeg`"),
        (&["fk", "orth3r", "--q", "9 0,0,0"], "`9 0`"),
        (&["fk", "orth3r", "--q", "inf,0,0"], "`inf`"),
    ];
    for (args, name) in cases {
        let (c, _, e) = run_cli(args);
        assert_eq!(c, 2, "{args:?}: {e}");
        assert!(e.contains(name) && !e.contains("unexpected argument"), "{args:?}: {e}");
    }
}

/// `plan pair` between configurations of opposite det J signs says so in plain language
/// (issue 14.6), with no Rust Debug text.
#[test]
fn plan_pair_across_a_singularity_says_why_in_plain_words() {
    use super::common::run_cli;
    let (c, o, e) = run_cli(&[
        "plan",
        "pair",
        "nonorth3r",
        "--q0",
        "0.62753,1.01262,2.60279",
        "--qT",
        "2.935,2.483,0.668",
    ]);
    assert_eq!(c, 1, "{e}");
    assert!(o.contains("opposite det J signs") && o.contains("no singularity-free motion exists"), "{o}");
    assert!(!o.contains("Some(") && !o.contains("None") && !o.contains("Singularity at node"), "{o}");
}

/// `plan amc` from a configuration whose pose has no other IKS of its det J sign says why there
/// is nothing to plan (exit 1), instead of an empty table.
#[test]
fn plan_amc_without_candidates_says_why() {
    use super::common::run_cli;
    let (c, o, e) = run_cli(&["plan", "amc", "orth3r", "--q0", "0,0,0"]);
    assert_eq!(c, 1, "{e}");
    assert!(o.contains("no candidate pairs") && o.contains("opposite det J sign"), "{o}");
    assert!(o.contains("pairs by status: none"), "{o}");
}
