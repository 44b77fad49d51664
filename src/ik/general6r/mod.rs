//! General 6R inverse kinematics: every solution (up to 16) of a tool pose.
//!
//! # Method
//! 1. [`dh`]: the robot's canonical chain is rewritten in standard DH form (axis lines, common
//!    normals), with constant base and tool transforms, so DH, modified-DH and URDF robots are
//!    treated alike.
//! 2. [`elim`]: the Raghavan–Roth / Manocha–Canny elimination, written numerically, for one
//!    *formulation* (which joints play the roles 1..6 of the closure loop, possibly reversed):
//!    14 equations whose coefficients are obtained by exact trigonometric interpolation, joints
//!    1 and 2 eliminated linearly (left null space of their 14 x 8 coefficient matrix), joints
//!    4 and 5 half-angle substituted, a dialytic 12 x 12 matrix quadratic in
//!    `t3 = tan((phi_3 - delta_3) / 2)` (a Moebius reparameterisation with a seeded offset
//!    `delta_3`, so no solution sits at infinity).
//! 3. Its roots, either
//!    - [`RootMethod::Qz`]: the 24 x 24 companion pencil solved by faer's generalized
//!      eigensolver (QZ), or
//!    - [`RootMethod::Eig`] (default, same roots, about 30 times faster at this size): a second
//!      Moebius shift that makes the leading coefficient well conditioned, the monic 24 x 24
//!      companion matrix, the pose-independent invariant subspace of the spurious eigenvalues
//!      `t3 = +-i` (the factor `(1 + t3^2)^4` of the determinant) removed by an orthogonal
//!      projection computed once per robot ([`elim::Deflation`]: 16 x 16 for the CRX and the
//!      Jacos, 12 x 12 for the UR10), and a Francis double-shift QR iteration ([`eig`]).
//!
//!    Null vectors give joints 4 and 5; roots closer than `CLUSTER_GAP` (1e-2 rad) (two solutions
//!    sharing the role-3 angle, whose null vectors mix) are separated by the shift structure of
//!    the monomial vectors ([`elim::Pencil::cluster_roots`]); back-substitution gives joints 1,
//!    2 (least squares of the 14 equations) and 6 (the loop).
//! 4. Every candidate is Newton-polished on the full pose equations ([`polish`]); only
//!    converged points with residual `<= tol_residual` are kept, deduplicated on the torus.
//!    Near singular solutions (`sigma_min < 1e-3 sigma_max`) a Newton search along the
//!    Jacobian null direction recovers a close partner that a near-double root may hide.
//!
//! # Singular formulations and nearly singular pencils
//! Special geometries (intersecting or parallel axes, spherical wrists) make most
//! formulations degenerate: the pencil is singular (`det` vanishes identically), or two
//! solutions share the role-3 angle for every pose (e.g. the wrist flip of a spherical wrist
//! when an arm joint plays role 3). The formulation is therefore chosen per robot geometry by
//! a seeded self-test over the 24 formulations (cyclic shift, direction, dialytic multiplier)
//! on 24 random configurations: of those recovering every configuration from its FK, the one
//! finding the most solutions in total (see `calibrate`; cached per DH table). If none passes,
//! every formulation that recovers at least one is used together. For the bundled robots the winner
//! has roles 1, 2 = the joints 6 and 1 next to the target (forward chain for the CRX, UR10 and
//! j2n6, reversed for the j2s6), see the test `chosen_formulations`.
//!
//! A regular formulation can still become *nearly* singular at particular poses (for the CRX
//! about 0.3 % of random poses, e.g. close to poses where pairs of solutions share joints 2
//! and 3): there the null vectors are unreliable. This is detected from the pivots of the
//! leading coefficient (`NEAR_SINGULAR_PIVOT`). The standard pass is then trusted only if the
//! pivot ratio is not tiny (`NEAR_SINGULAR_TRUST`), every root started close to its own
//! solution, no complex eigenvalue pair is nearly real (`EIG_LOOSE_TOL`) and the count is even.
//! Otherwise a rescue pass adds the roots of the rank-completed pencil, the near-real QZ
//! eigenvalues of the pencil (a near-double root can come out of the ill-conditioned companion
//! matrix as a complex pair with a large imaginary part; the QZ does not invert the leading
//! coefficient), and the solutions of two slightly moved poses, all Newton-polished onto the
//! target. Every candidate of any pass is kept only if Newton converges to residual
//! `<= tol_residual`, and deduplicated after polishing.

