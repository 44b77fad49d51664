use super::*;
use crate::kinematics;
use crate::robot::bundled;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_q(robot: &Robot, rng: &mut ChaCha8Rng) -> [f64; 6] {
    std::array::from_fn(|i| {
        let (lo, hi) = robot.sampling_range(i);
        rng.random_range(lo..hi)
    })
}

/// Independent reference: multi-start Newton from `starts` uniform random configurations.
pub fn multistart(robot: &Robot, target: &Frame, starts: usize, seed: u64) -> Vec<[f64; 6]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out: Vec<[f64; 6]> = Vec::new();
    for _ in 0..starts {
        let mut q: [f64; 6] =
            std::array::from_fn(|_| rng.random_range(-std::f64::consts::PI..std::f64::consts::PI));
        let r = polish::polish(robot, &mut q, target, 1e-10, 60, 0.3);
        if r <= 1e-10 {
            let q: [f64; 6] = std::array::from_fn(|i| wrap_to_pi(q[i]));
            if !out.iter().any(|s| torus_distance(s, &q) < 1e-6) {
                out.push(q);
            }
        }
    }
    out
}

#[test]
#[ignore]
fn explore_choices() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for name in ["crx10ial", "ur10", "jaco2n6", "jaco2s6"] {
        let r = bundled(name).unwrap();
        let poses: Vec<([f64; 6], Frame)> = (0..4)
            .map(|_| {
                let q = random_q(&r, &mut rng);
                (q, kinematics::fk(&r, &q))
            })
            .collect();
        let refs: Vec<usize> = poses.iter().map(|(_, t)| multistart(&r, t, 300, 5).len()).collect();
        println!(
            "{name}: dh a={:?} alpha={:?} d={:?}; reference counts {refs:?}",
            r_dh(&r).a,
            r_dh(&r).alpha,
            r_dh(&r).d
        );
        for reversed in [false, true] {
            for start in 0..6 {
                for mult_t5 in [false, true] {
                    let ch = Choice { reversed, start, mult_t5 };
                    let s = General6r::with_choices(&r, &[ch], RootMethod::Eig).unwrap();
                    let mut line = format!(
                        "  rev={reversed:5} start={start} t5={mult_t5:5} pre={:5}:",
                        s.forms[0].lhs_precomputed()
                    );
                    for (q, t) in &poses {
                        let tt = s.dh.base.inverse().mul(t).mul(&s.dh.tool.inverse());
                        let pen = s.forms[0].pencil(&tt);
                        let mut roots = Vec::new();
                        pen.roots_qz(1e-6, &mut roots);
                        struct Info { p_rank_ratio: f64, pencil_ratio: f64, n_real: usize }
                        let info = Info { p_rank_ratio: pen.p_rank_ratio, pencil_ratio: pen.regularity(), n_real: roots.len() };
                        let sols = s.solve(t, &IkSettings::default());
                        let has = sols.iter().any(|x| torus_distance(x, q) < 1e-8);
                        line += &format!(
                            " [rk {:.0e} pr {:.0e} re {} sol {} {}]",
                            info.p_rank_ratio,
                            info.pencil_ratio,
                            info.n_real,
                            sols.len(),
                            if has { "ok" } else { "MISS" }
                        );
                    }
                    println!("{line}");
                }
            }
        }
    }
}

fn r_dh(r: &Robot) -> DhChain {
    DhChain::from_robot(r).unwrap()
}

/// Round trip statistics of the chosen formulation, both root methods (diagnostic).
#[test]
#[ignore]
fn roundtrip_stats() {
    let n: usize = std::env::var("G6R_N").ok().and_then(|s| s.parse().ok()).unwrap_or(300);
    for name in ["crx10ial", "ur10", "jaco2n6", "jaco2s6"] {
        let r = bundled(name).unwrap();
        let t0 = std::time::Instant::now();
        let mut s = General6r::new(&r).unwrap();
        println!("{name}: calibration {:.1} ms, choices {:?}, eig dim {}", t0.elapsed().as_secs_f64() * 1e3, s.choices(), s.forms[0].eig_dim());
        for method in [RootMethod::Eig, RootMethod::Qz] {
            s.set_method(method);
            let mut rng = ChaCha8Rng::seed_from_u64(99);
            let mut miss = 0;
            let mut hist = [0usize; 17];
            let mut ncand = 0;
            let t0 = std::time::Instant::now();
            for _ in 0..n {
                let q = random_q(&r, &mut rng);
                let t = kinematics::fk(&r, &q);
                ncand += s.candidates(&t).len();
                let sols = s.solve(&t, &IkSettings::default());
                if !sols.iter().any(|x| torus_distance(x, &q) < 1e-8) {
                    miss += 1;
                }
                hist[sols.len().min(16)] += 1;
            }
            let dt = t0.elapsed().as_secs_f64() / n as f64;
            println!(
                "  {method:?}: miss {miss}/{n}, {:.1} us/pose (incl. candidates twice), {:.1} candidates/pose, hist {hist:?}",
                dt * 1e6,
                ncand as f64 / n as f64
            );
        }
    }
}

