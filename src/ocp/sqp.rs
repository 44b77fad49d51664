//! SQP with an l1 exact-penalty trust region (Fletcher's Sl1QP) over clarabel QPs.
//!
//! # Method
//! At the iterate `z` with multipliers `y`, the QP in the step `d` and elastic slacks is
//!
//! ```text
//! min  g'd + 1/2 d'Hd + rho * (sum p + sum m + sum v_tau + sum v_sing)
//! s.t. c_dyn + J_dyn d = p - m,                    p, m >= 0   (dynamics)
//!      c_up + J_up d + v_tau >= 0, c_lo + J_lo d + v_tau >= 0   (torque pairs, shared slack)
//!      c_sing + J_sing d + v_sing >= 0                         (singularity)
//!      max(lo - z, -Delta s) <= d <= min(hi - z, Delta s)      (bounds and trust region)
//! ```
//!
//! with `H` the positive semidefinite Hessian of [`Problem::hessian_values`] (exact objective,
//! dynamics and singularity curvature, block-wise projected onto the PSD cone, plus diagonal
//! damping; torque curvature omitted) and `s` the variable scales. The slacks make every QP
//! feasible (`d = 0` is), so an infeasible linearisation still yields a step.
//!
//! *Globalisation*: a trust region on the l1 merit `phi = f + rho * sum violation`, accepting a
//! step when `ared / pred >= tr_eta` (nonmonotone: `ared` measured from the largest merit of the
//! last `nonmonotone` accepted iterates). Before a rejection two second-order corrections are
//! tried: first a QP-free one, the minimum-norm projection of `z + d` back onto the dynamics
//! and QP-active rows (`J_A dz = -c_A(z + d)`, one sparse LDL; see `Projector`), which removes
//! the second-order defects of the bilinear `h u`, `h qd`, ... terms of the integrator chain
//! that made most early steps fail; then the classical one (the QP with constraints re-centred
//! at `z + d`). *Penalty*: when the QP cannot reduce the linearised
//! violation to half the current violation (and to `tol_feas`), `rho` is raised tenfold (up to `rho_max`) and the
//! QP re-solved. *Statuses*: `optimal` when the violation is below `tol_feas` and the predicted
//! merit decrease below `tol_opt` (or the step below `tol_step`), or already after an accepted
//! step whose end point is feasible and whose KKT residual with the step's QP multipliers is
//! below `tol_kkt` (saves the confirming QP); `infeasible` when a
//! stationary point of the violation is reached at `rho_max` or the trust region collapses
//! at an infeasible point; `max_iter`; `numerical_error` when clarabel fails repeatedly.
//!
//! # Reuse
//! The QP has a fixed sparsity pattern (structural zeros kept), presolve is off, and one
//! clarabel solver is built in the first iteration and then updated with
//! [`DefaultSolver::update_data`], so the symbolic factorisation is reused.
//!
//! # Hard rows first
//! With `qp_hard_dynamics` and `qp_hard_inequalities` (defaults) each QP is first solved
//! without any elastic slack (all linearised rows hard: 641 instead of 1887 QP variables and
//! 2274 instead of 3520 rows on the nonorth3r pair at N = 50), then, once that layout has
//! failed (infeasible linearisation inside the trust region, or a numerical failure), with
//! slacks on the torque and singularity rows only (987 variables, 2620 rows), and once that
//! has failed too, the elastic QP above. Each layout has its own reused solver; a layout that
//! failed is not tried again.

use super::settings::OcpSettings;
use super::transcription::{Eval, Family, Problem};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, SupportedConeT, ZeroConeT,
};
use std::time::Instant;

/// Final state of the SQP iteration.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SqpStatus {
    /// Converged to a KKT point within the tolerances.
    Optimal,
    /// Converged to a (local) minimiser of the constraint violation with violation left.
    Infeasible,
    /// The iteration limit was reached.
    MaxIter,
    /// The QP solver failed repeatedly or produced non-finite values.
    NumericalError,
}

/// Constraint rows of one family that stay violated.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Violated {
    /// Family.
    pub family: Family,
    /// Largest scaled violation in the family.
    pub max_violation: f64,
    /// Number of violated rows.
    pub rows: usize,
    /// Nodes (torque, singularity at nodes) or intervals (dynamics, interior singularity
    /// points) where it is violated, sorted, unique.
    pub nodes: Vec<usize>,
    /// For the collision family: the blocking pairs (e.g. ``link 1 capsule 0 / obstacle
    /// `ball` ``), sorted, unique; empty for the other families.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub pairs: Vec<String>,
}

impl std::fmt::Display for Violated {
    /// One plain-language line, e.g. `torque limit: 3 rows violated (max 1.200e-2) at nodes
    /// [4, 5, 6]`, with the blocking pairs of the collision family.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let at = match self.family {
            Family::Dynamics => "intervals",
            _ => "nodes/intervals",
        };
        write!(
            f,
            "{}: {} rows violated (max {:.3e}) at {at} {:?}",
            self.family, self.rows, self.max_violation, self.nodes
        )?;
        if !self.pairs.is_empty() {
            write!(f, "; blocking pairs: {}", self.pairs.join("; "))?;
        }
        Ok(())
    }
}

