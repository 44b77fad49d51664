//! FK + Jacobian + det J per evaluation, for the CRX-10iA/L and the orthogonal 3R.
//!
//! Run: `cargo bench --bench kinematics`. Issue target: under 300 ns for the CRX on the
//! 2-core development machine.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use cuspidal::kinematics;
use rand::{Rng, SeedableRng};

fn configs(r: &cuspidal::robot::Robot, n: usize) -> Vec<Vec<f64>> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    (0..n)
        .map(|_| {
            (0..r.dof())
                .map(|i| {
                    let (lo, hi) = r.sampling_range(i);
                    rng.random_range(lo..hi)
                })
                .collect()
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    for name in ["crx10ial", "orth3r"] {
        let r = cuspidal::robot::bundled(name).unwrap();
        let qs = configs(&r, 1024);
        let mut k = 0;
        c.bench_function(&format!("fk_jac_detj/{name}"), |b| {
            b.iter(|| {
                k = (k + 1) & 1023;
                black_box(kinematics::evaluate(&r, black_box(&qs[k])))
            })
        });
        let mut k = 0;
        c.bench_function(&format!("det_j_gradient/{name}"), |b| {
            b.iter(|| {
                k = (k + 1) & 1023;
                black_box(kinematics::det_j_gradient(&r, black_box(&qs[k])))
            })
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