/// Timing of the phases (diagnostic; run in release for meaningful numbers).
#[test]
#[ignore]
fn timing_phases() {
    let r = bundled("crx10ial").unwrap();
    let reps = 20;
    let s = General6r::new(&r).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let n = 500 * reps;
    let poses: Vec<Frame> = (0..n / reps).map(|_| kinematics::fk(&r, &random_q(&r, &mut rng))).collect();
    let per = |t0: f64| (thread_cpu_seconds() - t0) / n as f64 * 1e6;
    let t0 = thread_cpu_seconds();
    for t in poses.iter().cycle().take(n) {
        std::hint::black_box(General6r::new(&r).unwrap());
        std::hint::black_box(t);
    }
    let t_new = per(t0);
    let f = &s.forms[0];
    let tts: Vec<Frame> = poses.iter().map(|t| s.dh.base.inverse().mul(t).mul(&s.dh.tool.inverse())).collect();
    let t0 = thread_cpu_seconds();
    for tt in tts.iter().cycle().take(n) {
        std::hint::black_box(f.pencil(tt));
    }
    let t_pencil = per(t0);
    let pens: Vec<_> = tts.iter().map(|tt| f.pencil(tt)).collect();
    let t0 = thread_cpu_seconds();
    let mut nr = 0;
    for p in pens.iter().cycle().take(n) {
        let mut roots = Vec::new();
        p.roots_eig(1e-4, &mut roots);
        nr += roots.len();
    }
    let t_eig = per(t0);
    let t0 = thread_cpu_seconds();
    for p in pens.iter().cycle().take(n) {
        let mut roots = Vec::new();
        p.roots_qz(1e-4, &mut roots);
    }
    let t_qz = per(t0);
    let t0 = thread_cpu_seconds();
    let mut nc = 0;
    for t in poses.iter().cycle().take(n) {
        nc += s.candidates(t).len();
    }
    let t_cand = per(t0);
    let t0 = thread_cpu_seconds();
    let mut ns = 0;
    for t in poses.iter().cycle().take(n) {
        ns += s.solve(t, &IkSettings::default()).len();
    }
    let t_solve = per(t0);
    let t0 = thread_cpu_seconds();
    for t in poses.iter().cycle().take(n) {
        std::hint::black_box(solve_general_6r(&r, t, &IkSettings::default()));
    }
    let t_api = per(t0);
    println!(
        "crx per pose (us): new {t_new:.1}, pencil {t_pencil:.1}, roots_eig {t_eig:.1} ({:.1} roots), roots_qz {t_qz:.1}, \
         candidates {t_cand:.1} ({:.1}), solve {t_solve:.1} ({:.2} solutions), solve_general_6r {t_api:.1}",
        nr as f64 / n as f64,
        nc as f64 / n as f64,
        ns as f64 / n as f64
    );
}

#[test]
#[ignore]
fn timing_linalg() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let n = 24;
    let m = nalgebra::SMatrix::<f64, 24, 24>::from_fn(|_, _| rng.random_range(-1.0..1.0));
    let t0 = std::time::Instant::now();
    let mut acc = 0.0;
    for _ in 0..200 {
        let ev = m.complex_eigenvalues();
        acc += ev[0].re;
    }
    println!("nalgebra complex_eigenvalues 24: {:.1} us ({acc})", t0.elapsed().as_secs_f64() / 200.0 * 1e6);
    let mf = faer::Mat::<f64>::from_fn(n, n, |i, j| m[(i, j)]);
    let t0 = std::time::Instant::now();
    for _ in 0..200 {
        let ev = mf.eigenvalues().unwrap();
        acc += ev[0].re;
    }
    println!("faer eigenvalues 24: {:.1} us ({acc})", t0.elapsed().as_secs_f64() / 200.0 * 1e6);
    let m12 = nalgebra::SMatrix::<f64, 12, 12>::from_fn(|_, _| rng.random_range(-1.0..1.0));
    let t0 = std::time::Instant::now();
    for k in 0..2000 {
        let mut mm = m12;
        mm[(0, 0)] += k as f64 * 1e-6;
        acc += mm.lu().determinant();
    }
    println!("nalgebra lu det 12: {:.3} us ({acc})", t0.elapsed().as_secs_f64() / 2000.0 * 1e6);
    let m16 = nalgebra::SMatrix::<f64, 16, 16>::from_fn(|_, _| rng.random_range(-1.0..1.0));
    let t0 = std::time::Instant::now();
    for _ in 0..200 {
        let ev = m16.complex_eigenvalues();
        acc += ev[0].re;
    }
    println!("nalgebra complex_eigenvalues 16: {:.1} us ({acc})", t0.elapsed().as_secs_f64() / 200.0 * 1e6);
}