/// Result of [`solve`].
#[derive(Clone, Debug)]
pub struct SqpOutcome {
    /// Final status.
    pub status: SqpStatus,
    /// Final iterate.
    pub z: Vec<f64>,
    /// Number of QP solves (SQP iterations, including rejected steps and re-solves).
    pub iterations: usize,
    /// Accepted steps.
    pub accepted: usize,
    /// Final objective (s).
    pub objective: f64,
    /// Final largest scaled violation.
    pub max_violation: f64,
    /// Final penalty weight.
    pub rho: f64,
    /// Families violated by more than `tol_feas` at the final iterate.
    pub violated: Vec<Violated>,
    /// Time spent inside clarabel (ms).
    pub qp_ms: f64,
    /// Interior-point iterations of all QPs together.
    pub ipm_iterations: usize,
    /// Time spent evaluating functions, derivatives and Hessians (ms).
    pub eval_ms: f64,
    /// Whether the solver object was reused across iterations (false if clarabel refused an
    /// update and the solver had to be rebuilt).
    pub solver_reused: bool,
}

/// Triplet pattern converted to CSC, with a map from triplet position to nonzero slot.
struct Csc {
    m: usize,
    n: usize,
    colptr: Vec<usize>,
    rowval: Vec<usize>,
    map: Vec<usize>,
}

impl Csc {
    fn new(m: usize, n: usize, trip: &[(usize, usize)]) -> Csc {
        let mut idx: Vec<usize> = (0..trip.len()).collect();
        idx.sort_by_key(|&t| (trip[t].1, trip[t].0));
        let mut colptr = vec![0usize; n + 1];
        let mut rowval = Vec::with_capacity(trip.len());
        let mut map = vec![0usize; trip.len()];
        let mut last: Option<(usize, usize)> = None;
        for &t in &idx {
            let (r, c) = trip[t];
            if last != Some((r, c)) {
                rowval.push(r);
                colptr[c + 1] += 1;
                last = Some((r, c));
            }
            map[t] = rowval.len() - 1;
        }
        for c in 0..n {
            colptr[c + 1] += colptr[c];
        }
        Csc { m, n, colptr, rowval, map }
    }

    fn values(&self, vals: &[f64]) -> Vec<f64> {
        let mut nz = vec![0.0; self.rowval.len()];
        for (t, &v) in vals.iter().enumerate() {
            nz[self.map[t]] += v;
        }
        nz
    }

    fn matrix(&self, nz: Vec<f64>) -> CscMatrix<f64> {
        CscMatrix::new(self.m, self.n, self.colptr.clone(), self.rowval.clone(), nz)
    }
}

/// The QP layout and its fixed patterns.
struct Qp<'p, 'a> {
    p: &'p Problem<'a>,
    nv: usize,
    m_eq: usize,
    m_in: usize,
    links: Vec<(usize, usize)>,
    jac_pat: Vec<(usize, usize)>,
    a: Csc,
    hp: Csc,
    scale: Vec<f64>,
    tr_scale: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    n_slack: usize,
    /// Whether the dynamics rows carry elastic slacks (else they are hard equalities).
    elastic_dyn: bool,
    /// Whether the torque and singularity rows carry elastic slacks.
    elastic_ineq: bool,
}

impl<'p, 'a> Qp<'p, 'a> {
    fn new(
        p: &'p Problem<'a>,
        z: &[f64],
        tr_rate_weight: f64,
        elastic_dyn: bool,
        elastic_ineq: bool,
    ) -> Self {
        let nv = p.nv();
        let (md, mt, ms) = (p.m_dyn(), p.m_tau(), p.m_single());
        let md_el = if elastic_dyn { md } else { 0 };
        let o_p = nv;
        let o_m = o_p + md_el;
        let o_t = o_m + md_el;
        let (mt_el, ms_el) = if elastic_ineq { (mt, ms) } else { (0, 0) };
        let o_s = o_t + mt_el / 2;
        let nq = o_s + ms_el;
        let n_slack = nq - nv;
        let links = p.h_links();
        let m_eq = md + links.len();
        let m_in = mt + ms + 2 * nv + n_slack;
        let jac_pat = p.jac_pattern(z);
        let mut trip: Vec<(usize, usize)> = jac_pat.clone();
        // slack columns of the nonlinear rows
        for r in 0..md_el {
            trip.push((r, o_p + r));
            trip.push((r, o_m + r));
        }
        for t in 0..mt_el {
            trip.push((md + t, o_t + t / 2));
        }
        for s in 0..ms_el {
            trip.push((md + mt + s, o_s + s));
        }
        // linear linking rows h_{k+1} - h_k = 0 (after all nonlinear rows; zero cone)
        let rl = md + mt + ms;
        for (l, &(a0, a1)) in links.iter().enumerate() {
            trip.push((rl + l, a0));
            trip.push((rl + l, a1));
        }
        // box rows
        let rb = rl + links.len();
        for i in 0..nv {
            trip.push((rb + i, i));
            trip.push((rb + nv + i, i));
        }
        // slack nonnegativity
        let rs = rb + 2 * nv;
        for j in 0..n_slack {
            trip.push((rs + j, nv + j));
        }
        let a = Csc::new(m_eq + m_in, nq, &trip);
        let hp = Csc::new(nq, nq, &p.hess_pattern());
        let (lo, hi) = p.var_bounds();
        let scale = p.var_scale();
        let rate_w = tr_rate_weight;
        let mut tr_scale = scale.clone();
        for k in 1..p.nint {
            let b = p.ix(k).unwrap();
            for c in p.n..3 * p.n {
                tr_scale[b + c] *= rate_w;
            }
        }
        for k in 0..p.nint {
            for i in 0..p.n {
                tr_scale[p.iu(k) + i] *= rate_w;
            }
        }
        Qp {
            p,
            nv,
            m_eq,
            m_in,
            links,
            jac_pat,
            a,
            hp,
            scale,
            tr_scale,
            lo,
            hi,
            n_slack,
            elastic_dyn,
            elastic_ineq,
        }
    }

