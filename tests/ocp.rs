//! The time-optimal OCP: transcription derivatives, solves on the 3R robots, the lower bound
//! from the jerk-limited 1-DOF profile, tunnelling, infeasibility.

use cuspidal::ocp::{self, Connection, Family, OcpSettings, OcpStatus};
use cuspidal::robot;
use rand::{Rng, SeedableRng};

/// Central finite differences of every constraint row and of the objective gradient against the
/// analytic Jacobian (every block: dynamics, torque, singularity at nodes and interior points),
/// at a random perturbation of the initial guess. Tolerance: `1e-5 * max(1, |J|)` with step
/// `1e-6` (scaled by the variable scale), seed 7.
fn check_jacobian(name: &str, q0: &[f64], qt: &[f64], m_int: usize) {
    let r = robot::load(name).unwrap();
    let s = OcpSettings { nodes: 6, interior_points: m_int, ..OcpSettings::default() };
    let (p, mut z) = ocp::build(&r, q0, qt, None, &s);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let scale = p.var_scale();
    for (i, zi) in z.iter_mut().enumerate() {
        *zi += 0.05 * scale[i] * rng.random_range(-1.0..1.0);
    }
    let e = p.eval(&z);
    let pat = p.jac_pattern(&z);
    let nv = p.nv();
    let m = p.m_nl();
    let mut dense = vec![0.0; m * nv];
    for (t, &(row, col)) in pat.iter().enumerate() {
        dense[row * nv + col] += e.jac[t];
    }
    let mut worst = [0.0f64; 3];
    for col in 0..nv {
        let d = 1e-6 * scale[col];
        let mut zp = z.clone();
        zp[col] += d;
        let (fp, cp) = p.constraints(&zp);
        zp[col] -= 2.0 * d;
        let (fm, cm) = p.constraints(&zp);
        let g = (fp - fm) / (2.0 * d);
        assert!(
            (g - e.grad[col]).abs() <= 1e-6 * g.abs().max(1.0),
            "{name}: grad[{col}] fd {g} vs {}",
            e.grad[col]
        );
        for row in 0..m {
            let fd = (cp[row] - cm[row]) / (2.0 * d);
            let an = dense[row * nv + col];
            let err = (fd - an).abs() / an.abs().max(1.0);
            let fam = p.row_family(row) as usize;
            worst[fam] = worst[fam].max(err);
            assert!(err <= 1e-5, "{name}: row {row} ({:?}) col {col}: fd {fd} vs {an}", p.row_location(row));
        }
    }
    // every family was exercised
    assert!(p.m_dyn() > 0 && p.m_tau() > 0 && p.m_sing() > (p.nint - 1) * usize::from(m_int > 0));
    eprintln!("{name}: worst relative Jacobian error per family (dyn, tau, sing) = {worst:?}");
}

#[test]
fn jacobians_match_finite_differences() {
    check_jacobian("orth3r", &[0.0, -1.0, 1.0], &[0.5, -0.8, 1.3], 3);
    check_jacobian("nonorth3r", &[0.0, -1.0, 1.0], &[0.5, -0.8, 1.3], 2);
    check_jacobian("crx10ial", &[0.1, 0.2, -0.3, 0.4, 0.5, 0.6], &[0.3, 0.0, -0.5, 0.6, 0.8, 0.2], 1);
}

/// Independent closed form of the time-optimal rest-to-rest duration of one joint moving `d`
/// (rad) under velocity, acceleration and jerk limits (the 7-phase jerk-limited profile).
fn rest_to_rest_time(d: f64, v: f64, a: f64, j: f64) -> f64 {
    let d = d.abs();
    if d == 0.0 {
        return 0.0;
    }
    let pure_jerk = 4.0 * (d / (2.0 * j)).cbrt();
    if v * j >= a * a {
        let d_full = v * (v / a + a / j);
        if d >= d_full {
            return d / v + v / a + a / j;
        }
        if d >= 2.0 * a * a * a / (j * j) {
            let vp = 0.5 * a * (-a / j + (a * a / (j * j) + 4.0 * d / a).sqrt());
            return 2.0 * (vp / a + a / j);
        }
        pure_jerk
    } else {
        let d_full = 2.0 * v * (v / j).sqrt();
        if d >= d_full {
            return d / v + 2.0 * (v / j).sqrt();
        }
        pure_jerk
    }
}

/// The lower bound `max_i T_i(|qT_i - q0_i|)` of the joints' own time-optimal motions.
fn lower_bound(r: &robot::Robot, q0: &[f64], qt: &[f64]) -> f64 {
    r.joints
        .iter()
        .enumerate()
        .map(|(i, jt)| {
            let l = &jt.limits;
            rest_to_rest_time(qt[i] - q0[i], l.qd_max, l.qdd_max, l.jerk_max)
        })
        .fold(0.0, f64::max)
}

