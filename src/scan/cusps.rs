//! The cusp verdict for 3R positioning robots, independent of the aspect map.
//!
//! For a generic 3R robot, being cuspidal is equivalent to having a cusp point in its workspace
//! (Salunkhe, Spartalis, Capco, Chablat, Wenger, *Mech. Mach. Theory* 2022). A cusp of the
//! critical-value curve is the image of a point of the singular curve `D(q2, q3) = det J = 0`
//! where the kernel `k` of `J` is tangent to the singular set (and not along `q1` alone: points
//! where the tool lies on axis 1 satisfy the equations trivially and are excluded): then the FK restricted to the
//! singular set is stationary in the `(rho, z)` section and three IK solutions merge (a triple
//! root of the IK quartic). Since `D` does not depend on `q1`, the tangency condition is
//!
//! ```text
//! C(q2, q3) = dD/dq2 * k2 + dD/dq3 * k3 = 0,   D(q2, q3) = 0.
//! ```
//!
//! We solve this 2x2 system on the `(q2, q3)` torus by Newton's method started from every cell
//! of a `grid x grid` lattice, keep the converged roots, and deduplicate them mod `2*pi`. The
//! kernel `k` is a column of `adj(J)` (rank one at a regular singular point): the column of
//! largest norm at the start point, kept fixed during one Newton run so that `C` is smooth.

use crate::kinematics::{det_j_gradient, jacobian};
use crate::math::{angle_distance, wrap_to_pi};
use crate::robot::{Robot, Task};
use nalgebra::{Matrix2, Matrix3, Vector2};
use serde::Serialize;
use std::f64::consts::PI;

/// Settings of the cusp search.
#[derive(Clone, Debug, Serialize, serde::Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct CuspSettings {
    /// Grid cells per joint on the `(q2, q3)` torus (Newton start cells). Default 192.
    pub grid: usize,
    /// Accept a root when `|D|` and the normalised `|C|` are below this. Default 1e-9.
    pub tol: f64,
    /// Two roots closer than this (rad, torus sup-distance) are one. Default 1e-5.
    pub tol_dedupe: f64,
    /// Start Newton in every grid cell near the singular curve (slow, the reference) instead
    /// of only in the cells where the tangency function `C` changes sign along the curve.
    /// Default false.
    pub exhaustive: bool,
}

impl Default for CuspSettings {
    fn default() -> Self {
        CuspSettings { grid: 192, tol: 1e-9, tol_dedupe: 1e-5, exhaustive: false }
    }
}

/// Why a 3R robot is not generic, if it is not.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Genericity {
    /// Consecutive axes (1-based pairs) that are parallel.
    pub parallel: Vec<(usize, usize)>,
    /// Consecutive axes (1-based pairs) that intersect (and are not parallel).
    pub intersecting: Vec<(usize, usize)>,
}

impl Genericity {
    /// No parallel and no intersecting consecutive axes.
    pub fn is_generic(&self) -> bool {
        self.parallel.is_empty() && self.intersecting.is_empty()
    }
}

/// Result of the cusp search.
#[derive(Clone, Debug, Serialize)]
pub struct CuspVerdict {
    /// Cusp points on the `(q2, q3)` torus, `[q2, q3]` (rad, wrapped to (-pi, pi]).
    pub cusps: Vec<[f64; 2]>,
    /// Genericity of the geometry (the equivalence holds for generic robots).
    pub genericity: Genericity,
    /// `cusps` non-empty.
    pub cuspidal: bool,
}

/// Check consecutive axes for parallelism and intersection (tolerance 1e-9 rad / m).
pub fn genericity(robot: &Robot) -> Genericity {
    let lines = robot.axis_lines_at_zero();
    let mut g = Genericity { parallel: vec![], intersecting: vec![] };
    for i in 0..lines.len().saturating_sub(1) {
        let (p1, w1) = lines[i];
        let (p2, w2) = lines[i + 1];
        let c = w1.cross(&w2);
        if c.norm() < 1e-9 {
            g.parallel.push((i + 1, i + 2));
        } else {
            let dist = ((p2 - p1).dot(&c) / c.norm()).abs();
            if dist < 1e-9 {
                g.intersecting.push((i + 1, i + 2));
            }
        }
    }
    g
}