    /// Values of A in triplet order.
    fn a_values(&self, jac: &[f64]) -> Vec<f64> {
        let md = self.p.m_dyn();
        let mut v = Vec::with_capacity(self.a.map.len());
        for (t, &(r, _)) in self.jac_pat.iter().enumerate() {
            v.push(if r < md { jac[t] } else { -jac[t] });
        }
        for _ in 0..if self.elastic_dyn { md } else { 0 } {
            v.push(-1.0);
            v.push(1.0);
        }
        let (mt_el, ms_el) = if self.elastic_ineq { (self.p.m_tau(), self.p.m_single()) } else { (0, 0) };
        for _ in 0..mt_el + ms_el {
            v.push(-1.0);
        }
        for _ in 0..self.links.len() {
            v.push(-1.0);
            v.push(1.0);
        }
        for _ in 0..self.nv {
            v.push(1.0);
            v.push(-1.0);
        }
        for _ in 0..self.n_slack {
            v.push(-1.0);
        }
        v
    }

    /// Right-hand side b for constraint values `c` (scaled, nonlinear rows) at `z`.
    fn b_vector(&self, c: &[f64], z: &[f64], delta: f64) -> Vec<f64> {
        let md = self.p.m_dyn();
        let mut b = Vec::with_capacity(self.m_eq + self.m_in);
        for &v in &c[..md] {
            b.push(-v);
        }
        for &v in &c[md..] {
            b.push(v);
        }
        for &(a0, a1) in &self.links {
            b.push(z[a0] - z[a1]);
        }
        let mut lower = Vec::with_capacity(self.nv);
        for i in 0..self.nv {
            let up = (self.hi[i] - z[i]).min(delta * self.tr_scale[i]).max(0.0);
            b.push(up);
            lower.push((self.lo[i] - z[i]).max(-delta * self.tr_scale[i]).min(0.0));
        }
        for l in lower {
            b.push(-l);
        }
        b.extend(std::iter::repeat_n(0.0, self.n_slack));
        b
    }

    /// Linear cost, divided by `rho` (the QP objective is `(g'd + 1/2 d'Hd) / rho + sum
    /// slacks`, which keeps its magnitude independent of the penalty).
    fn q_vector(&self, grad: &[f64], rho: f64) -> Vec<f64> {
        let mut q: Vec<f64> = grad.iter().map(|g| g / rho).collect();
        q.extend(std::iter::repeat_n(1.0, self.n_slack));
        q
    }

    /// KKT residual at `z` (with objective gradient `grad`, scaled constraints `c` and
    /// Jacobian values `jac` evaluated there) for the multipliers `lam` of a QP solved at an
    /// earlier iterate (rows in this layout's order, merit units): the infinity norms of the
    /// Lagrangian gradient `grad + A(z)' lam` over the step variables and of the
    /// complementarity products `|lam_r| * slack_r(z)` of the inequality and box rows.
    fn kkt_residual(&self, grad: &[f64], c: &[f64], jac: &[f64], z: &[f64], lam: &[f64]) -> (f64, f64) {
        let md = self.p.m_dyn();
        let nl = self.p.m_nl();
        let mut r = grad.to_vec();
        for (t, &(row, col)) in self.jac_pat.iter().enumerate() {
            let v = if row < md { jac[t] } else { -jac[t] };
            r[col] += v * lam[row];
        }
        for (l, &(a0, a1)) in self.links.iter().enumerate() {
            r[a0] -= lam[nl + l];
            r[a1] += lam[nl + l];
        }
        let rb = nl + self.links.len();
        let mut comp = 0.0f64;
        for i in 0..self.nv {
            let (lu, ll) = (lam[rb + i], lam[rb + self.nv + i]);
            r[i] += lu - ll;
            comp = comp.max(lu.abs() * (self.hi[i] - z[i])).max(ll.abs() * (z[i] - self.lo[i]));
        }
        for row in md..nl {
            comp = comp.max(lam[row].abs() * c[row].max(0.0));
        }
        (r.iter().fold(0.0f64, |a, v| a.max(v.abs())), comp)
    }