#[test]
fn closed_form_rest_to_rest_agrees_with_the_guess_profile() {
    // the guess module's bisection profile against the closed form above (three regimes)
    for &(d, v, a, j) in
        &[(3.0, 2.0, 10.0, 100.0), (0.3, 2.0, 10.0, 100.0), (0.01, 2.0, 10.0, 100.0), (1.0, 0.5, 10.0, 30.0)]
    {
        let t = ocp::guess::rest_to_rest(d, v, a, j).duration();
        assert!((t - rest_to_rest_time(d, v, a, j)).abs() < 1e-9, "{d} {v} {a} {j}: {t}");
    }
}

/// A pair inside one aspect solves `optimal`, passes the dense verification, and its `T`
/// respects the per-joint lower bound (minus 0.5 %: the velocity bound is imposed at the nodes
/// only and the cubic may exceed it between nodes by about `jerk_max h^2 / 8`, which can make
/// the discrete optimum marginally faster than the continuous bound).
fn solves_within_aspect(name: &str, q0: &[f64], qt: &[f64]) -> f64 {
    let r = robot::load(name).unwrap();
    let s = OcpSettings::default();
    let res = ocp::solve_pair(&r, q0, qt, Connection::Straight, &s).unwrap();
    let ver = res.verification.clone().unwrap();
    assert_eq!(res.status, OcpStatus::Optimal, "{name}: {res:#?}");
    assert!(ver.passed && ver.sign_kept && ver.min_mu >= 0.9 * s.eps, "{ver:?}");
    assert!(ver.terminal < 1e-6, "{ver:?}");
    let t = res.t.unwrap();
    let lb = lower_bound(&r, q0, qt);
    assert!(t >= lb * (1.0 - 0.005), "{name}: T = {t} below the lower bound {lb}");
    assert!(t <= res.t_guess.unwrap() + 1e-9, "{name}: T = {t} worse than the guess");
    eprintln!("{name}: T = {t:.6} s, bound {lb:.6} s, {} QPs, {:.0} ms", res.iterations, res.solve_ms);
    t
}

#[test]
fn orth3r_pair_in_one_aspect_is_optimal_and_verified() {
    solves_within_aspect("orth3r", &[0.0, -1.0, 1.0], &[0.5, -0.8, 1.3]);
}

#[test]
fn nonorth3r_pair_in_one_aspect_is_optimal_and_verified() {
    solves_within_aspect("nonorth3r", &[0.0, -1.0, 1.0], &[0.5, -0.8, 1.3]);
}

/// The cheaper QP linear algebra of the defaults (no iterative refinement, static
/// regularisation 1e-10) reaches the same optimum as clarabel's own defaults (10 refinement
/// steps, regularisation 1e-8): both optimal and verified, `T` equal to 1e-6 relative.
#[test]
fn unrefined_qp_solves_reach_the_refined_optimum() {
    let r = robot::load("nonorth3r").unwrap();
    let (q0, qt) = ([0.0, -1.0, 1.0], [0.5, -0.8, 1.3]);
    let fast = OcpSettings { nodes: 30, ..OcpSettings::default() };
    assert_eq!((fast.qp_refine_max_iter, fast.qp_static_reg), (0, 1e-10));
    let refined = OcpSettings { qp_refine_max_iter: 10, qp_static_reg: 1e-8, ..fast.clone() };
    let mut ts = Vec::new();
    for s in [&fast, &refined] {
        let res = ocp::solve_pair(&r, &q0, &qt, Connection::Straight, s).unwrap();
        assert_eq!(res.status, OcpStatus::Optimal, "{res:#?}");
        assert!(res.verification.as_ref().unwrap().passed, "{res:#?}");
        ts.push(res.t.unwrap());
    }
    assert!((ts[0] - ts[1]).abs() <= 1e-6 * ts[1], "T {} (defaults) vs {} (refined)", ts[0], ts[1]);
}

