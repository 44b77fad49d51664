//! Scans: time per 3R verdict and a CRX-10iA/L scan.
//!
//! Run: `cargo bench --bench scan`. Issue 6 targets on the 2-core development machine:
//! - one 3R verdict (aspect map + poses + witness + cusp verdict), sweep settings (torus,
//!   eps 1e-4, 300 poses, 192^2 grid): under 20 ms;
//! - a CRX-10iA/L scan inside its limits with the CLI defaults (24 cells per relevant joint,
//!   2000 poses): under 2 minutes (timed once, printed).
//!
//! The 10,000-robot sweep is timed with the release binary (see README, "Scans and sweeps").

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use cuspidal::aspects::{self, AspectSettings, Domain};
use cuspidal::scan::cusps::{find_cusps, CuspSettings};
use cuspidal::scan::robot_scan::{scan_robot, ScanSettings};
use std::time::{Duration, Instant};

fn sweep_settings() -> ScanSettings {
    let mut s = ScanSettings { poses: 300, ..ScanSettings::default() };
    s.aspects = AspectSettings {
        domain: Domain::Torus,
        eps: 1e-4,
        resolution: vec![192],
        ..AspectSettings::default()
    };
    s
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("scan");
    g.sample_size(20).warm_up_time(Duration::from_millis(500));
    let s = sweep_settings();
    for name in ["orth3r", "nonorth3r"] {
        let r = cuspidal::robot::bundled(name).unwrap();
        g.bench_function(format!("3r_verdict/{name}"), |b| b.iter(|| black_box(scan_robot(&r, &s).unwrap())));
        g.bench_function(format!("3r_map_192/{name}"), |b| {
            b.iter(|| black_box(aspects::build(&r, &s.aspects).unwrap()))
        });
        g.bench_function(format!("3r_cusps/{name}"), |b| {
            b.iter(|| black_box(find_cusps(&r, &CuspSettings::default()).unwrap()))
        });
    }
    g.finish();
    let crx = cuspidal::robot::bundled("crx10ial").unwrap();
    let mut cs = ScanSettings::default();
    cs.aspects.resolution = vec![24];
    let t = Instant::now();
    let rep = scan_robot(&crx, &cs).unwrap();
    eprintln!(
        "[scan bench] crx10ial scan (limits, 24 cells, {} poses): {:.2} s, cuspidal {}, {} + {} components, {:.1} % of poses admit a change",
        rep.poses,
        t.elapsed().as_secs_f64(),
        rep.cuspidal,
        rep.components_pos,
        rep.components_neg,
        100.0 * rep.change_fraction
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