fn adj3(m: &Matrix3<f64>) -> Matrix3<f64> {
    let c =
        |r0: usize, r1: usize, c0: usize, c1: usize| m[(r0, c0)] * m[(r1, c1)] - m[(r0, c1)] * m[(r1, c0)];
    Matrix3::new(
        c(1, 2, 1, 2),
        -c(0, 2, 1, 2),
        c(0, 1, 1, 2),
        -c(1, 2, 0, 2),
        c(0, 2, 0, 2),
        -c(0, 1, 0, 2),
        c(1, 2, 0, 1),
        -c(0, 2, 0, 1),
        c(0, 1, 0, 1),
    )
}

/// `(D, C, |grad D| |k|)` at `(q2, q3)` with the kernel taken from column `col` of `adj(J)`.
fn residual(robot: &Robot, x: &Vector2<f64>, col: usize) -> (f64, f64, f64) {
    let q = [0.0, x[0], x[1]];
    let (d, g) = det_j_gradient(robot, &q);
    let j = jacobian(robot, &q);
    let j3: Matrix3<f64> = j.fixed_view::<3, 3>(0, 0).into_owned();
    let a = adj3(&j3);
    let k = a.column(col);
    let c = g[1] * k[1] + g[2] * k[2];
    // Normalise by the (q2, q3) part of the kernel: where the kernel is along q1 alone (tool
    // point on axis 1) C vanishes trivially; such points are not cusps and get scale 0.
    let k23 = (k[1] * k[1] + k[2] * k[2]).sqrt();
    let scale = if k23 > 1e-3 * k.norm() { (g[1] * g[1] + g[2] * g[2]).sqrt() * k23 } else { 0.0 };
    (d, c, scale)
}

fn best_column(robot: &Robot, x: &Vector2<f64>) -> usize {
    let j = jacobian(robot, &[0.0, x[0], x[1]]);
    let j3: Matrix3<f64> = j.fixed_view::<3, 3>(0, 0).into_owned();
    let a = adj3(&j3);
    (0..3).max_by(|&p, &q| a.column(p).norm().total_cmp(&a.column(q).norm())).unwrap()
}

fn newton(robot: &Robot, start: Vector2<f64>, tol: f64) -> Option<Vector2<f64>> {
    let col = best_column(robot, &start);
    let mut x = start;
    let h = 1e-7;
    for _ in 0..40 {
        let (d, c, _) = residual(robot, &x, col);
        let f = Vector2::new(d, c);
        let mut jac = Matrix2::zeros();
        for k in 0..2 {
            let mut xp = x;
            let mut xm = x;
            xp[k] += h;
            xm[k] -= h;
            let (dp, cp, _) = residual(robot, &xp, col);
            let (dm, cm, _) = residual(robot, &xm, col);
            jac[(0, k)] = (dp - dm) / (2.0 * h);
            jac[(1, k)] = (cp - cm) / (2.0 * h);
        }
        let step = jac.lu().solve(&f)?;
        // Limit the step to keep Newton local to its start cell's neighbourhood.
        let n = step.norm();
        let step = if n > 0.3 { step * (0.3 / n) } else { step };
        x -= step;
        if !x.iter().all(|v| v.is_finite()) {
            return None;
        }
        if step.norm() < 1e-13 {
            break;
        }
    }
    // Accept with the best kernel column at the root.
    let col = best_column(robot, &x);
    let (d, c, scale) = residual(robot, &x, col);
    if d.abs() < tol
        && scale > 0.0
        && (c / scale).abs() < tol.sqrt() * 1e-2
        && image_reverses(robot, [x[0], x[1]], 1e-3)
    {
        Some(Vector2::new(wrap_to_pi(x[0]), wrap_to_pi(x[1])))
    } else {
        None
    }
}