/// A long 3R motion on a coarse grid (N = 10): the node-only velocity and torque bounds let the
/// solution exceed the limits between the nodes, so without retries it is
/// `verification_failed`; with the default retries (tightened node bounds, re-solved from the
/// solution) it is `optimal`, no faster than the failing one, and an independent re-check at
/// 100 samples per interval (torques recomputed by RNEA from the sampled states) stays within
/// the verification tolerance of every limit.
#[test]
fn verification_retry_keeps_the_limits_between_nodes() {
    let r = robot::load("nonorth3r").unwrap();
    let (q0, qt) = ([0.0, -1.0, 1.0], [2.5, -2.5, 2.0]);
    let s = OcpSettings { nodes: 10, ..OcpSettings::default() };
    let s0 = OcpSettings { verify_retries: 0, ..s.clone() };
    let failing = ocp::solve_pair(&r, &q0, &qt, Connection::Straight, &s0).unwrap();
    assert_eq!(failing.status, OcpStatus::VerificationFailed, "{failing:#?}");
    let failed = &failing.verification.as_ref().unwrap().failed;
    assert!(failed.iter().all(|f| f == "qd" || f == "torque"), "{failed:?}");
    let res = ocp::solve_pair(&r, &q0, &qt, Connection::Straight, &s).unwrap();
    assert_eq!(res.status, OcpStatus::Optimal, "{res:#?}");
    assert!(res.verify_retries >= 1 && res.verification.as_ref().unwrap().passed);
    assert!(res.t.unwrap() >= failing.t.unwrap() - 1e-9, "{:?} < {:?}", res.t, failing.t);
    let tol = 1.0 + s.verify_tol_rel;
    for sm in res.trajectory.as_ref().unwrap().resample(&r, 100) {
        let tau = cuspidal::dynamics::inverse_dynamics(&r, &sm.q, &sm.qd, &sm.qdd);
        for (i, j) in r.joints.iter().enumerate() {
            assert!(sm.qd[i].abs() <= j.limits.qd_max * tol, "qd[{i}] = {} at t = {}", sm.qd[i], sm.t);
            assert!(tau[i].abs() <= j.limits.tau_max * tol, "tau[{i}] = {} at t = {}", tau[i], sm.t);
        }
    }
}

/// The det J branch of the back-off: with one interior point per interval and
/// `verify_tol_eps = 0.05`, the tunnelling pair dips to `mu ~ 0.914 eps` between the
/// constrained points (`verification_failed` without retries, singularity among the failed
/// families); the rounds raise the constrained points' bound by the deficit and the result is
/// `optimal`, with `s det(D J) >= 0.95 eps` recomputed independently from the configurations at
/// 100 samples per interval.
#[test]
fn verification_retry_adds_interior_det_points() {
    let r = robot::load("nonorth3r").unwrap();
    let q0 = [-1.6481516167031254, -0.5827533630252137, 2.936185875684651];
    let qt = [-0.8898017823062614, -1.1202950045530264, 2.072198176262118];
    let s = OcpSettings { interior_points: 1, verify_tol_eps: 0.05, ..OcpSettings::default() };
    let s0 = OcpSettings { verify_retries: 0, ..s.clone() };
    let failing = ocp::solve_pair(&r, &q0, &qt, Connection::Straight, &s0).unwrap();
    assert_eq!(failing.status, OcpStatus::VerificationFailed, "{failing:#?}");
    assert!(failing.verification.as_ref().unwrap().failed.contains(&"singularity".to_string()));
    let res = ocp::solve_pair(&r, &q0, &qt, Connection::Straight, &s).unwrap();
    assert_eq!(res.status, OcpStatus::Optimal, "{res:#?}");
    assert!(res.verify_retries >= 1);
    let sign = cuspidal::kinematics::scaled_det(&r, &q0).signum();
    for sm in res.trajectory.as_ref().unwrap().resample(&r, 100) {
        let d = sign * cuspidal::kinematics::scaled_det(&r, &sm.q);
        assert!(d >= 0.95 * s.eps, "s det = {d} at t = {}", sm.t);
    }
}

#[test]
fn the_aspect_path_seed_is_accepted() {
    // a polyline seed through a detour point: still optimal and verified
    let r = robot::load("orth3r").unwrap();
    let (q0, qt) = ([0.0, -1.0, 1.0], [0.5, -0.8, 1.3]);
    let path = vec![q0.to_vec(), vec![0.3, -1.0, 1.2], qt.to_vec()];
    let res = ocp::solve_pair(&r, &q0, &qt, Connection::Path(&path), &OcpSettings::default()).unwrap();
    assert_eq!(res.status, OcpStatus::Optimal, "{res:#?}");
    let nc = ocp::solve_pair(&r, &q0, &qt, Connection::NotConnected, &OcpSettings::default()).unwrap();
    assert_eq!(nc.status, OcpStatus::NotConnected);
    assert_eq!(nc.iterations, 0);
}

