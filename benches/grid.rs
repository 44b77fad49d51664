//! Aspect-map builds: label the grid and find its components.
//!
//! Run: `cargo bench --bench grid`. Issue 4 targets on the 2-core development machine:
//! - 3R grid of 1024^2 nodes, labelled and components found: under 0.2 s;
//! - CRX-10iA/L grid of 48^4 nodes inside the limits: under 15 s and under 2 GiB;
//! - certified mode on the 3R robots (1024^2, 3 subdivision levels): under 2 s.
//!
//! Besides criterion's timings, each case prints nodes per second, the bytes held by the map
//! and the peak during the build, and the process's peak resident set (VmHWM).

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use cuspidal::aspects::grid::GridMap;
use cuspidal::aspects::{AspectMap, AspectSettings, Domain};
use std::time::{Duration, Instant};

fn vm_hwm_kib() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

fn report(label: &str, robot: &cuspidal::robot::Robot, s: &AspectSettings) {
    let t = Instant::now();
    let m = GridMap::build(robot, s).unwrap();
    let wall = t.elapsed().as_secs_f64();
    let st = m.stats();
    let comps = m.components();
    eprintln!(
        "[grid bench] {label}: {} nodes ({} subcells), {} components, {:.3} s wall ({:.3} label + {:.3} components), \
         {:.3e} nodes/s, {:.3e} det evals/s, held {:.1} MiB, build peak {:.1} MiB, process VmHWM {} KiB, {} threads",
        st.grid_nodes,
        st.subcells,
        comps.len(),
        wall,
        st.label_seconds,
        st.component_seconds,
        st.grid_nodes as f64 / wall,
        st.evaluations as f64 / st.label_seconds.max(1e-12),
        st.memory_bytes as f64 / 1048576.0,
        st.peak_build_bytes as f64 / 1048576.0,
        vm_hwm_kib().unwrap_or(0),
        st.threads
    );
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("grid");
    g.sample_size(10).warm_up_time(Duration::from_millis(500));
    for name in ["orth3r", "nonorth3r"] {
        let r = cuspidal::robot::bundled(name).unwrap();
        let s = AspectSettings { domain: Domain::Torus, resolution: vec![1024], ..AspectSettings::default() };
        report(&format!("{name} 1024^2 grid"), &r, &s);
        g.bench_function(format!("3r_1024/{name}"), |b| {
            b.iter(|| black_box(GridMap::build(&r, &s).unwrap()))
        });
        let sc = AspectSettings { certified: true, ..s.clone() };
        report(&format!("{name} 1024^2 certified"), &r, &sc);
        g.bench_function(format!("3r_1024_certified/{name}"), |b| {
            b.iter(|| black_box(GridMap::build(&r, &sc).unwrap()))
        });
    }
    let r = cuspidal::robot::bundled("crx10ial").unwrap();
    let s = AspectSettings { domain: Domain::Limits, resolution: vec![48], ..AspectSettings::default() };
    report("crx10ial 48^4 grid (limits)", &r, &s);
    g.measurement_time(Duration::from_secs(30));
    g.bench_function("crx_48/limits", |b| b.iter(|| black_box(GridMap::build(&r, &s).unwrap())));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
