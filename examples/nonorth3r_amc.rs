//! The time-optimal assembly-mode change of the paper's non-orthogonal 3R robot (Problem 2,
//! Sec. III-C.1), seeded by its aspect-map path, written to `nonorth3r_amc.csv` (columns `t`
//! in s, `q1..q3` in rad, `tau1..tau3` in N m, `det` = det(D J)).
//!
//! `cargo run --release --example nonorth3r_amc [OUT.csv]`

use cuspidal::aspects::{self, AspectSettings, PathSettings};
use cuspidal::ocp::OcpSettings;
use std::fmt::Write as _;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args().nth(1).unwrap_or_else(|| "nonorth3r_amc.csv".into());
    let robot = cuspidal::robot::load("nonorth3r")?;
    let q0 = [0.62753, 1.01262, 2.60279];
    let s = OcpSettings::default(); // eps = 1e-3, N = 50
    let map = aspects::build(&robot, &AspectSettings { eps: s.eps, ..Default::default() })?;
    let plan = cuspidal::plan::amc(&robot, &q0, Some(map.as_map()), &PathSettings::default(), &s)?;
    for p in &plan.pairs {
        let t = p.result.t.map(|t| format!("{t:.6} s")).unwrap_or_else(|| "-".into());
        println!("pair {}: {:<20} T = {t}  qT = {:?}", p.index, p.result.status.as_str(), p.qt);
    }
    let Some(b) = plan.best else {
        println!("no optimal assembly-mode change");
        return Ok(());
    };
    let best = &plan.pairs[b].result;
    let traj = best.trajectory.as_ref().expect("an optimal result has a trajectory");
    let mut csv = String::from("t,q1,q2,q3,tau1,tau2,tau3,det\n");
    for sm in traj.resample(&robot, s.verify_substeps) {
        write!(csv, "{:.9}", sm.t)?;
        for x in sm.q.iter().chain(&sm.tau) {
            write!(csv, ",{x:.9e}")?;
        }
        writeln!(csv, ",{:.9e}", sm.det)?;
    }
    cuspidal::files::write_atomic(std::path::Path::new(&out), csv.as_bytes())?;
    let v = best.verification.as_ref().expect("verified");
    println!(
        "best: pair {b}, T = {:.6} s, verified {}, min s det(DJ) = {:.3e}; trajectory in {out}",
        best.t.unwrap_or(f64::NAN),
        v.passed,
        v.min_signed_det
    );
    Ok(())
}