pub mod dh;
pub mod eig;
pub mod elim;
pub mod polish;

use super::IkSettings;
use crate::kinematics;
use crate::math::{torus_distance, wrap_to_pi, Frame};
use crate::robot::Robot;
use dh::{DhChain, DhError};
use elim::{Choice, Formulation, Root};
use rand::{Rng, SeedableRng};
use std::collections::HashMap;
use std::sync::{Arc, OnceLock, RwLock};

/// How the roots of the matrix quadratic are computed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RootMethod {
    /// Generalized eigenvalues of the 24 x 24 companion pencil (faer QZ).
    Qz,
    /// Eigenvalues of a 24 x 24 standard companion matrix (Francis double-shift QR), after
    /// a Moebius shift that makes the leading coefficient well conditioned.
    Eig,
}

/// A prepared general 6R solver for one robot.
#[derive(Clone, Debug)]
pub struct General6r<'r> {
    robot: &'r Robot,
    dh: DhChain,
    forms: Arc<Vec<Formulation>>,
    method: RootMethod,
}

/// Seeded offsets of the half-angle parameterisations of roles 3, 4, 5 (rad).
const DELTA: [f64; 3] = [0.618_033_988_7, -1.236_067_977_5, 2.213_7];
/// Complex companion eigenvalues with `|Im u| <= EIG_REAL_TOL (1 + |u|)` are tried.
const EIG_REAL_TOL: f64 = 1e-4;
/// Complex QZ eigenvalues with a relative imaginary part below this are tried (real part).
const QZ_REAL_TOL: f64 = 1e-4;
/// Looser relative imaginary-part tolerance of the QZ eigenvalues tried for a nearly singular
/// pencil (every candidate is Newton-polished and kept only if it converges).
const QZ_REAL_TOL_NEAR_SINGULAR: f64 = 1e-2;
/// Complex companion eigenvalues with `|Im u| <= EIG_LOOSE_TOL (1 + |u|)` (but above
/// `EIG_REAL_TOL`) make a nearly singular pencil untrusted.
const EIG_LOOSE_TOL: f64 = 1e-1;
/// A nearly singular pencil with a pivot ratio at least this may be trusted (see `solve`).
const NEAR_SINGULAR_TRUST: f64 = 1e-5;
/// A pencil whose best leading-coefficient pivot ratio is below this counts as nearly singular
/// (about 0.3 % of random CRX poses).
const NEAR_SINGULAR_PIVOT: f64 = 1e-3;
/// Size of the pose perturbations for nearly singular pencils (rad, and m per char_length).
const PERTURBATION: f64 = 2e-2;
/// Roots closer than this (rad, in the half-angle parameter) form a cluster (see
/// [`elim::Pencil::cluster_roots`]).
const CLUSTER_GAP: f64 = 1e-2;
/// Candidates with an initial residual above this (m or rad) get at most `POOR_ITER` Newton
/// steps: every candidate of a true solution starts far below it (the eigenvalues are accurate
/// to about 1e-8), while structural spurious roots (e.g. `q5 = 0` of a spherical wrist) start
/// at 0.1 - 1 and only converge, if at all, to solutions already found.
const POOR_START: f64 = 1e-2;
/// A candidate starting below this residual (m or rad) came from an accurate null vector.
const GOOD_START: f64 = 1e-6;
/// Newton steps allowed from a poor start.
const POOR_ITER: usize = 8;
/// Solutions whose scaled Jacobian has `sigma_min < PARTNER_SIGMA * sigma_max` get a partner
/// search along the null direction.
const PARTNER_SIGMA: f64 = 1e-3;
/// Random configurations of the formulation self-test.
const CALIBRATION_SAMPLES: usize = 24;

fn length_scale(dh: &DhChain) -> f64 {
    dh.a.iter().chain(dh.d.iter()).map(|x| x.abs()).sum::<f64>().max(1e-3) / 3.0
}

/// All 24 formulations, the usually best ones first (roles 1, 2 = joints next to the target).
pub fn all_choices() -> Vec<Choice> {
    let mut v = Vec::with_capacity(24);
    for mult_t5 in [false, true] {
        for reversed in [false, true] {
            v.push(Choice { reversed, start: 5, mult_t5 });
        }
    }
    for start in 0..5 {
        for mult_t5 in [false, true] {
            for reversed in [false, true] {
                v.push(Choice { reversed, start, mult_t5 });
            }
        }
    }
    v
}

