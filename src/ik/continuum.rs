//! Positive-dimensional components (self-motion) of the solution set of a 6R pose target.
//!
//! # Method
//! At a configuration `q` solving the target, a rank-deficient Jacobian (`sigma_min <=
//! RANK_TOL sigma_max`) has a null direction `n`. The component through `q` is
//! positive-dimensional when moving along `n` by [`STEP`] rad and re-polishing on the full pose
//! equations gives a point that still solves the target to 1e-13, has moved along `n` (not back to `q`)
//! and is rank-deficient there too. The moving joints are those with `|n_k| > 0.05`. When signs
//! `s_k = +-1` with `sum s_k n_k = 0` exist and `sum s_k q_k` is also unchanged (to 1e-9) at the
//! verified point, the component keeps the relation `sum s_k q_k = c`: `q4 + q6 = c` for aligned
//! wrist axes (a line), `q2 + q3 + q4 + q6 = c` for the planar chain of four parallel axes of a UR
//! at `q5 = 0` (a curve).

use super::{newton, IkSettings, IkSolution, Target};
use crate::kinematics;
use crate::math::{torus_distance, wrap_to_pi};
use crate::robot::Robot;
use serde::Serialize;

/// `sigma_min / sigma_max` below this is a rank-deficient Jacobian.
const RANK_TOL: f64 = 1e-10;
/// Step (rad) along the null direction used to verify a component.
pub const STEP: f64 = 0.01;
/// Number of predictor-corrector steps that must stay on the component.
const WALK_STEPS: usize = 4;
/// A joint moves along a component when its null-direction entry exceeds this.
const MOVING: f64 = 0.05;
/// Residual (m / rad) the re-polished point on a component must reach.
const VERIFY_RESIDUAL: f64 = 1e-13;
/// Joint-value tolerance (rad) of [`Continuum::contains`].
const CONTAINS_TOL: f64 = 1e-5;

/// A one-parameter family of solutions through a configuration.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Continuum {
    /// A configuration on the component (rad, wrapped).
    pub q: Vec<f64>,
    /// Unit tangent of the component at `q` (joint space).
    pub direction: Vec<f64>,
    /// Joints (1-based) that move along the component.
    pub joints: Vec<usize>,
    /// The linear relation the moving joints keep, e.g. `q4 + q6 = 0.700000` (aligned wrist
    /// axes) or `q2 + q3 + q4 + q6 = -1.500000` (four parallel axes); `None` when none was found.
    pub relation: Option<String>,
    /// `(terms, c)`: `sum s_k q_k = c` over `terms = [(k, s_k)]` (0-based joints, `s_k = +-1`).
    #[serde(skip)]
    line: Option<(Vec<(usize, f64)>, f64)>,
}

impl Continuum {
    /// Whether `q` (rad) lies on this component: the fixed joints equal those of [`Self::q`]
    /// (mod 2 pi) and the relation, when known, holds.
    pub fn contains(&self, q: &[f64]) -> bool {
        let moving = |k: usize| self.joints.contains(&(k + 1));
        let fixed_ok =
            (0..q.len()).filter(|&k| !moving(k)).all(|k| wrap_to_pi(q[k] - self.q[k]).abs() <= CONTAINS_TOL);
        fixed_ok
            && match &self.line {
                Some((terms, c)) => {
                    let v: f64 = terms.iter().map(|&(k, sg)| sg * q[k]).sum();
                    wrap_to_pi(v - c).abs() <= CONTAINS_TOL
                }
                None => true,
            }
    }
}