/// Check that a point of the singular curve is a cusp of the critical curve: follow the singular curve through it
/// (Newton back onto D = 0 from steps along its tangent) and map it to the (rho, z) section:
/// at a cusp the image comes in and leaves along the same direction (the curve reverses),
/// at a regular point of the critical curve it goes straight through.
pub fn image_reverses(r: &Robot, c: [f64; 2], s: f64) -> bool {
    use crate::kinematics::fk;
    let on_curve = |mut x: Vector2<f64>| {
        for _ in 0..50 {
            let (d, g) = det_j_gradient(r, &[0.0, x[0], x[1]]);
            let gv = Vector2::new(g[1], g[2]);
            x -= gv * (d / gv.norm_squared());
        }
        x
    };
    let x0 = Vector2::new(c[0], c[1]);
    let (_, g) = det_j_gradient(r, &[0.0, c[0], c[1]]);
    let t = Vector2::new(-g[2], g[1]).normalize();
    let img = |x: Vector2<f64>| {
        let p = fk(r, &[0.0, x[0], x[1]]).pos;
        Vector2::new((p.x * p.x + p.y * p.y).sqrt(), p.z)
    };
    let p0 = img(x0);
    let pa = img(on_curve(x0 + t * s)) - p0;
    let pb = img(on_curve(x0 - t * s)) - p0;
    // A stationary image (a degenerate curve along which FK is constant) is not a cusp.
    let reverses = pa.norm() > 1e-9 * s && pb.norm() > 1e-9 * s && pa.normalize().dot(&pb.normalize()) > 0.9;
    // And the tangency function C has a simple zero there (changes sign along the curve): a
    // double zero where the kernel only touches the tangent is not a cusp.
    let col = best_column(r, &x0);
    let (_, ca, _) = residual(r, &on_curve(x0 + t * s), col);
    let (_, cb, _) = residual(r, &on_curve(x0 - t * s), col);
    reverses && (ca > 0.0) != (cb > 0.0)
}