type Key = [u64; 18];
/// Prepared formulations per DH geometry; cleared when it holds this many.
const CACHE_CAPACITY: usize = 256;

fn cache() -> &'static RwLock<HashMap<Key, Arc<Vec<Formulation>>>> {
    static CACHE: OnceLock<RwLock<HashMap<Key, Arc<Vec<Formulation>>>>> = OnceLock::new();
    CACHE.get_or_init(|| RwLock::new(HashMap::new()))
}

fn key_of(dh: &DhChain) -> Key {
    let mut k = [0u64; 18];
    for i in 0..6 {
        k[i] = dh.a[i].to_bits();
        k[6 + i] = dh.alpha[i].to_bits();
        k[12 + i] = dh.d[i].to_bits();
    }
    k
}

impl<'r> General6r<'r> {
    /// Prepare the solver of a 6-joint robot, choosing its formulation (see the module docs).
    ///
    /// The choice and the pose-independent parts of the elimination are cached per DH
    /// geometry `(a, alpha, d)` (process-wide, at most 256 geometries), so repeated calls for
    /// the same robot cost only the DH extraction.
    pub fn new(robot: &'r Robot) -> Result<General6r<'r>, DhError> {
        let dh = DhChain::from_robot(robot)?;
        let key = key_of(&dh);
        let cached = cache().read().ok().and_then(|c| c.get(&key).cloned());
        let forms = match cached {
            Some(f) => f,
            None => {
                let scale = length_scale(&dh);
                let choices = calibrate(robot, &dh);
                let f: Arc<Vec<Formulation>> =
                    Arc::new(choices.iter().map(|c| Formulation::new(&dh, *c, DELTA, scale)).collect());
                if let Ok(mut w) = cache().write() {
                    if w.len() >= CACHE_CAPACITY {
                        w.clear();
                    }
                    w.insert(key, f.clone());
                }
                f
            }
        };
        Ok(General6r { robot, dh, forms, method: RootMethod::Eig })
    }

    /// Prepare a solver with explicit formulations and root method (tests, diagnostics).
    pub fn with_choices(
        robot: &'r Robot,
        choices: &[Choice],
        method: RootMethod,
    ) -> Result<General6r<'r>, DhError> {
        let dh = DhChain::from_robot(robot)?;
        let scale = length_scale(&dh);
        let forms = Arc::new(choices.iter().map(|c| Formulation::new(&dh, *c, DELTA, scale)).collect());
        Ok(General6r { robot, dh, forms, method })
    }

    /// The DH description in use.
    pub fn dh(&self) -> &DhChain {
        &self.dh
    }

    /// The formulations in use.
    pub fn choices(&self) -> Vec<Choice> {
        self.forms.iter().map(|f| f.choice).collect()
    }

    /// Use another root method.
    pub fn set_method(&mut self, method: RootMethod) {
        self.method = method;
    }

    /// The DH-frame target `A_1 ... A_6` of a world tool pose.
    fn dh_target(&self, target: &Frame) -> Frame {
        self.dh.base.inverse().mul(target).mul(&self.dh.tool.inverse())
    }

    /// Robot joint values (wrapped) of DH joint angles.
    fn to_q(&self, theta: &[f64; 6]) -> [f64; 6] {
        std::array::from_fn(|i| wrap_to_pi(theta[i] - self.dh.offset[i]))
    }

