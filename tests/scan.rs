//! End-to-end tests of scans and sweeps (issue 6): map verdict against the cusp verdict over
//! orthogonal 3R families, 6R scans inside the joint limits, sharded and resumed sweeps through
//! the CLI, malformed family and experiment files.

use super::common::{data_path, run_cli, temp_dir};
use cuspidal::aspects::Domain;
use cuspidal::robot::{self, Robot};
use cuspidal::scan::cusps::{find_cusps, CuspSettings};
use cuspidal::scan::family::Family;
use cuspidal::scan::robot_scan::{scan_robot, ScanSettings};
use cuspidal::scan::sweep::read_table;
use rayon::prelude::*;
use std::path::Path;

/// Scan settings of the family tests: torus, small eps, a coarse grid and few poses (the
/// refinement passes take over where the first pass is inconclusive).
fn torus_settings(eps: f64, poses: usize, res: usize) -> ScanSettings {
    let mut s = ScanSettings { poses, ..ScanSettings::default() };
    s.aspects.domain = Domain::Torus;
    s.aspects.eps = eps;
    s.aspects.resolution = vec![res];
    s
}

/// An orthogonal 3R family in Khalil's notation: d2 = 1, r3 = 0, alpha = (-90, 90) deg, the
/// given r2 values and a `n3 x n4` grid over (d3, d4). In the base file's standard DH
/// a1 = d2, d2 = r2, a2 = d3, a3 = d4.
fn orth_family(r2: &[f64], d3: (f64, f64, usize), d4: (f64, f64, usize)) -> Family {
    let mut text = String::from("name = \"orth3r_test\"\nbase = \"orth3r\"\n");
    for r in r2 {
        for i in 0..d3.2 {
            for j in 0..d4.2 {
                let x = d3.0 + (d3.1 - d3.0) * i as f64 / (d3.2 - 1) as f64;
                let y = d4.0 + (d4.1 - d4.0) * j as f64 / (d4.2 - 1) as f64;
                text.push_str(&format!("[[robots]]\na1 = 1.0\nd2 = {r}\na2 = {x}\na3 = {y}\n"));
            }
        }
    }
    Family::parse(&text, "orth3r_test.toml", Path::new(".")).unwrap()
}

/// One orthogonal 3R robot (Khalil d2 = 1, r3 = 0) with the given r2, d3, d4.
fn orth_robot(r2: f64, d3: f64, d4: f64) -> Robot {
    let text =
        format!("name = \"one\"\nbase = \"orth3r\"\n[[robots]]\na1 = 1.0\nd2 = {r2}\na2 = {d3}\na3 = {d4}\n");
    Family::parse(&text, "one.toml", Path::new(".")).unwrap().robot(0).unwrap()
}

/// The cusp verdict of one robot (default search).
fn cusp_verdict(r: &Robot) -> bool {
    find_cusps(r, &CuspSettings::default()).unwrap().cuspidal
}