    fn cones(&self) -> Vec<SupportedConeT<f64>> {
        let md = self.p.m_dyn();
        let nl = self.links.len();
        vec![
            ZeroConeT(md),
            NonnegativeConeT(self.p.m_tau() + self.p.m_single()),
            ZeroConeT(nl),
            NonnegativeConeT(self.m_in - self.p.m_tau() - self.p.m_single()),
        ]
    }
}

/// clarabel settings of a QP layout: the slack-free layout uses `qp_refine_max_iter` and
/// `qp_static_reg`; the elastic layouts (reached after a slack-free QP failed: infeasible
/// linearisations, penalty weights up to `rho_max`, badly scaled) keep two refinement steps
/// and clarabel's regularisation 1e-8.
fn qp_settings(s: &OcpSettings, elastic: bool) -> DefaultSettings<f64> {
    let (refine, reg) = if elastic {
        (s.qp_refine_max_iter.max(2), s.qp_static_reg.max(1e-8))
    } else {
        (s.qp_refine_max_iter, s.qp_static_reg)
    };
    DefaultSettings {
        verbose: false,
        presolve_enable: false,
        input_sparse_dropzeros: false,
        max_iter: s.qp_max_iter,
        tol_gap_abs: s.qp_tol,
        tol_gap_rel: s.qp_tol,
        tol_feas: s.qp_tol,
        iterative_refinement_max_iter: refine,
        static_regularization_constant: reg,
        ..DefaultSettings::default()
    }
}

/// Merit `f + rho * sum(violation)` and the largest violation.
fn merit(p: &Problem, f: f64, c: &[f64], rho: f64) -> (f64, f64) {
    let v = p.row_violation(c);
    // torque pairs share one slack: their two rows cannot both be violated, so the sum is the max
    let sum: f64 = v.iter().sum::<f64>();
    let mx = v.iter().copied().fold(0.0, f64::max);
    (f + rho * sum, mx)
}

/// The families violated by more than `tol` at `c`.
pub fn violated_families(p: &Problem, c: &[f64], tol: f64) -> Vec<Violated> {
    let v = p.row_violation(c);
    let mut out: Vec<Violated> = Vec::new();
    for (r, &x) in v.iter().enumerate() {
        if x <= tol {
            continue;
        }
        let (fam, k, _) = p.row_location(r);
        let e = match out.iter_mut().find(|e| e.family == fam) {
            Some(e) => e,
            None => {
                out.push(Violated {
                    family: fam,
                    max_violation: 0.0,
                    rows: 0,
                    nodes: Vec::new(),
                    pairs: Vec::new(),
                });
                out.last_mut().unwrap()
            }
        };
        e.max_violation = e.max_violation.max(x);
        e.rows += 1;
        if !e.nodes.contains(&k) {
            e.nodes.push(k);
        }
        if let (Some((pair, _, _)), Some(cr)) = (p.collision_row(r), &p.collision) {
            let name = cr.model.pair_name(pair);
            if !e.pairs.contains(&name) {
                e.pairs.push(name);
            }
        }
    }
    for e in &mut out {
        e.nodes.sort_unstable();
        e.pairs.sort_unstable();
    }
    out.sort_by_key(|e| e.family);
    out
}

/// Second-order correction without a QP: the minimum-norm step `dz = argmin |S^-1 dz|^2`
/// subject to `J_A dz = -c_A(z + d)` on the rows `A` (all dynamics rows, the inequality rows
/// active in the QP step or violated at the trial point), with the Jacobian at `z`, over the
/// state and jerk variables (the interval lengths `h_k` stay, so the linear linking rows
/// remain satisfied; variables at a bound stay too). One sparse LDL of the quasi-definite
/// `[S^-2, J'; J, -delta I]` (fixed pattern; rows outside `A` get zero entries and a unit
/// diagonal).
struct Projector {
    /// Jacobian entries `(triplet position in the Jacobian, row)` on non-h columns.
    entries: Vec<(usize, usize)>,
    nv: usize,
    m: usize,
    w: Vec<f64>,
    kkt: Csc,
    /// The factorisation of the first call; later calls only refactor it (the pattern is
    /// fixed: rows left out get `-1` on the diagonal and zero Jacobian entries), which saves
    /// the AMD ordering and the symbolic analysis of every further projection.
    fact: std::cell::RefCell<Option<clarabel::qdldl::QDLDLFactorisation<f64>>>,
}

