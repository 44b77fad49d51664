//! Property tests of every input-file loader and of the CLI number parsing (issue 15, "Keep it
//! that way").
//!
//! Arbitrary text and mutations of the bundled files (robots/, experiments/, tests/data/) are
//! fed to the robot TOML, URDF, scene, experiment and family loaders and to the `--q` / target
//! parsers of the CLI. Every case must
//! - not panic (checked with `catch_unwind`),
//! - finish within [`CASE_TIME_LIMIT`],
//! - either load (and then the loaded value must be usable: forward kinematics, det J and the
//!   collision model are finite / build without a panic), or fail with a message that names the
//!   file and a place in it (a field, a line, a joint or link name, a flag).
//!
//! Mutations: delete, duplicate or swap lines; replace a number with `nan`, `inf`, `1e308`,
//! `-0`, huge integers, expressions such as `"90degdeg"`; truncate; insert random text; insert
//! deep nesting (`[[[[...]]]]`, `<a><a>...`).
//!
//! The runs are deterministic (fixed seeds, ChaCha RNG, no failure files). The default run takes
//! [`CASES`] cases per property; `cargo test --release --test props -- --ignored` runs
//! [`LONG_CASES`] (or `CUSPIDAL_PROPTEST_CASES`) per property.

use cuspidal::collision::{CollisionModel, Scene};
use cuspidal::experiment::config::ExperimentConfig;
use cuspidal::robot::{self, Robot};
use cuspidal::scan::family::Family;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed, TestCaseError, TestRunner};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::{Duration, Instant};

/// The CLI's number parsing, compiled into this test as it is (it belongs to the binary).
#[allow(dead_code)]
#[path = "../src/cli/common.rs"]
mod cli_common;

/// Cases per property in the default `cargo test` run.
const CASES: u32 = 256;
/// Cases per property in the `--ignored` long run.
const LONG_CASES: u32 = 20_000;
/// Wall time one case may take (release build; the slowest loader case takes milliseconds).
const CASE_TIME_LIMIT: Duration = Duration::from_secs(5);

fn root() -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn read_dir_files(dir: &str, ext: &str) -> Vec<String> {
    let mut v: Vec<_> = std::fs::read_dir(root().join(dir))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == ext))
        .collect();
    v.sort();
    v.into_iter().map(|p| std::fs::read_to_string(p).unwrap()).collect()
}

/// Seed files of each kind.
struct Seeds {
    robots: Vec<String>,
    urdfs: Vec<String>,
    scenes: Vec<String>,
    experiments: Vec<String>,
    families: Vec<String>,
}

fn seeds() -> Seeds {
    let mut robots = read_dir_files("robots", "toml");
    robots.extend(read_dir_files("tests/data", "toml").into_iter().filter(|t| t.contains("[[joints]]")));
    let urdfs = read_dir_files("tests/data", "urdf");
    let scenes = read_dir_files("experiments/scenes", "toml");
    let all = read_dir_files("experiments", "toml");
    let (families, experiments): (Vec<String>, Vec<String>) =
        all.into_iter().partition(|t| t.contains("[[grid]]") || t.contains("[[robots]]"));
    assert!(robots.len() >= 6 && !urdfs.is_empty() && !scenes.is_empty());
    assert!(!experiments.is_empty() && !families.is_empty());
    Seeds { robots, urdfs, scenes, experiments, families }
}

/// Replacements for a number of a seed file.
const NUMBERS: &[&str] = &[
    "nan",
    "inf",
    "-inf",
    "+inf",
    "1e308",
    "-1e308",
    "1e309",
    "-0",
    "-0.0",
    "0",
    "1e300",
    "-1e300",
    "1e-300",
    "5e-324",
    "1e200",
    "9223372036854775807",
    "9223372036854775808",
    "-9223372036854775809",
    "18446744073709551616",
    "4294967296",
    "\"90degdeg\"",
    "\"abc\"",
    "\"pi/0\"",
    "\"1e308*10\"",
    "\"-pi/2 deg\"",
    "1_000",
    "0x10",
    "1000",
    "-1000.0000001",
    "\"\"",
    "[]",
    "true",
    "NaN",
    "abc",
];