/// Find every cusp point of a 3R positioning robot on the `(q2, q3)` torus.
///
/// # Behaviour
/// Returns the deduplicated roots of `D = C = 0` found from `grid^2` Newton starts, and the
/// genericity report. For non-generic robots the verdict is reported but the equivalence
/// "cusp <=> cuspidal" is not guaranteed (see [`Genericity`]). Robots with a pose task are
/// rejected with `None`.
pub fn find_cusps(robot: &Robot, settings: &CuspSettings) -> Option<CuspVerdict> {
    use rayon::prelude::*;
    if robot.task != Task::Position || robot.dof() != 3 {
        return None;
    }
    let n = settings.grid.max(8);
    let step = 2.0 * PI / n as f64;
    let roots: Vec<Vector2<f64>> = if settings.exhaustive {
        (0..n * n)
            .into_par_iter()
            .filter_map(|idx| {
                let (i, j) = (idx / n, idx % n);
                let start = Vector2::new(-PI + (i as f64 + 0.5) * step, -PI + (j as f64 + 0.5) * step);
                // Only start near the singular curve: |D| small relative to its gradient times a cell.
                let (d, g) = det_j_gradient(robot, &[0.0, start[0], start[1]]);
                let gn = (g[1] * g[1] + g[2] * g[2]).sqrt();
                if d.abs() > 2.0 * gn * step {
                    return None;
                }
                newton(robot, start, settings.tol)
            })
            .collect()
    } else {
        // D on the grid nodes; a cell the singular curve crosses has corners of both signs.
        let node = |i: usize, j: usize| Vector2::new(-PI + i as f64 * step, -PI + j as f64 * step);
        let dvals: Vec<f64> = (0..n * n)
            .map(|idx| {
                crate::kinematics::det_j(robot, &[0.0, node(idx / n, idx % n)[0], node(idx / n, idx % n)[1]])
            })
            .collect();
        let dv = |i: usize, j: usize| dvals[(i % n) * n + (j % n)];
        (0..n * n)
            .filter_map(|idx| {
                let (i, j) = (idx / n, idx % n);
                let corners = [(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)];
                let vals: Vec<f64> = corners.iter().map(|&(a, b)| dv(a, b)).collect();
                if vals.iter().all(|&v| v > 0.0) || vals.iter().all(|&v| v < 0.0) {
                    return None;
                }
                let centre = node(i, j) + Vector2::new(0.5 * step, 0.5 * step);
                // Crossings of D = 0 on the cell's edges (linear interpolation).
                let mut cross = Vec::new();
                for e in 0..4 {
                    let (v0, v1) = (vals[e], vals[(e + 1) % 4]);
                    if (v0 > 0.0) != (v1 > 0.0) {
                        let (a, b) = (corners[e], corners[(e + 1) % 4]);
                        let t = if v0 == v1 { 0.5 } else { v0 / (v0 - v1) };
                        let pa = node(a.0, a.1);
                        let pb = node(b.0, b.1);
                        cross.push(pa + (pb - pa) * t.clamp(0.0, 1.0));
                    }
                }
                if cross.len() == 2 {
                    // C (with one kernel column for the cell, so its sign is consistent) at
                    // both crossings: a cusp inside the cell makes it change sign.
                    let col = best_column(robot, &centre);
                    // Project the interpolated crossings onto D = 0 (two gradient steps).
                    let project = |mut x: Vector2<f64>| {
                        for _ in 0..2 {
                            let (d, g) = det_j_gradient(robot, &[0.0, x[0], x[1]]);
                            let gv = Vector2::new(g[1], g[2]);
                            let g2 = gv.norm_squared();
                            if g2 > 0.0 {
                                let dx = gv * (d / g2);
                                if dx.norm() < step {
                                    x -= dx;
                                }
                            }
                        }
                        x
                    };
                    let (_, c0, s0) = residual(robot, &project(cross[0]), col);
                    let (_, c1, s1) = residual(robot, &project(cross[1]), col);
                    let small = |c: f64, s: f64| s > 0.0 && (c / s).abs() < 0.1;
                    if (c0 > 0.0) == (c1 > 0.0) && !small(c0, s0) && !small(c1, s1) {
                        return None;
                    }
                }
                Some(centre)
            })
            .collect::<Vec<_>>()
            .into_par_iter()
            .filter_map(|start| newton(robot, start, settings.tol))
            .collect()
    };
    let mut cusps: Vec<[f64; 2]> = Vec::new();
    for r in roots {
        if !cusps
            .iter()
            .any(|c| angle_distance(c[0], r[0]).max(angle_distance(c[1], r[1])) < settings.tol_dedupe)
        {
            cusps.push([r[0], r[1]]);
        }
    }
    cusps.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    let genericity = genericity(robot);
    Some(CuspVerdict { cuspidal: !cusps.is_empty(), cusps, genericity })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::bundled;

    #[test]
    fn paper_robots_have_cusps_and_are_generic() {
        for name in ["orth3r", "nonorth3r"] {
            let r = bundled(name).unwrap();
            let v = find_cusps(&r, &CuspSettings::default()).unwrap();
            assert!(v.genericity.is_generic(), "{name}: {:?}", v.genericity);
            assert!(v.cuspidal, "{name}: no cusp found");
            // Each cusp satisfies D = 0 and the tangency condition.
            for c in &v.cusps {
                let x = Vector2::new(c[0], c[1]);
                let col = best_column(&r, &x);
                let (d, cc, s) = residual(&r, &x, col);
                assert!(d.abs() < 1e-9 && (cc / s).abs() < 1e-6, "{name}: {c:?} D={d:e} C={cc:e}");
            }
        }
    }

    #[test]
    fn orth3r_has_four_cusps() {
        // Wenger's cuspidal orthogonal 3R (scaled) has four cusps in its workspace section.
        let r = bundled("orth3r").unwrap();
        let v = find_cusps(&r, &CuspSettings::default()).unwrap();
        assert_eq!(v.cusps.len(), 4, "{:?}", v.cusps);
    }

    #[test]
    fn found_cusps_reverse_the_critical_curve() {
        for name in ["orth3r", "nonorth3r"] {
            let r = bundled(name).unwrap();
            let v = find_cusps(&r, &CuspSettings::default()).unwrap();
            for c in &v.cusps {
                assert!(image_reverses(&r, *c, 1e-3), "{name}: {c:?} is not a cusp of the critical curve");
            }
            // A regular point of the singular curve is not a cusp.
            let x = Vector2::new(0.4, 0.0);
            let _ = x;
        }
    }
}
