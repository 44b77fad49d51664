//! `plan pair --export FILE`: the complete OCP instance as JSON (robot model, bounds, settings,
//! boundary configurations, the initial guess) for an independent solver
//! (`experiments/casadi_reference.py`) to solve the same transcription from the same guess.

use cuspidal::math::Frame;
use cuspidal::ocp::{OcpResult, OcpSettings, Problem};
use cuspidal::robot::{Robot, Task};
use serde_json::{json, Value};

fn frame(f: &Frame) -> Value {
    let m = f.to_matrix4();
    json!((0..4).map(|r| (0..4).map(|c| m[(r, c)]).collect::<Vec<f64>>()).collect::<Vec<_>>())
}

/// Robot model in the canonical chain `T(q) = base * P_1 * Rz(th_1) * ... * flange * tool`,
/// `th_i = sign_i q_i + offset_i`; inertials in `joint_frame_i * link_frame_i` (SI units).
pub fn robot_json(robot: &Robot) -> Value {
    let joints: Vec<Value> = robot
        .joints
        .iter()
        .map(|j| {
            let l = &j.limits;
            let i = &j.inertial;
            json!({
                "name": j.name, "pre": frame(&j.pre), "sign": j.sign, "offset": j.offset,
                "link_frame": frame(&j.link_frame), "mass": i.mass,
                "com": [i.com.x, i.com.y, i.com.z],
                "inertia": (0..3).map(|r| (0..3).map(|c| i.inertia[(r, c)]).collect::<Vec<f64>>()).collect::<Vec<_>>(),
                "viscous": j.friction.viscous, "coulomb": j.friction.coulomb, "smoothing": j.friction.smoothing,
                "continuous": l.continuous,
                "q_min": if l.continuous { Value::Null } else { json!(l.q_min) },
                "q_max": if l.continuous { Value::Null } else { json!(l.q_max) },
                "qd_max": l.qd_max, "qdd_max": l.qdd_max, "jerk_max": l.jerk_max, "tau_max": l.tau_max,
            })
        })
        .collect();
    json!({
        "name": robot.name,
        "task": match robot.task { Task::Position => "position", Task::Pose => "pose" },
        "char_length": robot.char_length,
        "gravity": [robot.gravity.x, robot.gravity.y, robot.gravity.z],
        "base": frame(&robot.base), "flange": frame(&robot.flange), "tool": frame(&robot.tool),
        "joints": joints,
    })
}

/// The OCP instance `p` with its initial guess `z0` and (optionally) our solution.
pub fn problem_json(p: &Problem, z0: &[f64], s: &OcpSettings, ours: Option<&OcpResult>) -> Value {
    let n = p.n;
    let nodes: Vec<Vec<f64>> = (0..=p.nint).map(|k| p.state(z0, k)[..3 * n].to_vec()).collect();
    let jerk: Vec<Vec<f64>> = (0..p.nint).map(|k| p.input(z0, k).to_vec()).collect();
    let ours = ours.map(|r| {
        json!({
            "status": r.status.as_str(), "T": r.t, "iterations": r.iterations,
            "accepted_steps": r.accepted_steps, "solve_ms": r.solve_ms, "qp_ms": r.qp_ms,
            "objective": r.objective,
            "verification_passed": r.verification.as_ref().map(|v| v.passed),
        })
    });
    json!({
        "format": "cuspidal-ocp-1",
        "robot": robot_json(p.robot),
        "q0": p.q0[..n].to_vec(), "qT": p.qt[..n].to_vec(),
        "sign": p.sign,
        "nodes": p.nint, "interior_points": p.m_int, "eps": p.eps, "k_jerk": p.k_jerk,
        "h_min": p.h_min, "h_max": p.h_max,
        "settings": serde_json::to_value(s).unwrap_or(Value::Null),
        "guess": { "h": p.h(z0), "T": p.h(z0) * p.nint as f64, "x": nodes, "u": jerk },
        "ours": ours,
    })
}