/// One edit of a text.
#[derive(Clone, Debug)]
enum Mutation {
    DeleteLine(usize),
    DuplicateLine(usize),
    SwapLines(usize, usize),
    /// Replace the `k`-th number with `NUMBERS[r]`.
    Number(usize, usize),
    /// Keep only the first `k` per mille of the text.
    Truncate(usize),
    /// Insert text at a character position.
    Insert(usize, String),
    /// Insert `n` levels of nesting at a line.
    Nest(usize, usize),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        1 => any::<usize>().prop_map(Mutation::DeleteLine),
        1 => any::<usize>().prop_map(Mutation::DuplicateLine),
        1 => (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Mutation::SwapLines(a, b)),
        4 => (any::<usize>(), 0..NUMBERS.len()).prop_map(|(k, r)| Mutation::Number(k, r)),
        1 => (0usize..1000).prop_map(Mutation::Truncate),
        1 => (any::<usize>(), "[ -~\n\t\u{1b}\u{0}é]{0,16}").prop_map(|(p, s)| Mutation::Insert(p, s)),
        1 => (any::<usize>(), prop::sample::select(vec![3usize, 40, 300, 20_000])).prop_map(|(l, n)| Mutation::Nest(l, n)),
    ]
}

/// Byte ranges of the numbers of `text` (a digit run not preceded by a letter, digit or `_`,
/// with an optional sign, fraction and exponent).
fn numbers(text: &str) -> Vec<(usize, usize)> {
    let b = text.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        let starts =
            b[i].is_ascii_digit() && (i == 0 || !(b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_'));
        if !starts {
            i += 1;
            continue;
        }
        let s = if i > 0 && b[i - 1] == b'-' { i - 1 } else { i };
        let mut j = i;
        while j < b.len() && (b[j].is_ascii_digit() || b[j] == b'.') {
            j += 1;
        }
        if j < b.len() && (b[j] == b'e' || b[j] == b'E') {
            j += 1;
            if j < b.len() && (b[j] == b'-' || b[j] == b'+') {
                j += 1;
            }
            while j < b.len() && b[j].is_ascii_digit() {
                j += 1;
            }
        }
        out.push((s, j));
        i = j;
    }
    out
}

fn apply(text: &str, muts: &[Mutation], xml: bool) -> String {
    let mut t = text.to_string();
    for m in muts {
        let mut lines: Vec<String> = t.lines().map(str::to_string).collect();
        let nl = lines.len().max(1);
        match m {
            Mutation::DeleteLine(k) => {
                if !lines.is_empty() {
                    lines.remove(k % nl);
                }
                t = lines.join("\n");
            }
            Mutation::DuplicateLine(k) => {
                if !lines.is_empty() {
                    let l = lines[k % nl].clone();
                    lines.insert(k % nl, l);
                }
                t = lines.join("\n");
            }
            Mutation::SwapLines(a, b) => {
                if !lines.is_empty() {
                    lines.swap(a % nl, b % nl);
                }
                t = lines.join("\n");
            }
            Mutation::Number(k, r) => {
                let nums = numbers(&t);
                if !nums.is_empty() {
                    let (s, e) = nums[k % nums.len()];
                    let rep = if xml { NUMBERS[*r].trim_matches('"') } else { NUMBERS[*r] };
                    t = format!("{}{}{}", &t[..s], rep, &t[e..]);
                }
            }
            Mutation::Truncate(pm) => {
                let chars: Vec<(usize, char)> = t.char_indices().collect();
                let keep = chars.len() * pm / 1000;
                t = chars.get(keep).map(|(i, _)| t[..*i].to_string()).unwrap_or(t);
            }
            Mutation::Insert(p, s) => {
                let idx: Vec<usize> = t.char_indices().map(|(i, _)| i).chain([t.len()]).collect();
                let at = idx[p % idx.len()];
                t.insert_str(at, s);
            }
            Mutation::Nest(l, n) => {
                let ins = if xml {
                    format!("{}{}", "<a>".repeat(*n), "</a>".repeat(*n))
                } else if l % 2 == 0 {
                    format!("nested = {}{}", "[".repeat(*n), "]".repeat(*n))
                } else {
                    format!("nested = {}{}", "{ a = ".repeat(*n), "}".repeat(*n))
                };
                if xml {
                    // Inside the root element, so the parser has to descend into it.
                    match t.find("<robot") {
                        Some(i) => {
                            let j = t[i..].find('>').map(|j| i + j + 1).unwrap_or(t.len());
                            t.insert_str(j, &ins);
                        }
                        None => t.push_str(&ins),
                    }
                } else {
                    lines.insert(l % nl, ins);
                    t = lines.join("\n");
                }
            }
        }
    }
    t
}

/// Whether an error message points at a place: a field, a line, a quoted name or a flag.
fn locates(msg: &str) -> bool {
    let row_col =
        msg.as_bytes().windows(3).any(|w| w[0].is_ascii_digit() && w[1] == b':' && w[2].is_ascii_digit());
    msg.contains("field `") || msg.contains("line") || msg.contains('`') || msg.contains('\'') || row_col
}

/// Run `f` on a case: no panic, bounded time, `Ok` or an error naming `file` and a place.
fn check_case<T>(
    what: &str,
    file: &str,
    input: &str,
    f: impl FnOnce() -> Result<T, String>,
) -> Result<Option<T>, TestCaseError> {
    check_case_at(what, file, true, input, f)
}

/// [`check_case`]; without `place`, naming `file` (a flag) is enough.
fn check_case_at<T>(
    what: &str,
    file: &str,
    place: bool,
    input: &str,
    f: impl FnOnce() -> Result<T, String>,
) -> Result<Option<T>, TestCaseError> {
    let t = Instant::now();
    let r = catch_unwind(AssertUnwindSafe(f));
    let dt = t.elapsed();
    let show = || {
        let mut s: String = input.chars().take(600).collect();
        if s.len() < input.len() {
            s.push_str("...");
        }
        s
    };
    let r = match r {
        Ok(r) => r,
        Err(p) => {
            let msg = p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()));
            return Err(TestCaseError::fail(format!("{what}: panic {msg:?} on input:\n{}", show())));
        }
    };
    if dt > CASE_TIME_LIMIT {
        return Err(TestCaseError::fail(format!("{what}: took {dt:?} on input:\n{}", show())));
    }
    match r {
        Ok(v) => Ok(Some(v)),
        Err(e) => {
            if !e.contains(file) || (place && !locates(&e)) {
                return Err(TestCaseError::fail(format!(
                    "{what}: error `{e}` does not name {file} and a place; input:\n{}",
                    show()
                )));
            }
            Ok(None)
        }
    }
}

