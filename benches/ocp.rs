//! Solve time and SQP iterations of the time-optimal OCP: the 3R pairs at N = 50 and N = 100,
//! the winning pair of the nonorth3r PtP job at N = 50 and two CRX-10iA/L pairs at N = 50 (the
//! bench pair and the winning pair of the 8-IKS assembly-mode change), straight-line seeds,
//! default settings otherwise (the instances of results/casadi_crosscheck).
//!
//! Run: `cargo bench --bench ocp`. Each case also prints `T`, the SQP iterations (QP solves),
//! the interior-point iterations of all QPs (a load-independent cost measure), the status and
//! the verification once. The CasADi + Ipopt reference on the same instances:
//! `cuspidal plan pair ... --export F.json` then `experiments/casadi_reference.py F.json`.

use criterion::{criterion_group, criterion_main, Criterion};
use cuspidal::ocp::{solve_pair, Connection, OcpSettings};

fn cases() -> Vec<(&'static str, Vec<f64>, Vec<f64>, usize)> {
    let (a, b) = (vec![0.0, -1.0, 1.0], vec![0.5, -0.8, 1.3]);
    let (c0, c1) = (vec![0.1, 0.2, -0.3, 0.4, 0.5, 0.6], vec![0.3, 0.0, -0.5, 0.6, 0.8, 0.2]);
    vec![
        ("orth3r", a.clone(), b.clone(), 50),
        ("orth3r", a.clone(), b.clone(), 100),
        ("nonorth3r", a.clone(), b.clone(), 50),
        ("nonorth3r", a, b, 100),
        ("nonorth3r", vec![2.935205, 2.482885, 0.667503], vec![1.192782, 0.353911, -1.469582], 50),
        ("crx10ial", c0, c1, 50),
        (
            "crx10ial",
            vec![-0.7135, 3.1168, 0.9131, -1.2181, -2.1943, -1.2099],
            vec![2.5067, 2.3668, 0.9241, -1.698, 2.284, 1.2932],
            50,
        ),
    ]
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("ocp_pair");
    g.sample_size(10);
    let mut seen = std::collections::HashMap::new();
    for (name, q0, qt, n) in cases() {
        // second instance of the same robot and N: suffix the bench id
        let k = seen.entry((name, n)).or_insert(0usize);
        *k += 1;
        let id = if *k == 1 { format!("{name}/N{n}") } else { format!("{name}/N{n}/pair{k}") };
        let r = cuspidal::robot::bundled(name).unwrap();
        let s = OcpSettings { nodes: n, ..OcpSettings::default() };
        let res = solve_pair(&r, &q0, &qt, Connection::Straight, &s).unwrap();
        eprintln!(
            "{id}: status {} T {:.6} s, {} SQP iterations (QPs, {} accepted), {} IPM iterations, {:.1} ms, verification {}",
            res.status.as_str(),
            res.t.unwrap_or(f64::NAN),
            res.iterations,
            res.accepted_steps,
            res.ipm_iterations,
            res.solve_ms,
            res.verification.as_ref().map(|v| v.passed).unwrap_or(false)
        );
        g.bench_function(id, |bch| bch.iter(|| solve_pair(&r, &q0, &qt, Connection::Straight, &s).unwrap()));
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