/// Tunnelling between nodes on the non-orthogonal 3R at N = 50 from a straight-line start:
/// with node-only singularity constraints (0 interior points, the paper's transcription) the
/// SQP converges, but between nodes `mu` falls below `eps` (to about 6.6e-4 for eps = 1e-3):
/// the verification catches it and, without back-off rounds, the status is
/// `verification_failed`. With the default back-off rounds the node bound is raised by the
/// measured deficit until the dense check passes (`optimal`, `T >= T_transcription`). With 3
/// interior points the same pair is `optimal` and verified. (This pair dips below `eps` between
/// nodes without changing sign; the verification treats a sign change the same way, and a sign
/// change is not retried without interior points.)
#[test]
fn node_only_constraints_tunnel_and_verification_catches_it() {
    let r = robot::load("nonorth3r").unwrap();
    let q0 = [-1.6481516167031254, -0.5827533630252137, 2.936185875684651];
    let qt = [-0.8898017823062614, -1.1202950045530264, 2.072198176262118];
    let backed_off = OcpSettings { interior_points: 0, ..OcpSettings::default() };
    let c = ocp::solve_pair(&r, &q0, &qt, Connection::Straight, &backed_off).unwrap();
    assert_eq!(c.status, OcpStatus::Optimal, "{c:#?}");
    assert!(c.tightening_rounds >= 1 && c.t.unwrap() >= c.t_transcription.unwrap());
    let vc = c.verification.clone().unwrap();
    assert!(vc.min_signed_det >= (1.0 - 1e-6) * backed_off.eps, "{vc:?}");
    let node_only = OcpSettings { verify_retries: 0, ..backed_off };
    let a = ocp::solve_pair(&r, &q0, &qt, Connection::Straight, &node_only).unwrap();
    let va = a.verification.clone().unwrap();
    assert_eq!(a.status, OcpStatus::VerificationFailed, "{a:#?}");
    assert!(va.failed.contains(&"singularity".to_string()) && va.min_mu < 0.9 * node_only.eps, "{va:?}");
    // the node values themselves satisfy the constraint: it is the interval that fails
    assert!(a.max_violation.unwrap() <= node_only.tol_feas);
    let b = ocp::solve_pair(&r, &q0, &qt, Connection::Straight, &OcpSettings::default()).unwrap();
    let vb = b.verification.clone().unwrap();
    assert_eq!(b.status, OcpStatus::Optimal, "{b:#?}");
    assert!(vb.passed && vb.sign_kept && vb.min_mu >= 0.9 * 1e-3, "{vb:?}");
    eprintln!("tunnelling: node-only min mu {:.3e}, with interior points {:.3e}", va.min_mu, vb.min_mu);
}

#[test]
fn eps_above_the_boundary_manipulability_is_infeasible_without_solving() {
    let r = robot::load("orth3r").unwrap();
    let s = OcpSettings { eps: 5.0, ..OcpSettings::default() };
    let res = ocp::solve_pair(&r, &[0.0, -1.0, 1.0], &[0.5, -0.8, 1.3], Connection::Straight, &s).unwrap();
    assert_eq!(res.status, OcpStatus::Infeasible);
    assert_eq!(res.iterations, 0);
    assert!(res.boundary.iter().any(|b| b.family == Family::Singularity && b.node == 0));
    // a goal with the other sign of det J cannot be reached singularity-free either
    let other_goal = [0.0, -1.0, -1.0];
    assert!(cuspidal::kinematics::scaled_det(&r, &other_goal) < 0.0);
    let other =
        ocp::solve_pair(&r, &[0.0, -1.0, 1.0], &other_goal, Connection::Straight, &OcpSettings::default())
            .unwrap();
    assert_eq!(other.status, OcpStatus::Infeasible);
    // found before the boundary check: the det J signs differ (issue 14 item 6)
    assert!(
        matches!(other.reason, Some(ocp::Infeasibility::OppositeDetSigns { det_q0, det_qt }) if det_q0 > 0.0 && det_qt < 0.0),
        "{:?}",
        other.reason
    );
    assert_eq!(other.iterations, 0);
}

#[test]
fn time_limit_below_the_bound_is_infeasible_naming_the_dynamics() {
    // h_max = 8 ms gives T <= 0.4 s, below the jerk-limited bound of this displacement
    let r = robot::load("orth3r").unwrap();
    let (q0, qt) = ([0.0, -1.0, 1.0], [0.5, -0.8, 1.3]);
    assert!(lower_bound(&r, &q0, &qt) > 0.4);
    let s = OcpSettings { h_max: 0.008, ..OcpSettings::default() };
    let res = ocp::solve_pair(&r, &q0, &qt, Connection::Straight, &s).unwrap();
    assert_eq!(res.status, OcpStatus::Infeasible, "{res:#?}");
    assert!(
        res.violated.iter().any(|v| v.family == Family::Dynamics && !v.nodes.is_empty()),
        "{:?}",
        res.violated
    );
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let r = robot::load("orth3r").unwrap();
    let s = OcpSettings::default();
    assert!(ocp::solve_pair(&r, &[0.0, 1.0], &[0.0, 1.0, 1.0], Connection::Straight, &s).is_err());
    assert!(ocp::solve_pair(&r, &[0.0, f64::NAN, 1.0], &[0.0, 1.0, 1.0], Connection::Straight, &s).is_err());
    assert!(ocp::solve_pair(&r, &[0.0, 7.0, 1.0], &[0.0, 1.0, 1.0], Connection::Straight, &s).is_err());
    let bad = OcpSettings { verify_substeps: 3, ..OcpSettings::default() };
    assert!(ocp::solve_pair(&r, &[0.0, -1.0, 1.0], &[0.5, -0.8, 1.3], Connection::Straight, &bad).is_err());
}

