//! Overhead of the collision constraints in the time-optimal OCP (issue 7, item 7): the same
//! OCP solved with and without a collision model, on the non-orthogonal 3R at N = 50
//! (straight-line seed, default settings otherwise):
//!
//! - `qb1_qa2`: the collision_amc return q_b1 -> q_a2 with the ball of
//!   `experiments/scenes/nonorth3r_block.toml` (the ball stays > 0.16 m away: rows inactive);
//! - `ball_on_the_way`: a 6 cm ball on the tool's straight path (rows active, the motion bends).
//!
//! Each case runs without the scene, with it (default settings: far pairs pruned) and with it
//! and every pair in the SQP (`collision_prune = false`).
//!
//! Measured 2026-12-14 (release, load average ~5 on 2 cores shared with other builds; medians):
//! `qb1_qa2` 459 ms without, 659 ms with the scene (x1.44; 3 of 5 pairs pruned), 893 ms with
//! every pair (x1.95), same `T` = 1.718843 s, 21 SQP iterations each; `ball_on_the_way` 70 ms
//! without (T = 0.6004 s, straight through the ball, 3 iterations), 2.25 s with the scene
//! (4 of 5 pairs pruned, 91 iterations, T = 0.7286 s), 4.21 s with every pair (101 iterations).
//!
//! Run: `cargo bench --bench collision_ocp`. Each case prints the status, `T`, SQP and
//! interior-point iterations, the number of collision rows, the pruned pairs and the solve
//! time once.

use criterion::{criterion_group, criterion_main, Criterion};
use cuspidal::collision::{CollisionModel, Scene};
use cuspidal::ocp::{self, Connection, OcpSettings};

fn ball_on_the_way(r: &cuspidal::robot::Robot, qa: &[f64], qb: &[f64]) -> CollisionModel {
    let mid: Vec<f64> = qa.iter().zip(qb).map(|(a, b)| 0.5 * (a + b)).collect();
    let p = cuspidal::kinematics::fk(r, &mid).pos;
    let text = format!(
        "margin = 0.005\n[[obstacles]]\nname = \"ball\"\nshape = \"sphere\"\nradius = 0.06\nxyz = [{}, {}, {}]\n",
        p.x, p.y, p.z
    );
    CollisionModel::new(r, Some(&Scene::parse(&text, "ball.toml").unwrap())).unwrap()
}

fn bench(c: &mut Criterion) {
    let r = cuspidal::robot::bundled("nonorth3r").unwrap();
    let path = format!("{}/experiments/scenes/nonorth3r_block.toml", env!("CARGO_MANIFEST_DIR"));
    let block = CollisionModel::new(&r, Some(&Scene::load(std::path::Path::new(&path)).unwrap())).unwrap();
    let (qa, qb) = (vec![0.3, 1.0, 2.0], vec![0.3, 1.6, 2.0]);
    let ball = ball_on_the_way(&r, &qa, &qb);
    let cases = [
        ("qb1_qa2", vec![0.3, 5.083185, 1.9], vec![-1.674004, 2.13356, 1.258117], &block),
        ("ball_on_the_way", qa, qb, &ball),
    ];
    let mut g = c.benchmark_group("ocp_collision");
    g.sample_size(10);
    let all_pairs = OcpSettings { collision_prune: false, ..OcpSettings::default() };
    for (name, q0, qt, cm) in cases.iter() {
        for (label, with, s) in [
            ("without", false, OcpSettings::default()),
            ("with_scene", true, OcpSettings::default()),
            ("with_scene_all_pairs", true, all_pairs.clone()),
        ] {
            let model = with.then_some(*cm);
            let res = ocp::solve_pair_with_collision(&r, q0, qt, Connection::Straight, &s, model).unwrap();
            let (p, _) = ocp::build_with_collision(&r, q0, qt, None, &s, model);
            eprintln!(
                "{name} {label}: status {} T {:.6} s, {} SQP iterations, {} IPM iterations, {} collision rows of {} nonlinear rows before pruning, {:?} pairs pruned, {:.1} ms, min distance {:?}",
                res.status.as_str(),
                res.t.unwrap_or(f64::NAN),
                res.iterations,
                res.ipm_iterations,
                p.m_coll(),
                p.m_nl(),
                res.collision_pruned,
                res.solve_ms,
                res.collision.as_ref().map(|c| c.min_distance)
            );
            g.bench_function(format!("{name}/{label}"), |bch| {
                bch.iter(|| {
                    ocp::solve_pair_with_collision(&r, q0, qt, Connection::Straight, &s, model).unwrap()
                })
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