/// CPU time (s) consumed by the calling thread (Linux /proc, 10 ms ticks): timings that do not
/// count time the thread waited for a core on a loaded machine.
pub fn thread_cpu_seconds() -> f64 {
    let st = std::fs::read_to_string("/proc/thread-self/stat").unwrap_or_default();
    let rest = st.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = rest.split_whitespace().collect();
    // fields after the command: state(0) ... utime(11) stime(12)
    let ut: f64 = f.get(11).and_then(|x| x.parse().ok()).unwrap_or(0.0);
    let stt: f64 = f.get(12).and_then(|x| x.parse().ok()).unwrap_or(0.0);
    (ut + stt) / 100.0
}

#[test]
#[ignore]
fn timing_eig_parts() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let n = 20000;
    let mut a0 = [[0.0f64; 24]; 24];
    for i in 0..12 {
        a0[i][12 + i] = 1.0;
        for j in 0..24 {
            a0[12 + i][j] = rng.random_range(-1.0..1.0);
        }
    }
    let t0 = thread_cpu_seconds();
    let mut acc = 0.0;
    for _ in 0..n {
        let mut a = a0;
        let (wr, _) = super::eig::eigenvalues(&mut a, 24).unwrap();
        acc += wr[0];
    }
    println!("hqr 24: {:.2} us ({acc})", (thread_cpu_seconds() - t0) / n as f64 * 1e6);
    let mut a1 = [[0.0f64; 16]; 16];
    for (i, row) in a1.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = a0[12 + (i % 12)][j];
        }
    }
    let t0 = thread_cpu_seconds();
    for _ in 0..n {
        let mut a = a1;
        let (wr, _) = super::eig::eigenvalues(&mut a, 16).unwrap();
        acc += wr[0];
    }
    println!("hqr 16: {:.2} us ({acc})", (thread_cpu_seconds() - t0) / n as f64 * 1e6);
    let m12 = nalgebra::SMatrix::<f64, 12, 12>::from_fn(|_, _| rng.random_range(-1.0..1.0));
    let t0 = thread_cpu_seconds();
    for k in 0..n {
        let mut mm = m12;
        mm[(0, 0)] += k as f64 * 1e-9;
        let lu = mm.lu();
        acc += lu.solve(&nalgebra::SVector::<f64, 12>::repeat(1.0)).unwrap()[0];
    }
    println!("lu12 + solve: {:.3} us ({acc})", (thread_cpu_seconds() - t0) / n as f64 * 1e6);
    let t0 = thread_cpu_seconds();
    for k in 0..n {
        let mut mm = m12;
        mm[(0, 0)] += k as f64 * 1e-9;
        let lu = mm.lu();
        acc += lu.solve(&m12).unwrap()[0];
    }
    println!("lu12 + solve 12 rhs: {:.3} us ({acc})", (thread_cpu_seconds() - t0) / n as f64 * 1e6);
    let r = bundled("crx10ial").unwrap();
    let q = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6];
    let t0 = thread_cpu_seconds();
    for k in 0..n {
        let mut qq = q;
        qq[0] += k as f64 * 1e-9;
        acc += kinematics::jacobian(&r, &qq)[(0, 0)];
    }
    println!("fk+jacobian: {:.3} us ({acc})", (thread_cpu_seconds() - t0) / n as f64 * 1e6);
    let t0 = thread_cpu_seconds();
    for k in 0..n {
        let mut qq = q;
        qq[0] += k as f64 * 1e-9;
        acc += kinematics::jacobian(&r, &qq).svd(false, true).singular_values[0];
    }
    println!("fk+jacobian+svd6: {:.3} us ({acc})", (thread_cpu_seconds() - t0) / n as f64 * 1e6);
}
