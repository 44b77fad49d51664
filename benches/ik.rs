//! IK benchmarks: time per `ik::solve` call on 1,000 fixed poses per robot.
//!
//! Criterion reports the time per batch of 1,000 poses (mean and median over its samples).
//! The per-call percentiles come from a custom pass printed first (lines `ik <robot> median ...
//! p99 ...`): every pose is solved `REPS` times, each call timed with `std::time::Instant`, and
//! the pose's time is the *minimum* of its `REPS` calls (on a shared machine this removes the
//! scheduler preemptions of other processes, which otherwise dominate the p99); the median and
//! the 99th percentile are over the 1,000 poses (seed 7), with the solution-count histogram.
//! For the CRX it also prints the histogram over 10,000 random poses (seed 11).
//!
//! Run: `cargo bench --bench ik` (add `-- --quick` for a shorter criterion pass; a filter that
//! matches no benchmark, e.g. `cargo bench --bench ik -- none`, prints only the percentiles and
//! the histogram).
//! Targets (issue 3): 3R under 2 us per pose, CRX under 50 us per pose with all solutions.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use cuspidal::ik::{self, IkSettings, Target};
use cuspidal::robot::{bundled, Robot};
use rand::{Rng, SeedableRng};
use std::hint::black_box;
use std::time::Instant;

/// Fixed poses per robot.
const POSES: usize = 1000;
/// Repetitions per pose in the percentile pass.
const REPS: usize = 5;
const ROBOTS: [&str; 5] = ["orth3r", "nonorth3r", "crx10ial", "ur10", "jaco2n6"];

/// `count` targets from seeded configurations inside the sampling ranges.
fn poses(r: &Robot, count: usize, seed: u64) -> Vec<Target> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|_| {
            let q: Vec<f64> = (0..r.dof())
                .map(|i| {
                    let (lo, hi) = r.sampling_range(i);
                    rng.random_range(lo..hi)
                })
                .collect();
            Target::from_q(r, &q)
        })
        .collect()
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let k = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[k.min(sorted.len() - 1)]
}

/// Median and p99 (us) per IK call (per pose the minimum of `REPS` calls), and the
/// solution-count histogram.
fn percentiles(name: &str) {
    let r = bundled(name).unwrap();
    let s = IkSettings::default();
    let targets = poses(&r, POSES, 7);
    // Warm-up (and per-robot caches of the solvers).
    for t in targets.iter().take(50) {
        black_box(ik::solve(&r, t, &s).unwrap());
    }
    let mut times = Vec::with_capacity(POSES);
    let mut hist = [0usize; 17];
    for t in &targets {
        let mut best = f64::INFINITY;
        let mut n = 0;
        for _ in 0..REPS {
            let t0 = Instant::now();
            n = black_box(ik::solve(&r, black_box(t), &s).unwrap()).solutions.len();
            best = best.min(t0.elapsed().as_secs_f64() * 1e6);
        }
        times.push(best);
        hist[n.min(16)] += 1;
    }
    times.sort_by(|a, b| a.total_cmp(b));
    let mean = times.iter().sum::<f64>() / times.len() as f64;
    let h: Vec<String> =
        hist.iter().enumerate().filter(|(_, c)| **c > 0).map(|(k, c)| format!("{k}: {c}")).collect();
    println!(
        "ik {name:<10} median {:>9.2} us  p99 {:>9.2} us  mean {:>9.2} us  max {:>9.2} us  counts {{{}}}",
        percentile(&times, 0.5),
        percentile(&times, 0.99),
        mean,
        times[times.len() - 1],
        h.join(", ")
    );
}

/// Solution-count histogram of the CRX over 10,000 random poses.
fn crx_histogram() {
    let r = bundled("crx10ial").unwrap();
    let s = IkSettings::default();
    let mut hist = [0usize; 17];
    let t0 = Instant::now();
    for t in poses(&r, 10_000, 11) {
        hist[ik::solve(&r, &t, &s).unwrap().solutions.len().min(16)] += 1;
    }
    let h: Vec<String> =
        hist.iter().enumerate().filter(|(_, c)| **c > 0).map(|(k, c)| format!("{k}: {c}")).collect();
    println!(
        "crx10ial solution counts over 10000 random poses (seed 11): {{{}}} in {:.2} s",
        h.join(", "),
        t0.elapsed().as_secs_f64()
    );
}

fn bench_ik(c: &mut Criterion) {
    for name in ROBOTS {
        percentiles(name);
    }
    crx_histogram();
    let mut g = c.benchmark_group("ik_solve");
    g.throughput(Throughput::Elements(POSES as u64));
    for name in ROBOTS {
        let r = bundled(name).unwrap();
        let s = IkSettings::default();
        let targets = poses(&r, POSES, 7);
        g.bench_function(format!("{name} x{POSES} poses"), |b| {
            b.iter(|| {
                let mut n = 0;
                for t in &targets {
                    n += ik::solve(&r, black_box(t), &s).unwrap().solutions.len();
                }
                n
            })
        });
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench_ik
}
criterion_main!(benches);