    /// Eliminate and find the roots of every formulation (see [`Elimination`]). With `rescue`,
    /// the extra roots of nearly singular pencils ([`Eliminated::add_rescue_roots`]) are
    /// included.
    fn eliminate(&self, target: &Frame, rescue: bool) -> Elimination<'_> {
        let t = self.dh_target(target);
        let mut min_pivot: f64 = 1.0;
        let mut loose = 0;
        let mut out = Vec::with_capacity(self.forms.len());
        for f in self.forms.iter() {
            let pencil = f.pencil(&t);
            let mut roots: Vec<Root> = Vec::with_capacity(16);
            let ok = match self.method {
                RootMethod::Eig => pencil.roots_eig_loose(EIG_REAL_TOL, EIG_LOOSE_TOL, &mut roots),
                RootMethod::Qz => None,
            };
            let pivot = match ok {
                Some((p, l)) => {
                    min_pivot = min_pivot.min(p);
                    loose += l;
                    p
                }
                None => {
                    if self.method == RootMethod::Eig {
                        min_pivot = 0.0;
                    }
                    roots.clear();
                    // Singular leading coefficient everywhere, or QZ requested: the QZ.
                    let _ = pencil.roots_qz(QZ_REAL_TOL, &mut roots);
                    1.0
                }
            };
            let groups = clusters(&roots, CLUSTER_GAP);
            let mut e = Eliminated { pencil, roots, groups, pivot };
            if rescue {
                let mut extra = Vec::new();
                e.add_rescue_roots(&mut extra);
                e.roots.extend(extra);
            }
            out.push(e);
        }
        Elimination { forms: out, min_pivot, loose }
    }

    /// Raw candidates (robot joint values, rad, wrapped, not polished) of every formulation:
    /// one per root, and those separating every cluster of close roots.
    pub fn candidates(&self, target: &Frame) -> Vec<[f64; 6]> {
        let mut out = Vec::new();
        for e in self.eliminate(target, true).forms {
            let mut roots = e.roots.clone();
            for c in &e.groups {
                e.pencil.cluster_roots(c.center, c.members.len(), &mut roots);
            }
            out.extend(roots.iter().map(|r| self.to_q(&e.pencil.back_substitute(r))));
        }
        out
    }

    /// Every solution of `target` (world tool pose): wrapped to (-pi, pi], residual
    /// `<= settings.tol_residual`, distinct (torus distance `>= settings.tol_dedupe`).
    pub fn solve(&self, target: &Frame, settings: &IkSettings) -> Vec<[f64; 6]> {
        let tol = settings.tol_residual;
        let budget = polish::Budget {
            max_iter: settings.max_polish_iter,
            max_step: 0.5,
            poor_start: POOR_START,
            poor_iter: POOR_ITER,
        };
        let mut out: Vec<[f64; 6]> = Vec::with_capacity(16);
        let mut jacs: Vec<nalgebra::Matrix6<f64>> = Vec::with_capacity(16);
        // Polish a candidate; the index of the solution it converged to, if it started close to
        // it (initial residual <= GOOD_START: the root's null vector was accurate).
        let mut try_add = |mut q: [f64; 6], out: &mut Vec<[f64; 6]>| -> Option<usize> {
            let p = polish::polish_budgeted(self.robot, &mut q, target, tol, &budget);
            if p.residual > tol {
                return None;
            }
            let good = p.initial <= GOOD_START;
            let q: [f64; 6] = std::array::from_fn(|i| wrap_to_pi(q[i]));
            if let Some(k) = out.iter().position(|s| torus_distance(s, &q) < settings.tol_dedupe) {
                return good.then_some(k);
            }
            out.push(q);
            jacs.push(p.jacobian);
            good.then_some(out.len() - 1)
        };
        let elim = self.eliminate(target, false);
        // Whether every root of every pencil started close to its own solution (accurate null
        // vectors, no two roots on one solution).
        let mut all_good = true;
        for e in &elim.forms {
            let found: Vec<Option<usize>> =
                e.roots.iter().map(|r| try_add(self.to_q(&e.pencil.back_substitute(r)), &mut out)).collect();
            let mut own: Vec<usize> = found.iter().flatten().copied().collect();
            own.sort_unstable();
            own.dedup();
            all_good &= own.len() == e.roots.len();
            // A cluster of k close roots whose candidates did not start close to k distinct
            // solutions: separate its null vectors.
            for c in &e.groups {
                let mut distinct: Vec<usize> = c.members.iter().filter_map(|&m| found[m]).collect();
                distinct.sort_unstable();
                distinct.dedup();
                if distinct.len() < c.members.len() {
                    let mut extra = Vec::new();
                    e.pencil.cluster_roots(c.center, c.members.len(), &mut extra);
                    for r in &extra {
                        try_add(self.to_q(&e.pencil.back_substitute(r)), &mut out);
                    }
                }
            }
        }
        // A nearly singular pencil (the pose is close to one where the elimination degenerates)
        // is trusted only if it is not too close, every root gave its own solution from an
        // accurate start, no eigenvalue pair is suspiciously close to real and the count is even
        // (real roots of a real pencil of even degree come in even numbers; a lost root of a
        // near-double pair leaves it odd).
        let trusted = elim.min_pivot >= NEAR_SINGULAR_TRUST
            && all_good
            && elim.loose == 0
            && out.len().is_multiple_of(2);
        if elim.min_pivot < NEAR_SINGULAR_PIVOT && !trusted {
            for e in &elim.forms {
                if e.pivot < NEAR_SINGULAR_PIVOT {
                    let mut extra = Vec::new();
                    e.add_rescue_roots(&mut extra);
                    for r in &extra {
                        try_add(self.to_q(&e.pencil.back_substitute(r)), &mut out);
                    }
                }
            }
            // Also solve slightly moved poses and polish back.
            for k in 0..2 {
                for q in self.candidates(&perturbed(target, k, self.robot.char_length)) {
                    try_add(q, &mut out);
                }
            }
        }
        // Near-double roots: look for a partner along the null direction of J.
        let n0 = out.len();
        for i in 0..n0 {
            let q = out[i];
            let Some(v) = polish::near_singular_direction_of(self.robot, jacs[i], PARTNER_SIGMA) else {
                continue;
            };
            for eps in [1e-4, 1e-3, 1e-2, 0.1] {
                for sgn in [1.0, -1.0] {
                    let mut qs: [f64; 6] = std::array::from_fn(|j| q[j] + sgn * eps * v[j]);
                    let r = polish::polish(self.robot, &mut qs, target, tol, settings.max_polish_iter, 0.2);
                    if r <= tol {
                        let qs: [f64; 6] = std::array::from_fn(|j| wrap_to_pi(qs[j]));
                        if !out.iter().any(|s| torus_distance(s, &qs) < settings.tol_dedupe) {
                            out.push(qs);
                        }
                    }
                }
            }
        }
        out
    }
}

