//! Rigorous bounds of `f(q) = det(D J(q))` over boxes and segments.
//!
//! # The bound
//! `f` is a trigonometric polynomial in the joint angles, of degree `d_i` in `q_i`:
//!
//! - Express the Jacobian in a frame attached to link `k` (for a pose task the 6x6 determinant
//!   is invariant under the change of frame and of reference point, which multiplies `J` by an
//!   adjoint matrix of determinant 1; for a position task `det J_v` is invariant under
//!   rotations). In link-`k` coordinates the column of joint `j` depends on `q_i` only if
//!   `j < i <= k` or `k < i < j`, and then with trigonometric degree 1 (it is transformed by
//!   `Ad(exp(xi_i q_i))`, whose entries are linear in `cos q_i`, `sin q_i`). The determinant is
//!   multilinear in the columns, so for a **pose task** (6 joints)
//!   `d_i <= min(i - 1, n - i)` (1-based): `d = (0, 1, 2, 2, 1, 0)`.
//! - **Position task** (3 joints), world frame: `f = det[w_j x (p - o_j)]`. In the frame of
//!   link 2 only the first column depends on `q_2` (`w_1`, `o_1` turn about axis 2 while `p`,
//!   `w_2`, `o_2`, `w_3`, `o_3` stay fixed), so `d_2 <= 1`. For `q_3`, write `r = p - o_3`
//!   (degree 1) and `c_j = w_j x r + w_j x (o_3 - o_j)`; the cubic term
//!   `det[w_1 x r, w_2 x r, w_3 x r] = (w_1 x r) . (r ((w_2 x r) . w_3)) = 0` vanishes, so
//!   `d_3 <= 2`. `d_1 = 0`. So `d = (0, 1, 2)`.
//!
//! Bernstein's inequality for trigonometric polynomials (more generally for entire functions
//! of exponential type `tau` bounded on the real line, `|g'| <= tau sup|g|`) applied to
//! `g(t) = f(c + t delta)`, of type `tau = sum_i d_i |delta_i|`, gives
//! `|g''| <= tau^2 H` with `H = sup |f|` over the whole torus. Taylor's theorem then bounds
//! `f` over the box `|q_i - c_i| <= r_i`:
//!
//! ```text
//! | f(q) - f(c) | <= sum_i |df/dq_i(c)| r_i  +  1/2 H (sum_i d_i r_i)^2  (+ margin)
//! ```
//!
//! with the gradient from [`kinematics::scaled_det_gradient`]. `H` itself is bounded from
//! samples on a torus grid of spacing `h_i`: every point is within `h_i / 2` of a sample, so
//! (Bernstein again, first order) `H <= max_samples |f| / (1 - tau_s)` with
//! `tau_s = sum_i d_i h_i / 2 < 1`.
//!
//! The `margin` (`1e-10 H`) covers floating-point rounding of the evaluations of `f` and its
//! gradient (about `1e-14 H` in practice). The degrees are also checked numerically by a test
//! (the Fourier coefficients above degree `d_i` vanish).
//!
//! [`kinematics::scaled_det_gradient`]: crate::kinematics::scaled_det_gradient

use super::eval::RowModel;
use crate::robot::{Robot, Task, MAX_JOINTS};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// The constants of the bound for one robot.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct DetBound {
    /// Trigonometric degree bound of `det(D J)` per joint.
    pub degrees: [u32; MAX_JOINTS],
    /// Upper bound of `sup |det(D J)|` over the torus (m^3 for position tasks).
    pub sup: f64,
    /// Largest sampled `|det(D J)|`.
    pub sampled_max: f64,
    /// Absolute margin added to every bound (`1e-10 sup`).
    pub margin: f64,
    /// Samples used for `sup`.
    pub samples: u64,
}