/// A loaded robot is usable: at three configurations spread over its sampling ranges, FK,
/// det J, manipulability and the inverse dynamics at the velocity limits are finite; the joint
/// relevance (`robot show`) and the collision model build.
fn use_robot(r: &Robot) -> Result<(), TestCaseError> {
    let _ = cuspidal::kinematics::relevant_joints(r);
    for f in [0.1, 0.5, 0.9] {
        let q: Vec<f64> = (0..r.dof())
            .map(|i| {
                let (lo, hi) = r.sampling_range(i);
                lo + f * (hi - lo)
            })
            .collect();
        let qd: Vec<f64> = r.joints.iter().map(|j| j.limits.qd_max).collect();
        let qdd: Vec<f64> = r.joints.iter().map(|j| j.limits.qdd_max).collect();
        let t = cuspidal::kinematics::fk(r, &q);
        let d = cuspidal::kinematics::det_j(r, &q);
        let mu = cuspidal::kinematics::manipulability(r, &q);
        let tau = cuspidal::dynamics::rnea::inverse_dynamics(r, &q, &qd, &qdd);
        prop_assert!(
            t.pos.iter().all(|x| x.is_finite()) && d.is_finite() && mu.is_finite(),
            "{}: fk {:?}, det J {d}, mu {mu}",
            r.name,
            t.pos
        );
        prop_assert!(tau[..r.dof()].iter().all(|x| x.is_finite()), "{}: tau {:?}", r.name, &tau[..r.dof()]);
    }
    prop_assert!(CollisionModel::new(r, None).is_ok(), "{}: collision model", r.name);
    Ok(())
}