#[test]
fn hessian_is_positive_semidefinite() {
    // with random multipliers (seed 11) the assembled QP Hessian has no eigenvalue below
    // -1e-9 * its largest
    let r = robot::load("nonorth3r").unwrap();
    let s = OcpSettings { nodes: 5, ..OcpSettings::default() };
    let (p, z) = ocp::build(&r, &[0.0, -1.0, 1.0], &[0.5, -0.8, 1.3], None, &s);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let y: Vec<f64> = (0..p.m_nl()).map(|_| rng.random_range(-5.0..5.0)).collect();
    let scale = p.var_scale();
    let vals = p.hessian_values(&z, &y, 0.0, true, &scale);
    let nv = p.nv();
    let mut h = nalgebra::DMatrix::<f64>::zeros(nv, nv);
    for (&(a, b), v) in p.hess_pattern().iter().zip(&vals) {
        h[(a, b)] += v;
        if a != b {
            h[(b, a)] += v;
        }
    }
    let eig = nalgebra::SymmetricEigen::new(h).eigenvalues;
    let top = eig.iter().copied().fold(0.0, f64::max);
    let low = eig.iter().copied().fold(f64::INFINITY, f64::min);
    assert!(low >= -1e-9 * top.max(1.0), "min eigenvalue {low}, max {top}");
}

#[test]
fn plan_pairs_picks_the_fastest_optimal_pair() {
    // two pairs without a map: one solvable, one whose goal has the other sign of det J
    // (infeasible at the boundary, never solved); the winner is the optimal one
    let r = robot::load("orth3r").unwrap();
    let bad_goal = [0.0, -1.0, -1.0];
    assert!(cuspidal::kinematics::scaled_det(&r, &bad_goal) < 0.0);
    let pairs = vec![(vec![0.0, -1.0, 1.0], bad_goal.to_vec()), (vec![0.0, -1.0, 1.0], vec![0.5, -0.8, 1.3])];
    let rep =
        cuspidal::plan::plan_pairs(&r, &pairs, None, &Default::default(), &OcpSettings::default()).unwrap();
    assert_eq!(rep.pairs[0].result.status, OcpStatus::Infeasible);
    assert_eq!(rep.pairs[1].result.status, OcpStatus::Optimal);
    assert_eq!(rep.best, Some(1));
}

/// Problem 2 on the non-orthogonal 3R with the aspect map (grid 256): pairs in other components
/// are `not_connected`, at least one assembly-mode change is optimal and verified. Slow in
/// debug builds (several OCPs): `cargo test --release -- --ignored amc`.
#[test]
#[ignore]
fn amc_on_nonorth3r_with_the_aspect_map() {
    let r = robot::load("nonorth3r").unwrap();
    let map = cuspidal::aspects::build(
        &r,
        &cuspidal::aspects::AspectSettings { resolution: vec![256], ..Default::default() },
    )
    .unwrap();
    let rep = cuspidal::plan::amc(
        &r,
        &[0.0, 0.5, 2.0],
        Some(map.as_map()),
        &Default::default(),
        &OcpSettings::default(),
    )
    .unwrap();
    assert!(rep.pairs.iter().any(|p| p.result.status == OcpStatus::NotConnected));
    let b = rep.best.expect("an assembly-mode change");
    assert!(rep.pairs[b].result.verification.as_ref().unwrap().passed);
}