/// The null directions of the Jacobian at `q` (right singular vectors with `sigma <= RANK_TOL
/// sigma_max`); empty when it has full rank.
fn null_directions(robot: &Robot, q: &[f64]) -> Vec<Vec<f64>> {
    let svd = kinematics::jacobian(robot, q).svd(false, true);
    let s = &svd.singular_values;
    let Some(vt) = svd.v_t else { return Vec::new() };
    let mut out: Vec<Vec<f64>> = (0..s.len())
        .filter(|&k| s[k] <= RANK_TOL * s.max())
        .map(|k| vt.row(k).iter().copied().collect())
        .collect();
    if out.len() > 1 {
        // Sums and differences of pairs of null vectors.
        let base = out.clone();
        for a in 0..base.len() {
            for b in a + 1..base.len() {
                for sg in [1.0, -1.0] {
                    let v: Vec<f64> =
                        base[a].iter().zip(&base[b]).map(|(x, y)| (x + sg * y) * 0.5f64.sqrt()).collect();
                    out.push(v);
                }
            }
        }
        // A null space of dimension > 1 mixes the directions: also try the two-joint directions
        // (e_i +- e_j) / sqrt 2 inside it (aligned axes turning against each other).
        let jm = kinematics::jacobian(robot, q);
        let h = std::f64::consts::FRAC_1_SQRT_2;
        for i in 0..q.len() {
            for j in i + 1..q.len() {
                for sg in [1.0, -1.0] {
                    let mut v = nalgebra::Vector6::zeros();
                    v[i] = h;
                    v[j] = sg * h;
                    if (jm * v).norm() <= RANK_TOL * s.max() {
                        out.insert(0, v.iter().copied().collect());
                    }
                }
            }
        }
    }
    out
}

/// The positive-dimensional component through the solution `q` (rad) of `target`, if any.
pub fn continuum_at(robot: &Robot, target: &Target, q: &[f64], settings: &IkSettings) -> Option<Continuum> {
    // On a component every point solves the target to rounding; a pose just off it (isolated
    // solutions on a nearly continuous curve) leaves a residual of the size of the offset.
    let tight = IkSettings { tol_residual: VERIFY_RESIDUAL, max_polish_iter: 100, ..settings.clone() };
    let settings = &tight;
    for n in null_directions(robot, q) {
        for sgn in [1.0, -1.0] {
            let Some(q2) = walk(robot, target, q, &n, sgn, settings) else { continue };
            let joints: Vec<usize> = (0..n.len()).filter(|&k| n[k].abs() > MOVING).map(|k| k + 1).collect();
            let (relation, line) = match relation_of(&joints, &n, q, &q2) {
                Some((terms, c)) => {
                    let mut text = String::new();
                    for (m, &(k, sg)) in terms.iter().enumerate() {
                        let op = match (m, sg > 0.0) {
                            (0, _) => "",
                            (_, true) => " + ",
                            (_, false) => " - ",
                        };
                        text.push_str(&format!("{op}q{}", k + 1));
                    }
                    text.push_str(&format!(" = {c:.6}"));
                    (Some(text), Some((terms, c)))
                }
                None => (None, None),
            };
            let qw: Vec<f64> = q.iter().map(|x| wrap_to_pi(*x)).collect();
            return Some(Continuum { q: qw, direction: n, joints, relation, line });
        }
    }
    None
}

/// Predictor-corrector walk of [`WALK_STEPS`] steps of [`STEP`] rad from `q` along `sgn n`, each
/// polished to [`VERIFY_RESIDUAL`]; every corrected point must lie within `0.1 STEP` of its
/// prediction, have moved at least `0.5 STEP` (mostly along the current tangent) and be
/// rank-deficient, its null direction closest to the previous one giving the next tangent.
/// Near (not on) a continuum pose the polish is pulled to one of the few isolated roots on the
/// nearby curve and fails one of these. Returns the first corrected point.
fn walk(
    robot: &Robot,
    target: &Target,
    q: &[f64],
    n: &[f64],
    sgn: f64,
    settings: &IkSettings,
) -> Option<Vec<f64>> {
    let mut prev = q.to_vec();
    let mut t: Vec<f64> = n.iter().map(|x| sgn * x).collect();
    let mut first = None;
    for _ in 0..WALK_STEPS {
        let pred: Vec<f64> = prev.iter().zip(&t).map(|(a, b)| a + STEP * b).collect();
        let mut q2 = pred.clone();
        newton::polish(robot, target, &mut q2, settings)?;
        let off = q2.iter().zip(&pred).map(|(a, b)| (a - b).powi(2)).sum::<f64>().sqrt();
        let d: Vec<f64> = q2.iter().zip(&prev).map(|(a, b)| a - b).collect();
        let len = d.iter().map(|x| x * x).sum::<f64>().sqrt();
        let along = d.iter().zip(&t).map(|(a, b)| a * b).sum::<f64>();
        if off > 0.1 * STEP || len < 0.5 * STEP || along < 0.99 * len {
            return None;
        }
        let next = null_directions(robot, &q2)
            .into_iter()
            .map(|v| {
                let dot: f64 = v.iter().zip(&t).map(|(a, b)| a * b).sum();
                (dot.abs(), if dot < 0.0 { v.iter().map(|x| -x).collect() } else { v })
            })
            .max_by(|a, b| a.0.total_cmp(&b.0))?;
        if next.0 < 0.9 {
            return None;
        }
        t = next.1;
        if first.is_none() {
            first = Some(q2.clone());
        }
        prev = q2;
    }
    first
}