/// Degree bounds of `det(D J)` per joint (see the module docs), or `None` for a robot this
/// derivation does not cover (position tasks need 3 joints, pose tasks 6).
pub fn degree_bounds(robot: &Robot) -> Option<[u32; MAX_JOINTS]> {
    let n = robot.dof();
    let mut d = [0u32; MAX_JOINTS];
    match (robot.task, n) {
        (Task::Position, 3) => {
            d[1] = 1;
            d[2] = 2;
        }
        (Task::Pose, 6) => {
            for (i, di) in d.iter_mut().enumerate().take(6) {
                let i1 = i + 1;
                *di = (i1 - 1).min(6 - i1) as u32;
            }
        }
        _ => return None,
    }
    Some(d)
}

impl DetBound {
    /// Compute the bound for `robot`, whose relevant joints are `axes` (0-based, ascending);
    /// the other joints are held at `fixed`. `None` when [`degree_bounds`] does not apply.
    pub fn compute(robot: &Robot, axes: &[usize], fixed: &[f64]) -> Option<DetBound> {
        let degrees = degree_bounds(robot)?;
        let k = axes.len();
        if k == 0 {
            return None;
        }
        // Sample spacing: tau_s = sum_i d_i pi / m_i <= tau_target, split evenly over axes.
        let tau_target: f64 = match k {
            1 | 2 => 0.1,
            3 => 0.3,
            _ => 0.5,
        };
        let m: Vec<usize> = axes
            .iter()
            .map(|&j| {
                let d = degrees[j].max(1) as f64;
                ((k as f64 * std::f64::consts::PI * d / tau_target).ceil() as usize).max(8)
            })
            .collect();
        let tau: f64 =
            axes.iter().zip(&m).map(|(&j, &mi)| degrees[j] as f64 * std::f64::consts::PI / mi as f64).sum();
        debug_assert!(tau < 1.0);
        let inner = axes[k - 1];
        let model = RowModel::new(robot, inner, fixed);
        let rows: usize = m[..k - 1].iter().product();
        let mi = m[k - 1];
        let two_pi = 2.0 * std::f64::consts::PI;
        let max = (0..rows)
            .into_par_iter()
            .map(|row| {
                let mut q = [0.0; MAX_JOINTS];
                q[..fixed.len()].copy_from_slice(fixed);
                let mut rem = row;
                for a in (0..k - 1).rev() {
                    let idx = rem % m[a];
                    rem /= m[a];
                    q[axes[a]] = -std::f64::consts::PI + two_pi * idx as f64 / m[a] as f64;
                }
                let ev = model.row(robot, &q[..robot.dof()]);
                let mut mx: f64 = 0.0;
                for j in 0..mi {
                    let th = -std::f64::consts::PI + two_pi * j as f64 / mi as f64;
                    mx = mx.max(ev.eval(th).abs());
                }
                mx
            })
            .reduce(|| 0.0, f64::max);
        let sup = max / (1.0 - tau);
        Some(DetBound { degrees, sup, sampled_max: max, margin: 1e-10 * sup, samples: (rows * mi) as u64 })
    }

    /// Bound of `|f(q) - f(c)|` over the box `|q_j - c_j| <= r_j` (`r` per joint, 0 for joints
    /// outside the box), given the gradient `g` of `f` at `c`.
    #[inline]
    pub fn box_slack(&self, g: &[f64], r: &[f64]) -> f64 {
        let mut lin = 0.0;
        let mut sigma = 0.0;
        for j in 0..r.len() {
            lin += g[j].abs() * r[j];
            sigma += self.degrees[j] as f64 * r[j];
        }
        lin + 0.5 * self.sup * sigma * sigma + self.margin
    }

    /// Exponential type `sum_j d_j |delta_j|` of `t -> f(a + t delta)`.
    #[inline]
    pub fn segment_type(&self, delta: &[f64]) -> f64 {
        delta.iter().enumerate().map(|(j, d)| self.degrees[j] as f64 * d.abs()).sum()
    }
}