/// A common 2 pi shift of a pair is the same OCP: the planner solves one and shifts its result
/// (identical T, the copy's trajectory starts at its own q0), the duration lower bound is below
/// T, and with `prune` a pair whose bound exceeds the best time is skipped (reported `pruned`).
#[test]
fn plan_reuses_2pi_copies_and_prunes_by_the_lower_bound() {
    use cuspidal::plan::{plan_pairs_with, PlanOptions};
    let r = robot::load("nonorth3r").unwrap();
    let tau = std::f64::consts::TAU;
    let (a, b) = (vec![0.3, -1.0, 1.0], vec![0.8, -0.8, 1.3]);
    let shift = |q: &[f64]| vec![q[0] - tau, q[1], q[2]];
    // a third pair with a long joint-1 motion: its lower bound exceeds the first pair's T
    let far = vec![0.3 + 5.0, -1.0, 1.0];
    let pairs = vec![(a.clone(), b.clone()), (shift(&a), shift(&b)), (far, a.clone())];
    let opts = PlanOptions { prune: true, ..Default::default() };
    // one worker: the pairs run in lower-bound order, so pair 0 is done before pair 2 is asked
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let rep = pool
        .install(|| plan_pairs_with(&r, &pairs, None, &Default::default(), &OcpSettings::default(), &opts))
        .unwrap();
    let (p0, p1, p2) = (&rep.pairs[0], &rep.pairs[1], &rep.pairs[2]);
    assert_eq!(p0.result.status, OcpStatus::Optimal);
    assert_eq!(p1.copy_of, Some(0));
    assert_eq!(p1.result.status, OcpStatus::Optimal);
    assert_eq!(p1.result.t, p0.result.t);
    let tr = p1.result.trajectory.as_ref().unwrap();
    assert!((tr.q0[0] - (0.3 - tau)).abs() < 1e-12);
    assert!(p0.lower_bound <= p0.result.t.unwrap() + 1e-9);
    assert!(p2.lower_bound > p0.result.t.unwrap());
    assert_eq!(p2.result.status, OcpStatus::Pruned);
    assert_eq!(rep.solved, 1);
}

/// Issue 14 item 6: a pair whose det J signs differ is infeasible before any solve, with both
/// values and a plain-language reason (it was `boundary Singularity at node 50 (joint None)`).
#[test]
fn opposite_det_signs_are_infeasible_before_any_solve() {
    let r = robot::load("nonorth3r").unwrap();
    let (q0, qt) = ([0.62753, 1.01262, 2.60279], [2.935, 2.483, 0.668]);
    let (d0, dt) = (cuspidal::kinematics::det_j(&r, &q0), cuspidal::kinematics::det_j(&r, &qt));
    assert!(d0 * dt < 0.0, "fixture: {d0} {dt}");
    let res = ocp::solve_pair(&r, &q0, &qt, Connection::Straight, &OcpSettings::default()).unwrap();
    assert_eq!(res.status, OcpStatus::Infeasible);
    assert_eq!(res.iterations, 0);
    assert!(res.trajectory.is_none());
    assert_eq!(res.reason, Some(ocp::Infeasibility::OppositeDetSigns { det_q0: d0, det_qt: dt }));
    let text = res.reason.as_ref().unwrap().to_string();
    assert!(text.contains("opposite det J signs") && text.contains("no singularity-free motion"), "{text}");
    assert!(text.contains(&format!("{d0:.4e}")) && text.contains(&format!("{dt:.4e}")), "{text}");
    assert_eq!(ocp::pair_infeasibility(&r, &q0, &qt).unwrap(), res.reason);
    // the JSON report carries it typed
    let v = serde_json::to_value(&res).unwrap();
    assert_eq!(v["reason"]["kind"], "opposite_det_signs");
    // same signs: no reason
    assert_eq!(ocp::pair_infeasibility(&r, &q0, &q0).unwrap(), None);
    assert!(matches!(ocp::pair_infeasibility(&r, &q0[..2], &qt), Err(ocp::OcpError::Size { .. })));
}

/// Every violation prints in plain language (Display), the joint named 1-based, no `None`.
#[test]
fn violations_display_in_plain_language() {
    let b = ocp::BoundaryViolation {
        family: Family::Singularity,
        node: 50,
        joint: None,
        amount: 0.1502,
        pair: None,
    };
    assert_eq!(b.to_string(), "at qT (node 50): s det(D J) is below eps by 1.502e-1");
    let t =
        ocp::BoundaryViolation { family: Family::Torque, node: 0, joint: Some(1), amount: 3.1, pair: None };
    assert_eq!(
        t.to_string(),
        "at q0 (node 0): the torque of joint 2 at rest exceeds its limit by 3.100e0 N m"
    );
    let c = ocp::BoundaryViolation {
        family: Family::Collision,
        node: 0,
        joint: None,
        amount: 0.002,
        pair: Some("link 1 capsule 0 / obstacle `ball`".into()),
    };
    assert!(c.to_string().contains("link 1 capsule 0 / obstacle `ball` is closer"), "{c}");
    let v = ocp::Violated {
        family: Family::Torque,
        max_violation: 0.012,
        rows: 3,
        nodes: vec![4, 5, 6],
        pairs: vec![],
    };
    assert_eq!(v.to_string(), "torque limit: 3 rows violated (max 1.200e-2) at nodes/intervals [4, 5, 6]");
    for s in [b.to_string(), t.to_string(), c.to_string(), v.to_string()] {
        assert!(!s.contains("None") && !s.contains("Some(") && !s.contains("Singularity"), "{s}");
    }
}