impl Projector {
    fn new(p: &Problem, jac_pat: &[(usize, usize)], scale: &[f64]) -> Self {
        let nv = p.nv();
        let m = p.m_nl();
        let mut is_h = vec![false; nv];
        for k in 0..p.nint {
            is_h[p.ih(k)] = true;
        }
        let keep: Vec<usize> = (0..jac_pat.len()).filter(|&t| !is_h[jac_pat[t].1]).collect();
        // upper triangle: diagonal of the variables, J' block (col nv + r), diagonal of the rows
        let mut trip: Vec<(usize, usize)> = (0..nv).map(|i| (i, i)).collect();
        trip.extend(keep.iter().map(|&t| (jac_pat[t].1, nv + jac_pat[t].0)));
        trip.extend((0..m).map(|r| (nv + r, nv + r)));
        let kkt = Csc::new(nv + m, nv + m, &trip);
        let w = (0..nv).map(|i| if is_h[i] { 1e10 } else { 1.0 / (scale[i] * scale[i]) }).collect();
        let entries = keep.iter().map(|&t| (t, jac_pat[t].0)).collect();
        Projector { entries, nv, m, w, kkt, fact: std::cell::RefCell::new(None) }
    }

    /// The correction for residuals `c` on rows `rows` (others ignored), Jacobian values `jac`
    /// (in [`Problem::jac_pattern`] order), variables `fixed` kept; `None` when the
    /// factorisation fails.
    fn correction(&self, jac: &[f64], c: &[f64], rows: &[bool], fixed: &[bool]) -> Option<Vec<f64>> {
        use clarabel::qdldl::{QDLDLFactorisation, QDLDLSettingsBuilder};
        let mut vals: Vec<f64> =
            self.w.iter().zip(fixed).map(|(&w, &f)| if f { w * 1e10 } else { w }).collect();
        vals.extend(self.entries.iter().map(|&(t, r)| if rows[r] { jac[t] } else { 0.0 }));
        vals.extend(rows.iter().map(|&a| if a { -1e-10 } else { -1.0 }));
        let nz = self.kkt.values(&vals);
        let mut cache = self.fact.borrow_mut();
        let f = match cache.as_mut() {
            Some(f) => {
                let idx: Vec<usize> = (0..nz.len()).collect();
                f.update_values(&idx, &nz);
                if f.refactor().is_err() {
                    *cache = None;
                    return None;
                }
                f
            }
            None => {
                let mut signs = vec![1i8; self.nv];
                signs.extend(std::iter::repeat_n(-1i8, self.m));
                let opts = QDLDLSettingsBuilder::default().Dsigns(signs).build().ok()?;
                cache.insert(QDLDLFactorisation::new(&self.kkt.matrix(nz), Some(opts)).ok()?)
            }
        };
        let mut b = vec![0.0; self.nv];
        b.extend(c.iter().zip(rows).map(|(v, &a)| if a { -v } else { 0.0 }));
        f.solve(&mut b);
        b.truncate(self.nv);
        b.iter().all(|v| v.is_finite()).then_some(b)
    }
}

struct QpSol {
    x: Vec<f64>,
    z: Vec<f64>,
    obj: f64,
}