/// Verdict of a bound over a box.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BoxVerdict {
    /// `f >= eps` on the whole box.
    Positive,
    /// `f <= -eps` on the whole box.
    Negative,
    /// `|f| < eps` on the whole box: no subbox can be proven.
    Blocked,
    /// Inconclusive.
    Unknown,
}

/// Classify the box with centre `c` (all joints) and half-widths `r` (per joint).
#[inline]
pub fn classify_box(robot: &Robot, bound: &DetBound, eps: f64, c: &[f64], r: &[f64]) -> BoxVerdict {
    let (f, g) = crate::kinematics::scaled_det_gradient(robot, c);
    let slack = bound.box_slack(&g[..c.len()], r);
    if f - slack >= eps {
        BoxVerdict::Positive
    } else if f + slack <= -eps {
        BoxVerdict::Negative
    } else if f + slack < eps && f - slack > -eps {
        BoxVerdict::Blocked
    } else {
        BoxVerdict::Unknown
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics;
    use crate::robot::bundled;
    use rand::{Rng, SeedableRng};

    /// Fourier coefficients of `t -> f(q + t e_i)` above the degree bound vanish (relative
    /// 1e-9), at 5 random base configurations per robot (seed 3), using 32 samples per period.
    #[test]
    fn degree_bounds_hold() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for name in ["orth3r", "nonorth3r", "crx10ial", "ur10", "jaco2n6"] {
            let r = bundled(name).unwrap();
            let d = degree_bounds(&r).unwrap();
            let n = r.dof();
            for _ in 0..5 {
                let q0: Vec<f64> = (0..n).map(|_| rng.random_range(-3.0..3.0)).collect();
                for (i, &di) in d.iter().enumerate().take(n) {
                    let m = 32;
                    let vals: Vec<f64> = (0..m)
                        .map(|s| {
                            let mut q = q0.clone();
                            q[i] += 2.0 * std::f64::consts::PI * s as f64 / m as f64;
                            kinematics::scaled_det(&r, &q)
                        })
                        .collect();
                    let top = vals.iter().fold(1e-300f64, |a, v| a.max(v.abs()));
                    for kk in (di as usize + 1)..m / 2 {
                        let (mut re, mut im) = (0.0, 0.0);
                        for (s, v) in vals.iter().enumerate() {
                            let ang = 2.0 * std::f64::consts::PI * (kk * s) as f64 / m as f64;
                            re += v * ang.cos();
                            im += v * ang.sin();
                        }
                        let amp = (re * re + im * im).sqrt() / m as f64;
                        assert!(amp <= 1e-9 * top, "{name} joint {} harmonic {kk}: {amp} vs {top}", i + 1);
                    }
                }
            }
        }
    }

    /// The bound encloses `f` on random boxes (10000 samples, seed 5).
    #[test]
    fn box_bound_encloses_samples() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for name in ["orth3r", "nonorth3r", "crx10ial"] {
            let r = bundled(name).unwrap();
            let rel = kinematics::relevant_joints(&r);
            let axes: Vec<usize> = (0..r.dof()).filter(|&i| rel[i]).collect();
            let fixed = crate::aspects::fixed_configuration(&r);
            let b = DetBound::compute(&r, &axes, &fixed).unwrap();
            assert!(b.sup >= b.sampled_max);
            for _ in 0..200 {
                let c: Vec<f64> = (0..r.dof()).map(|_| rng.random_range(-3.0..3.0)).collect();
                let rad: Vec<f64> = (0..r.dof()).map(|_| rng.random_range(0.0..0.3)).collect();
                let (f, g) = kinematics::scaled_det_gradient(&r, &c);
                let slack = b.box_slack(&g[..r.dof()], &rad);
                for _ in 0..50 {
                    let q: Vec<f64> =
                        (0..r.dof()).map(|j| c[j] + rad[j] * rng.random_range(-1.0..1.0)).collect();
                    let fq = kinematics::scaled_det(&r, &q);
                    assert!((fq - f).abs() <= slack, "{name}: |{fq} - {f}| > {slack}");
                }
            }
        }
    }
}