/// Signs `s` (first `+1`) over the moving `joints` (1-based) with `sum s_k n_k = 0` and `sum s_k
/// q_k` equal at `q` and at the verified point `q2`: the relation `sum s_k q_k = c` (terms
/// 0-based), `c` wrapped.
fn relation_of(joints: &[usize], n: &[f64], q: &[f64], q2: &[f64]) -> Option<(Vec<(usize, f64)>, f64)> {
    let m = joints.len();
    if !(2..=6).contains(&m) {
        return None;
    }
    for bits in 0..1u32 << (m - 1) {
        let terms: Vec<(usize, f64)> = joints
            .iter()
            .enumerate()
            .map(|(t, &k)| (k - 1, if t > 0 && (bits >> (t - 1)) & 1 == 1 { -1.0 } else { 1.0 }))
            .collect();
        let dn: f64 = terms.iter().map(|&(k, sg)| sg * n[k]).sum();
        let dq: f64 = terms.iter().map(|&(k, sg)| sg * wrap_to_pi(q2[k] - q[k])).sum();
        if dn.abs() <= 1e-6 && dq.abs() <= 1e-9 {
            let c = wrap_to_pi(terms.iter().map(|&(k, sg)| sg * q[k]).sum());
            return Some((terms, c));
        }
    }
    None
}

/// Every positive-dimensional component found through `seeds` (solutions of `target`, rad) and
/// through the multi-start Newton solutions of `target` ([`newton::reference_solutions`], 48
/// starts, fixed seed), deduplicated; also returns those multi-start solutions.
pub fn find_continua(
    robot: &Robot,
    target: &Target,
    seeds: &[Vec<f64>],
    settings: &IkSettings,
) -> (Vec<Continuum>, Vec<Vec<f64>>) {
    let mut out: Vec<Continuum> = Vec::new();
    let reference = newton::reference_solutions(robot, target, 48, 0x16b, settings.tol_dedupe);
    for q in seeds.iter().chain(&reference) {
        if out.iter().any(|c| c.contains(q)) {
            continue;
        }
        if newton::residual(robot, target, q) > settings.tol_residual {
            continue;
        }
        if let Some(c) = continuum_at(robot, target, q, settings) {
            out.push(c);
        }
    }
    (out, reference)
}

/// The solutions of `sols` that are roots of `target`: re-polished with the residual tolerance
/// 1e-13 (`VERIFY_RESIDUAL`, at most 100 iterations) they converge, and, re-polished, stay within
/// `settings.tol_dedupe` of a root kept before them only once (the lowest residual is kept).
pub fn roots_only(
    robot: &Robot,
    target: &Target,
    sols: Vec<IkSolution>,
    settings: &IkSettings,
) -> Vec<IkSolution> {
    let tight = IkSettings { tol_residual: VERIFY_RESIDUAL, max_polish_iter: 100, ..settings.clone() };
    let mut out: Vec<IkSolution> = Vec::with_capacity(sols.len());
    for s in sols {
        let mut q = s.q.clone();
        if newton::polish(robot, target, &mut q, &tight).is_none() {
            continue;
        }
        q.iter_mut().for_each(|x| *x = wrap_to_pi(*x));
        let p = IkSolution { multiplicity: s.multiplicity, ..IkSolution::new(robot, target, q) };
        match out.iter().position(|o| torus_distance(&o.q, &p.q) <= settings.tol_dedupe) {
            Some(i) if p.residual < out[i].residual => out[i] = p,
            Some(_) => {}
            None => out.push(p),
        }
    }
    out
}

/// Whether `q` is rank-deficient (see [`continuum_at`]).
pub fn is_singular(robot: &Robot, q: &[f64]) -> bool {
    !null_directions(robot, q).is_empty()
}