/// Run the SQP from `z0` (inside the simple bounds).
pub fn solve(p: &Problem, z0: Vec<f64>, s: &OcpSettings) -> SqpOutcome {
    let t_eval = Instant::now();
    let mut eval_ms = 0.0;
    let mut qp_ms = 0.0;
    let mut ipm = 0usize;
    let mut z = z0;
    let qp = Qp::new(p, &z, s.tr_rate_weight, true, true);
    // the same QP without (some of) the elastic slacks, a smaller KKT system, tried first in
    // this order: no slacks at all, then hard dynamics only; a layout that fails once
    // (infeasible linearisation inside the trust region, or a numerical failure) is not tried
    // again, the elastic QP above being the last resort
    let mut hard: Vec<Qp> = Vec::new();
    if s.qp_hard_dynamics {
        if s.qp_hard_inequalities {
            hard.push(Qp::new(p, &z, s.tr_rate_weight, false, false));
        }
        hard.push(Qp::new(p, &z, s.tr_rate_weight, false, true));
    }
    let mut solvers_h: Vec<Option<DefaultSolver<f64>>> = hard.iter().map(|_| None).collect();
    if s.verbose {
        for q in hard.iter().chain(std::iter::once(&qp)) {
            eprintln!(
                "qp layout: {} variables, {} rows, A nnz {}, P nnz {}",
                q.a.n,
                q.a.m,
                q.a.rowval.len(),
                q.hp.rowval.len()
            );
        }
    }
    // first hard layout still in use (`hard.len()`: only the elastic QP is left)
    let mut level = 0usize;
    let nv = qp.nv;
    let proj = Projector::new(p, &qp.jac_pat, &qp.scale);
    let m_nl = p.m_nl();
    let mut y = vec![0.0; m_nl];
    let mut e: Eval = p.eval(&z);
    eval_ms += t_eval.elapsed().as_secs_f64() * 1e3;
    let mut rho = s.rho_init;
    let mut delta = s.tr_init;
    let mut solver: Option<DefaultSolver<f64>> = None;
    // QP tolerance of the next solve: loose while the SQP is far from convergence
    let qp_tol = std::cell::Cell::new(if s.qp_tol_adaptive { s.qp_tol.max(1e-5) } else { s.qp_tol });
    let mut reused = true;
    let mut iterations = 0usize;
    let mut accepted = 0usize;
    let mut qp_failures = 0usize;
    let mut status = SqpStatus::MaxIter;
    // (objective, violation sum) of the accepted iterates, for the nonmonotone test
    let mut hist: Vec<(f64, f64)> = Vec::new();

    // Solve the QP for the current data; returns None on failure.
    let solve_qp = |qp: &Qp,
                    solver: &mut Option<DefaultSolver<f64>>,
                    reused: &mut bool,
                    pnz: &[f64],
                    q: &[f64],
                    anz: &[f64],
                    b: &[f64],
                    rho_now: f64,
                    qp_ms: &mut f64,
                    ipm: &mut usize|
     -> Option<QpSol> {
        let t = Instant::now();
        let mut need_new = solver.is_none();
        if let Some(sv) = solver.as_mut() {
            if sv.update_data(&pnz.to_vec(), &q.to_vec(), &anz.to_vec(), &b.to_vec()).is_err() {
                need_new = true;
                *reused = false;
            }
        }
        if need_new {
            let pm = qp.hp.matrix(pnz.to_vec());
            let am = qp.a.matrix(anz.to_vec());
            match DefaultSolver::new(&pm, q, &am, b, &qp.cones(), qp_settings(s, qp.n_slack > 0)) {
                Ok(sv) => *solver = Some(sv),
                Err(_) => return None,
            }
        }
        let sv = solver.as_mut().unwrap();
        if s.qp_tol_adaptive && sv.settings().tol_gap_abs != qp_tol.get() {
            let mut st = sv.settings().clone();
            st.tol_gap_abs = qp_tol.get();
            st.tol_gap_rel = qp_tol.get();
            st.tol_feas = qp_tol.get();
            if sv.update_settings(st).is_err() {
                *reused = false;
            }
        }
        sv.solve();
        *qp_ms += t.elapsed().as_secs_f64() * 1e3;
        let sol = &sv.solution;
        *ipm += sol.iterations as usize;
        if s.verbose {
            eprintln!(
                "  qp: {:?} {} ipm iterations, {:.1} ms (clarabel solve {:.1} ms), KKT nnz {} L nnz {}",
                sol.status,
                sol.iterations,
                t.elapsed().as_secs_f64() * 1e3,
                sol.solve_time * 1e3,
                sv.info.linsolver.nnzA,
                sv.info.linsolver.nnzL
            );
        }
        match sol.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {}
            _ => return None,
        }
        if sol.x.iter().any(|v| !v.is_finite()) {
            return None;
        }
        // undo the 1/rho scaling of the objective: duals and objective in merit units
        Some(QpSol {
            x: sol.x.clone(),
            z: sol.z.iter().map(|v| v * rho_now).collect(),
            obj: sol.obj_val * rho_now,
        })
    };

    while iterations < s.max_iter {
        let t0 = Instant::now();
        let hv = p.hessian_values(&z, &y, s.hess_damping, s.sing_curvature, &qp.scale);
        let pnz_raw = qp.hp.values(&hv);
        let anz = qp.a.values(&qp.a_values(&e.jac));
        let hdata: Vec<(Vec<f64>, Vec<f64>)> = hard
            .iter()
            .enumerate()
            .map(|(l, h)| {
                if l < level {
                    (Vec::new(), Vec::new())
                } else {
                    (h.hp.values(&hv), h.a.values(&h.a_values(&e.jac)))
                }
            })
            .collect();
        eval_ms += t0.elapsed().as_secs_f64() * 1e3;
        let (_, vmax) = merit(p, e.f, &e.c, rho);
        // a feasible iterate needs no more than `rho > |y|_inf` (exact l1 penalty): lower an
        // inflated penalty (raised while a large violation could not be halved within the trust
        // region), else the QP's slack noise (~ qp_tol * rho) swamps the predicted decrease
        if vmax <= s.tol_feas && rho > s.rho_init {
            let ymax = y.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            rho = rho.min((10.0 * ymax).max(s.rho_init));
        }
        let (phi, _) = merit(p, e.f, &e.c, rho);
        let viol_sum = (phi - e.f) / rho;

        // QP with penalty steering
        let mut sol;
        let mut resolves = 0;
        loop {
            iterations += 1;
            sol = None;
            while sol.is_none() && level < hard.len() {
                let (h, (hp_raw, hanz)) = (&hard[level], &hdata[level]);
                let b = h.b_vector(&e.c, &z, delta);
                let q = h.q_vector(&e.grad, rho);
                let pnz: Vec<f64> = hp_raw.iter().map(|v| v / rho).collect();
                let sv = &mut solvers_h[level];
                sol = solve_qp(h, sv, &mut reused, &pnz, &q, hanz, &b, rho, &mut qp_ms, &mut ipm);
                if sol.is_none() {
                    if s.verbose {
                        eprintln!("  qp layout {level} failed: next layout from now on");
                    }
                    level += 1;
                }
            }
            if sol.is_none() {
                let b = qp.b_vector(&e.c, &z, delta);
                let q = qp.q_vector(&e.grad, rho);
                let pnz: Vec<f64> = pnz_raw.iter().map(|v| v / rho).collect();
                sol = solve_qp(&qp, &mut solver, &mut reused, &pnz, &q, &anz, &b, rho, &mut qp_ms, &mut ipm);
            }
            let Some(ref so) = sol else { break };
            let lin: f64 = so.x[nv..].iter().map(|v| v.max(0.0)).sum();
            if lin > s.tol_feas.max(0.5 * viol_sum)
                && rho < s.rho_max
                && resolves < 3
                && iterations < s.max_iter
            {
                rho = (rho * 10.0).min(s.rho_max);
                resolves += 1;
                continue;
            }
            break;
        }
        let Some(so) = sol else {
            qp_failures += 1;
            delta *= 0.25;
            if qp_failures > 5 || delta < s.tr_min {
                status = SqpStatus::NumericalError;
                break;
            }
            continue;
        };
        qp_failures = 0;
        let (phi, _) = merit(p, e.f, &e.c, rho);
        let viol_sum = (phi - e.f) / rho;
        let d = &so.x[..nv];
        let dnorm = d.iter().zip(&qp.tr_scale).map(|(a, b)| (a / b).abs()).fold(0.0, f64::max);
        let pred = rho * viol_sum - so.obj;
        let lin: f64 = so.x[nv..].iter().map(|v| v.max(0.0)).sum();
        let tr_active = dnorm >= 0.999 * delta;
        if s.qp_tol_adaptive {
            // 1e-2 of the larger of the predicted relative decrease and the violation
            let want = 1e-2 * (pred.abs() / e.f.abs().max(1.0)).max(vmax);
            qp_tol.set(want.clamp(s.qp_tol, 1e-5).min(qp_tol.get().max(s.qp_tol)));
        }
        if s.verbose {
            eprintln!(
                "sqp {iterations:4} f {:.6} viol {vmax:.2e} rho {rho:.1e} delta {delta:.2e} |d| {dnorm:.2e} pred {pred:.2e} lin {lin:.2e}",
                e.f
            );
        }
        // convergence
        if vmax <= s.tol_feas && !tr_active && (pred <= s.tol_opt * e.f.abs().max(1.0) || dnorm <= s.tol_step)
        {
            status = SqpStatus::Optimal;
            break;
        }
        if vmax > s.tol_feas
            && rho >= s.rho_max
            && (pred <= s.tol_opt * rho * viol_sum || dnorm <= s.tol_step)
        {
            status = SqpStatus::Infeasible;
            break;
        }
        // trial step
        let t1 = Instant::now();
        let mut zt: Vec<f64> = z.iter().zip(d).map(|(a, b)| a + b).collect();
        clip(&mut zt, &qp.lo, &qp.hi);
        let (ft, ct) = p.constraints(&zt);
        let (phit, _) = merit(p, ft, &ct, rho);
        eval_ms += t1.elapsed().as_secs_f64() * 1e3;
        // nonmonotone reference: the largest merit of the last accepted iterates (current rho)
        let phi_ref = hist.iter().rev().take(s.nonmonotone).map(|&(f, v)| f + rho * v).fold(phi, f64::max);
        let mut ratio = if pred > 0.0 { (phi_ref - phit) / pred } else { -1.0 };
        let mut step_y = so.z.clone();
        if s.verbose {
            eprintln!("      ratio {:.3e} (monotone {:.3e})", ratio, (phi - phit) / pred);
        }
        if ratio < s.tr_eta && s.soc_projection && pred > 0.0 {
            // cheap correction first: restore the dynamics and active rows at z + d by a
            // minimum-norm projection with the Jacobian at z (no QP solve)
            let t2 = Instant::now();
            let mut zp = zt.clone();
            let mut cp = ct.clone();
            let mut fp = ft;
            // rows active in the QP step: c + J d ~ 0 (inequalities), all dynamics rows
            let mut lin = e.c.clone();
            for (t, &(r, col)) in qp.jac_pat.iter().enumerate() {
                lin[r] += e.jac[t] * d[col];
            }
            let md = p.m_dyn();
            let active: Vec<bool> = (0..m_nl).map(|r| r < md || lin[r] <= 1e-6).collect();
            for _ in 0..s.soc_projection_steps {
                // variables at a bound stay there (a correction into the bound would be clipped)
                let fixed: Vec<bool> = (0..nv)
                    .map(|i| {
                        let tol = 1e-9 * qp.scale[i];
                        zp[i] <= qp.lo[i] + tol || zp[i] >= qp.hi[i] - tol
                    })
                    .collect();
                let rows: Vec<bool> = (0..m_nl).map(|r| active[r] || cp[r] < 0.0).collect();
                let Some(dz) = proj.correction(&e.jac, &cp, &rows, &fixed) else { break };
                zp.iter_mut().zip(&dz).for_each(|(a, b)| *a += b);
                clip(&mut zp, &qp.lo, &qp.hi);
                (fp, cp) = p.constraints(&zp);
            }
            let (phip, _) = merit(p, fp, &cp, rho);
            eval_ms += t2.elapsed().as_secs_f64() * 1e3;
            let rp = (phi_ref - phip) / pred;
            if s.verbose {
                let vv: f64 = p.row_violation(&cp).iter().sum();
                eprintln!("      projection ratio {rp:.3e} viol sum {vv:.3e} df {:.3e}", fp - e.f);
            }
            if rp >= s.tr_eta {
                ratio = rp;
                zt = zp;
            }
        }
        if ratio < s.tr_eta && s.second_order_correction && pred > 0.0 && iterations < s.max_iter {
            // second-order correction: c_soc = c(z + d) - J d
            let t2 = Instant::now();
            let mut jd = vec![0.0; m_nl];
            for (t, &(r, col)) in qp.jac_pat.iter().enumerate() {
                jd[r] += e.jac[t] * d[col];
            }
            let csoc: Vec<f64> = ct.iter().zip(&jd).map(|(a, b)| a - b).collect();
            eval_ms += t2.elapsed().as_secs_f64() * 1e3;
            iterations += 1;
            let mut s2o = None;
            if level < hard.len() {
                let (h, (hp_raw, hanz)) = (&hard[level], &hdata[level]);
                let b = h.b_vector(&csoc, &z, delta);
                let q = h.q_vector(&e.grad, rho);
                let pnz: Vec<f64> = hp_raw.iter().map(|v| v / rho).collect();
                let sv = &mut solvers_h[level];
                s2o = solve_qp(h, sv, &mut reused, &pnz, &q, hanz, &b, rho, &mut qp_ms, &mut ipm);
            }
            if s2o.is_none() {
                let b = qp.b_vector(&csoc, &z, delta);
                let q = qp.q_vector(&e.grad, rho);
                let pnz: Vec<f64> = pnz_raw.iter().map(|v| v / rho).collect();
                s2o = solve_qp(&qp, &mut solver, &mut reused, &pnz, &q, &anz, &b, rho, &mut qp_ms, &mut ipm);
            }
            if let Some(s2) = s2o {
                let t3 = Instant::now();
                let mut z2: Vec<f64> = z.iter().zip(&s2.x[..nv]).map(|(a, b)| a + b).collect();
                clip(&mut z2, &qp.lo, &qp.hi);
                let (f2, c2) = p.constraints(&z2);
                let (phi2, _) = merit(p, f2, &c2, rho);
                eval_ms += t3.elapsed().as_secs_f64() * 1e3;
                let r2 = (phi_ref - phi2) / pred;
                if r2 >= s.tr_eta {
                    ratio = r2;
                    zt = z2;
                    step_y = s2.z.clone();
                }
            }
        }
        if ratio >= s.tr_eta {
            hist.push((e.f, viol_sum));
            z = zt;
            let t4 = Instant::now();
            e = p.eval(&z);
            eval_ms += t4.elapsed().as_secs_f64() * 1e3;
            y.copy_from_slice(&step_y[..m_nl]);
            accepted += 1;
            // KKT test at the accepted point with the step's multipliers: stops without the QP
            // that would only confirm convergence
            if s.tol_kkt > 0.0 && !tr_active {
                let (_, vnew) = merit(p, e.f, &e.c, rho);
                let (stat, comp) = qp.kkt_residual(&e.grad, &e.c, &e.jac, &z, &step_y);
                let tol = s.tol_kkt * e.f.abs().max(1.0);
                if s.verbose {
                    eprintln!(
                        "      kkt: viol {vnew:.2e} stationarity {stat:.2e} complementarity {comp:.2e}"
                    );
                }
                if vnew <= s.tol_feas && stat <= tol && comp <= tol {
                    status = SqpStatus::Optimal;
                    break;
                }
            }
            let (_, vnew_g) = merit(p, e.f, &e.c, rho);
            if ratio > 0.75 && tr_active && vnew_g <= s.tr_grow_viol_ratio * vmax.max(s.tol_feas) {
                delta = (s.tr_grow * delta).min(s.tr_max);
            } else if ratio < 0.25 {
                delta = 0.5 * delta.min(dnorm.max(s.tr_min));
            }
        } else {
            delta = 0.25 * delta.min(dnorm.max(s.tr_min));
            if delta < s.tr_min {
                status = if vmax > s.tol_feas { SqpStatus::Infeasible } else { SqpStatus::NumericalError };
                break;
            }
        }
    }
    let (_, vmax) = merit(p, e.f, &e.c, rho);
    let violated = violated_families(p, &e.c, s.tol_feas);
    SqpOutcome {
        status,
        z,
        iterations,
        accepted,
        objective: e.f,
        max_violation: vmax,
        rho,
        violated,
        qp_ms,
        ipm_iterations: ipm,
        eval_ms,
        solver_reused: reused,
    }
}

/// Clamp `z` into `[lo, hi]` component-wise.
pub(crate) fn clip(z: &mut [f64], lo: &[f64], hi: &[f64]) {
    for i in 0..z.len() {
        z[i] = z[i].clamp(lo[i], hi[i]);
    }
}
