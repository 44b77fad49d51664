//! `cuspidal run`: expected exit codes of jobs and hand-written READMEs kept across re-runs.

use std::path::Path;
use std::process::Command;

/// The blocked return of experiments/collision_amc.toml: the goal is inside the ball, so the
/// command is `infeasible` before solving and exits 1.
const BLOCKED: &str =
    "plan pair nonorth3r --q0 0.3,5.083185,1.9 --qT 0.627529,1.012616,2.602793 --scene SCENE";

fn run(dir: &Path, exp: &Path) -> (i32, serde_json::Value) {
    let out = Command::new(env!("CARGO_BIN_EXE_cuspidal"))
        .current_dir(dir)
        .args(["run", exp.to_str().unwrap()])
        .output()
        .unwrap();
    let summary = std::fs::read_to_string(dir.join("results/t/summary.json")).unwrap();
    (out.status.code().unwrap_or(-1), serde_json::from_str(&summary).unwrap())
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
