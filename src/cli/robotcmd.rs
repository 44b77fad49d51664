//! `cuspidal robot show` and `cuspidal fk`.

use super::common::*;
use anyhow::Result;
use clap::{Args, Subcommand};
use cuspidal::kinematics;
use cuspidal::robot::Task;
use serde_json::json;
use std::process::ExitCode;

#[derive(Subcommand, Debug)]
pub enum RobotCmd {
    /// Parameters, limits, task and the joints det J depends on.
    Show {
        /// Robot file (.toml or .urdf) or bundled name (orth3r, nonorth3r, ur10, crx10ial, jaco2n6, jaco2s6).
        robot: String,
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
    },
    /// List the bundled robots.
    List {
        /// Machine-readable output: an array of `{name, task, dof}`.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Args, Debug)]
pub struct FkArgs {
    /// Robot file (.toml or .urdf) or bundled name.
    pub robot: String,
    /// Joint values, comma-separated (rad unless --deg), e.g. `--q -0.5,1.2,3`.
    #[arg(long, allow_hyphen_values = true)]
    pub q: String,
    /// Read angles in degrees.
    #[arg(long)]
    pub deg: bool,
    /// Machine-readable output.
    #[arg(long)]
    pub json: bool,
}

pub fn robot(cmd: RobotCmd) -> Result<ExitCode> {
    match cmd {
        RobotCmd::List { json } => {
            let mut list = Vec::new();
            for n in cuspidal::robot::bundled_names() {
                let r = cuspidal::robot::bundled(n)?;
                if !json {
                    println!("{n:10} {:?} {} joints", r.task, r.dof());
                }
                list.push(json!({"name": n, "task": format!("{:?}", r.task).to_lowercase(), "dof": r.dof()}));
            }
            if json {
                print_json(&serde_json::Value::Array(list))?;
            }
            Ok(ExitCode::SUCCESS)
        }
        RobotCmd::Show { robot, json } => {
            let r = load_robot(&robot)?;
            let rel = kinematics::relevant_joints(&r);
            let joints: Vec<_> = r
                .joints
                .iter()
                .enumerate()
                .map(|(i, j)| {
                    json!({
                        "name": j.name,
                        "q_min": if j.limits.continuous { serde_json::Value::Null } else { json!(j.limits.q_min) },
                        "q_max": if j.limits.continuous { serde_json::Value::Null } else { json!(j.limits.q_max) },
                        "continuous": j.limits.continuous,
                        "qd_max": j.limits.qd_max,
                        "qdd_max": j.limits.qdd_max,
                        "jerk_max": j.limits.jerk_max,
                        "tau_max": j.limits.tau_max,
                        "mass": j.inertial.mass,
                        "com": [j.inertial.com.x, j.inertial.com.y, j.inertial.com.z],
                        "viscous": j.friction.viscous,
                        "coulomb": j.friction.coulomb,
                        "relevant": rel[i],
                    })
                })
                .collect();
            let dh = r.dh.as_ref().map(|(conv, rows)| {
                json!({
                    "convention": format!("{conv:?}").to_lowercase(),
                    "rows": rows.iter().map(|d| json!({"a": d.a, "alpha": d.alpha, "d": d.d, "offset": d.offset})).collect::<Vec<_>>(),
                })
            });
            let relevant: Vec<usize> = (0..r.dof()).filter(|&i| rel[i]).map(|i| i + 1).collect();
            if json {
                print_json(&json!({
                    "name": r.name,
                    "source": r.source,
                    "task": format!("{:?}", r.task).to_lowercase(),
                    "dof": r.dof(),
                    "char_length": r.char_length,
                    "gravity": [r.gravity.x, r.gravity.y, r.gravity.z],
                    "dh": dh,
                    "joints": joints,
                    "relevant_joints": relevant,
                }))?;
            } else {
                println!("robot    {} ({})", r.name, r.source);
                println!("task     {:?}, {} joints", r.task, r.dof());
                if r.task == Task::Pose {
                    println!("L        {} m (mu = |det J| / L^3)", r.char_length);
                }
                if let Some((conv, rows)) = &r.dh {
                    println!("DH ({conv:?}):   a [m]      alpha [rad]   d [m]      offset [rad]");
                    for (i, d) in rows.iter().enumerate() {
                        println!(
                            "  {:<8} {:>9.5} {:>12.6} {:>10.5} {:>12.6}",
                            i + 1,
                            d.a,
                            d.alpha,
                            d.d,
                            d.offset
                        );
                    }
                }
                println!(
                    "joint       q_min      q_max     qd_max   qdd_max  jerk_max  tau_max   mass  relevant"
                );
                for (i, j) in r.joints.iter().enumerate() {
                    let l = &j.limits;
                    let (lo, hi) = if l.continuous {
                        ("cont.".to_string(), "cont.".to_string())
                    } else {
                        (format!("{:.4}", l.q_min), format!("{:.4}", l.q_max))
                    };
                    println!(
                        "{:<8} {:>9} {:>10} {:>9.4} {:>9.2} {:>9.1} {:>8.1} {:>6.3}  {}",
                        j.name,
                        lo,
                        hi,
                        l.qd_max,
                        l.qdd_max,
                        l.jerk_max,
                        l.tau_max,
                        j.inertial.mass,
                        if rel[i] { "yes" } else { "no" }
                    );
                }
                println!("det J depends on joints {relevant:?}");
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}

pub fn fk(a: FkArgs) -> Result<ExitCode> {
    let r = load_robot(&a.robot)?;
    let q = parse_q(&r, &a.q, a.deg)?;
    let e = kinematics::evaluate(&r, &q);
    let p = e.tool.pos;
    let rpy = e.tool.rpy();
    let sd = e.det_j * kinematics::det_scale(&r);
    if a.json {
        let m = e.tool.to_matrix4();
        let rows: Vec<Vec<f64>> = (0..4).map(|i| (0..4).map(|j| m[(i, j)]).collect()).collect();
        print_json(&json!({
            "robot": r.name,
            "q": q,
            "position": [p.x, p.y, p.z],
            "rpy": rpy,
            "matrix": rows,
            "det_j": e.det_j,
            "scaled_det_j": sd,
            "mu": e.mu,
            "within_limits": r.within_limits(&q),
        }))?;
    } else {
        println!("position [m]      {}", fmt_list(&[p.x, p.y, p.z], 9));
        if r.task == Task::Pose {
            println!("rpy [rad]         {}  (R = Rz(yaw) Ry(pitch) Rx(roll))", fmt_list(&rpy, 9));
        }
        println!("det J             {:.9e}", e.det_j);
        println!("mu = |det(D J)|   {:.9e}", e.mu);
        if !r.within_limits(&q) {
            println!("note: q is outside the joint limits");
        }
    }
    Ok(ExitCode::SUCCESS)
}