/// Issue 15 item 12: `nodes` and the verification samples have upper limits, checked by the
/// settings validation with the estimate and the flag (`--nodes 100000000` allocated first).
#[test]
fn ocp_sizes_have_upper_limits() {
    let s = OcpSettings { nodes: 100_000_000, ..OcpSettings::default() };
    let e = s.validate().unwrap_err();
    assert!(matches!(e, ocp::SettingsError::TooLarge { field: "nodes", .. }), "{e}");
    assert!(e.to_string().contains("--nodes"), "{e}");
    OcpSettings { nodes: ocp::MAX_NODES, ..OcpSettings::default() }.validate().unwrap();
    let s = OcpSettings { verify_substeps: 10_000_000, ..OcpSettings::default() };
    assert!(matches!(s.validate(), Err(ocp::SettingsError::TooLarge { field: "verify_substeps", .. })));
    let t0 = std::time::Instant::now();
    let (code, _, err) = crate::common::run_cli(&[
        "plan",
        "pair",
        "orth3r",
        "--q0",
        "0,-1,1",
        "--qT",
        "0.5,-0.8,1.3",
        "--nodes",
        "100000000",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("nodes") && err.contains("2000"), "{err}");
    assert!(t0.elapsed().as_secs_f64() < 10.0);
}

/// The largest relative excess of every bound along `traj`, re-integrated independently of the
/// library's verification: the piecewise-constant jerk integrated exactly (cubic) from
/// `[q0, 0, 0]` at `substeps` points per interval in this test's own loop; torques by the
/// library's RNEA, `s det(D J)` by its kinematics. Returns `[q (rad), qd, qdd, jerk, torque,
/// eps]` (dimensionless but `q`; eps: `1 - min s det(D J) / eps`), each clipped at 0.
fn independent_excess(r: &robot::Robot, traj: &ocp::Trajectory, eps: f64, substeps: usize) -> [f64; 6] {
    let n = r.dof();
    let (mut q, mut qd, mut qdd) = (traj.q0.clone(), vec![0.0; n], vec![0.0; n]);
    let sign = cuspidal::kinematics::scaled_det(r, &q).signum();
    let mut worst = [0.0f64; 6];
    let check = |q: &[f64], qd: &[f64], qdd: &[f64], u: &[f64], w: &mut [f64; 6]| {
        let tau = cuspidal::dynamics::inverse_dynamics(r, q, qd, qdd);
        for (i, j) in r.joints.iter().enumerate() {
            let l = &j.limits;
            if !l.continuous {
                w[0] = w[0].max(l.q_min - q[i]).max(q[i] - l.q_max);
            }
            w[1] = w[1].max(qd[i].abs() / l.qd_max - 1.0);
            w[2] = w[2].max(qdd[i].abs() / l.qdd_max - 1.0);
            w[3] = w[3].max(u[i].abs() / l.jerk_max - 1.0);
            w[4] = w[4].max(tau[i].abs() / l.tau_max - 1.0);
        }
        w[5] = w[5].max(1.0 - sign * cuspidal::kinematics::scaled_det(r, q) / eps);
    };
    for u in &traj.jerk {
        for k in 0..substeps {
            let t = traj.h * k as f64 / substeps as f64;
            let qs: Vec<f64> =
                (0..n).map(|i| q[i] + qd[i] * t + qdd[i] * t * t / 2.0 + u[i] * t * t * t / 6.0).collect();
            let vs: Vec<f64> = (0..n).map(|i| qd[i] + qdd[i] * t + u[i] * t * t / 2.0).collect();
            let as_: Vec<f64> = (0..n).map(|i| qdd[i] + u[i] * t).collect();
            check(&qs, &vs, &as_, u, &mut worst);
        }
        let h = traj.h;
        for i in 0..n {
            q[i] += qd[i] * h + qdd[i] * h * h / 2.0 + u[i] * h * h * h / 6.0;
            qd[i] += qdd[i] * h + u[i] * h * h / 2.0;
            qdd[i] += u[i] * h;
        }
    }
    let last = traj.jerk.last().unwrap().clone();
    check(&q, &qd, &qdd, &last, &mut worst);
    worst.map(|w| w.max(0.0))
}

/// Assert that `res` is `optimal` under the default strict verification and that the
/// independent re-integration at 4x the verification density finds no excess above 1e-6
/// relative (1e-6 rad on the joint limits) on q, qd, qdd, jerk, torque and eps; `T` is at
/// least the untightened optimum `T_transcription`.
fn assert_strictly_verified(what: &str, r: &robot::Robot, res: &ocp::OcpResult, s: &OcpSettings) {
    assert_eq!(res.status, OcpStatus::Optimal, "{what}: {res:#?}");
    assert_eq!(
        (s.verify_tol_rel, s.verify_tol_eps, s.verify_tol_q, s.verify_substeps),
        (1e-6, 1e-6, 1e-6, 40)
    );
    let (t, t0) = (res.t.unwrap(), res.t_transcription.unwrap());
    assert!(t >= t0 - 1e-9 * t0, "{what}: T = {t} below T_transcription = {t0}");
    assert_eq!(res.tightening_rounds, res.verify_retries);
    if res.tightening_rounds == 0 {
        assert_eq!(t, t0, "{what}");
    }
    let w = independent_excess(r, res.trajectory.as_ref().unwrap(), s.eps, 4 * s.verify_substeps);
    let names = ["q", "qd", "qdd", "jerk", "torque", "eps"];
    for (name, e) in names.iter().zip(w) {
        assert!(e <= 1e-6, "{what}: {name} exceeds its bound by {e:e} (relative) at 160 substeps");
    }
    eprintln!(
        "{what}: T = {t:.6} s, T_transcription = {t0:.6} s, {} rounds, excess {w:?}",
        res.tightening_rounds
    );
}

/// Issue 16.3: "optimal" means verified at the documented bounds. The nonorth3r pair
/// (the untightened optimum 3.156622 s fails on qd between the nodes) ends `optimal` after
/// back-off rounds; with `verify_retries = 0` it is `verification_failed` naming qd as the worst
/// violation; the verified trajectory re-integrated independently at 160 substeps stays within
/// 1e-6 of every bound.
#[test]
fn strict_verification_3r_pair_holds_at_4x_density() {
    let r = robot::load("nonorth3r").unwrap();
    let (q0, qt) = ([4.027554, -1.775846, -2.139243], [-1.892615, -3.943174, -3.783345]);
    let s = OcpSettings::default();
    let res = ocp::solve_pair(&r, &q0, &qt, Connection::Straight, &s).unwrap();
    assert_strictly_verified("nonorth3r pair", &r, &res, &s);
    assert!(res.tightening_rounds >= 1);
    assert!((res.t_transcription.unwrap() - 3.156622).abs() < 1e-5, "{:?}", res.t_transcription);
    let s0 = OcpSettings { verify_retries: 0, ..s.clone() };
    let untight = ocp::solve_pair(&r, &q0, &qt, Connection::Straight, &s0).unwrap();
    assert_eq!(untight.status, OcpStatus::VerificationFailed);
    let v = untight.verification.unwrap();
    assert_eq!(v.worst.as_deref(), Some("qd"), "{v:?}");
    assert!(v.worst_rel > 1e-6);
    assert_eq!(untight.t, untight.t_transcription);
}

/// The paper's nonorth3r assembly-mode change (`plan amc nonorth3r --q0 0.62753,1.01262,2.60279`,
/// aspect map at 256): every `optimal` pair, the best included, holds at 4x density.
#[test]
fn strict_verification_amc_nonorth3r_holds_at_4x_density() {
    let r = robot::load("nonorth3r").unwrap();
    let s = OcpSettings::default();
    let map = cuspidal::aspects::build(
        &r,
        &cuspidal::aspects::AspectSettings { eps: s.eps, resolution: vec![256], ..Default::default() },
    )
    .unwrap();
    let q0 = [0.62753, 1.01262, 2.60279];
    let rep = cuspidal::plan::amc(&r, &q0, Some(map.as_map()), &Default::default(), &s).unwrap();
    let b = rep.best.expect("an assembly-mode change");
    for (k, p) in rep.pairs.iter().enumerate() {
        if p.result.status == OcpStatus::Optimal && p.copy_of.is_none() {
            assert_strictly_verified(&format!("amc pair {k}"), &r, &p.result, &s);
        }
    }
    assert_eq!(rep.pairs[b].result.status, OcpStatus::Optimal);
}

/// A CRX-10iA/L pair inside one aspect holds at 4x density too.
#[test]
fn strict_verification_crx_pair_holds_at_4x_density() {
    let r = robot::load("crx10ial").unwrap();
    let (q0, qt) = ([0.1, 0.2, -0.3, 0.4, 0.5, 0.6], [0.3, 0.0, -0.5, 0.6, 0.8, 0.2]);
    let s = OcpSettings::default();
    let res = ocp::solve_pair(&r, &q0, &qt, Connection::Straight, &s).unwrap();
    assert_strictly_verified("crx10ial pair", &r, &res, &s);
}