/// Relative distance of every robot of a `n3 x n4` (d3, d4) slice to the boundary of the cusp
/// verdict.
///
/// Definition: along every grid line (fixed d3, or fixed d4), each pair of neighbouring robots
/// whose cusp verdicts differ brackets a boundary point; it is located by `bisections`
/// bisection steps of the cusp verdict on that segment (its midpoint after the last step). The
/// distance of a robot is the smallest |difference in the varying parameter| to a boundary
/// point on its own row or column, divided by that parameter's swept range. Robots with no
/// verdict change on their row and column get `f64::INFINITY`.
fn boundary_distance(
    r2: f64,
    d3: (f64, f64, usize),
    d4: (f64, f64, usize),
    verdict: &[bool],
    bisections: usize,
) -> Vec<f64> {
    let x = |i: usize| d3.0 + (d3.1 - d3.0) * i as f64 / (d3.2 - 1) as f64;
    let y = |j: usize| d4.0 + (d4.1 - d4.0) * j as f64 / (d4.2 - 1) as f64;
    let at = |i: usize, j: usize| verdict[i * d4.2 + j];
    // Segments: (fixed index, axis, lower index) with axis 0 = varying d3, 1 = varying d4.
    let mut segs = Vec::new();
    for i in 0..d3.2 {
        for j in 0..d4.2 {
            if i + 1 < d3.2 && at(i, j) != at(i + 1, j) {
                segs.push((i, j, 0usize));
            }
            if j + 1 < d4.2 && at(i, j) != at(i, j + 1) {
                segs.push((i, j, 1usize));
            }
        }
    }
    let points: Vec<(usize, usize, usize, f64)> = segs
        .par_iter()
        .map(|&(i, j, axis)| {
            let (mut lo, mut hi) = if axis == 0 { (x(i), x(i + 1)) } else { (y(j), y(j + 1)) };
            let v_lo = at(i, j);
            for _ in 0..bisections {
                let mid = 0.5 * (lo + hi);
                let r = if axis == 0 { orth_robot(r2, mid, y(j)) } else { orth_robot(r2, x(i), mid) };
                if cusp_verdict(&r) == v_lo {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            (i, j, axis, 0.5 * (lo + hi))
        })
        .collect();
    let (range3, range4) = (d3.1 - d3.0, d4.1 - d4.0);
    let mut dist = vec![f64::INFINITY; d3.2 * d4.2];
    for i in 0..d3.2 {
        for j in 0..d4.2 {
            let d = &mut dist[i * d4.2 + j];
            for &(pi, pj, axis, b) in &points {
                if axis == 0 && pj == j {
                    *d = d.min((x(i) - b).abs() / range3);
                }
                if axis == 1 && pi == i {
                    *d = d.min((y(j) - b).abs() / range4);
                }
            }
        }
    }
    dist
}

/// Runs the agreement check over `r2 x d3 x d4` and returns (agree, total).
fn agreement(r2s: &[f64], d3: (f64, f64, usize), d4: (f64, f64, usize), s: &ScanSettings) -> (usize, usize) {
    let fam = orth_family(r2s, d3, d4);
    assert_eq!(fam.params, ["a1", "a2", "a3", "d2"], "member columns");
    let reports: Vec<_> = (0..fam.len())
        .into_par_iter()
        .map(|i| {
            let r = fam.robot(i).unwrap();
            scan_robot(&r, s).unwrap()
        })
        .collect();
    let per_slice = d3.2 * d4.2;
    let mut agree = 0;
    let mut far_failures = Vec::new();
    for (k, &r2) in r2s.iter().enumerate() {
        let reps = &reports[k * per_slice..(k + 1) * per_slice];
        let cusp: Vec<bool> = reps.iter().map(|r| r.cusp.as_ref().unwrap().cuspidal).collect();
        let dist = boundary_distance(r2, d3, d4, &cusp, 5);
        for (m, rep) in reps.iter().enumerate() {
            let c = rep.cusp.as_ref().unwrap();
            assert!(c.genericity.is_generic(), "robot {:?}: {:?}", fam.members[k * per_slice + m], c);
            if rep.cuspidal == c.cuspidal {
                agree += 1;
            } else {
                // Member values follow the sorted parameter names: a1, a2 (d3), a3 (d4), d2 (r2).
                let p = &fam.members[k * per_slice + m];
                eprintln!(
                    "disagreement: r2 {r2} d3 {:.4} d4 {:.4}: map {} cusps {} ({} cusp points), boundary distance {:.4}, {} refinement(s), notes {:?}",
                    p[1], p[2], rep.cuspidal, c.cuspidal, c.cusps.len(), dist[m], rep.refinements, rep.notes
                );
                if dist[m] > 0.02 {
                    far_failures.push((r2, p[1], p[2], dist[m]));
                }
            }
        }
    }
    eprintln!("agreement {agree}/{} robots", reports.len());
    assert!(far_failures.is_empty(), "disagreements farther than 2 % from a boundary: {far_failures:?}");
    (agree, reports.len())
}

/// Orthogonal 3R robots (d2 = 1, r3 = 0) across the (d3, d4) plane at three r2, on the torus
/// with eps = 1e-4: the map verdict agrees with the cusp verdict on >= 99 % of the robots and
/// on every robot farther than 2 % (of the swept range) from a boundary of the cusp verdict.
/// The d3 grid is offset from the d4 grid so that no robot has d3 = d4 exactly (r3 = 0,
/// d3 = d4 puts the tool point on axis 2: a non-generic robot with a degenerate singular curve).
#[test]
fn orth3r_map_verdict_agrees_with_cusp_verdict() {
    let (agree, total) =
        agreement(&[0.5, 1.0, 2.0], (0.15, 3.95, 8), (0.1, 4.0, 8), &torus_settings(1e-4, 150, 160));
    assert!(agree as f64 >= 0.99 * total as f64, "agreement {agree}/{total} < 99 %");
}

/// The same over a finer grid and five r2 values (500 robots).
#[test]
#[ignore = "heavy: ~500 scans; run with --ignored"]
fn orth3r_map_verdict_agrees_with_cusp_verdict_fine() {
    let (agree, total) = agreement(
        &[0.25, 0.5, 1.0, 1.5, 2.0],
        (0.12, 3.97, 10),
        (0.1, 4.0, 10),
        &torus_settings(1e-4, 300, 192),
    );
    assert!(agree as f64 >= 0.99 * total as f64, "agreement {agree}/{total} < 99 %");
}

/// The paper's orthogonal robot is cuspidal (verified witness, 4 cusps); a PUMA-like arm and an
/// elbow arm are not (their axes 2 and 3 are parallel: the cusp criterion is reported as not
/// applicable, and the map finds no nonsingular change).
#[test]
fn paper_robot_cuspidal_puma_and_elbow_not() {
    let s = torus_settings(1e-4, 300, 192);
    let orth = scan_robot(&robot::bundled("orth3r").unwrap(), &s).unwrap();
    assert!(orth.cuspidal && orth.witness.is_some(), "{:?}", orth.notes);
    assert_eq!(orth.cusp.as_ref().unwrap().cusps.len(), 4);
    assert_eq!(orth.disagreement, Some(false));
    for f in ["puma3r.toml", "elbow3r.toml"] {
        let r = robot::load(&data_path(f)).unwrap();
        let rep = scan_robot(&r, &s).unwrap();
        assert!(!rep.cuspidal, "{f}: {:?}", rep.witness);
        assert_eq!(rep.max_iks_per_aspect, 1, "{f}");
        assert_eq!(rep.max_iks, 4, "{f}: 4 IKS somewhere in the workspace");
        let c = rep.cusp.as_ref().unwrap();
        assert!(!c.genericity.is_generic() && rep.disagreement.is_none(), "{f}: {c:?}");
    }
}

/// Smallest `s det(D J)` (`s` the sign at the first waypoint) along a witness polyline,
/// resampled every `step` rad (Euclidean, all joints): an independent re-check of its margin.
fn min_signed_det_along(r: &Robot, path: &[Vec<f64>], step: f64) -> f64 {
    let det = |q: &[f64]| cuspidal::kinematics::scaled_det(r, q);
    let s = det(&path[0]).signum();
    let mut m = f64::INFINITY;
    for w in path.windows(2) {
        let len = w[0].iter().zip(&w[1]).map(|(a, b)| (a - b).powi(2)).sum::<f64>().sqrt();
        let n = (len / step).ceil().max(1.0) as usize;
        for k in 0..=n {
            let t = k as f64 / n as f64;
            let q: Vec<f64> = w[0].iter().zip(&w[1]).map(|(a, b)| a + t * (b - a)).collect();
            m = m.min(s * det(&q));
        }
    }
    m
}

/// Relative tolerance of the margin's independent re-check: the margin is the minimum over the
/// scan's re-check samples (spacing `path.check_step` = 0.01 rad); between them the path is
/// verified only down to `margin_eps`, so a 10x finer resampling may find values below the
/// margin by the curvature of `det` over one sample spacing (observed < 1e-3 relative).
const MARGIN_RECHECK_TOL: f64 = 1e-2;

/// The margin's witness is genuine: two different IKS of one tool point (1e-9 m), and its path
/// resampled 10x finer than the scan's re-check keeps `s det(D J) >= margin_eps` everywhere and
/// `>= margin (1 - MARGIN_RECHECK_TOL)`.
fn assert_margin_witness_rechecks(r: &Robot, rep: &cuspidal::scan::robot_scan::ScanReport) {
    let (m, e) = (rep.margin.unwrap(), rep.margin_eps.unwrap());
    let w = rep.margin_witness.as_ref().expect("a margin comes with its witness");
    assert_eq!(w.min_mu, m, "the margin is the witness path's min s det(D J)");
    let (pa, pb) = (cuspidal::kinematics::fk(r, &w.q_a).pos, cuspidal::kinematics::fk(r, &w.q_b).pos);
    assert!((pa - pb).norm() < 1e-9, "the two IKS reach different points");
    assert!(cuspidal::math::torus_distance(&w.q_a, &w.q_b) > 1e-3, "the two IKS are one solution");
    let fine = min_signed_det_along(r, &w.path, 1e-3);
    eprintln!("margin {m:.4e} at eps {e:e}: fine re-check min {fine:.4e}");
    assert!(fine >= e, "fine re-check {fine:e} < margin_eps {e:e}");
    assert!(fine >= m * (1.0 - MARGIN_RECHECK_TOL), "fine re-check {fine:e} below margin {m:e}");
}

/// The near-C1 orthogonal 3R robot of the margin tests (Khalil d2 = 1, r2 = 1, r3 = 0,
/// d3 = 0.75, d4 = 3.05): just above the C1 boundary (its cusp verdict changes at d4 ~ 3.08),
/// found by a sweep of d4 over 3.015..3.18 at eps 1e-3, 1e-4, 1e-5, 1e-6 (torus, 192 cells):
/// no verified witness at 1e-3 or 1e-4, one at 1e-5.
fn near_c1_robot() -> Robot {
    orth_robot(1.0, 0.75, 3.05)
}

/// Issue 16.1: a near-C1 orthogonal 3R robot is non-cuspidal at eps 1e-3 (the user's eps: the
/// `cuspidal` field), and the margin search (1e-3, 1e-4, 1e-5) calls it cuspidal with a margin
/// between 1e-5 and 1e-4, whose witness path re-checks.
#[test]
fn margin_search_finds_the_near_c1_robot_cuspidal() {
    use cuspidal::scan::robot_scan::Verdict;
    let r = near_c1_robot();
    let rep = scan_robot(&r, &torus_settings(1e-3, 300, 192)).unwrap();
    assert!(!rep.cuspidal, "a witness at eps 1e-3: {:?}", rep.witness.as_ref().map(|w| w.min_mu));
    assert!(rep.cusp.as_ref().unwrap().cuspidal && rep.cusp.as_ref().unwrap().genericity.is_generic());
    assert_eq!(rep.verdict, Verdict::Cuspidal, "{}: {:?}", rep.verdict_reason, rep.notes);
    assert_eq!(rep.margin_eps_tried, [1e-3, 1e-4, 1e-5]);
    assert_eq!(rep.margin_eps, Some(1e-5));
    let m = rep.margin.unwrap();
    assert!(m > 1e-5 && m < 1e-4, "margin {m:e}");
    assert_margin_witness_rechecks(&r, &rep);
    // A cuspidal robot at the user's eps: the margin is >= eps and no smaller eps is tried.
    let orth = robot::bundled("orth3r").unwrap();
    let rep = scan_robot(&orth, &torus_settings(1e-3, 150, 160)).unwrap();
    assert!(rep.cuspidal && rep.verdict == Verdict::Cuspidal, "{}", rep.verdict_reason);
    assert_eq!((rep.margin_eps_tried.as_slice(), rep.margin_eps), (&[1e-3][..], Some(1e-3)));
    assert!(rep.margin.unwrap() >= rep.witness.as_ref().unwrap().min_mu, "the margin is the best path's");
    assert_margin_witness_rechecks(&orth, &rep);
}

/// Issue 16.1: the PUMA-like and elbow arms (no cusp point) are `non-cuspidal`: no witness down
/// to the smallest eps of the default ladder (1e-4, 1e-5, 1e-6 from eps 1e-4), no margin.
#[test]
fn margin_search_non_cuspidal_robots() {
    use cuspidal::scan::robot_scan::Verdict;
    for f in ["puma3r.toml", "elbow3r.toml"] {
        let r = robot::load(&data_path(f)).unwrap();
        let rep = scan_robot(&r, &torus_settings(1e-4, 300, 192)).unwrap();
        assert_eq!(rep.verdict, Verdict::NonCuspidal, "{f}: {}", rep.verdict_reason);
        assert_eq!(rep.margin_eps_tried, [1e-4, 1e-5, 1e-6], "{f}");
        assert!(rep.margin.is_none() && rep.margin_eps.is_none() && rep.margin_witness.is_none(), "{f}");
        assert!(!rep.cuspidal && rep.cusp.as_ref().unwrap().cusps.is_empty(), "{f}");
    }
}

/// Issue 16.1: cusps but no witness at the smallest eps tried is `undecided`, never a silent
/// `non-cuspidal`: the near-C1 robot with a ladder stopped at 1e-4 (`margin_eps_min`), above
/// its margin.
#[test]
fn margin_search_too_short_is_undecided() {
    use cuspidal::scan::robot_scan::Verdict;
    let r = near_c1_robot();
    let s = ScanSettings { margin_eps_min: 1e-4, ..torus_settings(1e-3, 300, 192) };
    let rep = scan_robot(&r, &s).unwrap();
    assert_eq!(rep.verdict, Verdict::Undecided, "{}", rep.verdict_reason);
    assert_eq!(rep.margin_eps_tried, [1e-3, 1e-4]);
    assert!(rep.margin.is_none() && rep.margin_witness.is_none() && !rep.cuspidal);
    assert!(
        rep.verdict_reason.contains("cusp point") && rep.verdict_reason.contains("1e-4"),
        "{}",
        rep.verdict_reason
    );
    let v = serde_json::to_value(&rep).unwrap();
    assert_eq!((v["verdict"].as_str(), v["margin"].is_null()), (Some("undecided"), true));
}

/// 6R robots inside their joint limits (eps 1e-3): UR10 and Jaco j2s6 are not cuspidal, the
/// CRX-10iA/L and Jaco j2n6 are (verified witness: two IKS of one pose joined by a densely
/// re-checked path). Small maps and few poses keep it fast.
#[test]
fn six_r_scans_inside_limits() {
    use cuspidal::scan::robot_scan::Verdict;
    // The margin search stops at 1e-4 here (each eps costs a 6R map; the default goes to 1e-6).
    let mut s = ScanSettings { poses: 40, margin_eps_min: 1e-4, ..ScanSettings::default() };
    s.aspects.resolution = vec![16];
    for (name, cuspidal) in [("ur10", false), ("jaco2s6", false), ("crx10ial", true), ("jaco2n6", true)] {
        let r = robot::bundled(name).unwrap();
        let rep = scan_robot(&r, &s).unwrap();
        assert_eq!(rep.cuspidal, cuspidal, "{name}: {:?}", rep.notes);
        // The verdict as eps -> 0, with a margin when cuspidal.
        if cuspidal {
            assert_eq!(rep.verdict, Verdict::Cuspidal, "{name}: {}", rep.verdict_reason);
            assert!(rep.margin.unwrap() >= rep.eps, "{name}: margin {:?}", rep.margin);
            let w = rep.margin_witness.as_ref().unwrap();
            assert!(w.path.iter().all(|q| r.within_limits(q)), "{name}: margin path leaves the limits");
            assert_margin_witness_rechecks(&r, &rep);
        } else {
            assert_eq!(rep.verdict, Verdict::NonCuspidal, "{name}: {}", rep.verdict_reason);
            assert_eq!((rep.margin, rep.margin_eps_tried.as_slice()), (None, &[1e-3, 1e-4][..]), "{name}");
        }
        if let Some(w) = &rep.witness {
            assert!(w.min_mu >= rep.eps, "{name}: witness path min mu {}", w.min_mu);
            let ta = cuspidal::kinematics::fk(&r, &w.q_a);
            let tb = cuspidal::kinematics::fk(&r, &w.q_b);
            let (dp, da) = ta.distance(&tb);
            assert!(dp < 1e-6 && da < 1e-6, "{name}: the two IKS reach different poses");
            assert!(r.within_limits(&w.q_a) && r.within_limits(&w.q_b), "{name}");
            for q in &w.path {
                assert!(r.within_limits(q), "{name}: the witness path leaves the limits");
            }
        } else {
            assert_eq!(rep.max_iks_per_aspect, 1, "{name}");
        }
    }
}

/// The same with the default 6R settings (24 cells per relevant joint, 2000 poses).
#[test]
#[ignore = "heavy: full 6R scans"]
fn six_r_scans_inside_limits_default_settings() {
    let s = ScanSettings {
        aspects: cuspidal::aspects::AspectSettings { resolution: vec![24], ..Default::default() },
        ..Default::default()
    };
    for (name, cuspidal) in [("ur10", false), ("jaco2s6", false), ("crx10ial", true), ("jaco2n6", true)] {
        let rep = scan_robot(&robot::bundled(name).unwrap(), &s).unwrap();
        assert_eq!(rep.cuspidal, cuspidal, "{name}: {:?}", rep.notes);
    }
}

/// A small family file for the CLI tests (12 robots around the cuspidal/non-cuspidal boundary).
fn write_family(dir: &Path, steps: usize) -> std::path::PathBuf {
    let p = dir.join("fam.toml");
    std::fs::write(
        &p,
        format!(
            "name = \"fam\"\nbase = \"orth3r\"\n[[grid]]\nparam = \"a1\"\nfrom = 1.0\nto = 1.0\nsteps = 1\n\
             [[grid]]\nparam = \"d2\"\nfrom = 1.0\nto = 1.0\nsteps = 1\n\
             [[grid]]\nparam = \"a2\"\nfrom = 0.4\nto = 1.6\nsteps = {steps}\n\
             [[grid]]\nparam = \"a3\"\nfrom = 0.5\nto = 3.5\nsteps = 4\n"
        ),
    )
    .unwrap();
    p
}

/// Rows of a sweep CSV without the wall-time column (which differs between runs).
fn rows_without_time(p: &Path) -> std::collections::BTreeMap<usize, Vec<String>> {
    let t = read_table(p).unwrap();
    let k = t.header.iter().position(|h| h == "seconds").unwrap();
    t.rows
        .into_iter()
        .map(|(i, mut v)| {
            v.remove(k);
            (i, v)
        })
        .collect()
}

const SWEEP_FLAGS: &[&str] = &["--domain", "torus", "--eps", "1e-4", "--poses", "60", "--resolution", "96"];

/// `sweep --shard i/3` three times, `merge`: equals the unsharded sweep row for row.
#[test]
fn sharded_sweep_merged_equals_unsharded() {
    let dir = temp_dir("scan-shards");
    let fam = write_family(&dir, 3);
    let full = dir.join("full.csv");
    let (c, _, e) =
        run_cli(&[&["sweep", fam.to_str().unwrap(), "--out", full.to_str().unwrap()], SWEEP_FLAGS].concat());
    assert_eq!(c, 0, "{e}");
    let mut parts = Vec::new();
    for i in 0..3 {
        let p = dir.join(format!("part{i}.csv"));
        let shard = format!("{i}/3");
        let (c, _, e) = run_cli(
            &[
                &["sweep", fam.to_str().unwrap(), "--shard", &shard, "--out", p.to_str().unwrap()],
                SWEEP_FLAGS,
            ]
            .concat(),
        );
        assert_eq!(c, 0, "{e}");
        assert_eq!(read_table(&p).unwrap().rows.len(), 4, "shard {i} holds every third robot");
        parts.push(p.to_str().unwrap().to_string());
    }
    let merged = dir.join("merged.csv");
    let mut args = vec!["merge"];
    args.extend(parts.iter().map(|s| s.as_str()));
    args.extend(["--out", merged.to_str().unwrap()]);
    let (c, _, e) = run_cli(&args);
    assert_eq!(c, 0, "{e}");
    let m = rows_without_time(&merged);
    assert_eq!(m.len(), 12);
    assert_eq!(m, rows_without_time(&full));
    // Merging an incomplete set fails and names the missing members.
    let (c, _, e) = run_cli(&["merge", &parts[0], &parts[1], "--out", dir.join("bad.csv").to_str().unwrap()]);
    assert_eq!(c, 2);
    assert!(e.contains("incomplete"), "{e}");
}

/// A sweep whose CLI process is killed (SIGKILL) mid-run, then resumed with `--resume`,
/// equals an uninterrupted sweep, and the resumed run computes only the missing robots.
#[test]
fn killed_and_resumed_sweep_equals_uninterrupted() {
    let dir = temp_dir("scan-kill");
    let fam = write_family(&dir, 6); // 24 robots
    let full = dir.join("full.csv");
    let (c, _, e) =
        run_cli(&[&["sweep", fam.to_str().unwrap(), "--out", full.to_str().unwrap()], SWEEP_FLAGS].concat());
    assert_eq!(c, 0, "{e}");
    let part = dir.join("part.csv");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_cuspidal"))
        .args([&["sweep", fam.to_str().unwrap(), "--out", part.to_str().unwrap()], SWEEP_FLAGS].concat())
        .env("RAYON_NUM_THREADS", "1")
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Wait for a few rows, then kill.
    let t0 = std::time::Instant::now();
    loop {
        let rows = std::fs::read_to_string(&part).map(|t| t.lines().count().saturating_sub(2)).unwrap_or(0);
        if rows >= 3 {
            break;
        }
        assert!(child.try_wait().unwrap().is_none(), "the sweep finished before it could be killed");
        assert!(t0.elapsed().as_secs() < 120, "no rows after 120 s");
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.kill().unwrap();
    assert!(!child.wait().unwrap().success(), "the child was killed");
    let done = read_table(&part).unwrap().rows.len();
    assert!(done >= 3 && done < 24, "{done} rows after the kill");
    let (c, _, e) = run_cli(
        &[&["sweep", fam.to_str().unwrap(), "--out", part.to_str().unwrap(), "--resume"], SWEEP_FLAGS]
            .concat(),
    );
    assert_eq!(c, 0, "{e}");
    assert!(e.contains(&format!("{} robots computed", 24 - done)), "{e}");
    assert_eq!(rows_without_time(&part), rows_without_time(&full));
}

/// Malformed family and experiment files fail (exit 2) with an error naming the field, and
/// nothing is written under results/.
#[test]
fn malformed_family_and_experiment_files_write_nothing() {
    let dir = temp_dir("scan-malformed");
    let fam_cases = [
        (
            "name = \"t\"\nbase = \"orth3r\"\n[[grid]]\nparam = \"b2\"\nfrom = 0.0\nto = 1.0\nsteps = 2\n",
            "grid[0].param",
        ),
        (
            "name = \"t\"\nbase = \"orth3r\"\n[[grid]]\nparam = \"a2\"\nfrom = 0.0\nto = 1.0\nsteps = 0\n",
            "grid[0].steps",
        ),
        ("name = \"t\"\nbase = \"orth3r\"\n[[grid]]\nparam = \"a2\"\nfrom = 0.0\nto = 1.0\n", "steps"),
        (
            "name = \"t\"\nbase = \"orth3r\"\n[[grid]]\nparam = \"a2\"\nform = 0.0\nto = 1.0\nsteps = 2\n",
            "form",
        ),
        ("name = \"t\"\nbase = \"nope.toml\"\n[[robots]]\na2 = 1.0\n", "base"),
        ("base = \"orth3r\"\n[[robots]]\na2 = 1.0\n", "name"),
        ("name = \"t\"\nbase = \"orth3r\"\n[[robots]]\na2 = 1.0\n[[robots]]\na3 = 1.0\n", "robots[1]"),
        // The name is the default output file name: `../x` would write outside results/.
        ("name = \"../x\"\nbase = \"orth3r\"\n[[robots]]\na2 = 1.0\n", "field `name`"),
    ];
    for (k, (text, field)) in fam_cases.iter().enumerate() {
        let f = dir.join(format!("fam{k}.toml"));
        std::fs::write(&f, text).unwrap();
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_cuspidal"))
            .current_dir(&dir)
            .args(["sweep", f.to_str().unwrap()])
            .output()
            .unwrap();
        let e = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "family case {k}: {e}");
        assert!(e.contains(field), "family case {k}: `{e}` does not name `{field}`");
        assert!(!dir.join("results").exists(), "family case {k} wrote results/");
    }
    // Valid family, bad scan settings: refused before the CSV is created.
    let ok = dir.join("ok.toml");
    std::fs::write(&ok, "name = \"t\"\nbase = \"orth3r\"\n[[robots]]\na2 = 1.0\n").unwrap();
    for (flags, field) in [(["--poses", "0"], "poses"), (["--resolution", "1"], "resolution")] {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_cuspidal"))
            .current_dir(&dir)
            .args([&["sweep", ok.to_str().unwrap()][..], &flags[..]].concat())
            .output()
            .unwrap();
        let e = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "sweep {flags:?}: {e}");
        assert!(e.contains(field), "sweep {flags:?}: `{e}` does not name `{field}`");
        assert!(!dir.join("results").exists(), "sweep {flags:?} wrote results/");
    }
    let exp_cases = [
        ("name = \"t\"\n", "jobs"),
        ("name = \"t\"\n[[jobs]]\nname = \"a\"\ncommand = \"scan orth3r --poses many\"\n", "jobs[0].command"),
        ("name = \"t\"\n[[jobs]]\nname = \"a\"\ncommand = \"fk orth3r --q 0,0,0\"\n[[jobs]]\nname = \"b\"\ncommand = \"sweep\"\n", "jobs[1].command"),
        ("name = \"t\"\n[[jobs]]\nname = \"a\"\ncommand = \"fk orth3r --q 0,0,0\"\ncolour = 1\n", "colour"),
        ("name = \"t\"\n[[jobs]]\nname = \"a\"\ncommand = \"fk {nope}\"\n", "jobs[0].command"),
    ];
    for (k, (text, field)) in exp_cases.iter().enumerate() {
        let f = dir.join(format!("exp{k}.toml"));
        std::fs::write(&f, text).unwrap();
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_cuspidal"))
            .current_dir(&dir)
            .args(["run", f.to_str().unwrap()])
            .output()
            .unwrap();
        let e = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "experiment case {k}: {e}");
        assert!(e.contains(field), "experiment case {k}: `{e}` does not name `{field}`");
        assert!(!dir.join("results").exists(), "experiment case {k} wrote results/");
    }
}