/// One formulation's elimination for one pose: the pencil, its roots and their clusters.
struct Eliminated<'f> {
    pencil: elim::Pencil<'f>,
    roots: Vec<Root>,
    groups: Vec<Cluster>,
    /// Pivot ratio of the leading coefficient (1 for the QZ).
    pivot: f64,
}

impl Eliminated<'_> {
    /// For a nearly singular pencil (`pivot < NEAR_SINGULAR_PIVOT`): the roots of the
    /// rank-completed pencil ([`elim::Pencil::roots_singular`]) and the near-real QZ
    /// eigenvalues. The companion matrix of a nearly singular leading coefficient is
    /// ill-conditioned: a near-double root can come out as a complex pair with a large
    /// imaginary part; the QZ does not invert the leading coefficient.
    fn add_rescue_roots(&self, out: &mut Vec<Root>) {
        if self.pivot < NEAR_SINGULAR_PIVOT {
            self.pencil.roots_singular(EIG_REAL_TOL, out);
            let _ = self.pencil.roots_qz(QZ_REAL_TOL_NEAR_SINGULAR, out);
        }
    }
}

/// Every formulation's elimination for one pose.
struct Elimination<'f> {
    forms: Vec<Eliminated<'f>>,
    /// Smallest pivot ratio of the leading coefficients used (near 0 when a pencil is nearly
    /// singular; 1 with the QZ).
    min_pivot: f64,
    /// Complex eigenvalue pairs nearly real at `EIG_LOOSE_TOL` but not at `EIG_REAL_TOL`.
    loose: usize,
}

/// Roots closer than `CLUSTER_GAP`: circular mean and member indices.
struct Cluster {
    center: f64,
    members: Vec<usize>,
}

/// `target` moved by a fixed small rigid motion number `k` ([`PERTURBATION`]).
fn perturbed(target: &Frame, k: usize, length: f64) -> Frame {
    let axes = [[0.48, -0.6, 0.64], [-0.8, 0.36, 0.48]];
    let a = nalgebra::Vector3::from(axes[k % 2]).normalize();
    let rot = nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(a), PERTURBATION);
    let l = if length > 0.0 { length } else { 1.0 };
    let d = Frame::new(*rot.matrix(), nalgebra::Vector3::new(a.y, a.z, a.x) * (PERTURBATION * l));
    target.mul(&d)
}

