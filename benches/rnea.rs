//! Inverse dynamics (RNEA), its analytic derivatives and the mass matrix, per call, for the
//! CRX-10iA/L (6R) and the orthogonal 3R.
//!
//! Run: `cargo bench --bench rnea`. Target (issue 5): `inverse_dynamics_derivatives` in a few
//! microseconds for a 6R, since the OCP evaluates it at every node of every SQP iteration.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use cuspidal::dynamics;
use rand::{Rng, SeedableRng};

/// 1024 seeded states (q in the sampling ranges, qd and qdd within the limits), seed 1.
fn states(r: &cuspidal::robot::Robot) -> Vec<[[f64; 6]; 3]> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    (0..1024)
        .map(|_| {
            let mut x = [[0.0; 6]; 3];
            for (i, j) in r.joints.iter().enumerate() {
                let (lo, hi) = r.sampling_range(i);
                let l = &j.limits;
                x[0][i] = rng.random_range(lo..hi);
                x[1][i] = rng.random_range(-l.qd_max..l.qd_max);
                x[2][i] = rng.random_range(-l.qdd_max..l.qdd_max);
            }
            x
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    for name in ["crx10ial", "orth3r"] {
        let r = cuspidal::robot::bundled(name).unwrap();
        let n = r.dof();
        let xs = states(&r);
        let mut k = 0;
        c.bench_function(&format!("rnea/{name}"), |b| {
            b.iter(|| {
                k = (k + 1) & 1023;
                let x = black_box(&xs[k]);
                black_box(dynamics::inverse_dynamics(&r, &x[0][..n], &x[1][..n], &x[2][..n]))
            })
        });
        let mut k = 0;
        c.bench_function(&format!("rnea_derivatives/{name}"), |b| {
            b.iter(|| {
                k = (k + 1) & 1023;
                let x = black_box(&xs[k]);
                black_box(dynamics::inverse_dynamics_derivatives(&r, &x[0][..n], &x[1][..n], &x[2][..n]))
            })
        });
        let mut k = 0;
        c.bench_function(&format!("mass_matrix/{name}"), |b| {
            b.iter(|| {
                k = (k + 1) & 1023;
                black_box(dynamics::mass_matrix(&r, black_box(&xs[k][0][..n])))
            })
        });
        let mut k = 0;
        c.bench_function(&format!("forward_dynamics/{name}"), |b| {
            b.iter(|| {
                k = (k + 1) & 1023;
                let x = black_box(&xs[k]);
                black_box(dynamics::forward_dynamics(&r, &x[0][..n], &x[1][..n], &x[2][..n]))
            })
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
