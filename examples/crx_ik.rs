//! Every inverse-kinematic solution of one FANUC CRX-10iA/L pose, with its det J sign,
//! manipulability and the 2 pi copies inside the joint limits.
//!
//! `cargo run --release --example crx_ik`

use cuspidal::ik::{self, IkSettings, Target};
use cuspidal::kinematics;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let robot = cuspidal::robot::load("crx10ial")?;
    // The pose of a configuration (rad); any 4x4 pose works: Target::Pose(frame).
    let q = [0.3, -0.4, 0.8, 1.1, -0.9, 0.5];
    let target = Target::from_q(&robot, &q);
    let res = ik::solve(&robot, &target, &IkSettings::default())?;
    let tool = kinematics::fk(&robot, &q);
    println!("tool at [{:.4}, {:.4}, {:.4}] m", tool.pos.x, tool.pos.y, tool.pos.z);
    println!("{} solutions (distinct mod 2 pi):", res.solutions.len());
    println!("  #  q [rad]                                                  det J sign        mu  residual");
    for (i, s) in res.solutions.iter().enumerate() {
        let qs: Vec<String> = s.q.iter().map(|x| format!("{x:8.4}")).collect();
        println!("{i:3}  [{}]  {:+2}  {:9.3e}  {:8.1e}", qs.join(","), s.sign, s.mu, s.residual);
    }
    let found = res.solutions.iter().any(|s| cuspidal::math::torus_distance(&s.q, &q) < 1e-8);
    println!("the generating configuration is among them: {found}");
    let copies = ik::with_copies(&robot, &res.solutions);
    println!("{} configurations inside the joint limits, 2 pi copies included", copies.len());
    Ok(())
}
