//! Collision-aware connectivity query on the CRX-10iA/L with a 5-obstacle scene (issue 7).
//!
//! Run: `cargo bench --bench collision`. Target on the 2-core development machine: under 5 s
//! for the whole query with the CLI defaults, as `cuspidal connect crx10ial
//! --q0=0.3,0.4,-0.6,0.8,-1.0,0.5 --same-pose --scene experiments/scenes/crx_5obstacles.toml`
//! runs it: the collision-checked roadmap (20000 samples, k = 12, seed 0, eps 1e-3, inside
//! the limits), the IK of q0's pose, the location of q0 and of every IKS (2 pi copies inside
//! the limits included), and a densely re-checked path to each IKS in q0's component.
//! `crx_connect/build_5000` is the roadmap alone with 5000 samples.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use cuspidal::aspects::{self, AspectMap, AspectSettings, PathSettings, Sampler};
use cuspidal::collision::{CollisionModel, Scene};
use cuspidal::ik::{self, IkSettings, Target};
use cuspidal::robot::Robot;
use std::sync::Arc;
use std::time::Duration;

/// The start configuration of the query (rad): collision-free in the scene, 15 IKS inside the
/// limits, 4 of them (q0 included) in q0's component.
const Q0: [f64; 6] = [0.3, 0.4, -0.6, 0.8, -1.0, 0.5];

fn settings(samples: usize) -> AspectSettings {
    AspectSettings {
        sampler: Sampler::Roadmap,
        roadmap_samples: samples,
        seed: 0,
        ..AspectSettings::default()
    }
}

/// The whole `connect` query; returns the number of IKS joined to q0 by a verified path.
fn connect(robot: &Robot, cm: &Arc<CollisionModel>, s: &AspectSettings) -> usize {
    let map = aspects::build_with_collision(robot, s, Some(cm.clone())).unwrap();
    let res = ik::solve(robot, &Target::from_q(robot, &Q0), &IkSettings::default()).unwrap();
    let sols: Vec<_> =
        ik::with_copies(robot, &res.solutions).into_iter().filter(|s| s.within_limits).collect();
    let ps = PathSettings::default();
    let c0 = map.locate(&Q0).unwrap().component();
    let mut joined = 0;
    for sol in &sols {
        if c0.is_some()
            && map.locate(&sol.q).unwrap().component() == c0
            && map.path(&Q0, &sol.q, &ps).unwrap().connected()
        {
            joined += 1;
        }
    }
    joined
}

fn bench(c: &mut Criterion) {
    let robot = cuspidal::robot::bundled("crx10ial").unwrap();
    let path = format!("{}/experiments/scenes/crx_5obstacles.toml", env!("CARGO_MANIFEST_DIR"));
    let scene = Scene::load(std::path::Path::new(&path)).unwrap();
    assert_eq!(scene.obstacles.len(), 5);
    let cm = Arc::new(CollisionModel::new(&robot, Some(&scene)).unwrap());
    assert!(cm.is_free(&Q0));
    let t = std::time::Instant::now();
    let joined = connect(&robot, &cm, &settings(20000));
    eprintln!(
        "[collision bench] crx10ial connect, 5 obstacles, 20000 samples: {:.2} s, {joined} IKS joined",
        t.elapsed().as_secs_f64()
    );
    let mut g = c.benchmark_group("crx_connect");
    g.sample_size(10).warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(8));
    g.bench_function("query_20000", |b| b.iter(|| black_box(connect(&robot, &cm, &settings(20000)))));
    g.bench_function("build_5000", |b| {
        b.iter(|| {
            black_box(aspects::build_with_collision(&robot, &settings(5000), Some(cm.clone())).unwrap())
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