/// `scan --plan` (issue 6): on the cuspidal nonorth3r (torus, eps 1e-3, seed 1, 200 poses) the
/// witness's assembly-mode change is solved as a time-optimal OCP seeded with its verified
/// path: `optimal`, verification passed, between two different IKS of one tool point (1e-9 m),
/// and the written trajectory keeps the start's det J sign with `s det(D J) >= eps (1 - 1e-2)`
/// at every verification substep (1e-2 is the default `verify_tol_eps`); the JSON fields exist
/// with finite, positive values. On the non-cuspidal PUMA-like arm, `--plan` reports that
/// there is nothing to plan and succeeds.
#[test]
fn scan_plan_solves_the_witness_change() {
    let dir = temp_dir("scan-plan");
    let out = dir.join("out");
    let (c, o, e) = run_cli(&[
        "scan",
        "nonorth3r",
        "--domain",
        "torus",
        "--poses",
        "200",
        "--plan",
        "--nodes",
        "40",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(c, 0, "{e}");
    let v: serde_json::Value = serde_json::from_str(&o).unwrap();
    assert_eq!(v["cuspidal"], true);
    let p = &v["witness"]["plan"];
    assert_eq!(p["status"], "optimal", "{p}");
    assert_eq!(p["verification"]["passed"], true, "{p}");
    assert_eq!(p["verification"]["sign_kept"], true, "{p}");
    assert_eq!(p["nodes"], 40);
    assert_eq!(p["eps"].as_f64(), v["eps"].as_f64());
    let t = p["T"].as_f64().unwrap();
    assert!(t.is_finite() && t > 0.0, "T = {t}");
    assert!(p["iterations"].as_u64().unwrap() >= 1);
    assert!(p["solve_ms"].as_f64().unwrap() > 0.0);
    let q = |k: &str| -> Vec<f64> { p[k].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect() };
    let (q0, qt) = (q("q0"), q("qT"));
    let r = robot::bundled("nonorth3r").unwrap();
    let eps = v["eps"].as_f64().unwrap();
    assert!((cuspidal::kinematics::fk(&r, &q0).pos - cuspidal::kinematics::fk(&r, &qt).pos).norm() < 1e-9);
    assert!(cuspidal::math::torus_distance(&q0, &qt) > 1e-3, "the two IKS must differ");
    let s0 = cuspidal::kinematics::scaled_det(&r, &q0).signum();
    assert_eq!(s0, cuspidal::kinematics::scaled_det(&r, &qt).signum());
    // The written trajectory: every substep keeps the sign and the eps margin.
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let mut lines = csv.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let (iq1, idet) = (head.iter().position(|h| *h == "q1").unwrap(), head.len() - 1);
    let mut rows = 0;
    let mut last_q = Vec::new();
    for l in lines {
        let x: Vec<f64> = l.split(',').map(|f| f.parse().unwrap()).collect();
        assert!(s0 * x[idet] >= eps * (1.0 - 1e-2), "det {} at t = {}", x[idet], x[0]);
        let qk = &x[iq1..iq1 + 3];
        assert!(s0 * cuspidal::kinematics::scaled_det(&r, qk) >= eps * (1.0 - 1e-2));
        last_q = qk.to_vec();
        rows += 1;
    }
    assert!(rows > 40 * 10, "{rows} samples");
    assert!(last_q.iter().zip(&qt).all(|(a, b)| (a - b).abs() < 1e-6), "ends at qT: {last_q:?}");
    for f in ["summary.json", "trajectory.csv", "jerk_torque.png", "path_on_aspects.png", "workspace.png"] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["report"]["witness"]["plan"]["status"], "optimal");

    // Not cuspidal: nothing to plan, no error.
    let puma = data_path("puma3r.toml");
    let (c, o, e) = run_cli(&["scan", &puma, "--domain", "torus", "--poses", "100", "--plan", "--json"]);
    assert_eq!(c, 0, "{e}");
    let v: serde_json::Value = serde_json::from_str(&o).unwrap();
    assert_eq!(v["cuspidal"], false);
    assert_eq!(v["plan"]["status"], "nothing_to_plan");
    let (c, o, e) = run_cli(&["scan", &puma, "--domain", "torus", "--poses", "100", "--plan"]);
    assert_eq!(c, 0, "{e}");
    assert!(o.contains("nothing to plan"), "{o}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `sweep`, `merge` and `plot-sweep` print a final JSON summary with `--json`.
#[test]
fn sweep_merge_and_plot_sweep_print_json_summaries() {
    let dir = temp_dir("scan-json");
    let fam = write_family(&dir, 3); // 12 robots
    let parts: Vec<String> =
        (0..2).map(|i| dir.join(format!("p{i}.csv")).to_str().unwrap().to_string()).collect();
    for (i, p) in parts.iter().enumerate() {
        let shard = format!("{i}/2");
        let (c, o, e) = run_cli(
            &[&["sweep", fam.to_str().unwrap(), "--shard", &shard, "--out", p, "--json"], SWEEP_FLAGS]
                .concat(),
        );
        assert_eq!(c, 0, "{e}");
        let v: serde_json::Value = serde_json::from_str(&o).unwrap_or_else(|e| panic!("{e}: {o}"));
        assert_eq!((v["family"].as_str(), v["members"].as_u64()), (Some("fam"), Some(12)));
        assert_eq!((v["rows"].as_u64(), v["computed"].as_u64()), (Some(6), Some(6)), "{v}");
        assert_eq!(v["shard"], shard.as_str());
        assert_eq!(v["failed"], serde_json::json!([]));
        assert_eq!(v["settings"].as_str(), read_table(Path::new(p)).unwrap().settings.as_deref());
    }
    let merged = dir.join("m.csv");
    let (c, o, e) = run_cli(&["merge", &parts[0], &parts[1], "--out", merged.to_str().unwrap(), "--json"]);
    assert_eq!(c, 0, "{e}");
    let v: serde_json::Value = serde_json::from_str(&o).unwrap();
    assert_eq!((v["rows"].as_u64(), v["members"].as_u64()), (Some(12), Some(12)));
    let png = dir.join("m.png");
    let (c, o, e) = run_cli(&[
        "plot-sweep",
        merged.to_str().unwrap(),
        "--x",
        "a2",
        "--y",
        "a3",
        "--png",
        png.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(c, 0, "{e}");
    let v: serde_json::Value = serde_json::from_str(&o).unwrap();
    assert_eq!(v["drawn"].as_u64(), Some(12));
    assert!(v["agree"].as_u64().unwrap() <= 12 && png.exists());
    let (c, o, _) = run_cli(&["robot", "list", "--json"]);
    assert_eq!(c, 0);
    let v: serde_json::Value = serde_json::from_str(&o).unwrap();
    let crx = v.as_array().unwrap().iter().find(|r| r["name"] == "crx10ial").unwrap();
    assert_eq!((crx["dof"].as_u64(), crx["task"].as_str()), (Some(6), Some("pose")));
}

/// A sweep killed inside a row (the row half written, no newline) resumes to the
/// uninterrupted result; the torn row is recomputed, not kept with its cut value.
#[test]
fn sweep_killed_mid_row_resumes_to_the_full_result() {
    let dir = temp_dir("scan-midrow");
    let fam = write_family(&dir, 3);
    let full = dir.join("full.csv");
    let (c, _, e) =
        run_cli(&[&["sweep", fam.to_str().unwrap(), "--out", full.to_str().unwrap()], SWEEP_FLAGS].concat());
    assert_eq!(c, 0, "{e}");
    let part = dir.join("part.csv");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_cuspidal"))
        .args([&["sweep", fam.to_str().unwrap(), "--out", part.to_str().unwrap()], SWEEP_FLAGS].concat())
        .env("CUSPIDAL_FAULT", "sweep-mid-row")
        .output()
        .unwrap();
    assert!(!out.status.success(), "the fault hook aborts the sweep");
    let text = std::fs::read_to_string(&part).unwrap();
    assert!(!text.ends_with('\n'), "the file ends inside a row: {text}");
    assert_eq!(read_table(&part).unwrap().rows.len(), 1, "the torn row is not read as a row");
    let (c, _, e) = run_cli(
        &[&["sweep", fam.to_str().unwrap(), "--out", part.to_str().unwrap(), "--resume"], SWEEP_FLAGS]
            .concat(),
    );
    assert_eq!(c, 0, "{e}");
    assert!(e.contains("11 robots computed"), "{e}");
    assert_eq!(rows_without_time(&part), rows_without_time(&full));
}

/// A family whose first member cannot be built (a length of 1e200 m) is swept like one whose
/// later member cannot: an `error: ...` row for it, the other rows computed, exit 1.
#[test]
fn unbuildable_first_member_is_an_error_row_not_an_abort() {
    let dir = temp_dir("scan-badfirst");
    let fam = dir.join("bad.toml");
    std::fs::write(
        &fam,
        "name = \"bad\"\nbase = \"orth3r\"\n[[robots]]\na2 = 1e200\n[[robots]]\na2 = 1.0\n[[robots]]\na2 = 1e200\n",
    )
    .unwrap();
    let out = dir.join("bad.csv");
    let (c, o, e) = run_cli(
        &[&["sweep", fam.to_str().unwrap(), "--out", out.to_str().unwrap(), "--json"], SWEEP_FLAGS].concat(),
    );
    assert_eq!(c, 1, "{e}");
    let v: serde_json::Value = serde_json::from_str(&o).unwrap();
    assert_eq!(v["failed"], serde_json::json!([0, 2]), "{e}");
    let t = read_table(&out).unwrap();
    assert_eq!(t.rows.len(), 3);
    assert!(t.rows[&0][2].starts_with("error:") && t.rows[&0][2].contains("a2"), "{:?}", t.rows[&0]);
    assert!(!t.rows[&1][2].starts_with("error:"), "{:?}", t.rows[&1]);
}

/// Issue 16.1: a sweep carries `verdict`, `margin` and `margin_eps` after the older columns
/// (whose positions stay), never `non-cuspidal` against a cuspidal cusp verdict, every margin
/// `>= margin_eps > 0`; `plot-sweep --color margin` draws them and counts the margins.
#[test]
fn sweep_margin_columns_and_margin_map() {
    let dir = temp_dir("scan-margin");
    let fam = write_family(&dir, 3); // 12 robots
    let csv = dir.join("m.csv");
    let (c, _, e) =
        run_cli(&[&["sweep", fam.to_str().unwrap(), "--out", csv.to_str().unwrap()], SWEEP_FLAGS].concat());
    assert_eq!(c, 0, "{e}");
    let t = read_table(&csv).unwrap();
    let n = t.header.len();
    assert_eq!(t.header[n - 3..], ["verdict", "margin", "margin_eps"], "{:?}", t.header);
    assert_eq!(t.header[n - 4], "seconds", "the older columns keep their positions");
    let col = |name: &str| t.header.iter().position(|h| h == name).unwrap();
    let (kv, km, ke, kc) = (col("verdict"), col("margin"), col("margin_eps"), col("cuspidal_cusps"));
    let mut cuspidal = 0;
    for row in t.rows.values() {
        assert!(["cuspidal", "non-cuspidal", "undecided"].contains(&row[kv].as_str()), "{row:?}");
        assert!(!(row[kc] == "true" && row[kv] == "non-cuspidal"), "silent non-cuspidal: {row:?}");
        if row[kv] == "cuspidal" {
            cuspidal += 1;
            let (m, e): (f64, f64) = (row[km].parse().unwrap(), row[ke].parse().unwrap());
            assert!(e > 0.0 && m >= e, "{row:?}");
        } else {
            assert!(row[km].is_empty() && row[ke].is_empty(), "{row:?}");
        }
    }
    assert!(cuspidal > 0 && cuspidal < 12, "the family straddles the boundary: {cuspidal} cuspidal");
    let png = dir.join("margin.png");
    let (c, o, e) = run_cli(&[
        "plot-sweep",
        csv.to_str().unwrap(),
        "--x",
        "a2",
        "--y",
        "a3",
        "--color",
        "margin",
        "--png",
        png.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(c, 0, "{e}");
    let v: serde_json::Value = serde_json::from_str(&o).unwrap();
    assert_eq!((v["drawn"].as_u64(), v["with_margin"].as_u64()), (Some(12), Some(cuspidal)));
    assert!(png.exists());
}

/// `plot-sweep` on a CSV whose parameter column holds `NaN` or `inf` (hand-edited) is exit 2
/// naming the value, at once (issue 15.10: it panicked on NaN and hung on inf).
#[test]
fn plot_sweep_refuses_non_finite_parameters() {
    let dir = temp_dir("scan-nanplot");
    let merged = concat!(env!("CARGO_MANIFEST_DIR"), "/results/slurm/merged.csv");
    let text = std::fs::read_to_string(merged).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let k = lines[1].split(',').position(|h| h == "a2").unwrap();
    for bad in ["NaN", "inf", "-inf"] {
        let mut out = vec![lines[0].to_string(), lines[1].to_string()];
        for (i, l) in lines[2..].iter().enumerate() {
            let mut c: Vec<String> = l.split(',').map(str::to_string).collect();
            if i == 3 {
                c[k] = bad.to_string();
            }
            out.push(c.join(","));
        }
        let csv = dir.join("bad.csv");
        std::fs::write(&csv, out.join("\n") + "\n").unwrap();
        let png = dir.join("bad.png");
        let t0 = std::time::Instant::now();
        let (c, _, e) = run_cli(&[
            "plot-sweep",
            csv.to_str().unwrap(),
            "--x",
            "a2",
            "--y",
            "a3",
            "--png",
            png.to_str().unwrap(),
        ]);
        assert_eq!(c, 2, "{bad}: {e}");
        assert!(e.contains(&format!("`{bad}`")) && e.contains("finite"), "{bad}: {e}");
        assert!(t0.elapsed().as_secs() < 10 && !png.exists());
    }
    let (c, _, e) = run_cli(&[
        "plot-sweep",
        merged,
        "--x",
        "a2",
        "--y",
        "a3",
        "--where",
        "d2=nan",
        "--png",
        dir.join("w.png").to_str().unwrap(),
    ]);
    assert_eq!(c, 2, "{e}");
}