/// Clusters (circular mean, members; at least 2) of root angles closer than `gap` (rad) on
/// the circle.
fn clusters(roots: &[Root], gap: f64) -> Vec<Cluster> {
    use std::f64::consts::PI;
    let n = roots.len();
    if n < 2 {
        return Vec::new();
    }
    let mut a: Vec<(f64, usize)> = roots.iter().enumerate().map(|(i, r)| (wrap_to_pi(r.psi3), i)).collect();
    a.sort_by(|x, y| x.0.total_cmp(&y.0));
    // Start after the largest circular gap, so no cluster straddles the start.
    let gaps: Vec<f64> = (0..n)
        .map(|i| if i + 1 < n { a[i + 1].0 - a[i].0 } else { a[0].0 + 2.0 * PI - a[n - 1].0 })
        .collect();
    let start = (0..n).max_by(|&i, &j| gaps[i].total_cmp(&gaps[j])).map_or(0, |i| (i + 1) % n);
    let mut out = Vec::new();
    let mut i = 0;
    while i < n {
        let (first, fi) = a[(start + i) % n];
        let mut unwrapped = vec![first];
        let mut members = vec![fi];
        let mut j = i + 1;
        while j < n {
            let prev = *unwrapped.last().unwrap_or(&first);
            let (x, xi) = a[(start + j) % n];
            let d = wrap_to_pi(x - prev);
            if d.abs() >= gap {
                break;
            }
            unwrapped.push(prev + d);
            members.push(xi);
            j += 1;
        }
        if members.len() >= 2 {
            let mean = unwrapped.iter().sum::<f64>() / unwrapped.len() as f64;
            out.push(Cluster { center: wrap_to_pi(mean), members });
        }
        i = j;
    }
    out
}

/// The formulation self-test of a DH geometry: see the module docs. The four usually best
/// formulations are scored on `CALIBRATION_SAMPLES` random configurations: every configuration
/// recovered, then the most solutions in total (a formulation in which two solutions share the
/// role-3 angle for every pose, e.g. a wrist flip, recovers its sample configurations but loses
/// some of their partners), then the listed order. If none recovers all, the other 20 are tried
/// in order; if none of the 24 recovers all, all that recover at least one are used together.
fn calibrate(robot: &Robot, dh: &DhChain) -> Vec<Choice> {
    let scale = length_scale(dh);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x6a11_5eed);
    let qs: Vec<[f64; 6]> = (0..CALIBRATION_SAMPLES)
        .map(|_| std::array::from_fn(|_| rng.random_range(-std::f64::consts::PI..std::f64::consts::PI)))
        .collect();
    let targets: Vec<Frame> = qs.iter().map(|q| kinematics::fk(robot, q)).collect();
    let settings = IkSettings::default();
    let score = |c: Choice, stop_at_miss: bool| -> (usize, usize) {
        let s = General6r {
            robot,
            dh: dh.clone(),
            forms: Arc::new(vec![Formulation::new(dh, c, DELTA, scale)]),
            method: RootMethod::Eig,
        };
        let (mut ok, mut total) = (0, 0);
        for (q, t) in qs.iter().zip(&targets) {
            let sols = s.solve(t, &settings);
            total += sols.len();
            if sols.iter().any(|x| torus_distance(x, q) < 1e-6) {
                ok += 1;
            } else if stop_at_miss {
                break;
            }
        }
        (ok, total)
    };
    let all = all_choices();
    let mut best: Option<(Choice, usize)> = None;
    for &c in &all[..4] {
        let (ok, total) = score(c, true);
        if ok == qs.len() && best.is_none_or(|(_, t)| total > t) {
            best = Some((c, total));
        }
    }
    if let Some((c, _)) = best {
        return vec![c];
    }
    let mut partial = Vec::new();
    for &c in &all[4..] {
        let (ok, _) = score(c, false);
        if ok == qs.len() {
            return vec![c];
        }
        if ok > 0 {
            partial.push(c);
        }
    }
    if partial.is_empty() {
        all
    } else {
        partial
    }
}

/// Every IK solution of a 6R robot for a world tool pose, wrapped to (-pi, pi], Newton-polished
/// on the full pose equations, residual <= settings.tol_residual, distinct mod 2*pi.
///
/// Returns an empty list for an unreachable pose and for a robot without a 6R DH description
/// (not 6 joints, coincident consecutive axes).
pub fn solve_general_6r(robot: &Robot, target: &Frame, settings: &IkSettings) -> Vec<[f64; 6]> {
    match General6r::new(robot) {
        Ok(s) => s.solve(target, settings),
        Err(_) => Vec::new(),
    }
}

#[cfg(test)]
mod tests;