fn runner(cases: u32, seed: u64) -> TestRunner {
    TestRunner::new(Config {
        cases,
        rng_seed: RngSeed::Fixed(seed),
        failure_persistence: None,
        max_shrink_iters: 200,
        ..Config::default()
    })
}

fn long_cases() -> u32 {
    std::env::var("CUSPIDAL_PROPTEST_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(LONG_CASES)
}

/// Mutated seed text, or (one time in eight) arbitrary text.
fn text_input(seeds: Vec<String>, xml: bool) -> impl Strategy<Value = String> {
    let n = seeds.len();
    prop_oneof![
        7 => (0..n, prop::collection::vec(mutation(), 1..6)).prop_map(move |(k, m)| apply(&seeds[k], &m, xml)),
        1 => "(?s:.{0,300})".prop_map(|s: String| s),
    ]
}

fn robot_toml_property(cases: u32, seed: u64) {
    runner(cases, seed)
        .run(&text_input(seeds().robots, false), |t| {
            let file = "fuzz_robot.toml";
            let r = check_case("robot TOML", file, &t, || {
                robot::file::RobotFile::parse(&t, file).and_then(|f| f.build(file)).map_err(|e| e.to_string())
            })?;
            if let Some(r) = r {
                use_robot(&r)?;
            }
            Ok(())
        })
        .unwrap();
}

fn urdf_property(cases: u32, seed: u64) {
    runner(cases, seed)
        .run(&text_input(seeds().urdfs, true), |t| {
            let file = "fuzz_robot.urdf";
            let r = check_case("URDF", file, &t, || {
                robot::urdf::parse_urdf(&t, file, &robot::urdf::UrdfOptions::default())
                    .map_err(|e| e.to_string())
            })?;
            if let Some(r) = r {
                use_robot(&r)?;
            }
            Ok(())
        })
        .unwrap();
}

fn scene_property(cases: u32, seed: u64) {
    let crx = robot::bundled("crx10ial").unwrap();
    runner(cases, seed)
        .run(&text_input(seeds().scenes, false), |t| {
            let file = "fuzz_scene.toml";
            let s = check_case("scene", file, &t, || Scene::parse(&t, file).map_err(|e| e.to_string()))?;
            if let Some(s) = s {
                let built = catch_unwind(AssertUnwindSafe(|| CollisionModel::new(&crx, Some(&s)).is_ok()));
                prop_assert!(built.is_ok(), "collision model of an accepted scene panicked:\n{t}");
            }
            Ok(())
        })
        .unwrap();
}

fn experiment_property(cases: u32, seed: u64) {
    runner(cases, seed)
        .run(&text_input(seeds().experiments, false), |t| {
            let file = "fuzz_experiment.toml";
            let c = check_case("experiment", file, &t, || {
                ExperimentConfig::parse(&t, file).map_err(|e| e.to_string())
            })?;
            if let Some(c) = c {
                for j in &c.jobs {
                    prop_assert!(c.expand(j, "out").is_ok());
                }
            }
            Ok(())
        })
        .unwrap();
}

fn family_property(cases: u32, seed: u64) {
    let dir = root().join("experiments");
    runner(cases, seed)
        .run(&text_input(seeds().families, false), |t| {
            let file = "fuzz_family.toml";
            let f =
                check_case("family", file, &t, || Family::parse(&t, file, &dir).map_err(|e| e.to_string()))?;
            if let Some(f) = f {
                prop_assert!(f.len() <= cuspidal::scan::family::MAX_FAMILY_SIZE);
                // Every member either builds or is an error (a sweep's error row), never a panic.
                for idx in [0, f.len() / 2, f.len().saturating_sub(1)] {
                    let r = catch_unwind(AssertUnwindSafe(|| f.robot(idx).map(|r| use_robot(&r))));
                    match r {
                        Ok(Ok(used)) => used?,
                        Ok(Err(_)) => {}
                        Err(_) => return Err(TestCaseError::fail(format!("member {idx} panicked:\n{t}"))),
                    }
                }
            }
            Ok(())
        })
        .unwrap();
}

/// Number lists as typed on a command line: mutated valid lists or arbitrary text.
fn cli_input() -> impl Strategy<Value = String> {
    let tok = prop_oneof![
        "-?[0-9]{1,3}(\\.[0-9]{0,4})?",
        prop::sample::select(NUMBERS.to_vec()).prop_map(str::to_string),
        prop::sample::select(vec!["pi", "-pi/2", "90deg", "2*pi", "1e3", " ", "", "1,,2", "π", "\u{1b}"])
            .prop_map(str::to_string),
    ];
    prop_oneof![
        prop::collection::vec(tok, 0..9).prop_map(|v| v.join(",")),
        "(?s:.{0,60})".prop_map(|s: String| s),
    ]
}

fn cli_property(cases: u32, seed: u64) {
    let orth = robot::bundled("orth3r").unwrap();
    let crx = robot::bundled("crx10ial").unwrap();
    runner(cases, seed)
        .run(&(cli_input(), any::<bool>()), |(s, deg)| {
            // The flag stands in for the file: every error must name it.
            check_case_at("parse_list", "--q", false, &s, || {
                cli_common::parse_list(&s, "--q", deg).map_err(|e| format!("{e:#}"))
            })?;
            let q = check_case_at("parse_q_flag", "--q0", false, &s, || {
                cli_common::parse_q_flag(&orth, &s, "--q0", deg).map_err(|e| format!("{e:#}"))
            })?;
            if let Some(q) = q {
                prop_assert_eq!(q.len(), 3);
                prop_assert!(q.iter().all(|x| x.is_finite()));
            }
            check_case_at("parse_task_target", "--pose", false, &s, || {
                cli_common::parse_task_target(&crx, &s, "--pose", deg).map_err(|e| format!("{e:#}"))
            })?;
            Ok(())
        })
        .unwrap();
}

#[test]
fn robot_toml_never_panics_and_names_the_field() {
    robot_toml_property(CASES, 1);
}

#[test]
fn urdf_never_panics_and_names_the_place() {
    urdf_property(CASES, 2);
}

#[test]
fn scene_never_panics_and_names_the_field() {
    scene_property(CASES, 3);
}

#[test]
fn experiment_never_panics_and_names_the_field() {
    experiment_property(CASES, 4);
}

#[test]
fn family_never_panics_and_names_the_field() {
    family_property(CASES, 5);
}

#[test]
fn cli_number_parsing_never_panics_and_names_the_flag() {
    cli_property(4 * CASES, 6);
}

/// The seed files themselves load (the mutations start from valid files).
#[test]
fn seed_files_load() {
    let s = seeds();
    for t in &s.robots {
        robot::file::RobotFile::parse(t, "seed.toml").and_then(|f| f.build("seed.toml")).unwrap();
    }
    for t in &s.urdfs {
        robot::urdf::parse_urdf(t, "seed.urdf", &robot::urdf::UrdfOptions::default()).unwrap();
    }
    for t in &s.scenes {
        Scene::parse(t, "seed.toml").unwrap();
    }
    for t in &s.experiments {
        ExperimentConfig::parse(t, "seed.toml").unwrap();
    }
    for t in &s.families {
        Family::parse(t, "seed.toml", &root().join("experiments")).unwrap();
    }
}

#[test]
#[ignore = "long run: cargo test --release --test props -- --ignored (CUSPIDAL_PROPTEST_CASES)"]
fn long_run_of_every_property() {
    let n = long_cases();
    robot_toml_property(n, 101);
    urdf_property(n, 102);
    scene_property(n, 103);
    experiment_property(n, 104);
    family_property(n, 105);
    cli_property(4 * n, 106);
}
