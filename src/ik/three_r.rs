//! Every inverse-kinematic solution of a 3R positioning robot: a univariate quartic in the
//! half-angle of joint 3, with lower-degree forms for the degenerate families.
//!
//! # Method
//! The solver works on the canonical chain of [`Robot`] directly, so standard DH, modified DH
//! and URDF robots, base frames and tool offsets are all handled the same way. With
//! `theta_i = sign_i q_i + offset_i`, the tool point `p` (world) satisfies
//!
//! ```text
//! p0 := (base * P_1)^-1 p = Rz(theta_1) v,   v = P_2 Rz(theta_2) w,   w = P_3 Rz(theta_3) t
//! ```
//!
//! with `t` the tool point in the rotated joint-3 frame. Removing `theta_1` leaves the two
//! invariants of a rotation about axis 1, `|p0|^2 = |v|^2` and `p0_z = v_z`, which are linear in
//! `(cos theta_2, sin theta_2)` and trigonometric-linear in `theta_3` (Kohli–Spanos / Wenger's 3R
//! derivation):
//!
//! ```text
//! E1: A1 c2 + B1 s2 + C1 = 0,   (A1, B1) = N(u1) W,   N(u) = [ux uy; uy -ux]
//! E2: A2 c2 + B2 s2 + C2 = 0,   (A2, B2) = N(u2) W
//! ```
//!
//! where `W = (w_x, w_y)` (joint-2 frame), `u1 = 2 b_xy` with `b` the joint-1 origin seen from the
//! joint-2 frame, and `u2 = g_xy` with `g` axis 1 seen from the joint-2 frame (`|u2| = sin
//! alpha_1`). The origin of the joint-1 frame is first moved along axis 1 to the foot of the
//! common normal, so that `u1 . u2 = 0` and `|u1| = 2 a_1`. Eliminating `(c2, s2)` with
//! `c2^2 + s2^2 = 1` gives, after division by `|W|^2`,
//!
//! ```text
//! F(theta_3) = |u2|^2 C1^2 + |u1|^2 C2^2 - 2 (u1.u2) C1 C2 - (u1 x u2)^2 |W|^2 = 0,
//! ```
//!
//! a trigonometric polynomial of degree 2 in `theta_3`. With `theta_3 = phi + 2 atan(x)` it is a
//! quartic in `x`; `phi` is chosen among 8 angles so that `|F(phi + pi)|`, the leading coefficient,
//! is largest: no root sits at `x = infinity`, and `theta_3 = pi` is not special. Real roots are
//! isolated between the critical points of the quartic (found recursively from its derivatives)
//! and refined by safeguarded Newton. Roots separated only by critical values at the quartic's
//! rounding level cannot be told apart in double precision: they are one multiple root (2 at a
//! fold, 3 at a cusp), reported once with its multiplicity ([`ThreeRSolutions::multiplicity`]);
//! the extremum between two resolved roots is never a candidate. Back-substitution solves E1,
//! E2 for `(c2, s2)`, then `theta_1 = atan2(v x p0, v . p0)` in the plane normal to axis 1: each
//! quartic root gives exactly one solution. Every candidate is Newton-polished on the full
//! position equations ([`newton::polish`]); polishing may not move it more than half way to
//! another candidate (it neither creates nor merges roots), and a candidate is kept only if its
//! residual is at most [`IkSettings::tol_residual`].
//!
//! # Degenerate families (lower-degree forms)
//! - axes 1 and 2 parallel (`sin alpha_1 = 0`): E2 reads `C2(theta_3) = 0`, one trigonometric
//!   equation of degree 1; then E1 gives two `theta_2`;
//! - axes 1 and 2 intersecting (`a_1 = 0`): E1 reads `C1(theta_3) = 0`; then E2 gives `theta_2`;
//! - axes 2 and 3 parallel or intersecting: `C1`, `C2` and `|W|^2` are polynomials in one
//!   function `Y(theta_3) = y0 + rho cos(theta_3 - phi0)` (`|w|^2`, resp. `w_z`), so `F` is a
//!   quadratic in `Y`.
//!
//! Configurations where a joint is free (the target on axis 1, the tool point on axis 3, ...) have
//! infinitely many solutions; the solver then returns the isolated representatives it finds and
//! says so in [`ThreeRSolutions::note`].

use super::{newton, IkSettings, Target};
use crate::math::{torus_distance, wrap_to_pi, Frame};
use crate::robot::Robot;
use nalgebra::Vector3;
use std::f64::consts::PI;

/// Sines below this (dimensionless) make two axes parallel.
const ANGLE_TOL: f64 = 1e-10;
/// Lengths below this fraction of the robot's size are zero.
const LENGTH_TOL: f64 = 1e-10;
/// A critical value of the quartic below this fraction of its term magnitude is a candidate
/// double root.
const NEAR_ROOT_TOL: f64 = 1e-10;
/// Rounding level of the elimination function `F(theta_3)`, relative to the magnitude of the
/// terms summed into it: a critical value below it is zero in double precision. Roots separated
/// only by such critical points cannot be told apart and are one multiple root.
const QUARTIC_NOISE: f64 = 16.0 * f64::EPSILON;
/// `|cos| <= 1 + this` is clamped to 1 (tangent, double solution).
const COS_SLACK: f64 = 1e-8;

/// `k0 + kc cos(theta) + ks sin(theta)`.
type Trig1 = [f64; 3];
/// `a0 + a1 cos(theta) + b1 sin(theta) + a2 cos(2 theta) + b2 sin(2 theta)`.
type Trig2 = [f64; 5];

/// Geometry class of a 3R positioning chain, which selects the elimination the solver uses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Family {
    /// Axes 1 and 2 parallel (`sin alpha_1 = 0`): `C2(theta_3) = 0` then two `theta_2`.
    ParallelAxes12,
    /// Axes 1 and 2 intersect (`a_1 = 0`): `C1(theta_3) = 0` then two `theta_2`.
    IntersectingAxes12,
    /// Axes 2 and 3 parallel: a quadratic in `|w|^2`.
    ParallelAxes23,
    /// Axes 2 and 3 intersect at height `h` (m) on axis 2: a quadratic in `w_z`.
    IntersectingAxes23 {
        /// Height (m) of the intersection point along axis 2 in the joint-2 frame.
        h: f64,
    },
    /// The general case: a quartic in `tan((theta_3 - phi) / 2)`.
    General,
}

/// The precomputed geometry of a 3R positioning chain.
#[derive(Clone, Debug)]
pub struct ThreeR {
    /// World point -> joint-1 frame (before its rotation): `(base * P_1)^-1`.
    to_frame1: Frame,
    /// `P_2` as in the robot.
    p2: Frame,
    /// Shift (m) of the joint-1 origin along axis 1 to the foot of the common normal.
    lambda: f64,
    /// `b = P_2.rot^T (P_2.pos - lambda e3)`.
    b: Vector3<f64>,
    /// Axis 1 in joint-2 coordinates: `P_2.rot^T e3`.
    g: Vector3<f64>,
    /// `w(theta_3) = w0 + wc cos + ws sin` (joint-2 frame, m).
    w0: Vector3<f64>,
    wc: Vector3<f64>,
    ws: Vector3<f64>,
    /// `(sign_i, offset_i)`.
    joint: [(f64, f64); 3],
    /// Robot size (m) for relative length tolerances.
    scale: f64,
    family: Family,
}

/// Why a target has no finite set of solutions, or none at all.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Note {
    /// No real solution: the target is outside the workspace.
    Unreachable,
    /// Infinitely many solutions (a joint is free); the text says which.
    SelfMotion(String),
}

/// Result of [`solve_3r`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ThreeRSolutions {
    /// Distinct solutions (rad), wrapped to `(-pi, pi]`, each with residual at most
    /// [`IkSettings::tol_residual`].
    pub q: Vec<[f64; 3]>,
    /// Multiplicity of each solution (same order as `q`): 1 for a simple root (Newton
    /// converges to it quadratically); 2 (3, at a cusp) for a double (triple) root of the
    /// elimination quartic whose roots double precision cannot tell apart (separated only by
    /// critical values below the quartic's rounding level), reported once. In the general
    /// family the solutions counted with multiplicity are the real roots of the quartic: even in
    /// number and at most 4.
    pub multiplicity: Vec<u8>,
    /// Set when the target is unreachable or has infinitely many solutions.
    pub note: Option<Note>,
}

impl ThreeR {
    /// Precompute the geometry of a 3-joint robot. Returns `None` when `robot.dof() != 3`.
    pub fn new(robot: &Robot) -> Option<ThreeR> {
        if robot.dof() != 3 {
            return None;
        }
        let j = &robot.joints;
        let to_frame1 = robot.base.mul(&j[0].pre).inverse();
        let p2 = j[1].pre;
        let p3 = j[2].pre;
        let t = robot.flange.mul(&robot.tool).pos;
        let scale = (p2.pos.norm() + p3.pos.norm() + t.norm()).max(1e-300);
        let len_tol = LENGTH_TOL * scale;

        let e3 = Vector3::z();
        let g: Vector3<f64> = p2.rot.transpose() * e3;
        let b_orig: Vector3<f64> = p2.rot.transpose() * p2.pos;
        let s12 = g.xy().norm();
        let parallel12 = s12 <= ANGLE_TOL;
        let lambda = if parallel12 { 0.0 } else { b_orig.xy().dot(&g.xy()) / (s12 * s12) };
        let b = b_orig - g * lambda;
        let a12 = b.xy().norm();

        let r1: Vector3<f64> = p3.rot.column(0).into_owned();
        let r2: Vector3<f64> = p3.rot.column(1).into_owned();
        let r3: Vector3<f64> = p3.rot.column(2).into_owned();
        let w0 = p3.pos + r3 * t.z;
        let wc = r1 * t.x + r2 * t.y;
        let ws = r2 * t.x - r1 * t.y;

        let s23 = r3.xy().norm();
        let family = if parallel12 {
            Family::ParallelAxes12
        } else if a12 <= len_tol {
            Family::IntersectingAxes12
        } else if s23 <= ANGLE_TOL {
            Family::ParallelAxes23
        } else {
            // Distance between axis 2 (the z axis) and axis 3 (through p3.pos along r3).
            let n = Vector3::new(-r3.y, r3.x, 0.0) / s23;
            let dist = p3.pos.dot(&n).abs();
            if dist <= len_tol {
                let mu = -p3.pos.xy().dot(&r3.xy()) / (s23 * s23);
                Family::IntersectingAxes23 { h: p3.pos.z + mu * r3.z }
            } else {
                Family::General
            }
        };
        let mut joint = [(1.0, 0.0); 3];
        for (k, jt) in j.iter().enumerate() {
            joint[k] = (jt.sign, jt.offset);
        }
        Some(ThreeR { to_frame1, p2, lambda, b, g, w0, wc, ws, joint, scale, family })
    }

    /// The geometry class used by the solver.
    pub fn family(&self) -> Family {
        self.family
    }

    /// Raw (unpolished) candidates `(theta_1, theta_2, theta_3)` (chain angles, rad) for the
    /// world target point `p` (m), written to `out` with their multiplicities in `mult`;
    /// returns a note.
    fn candidates(&self, p: &Vector3<f64>, out: &mut Vec<[f64; 3]>, mult: &mut Vec<u8>) -> Option<Note> {
        let len_tol = LENGTH_TOL * self.scale;
        let p0 = self.to_frame1.apply(p);
        let mut p0s = p0;
        p0s.z -= self.lambda;
        let (b, g) = (&self.b, &self.g);
        let (w0, wc, ws) = (&self.w0, &self.wc, &self.ws);
        let wx: Trig1 = [w0.x, wc.x, ws.x];
        let wy: Trig1 = [w0.y, wc.y, ws.y];
        let wz: Trig1 = [w0.z, wc.z, ws.z];
        // |w|^2 is trigonometric-linear because wc, ws are orthogonal with equal norms.
        let wsq: Trig1 = [
            w0.norm_squared() + 0.5 * (wc.norm_squared() + ws.norm_squared()),
            2.0 * w0.dot(wc),
            2.0 * w0.dot(ws),
        ];
        let a1 = lin2(2.0 * b.x, &wx, 2.0 * b.y, &wy);
        let b1 = lin2(2.0 * b.y, &wx, -2.0 * b.x, &wy);
        let mut c1 = lin2(1.0, &wsq, 2.0 * b.z, &wz);
        c1[0] += b.norm_squared() - p0s.norm_squared();
        let a2 = lin2(g.x, &wx, g.y, &wy);
        let b2 = lin2(g.y, &wx, -g.x, &wy);
        let mut c2 = lin2(g.z, &wz, 0.0, &wz);
        c2[0] += (self.p2.pos.z - self.lambda) - p0s.z;

        let mut note = None;
        let mut th3 = [0.0f64; 8];
        let mut m3 = [1u8; 8];
        let mut n3 = 0usize;
        let mut push3 = |x: f64, m: u8, n3: &mut usize| {
            if *n3 < th3.len() {
                th3[*n3] = x;
                m3[*n3] = m;
                *n3 += 1;
            }
        };
        let mut two_branch: Option<bool> = None; // Some(true): theta_2 from E1, Some(false): from E2
        match self.family {
            Family::ParallelAxes12 | Family::IntersectingAxes12 => {
                let (eq, from_e1) =
                    if self.family == Family::ParallelAxes12 { (c2, true) } else { (c1, false) };
                two_branch = Some(from_e1);
                let tol = if from_e1 { len_tol } else { len_tol * self.scale };
                match trig1_roots(&eq, tol) {
                    TrigRoots::Roots(r, k) => {
                        let m = if k == 1 { 2 } else { 1 };
                        for &x in &r[..k] {
                            push3(x, m, &mut n3);
                        }
                    }
                    TrigRoots::None => {}
                    TrigRoots::All => {
                        note = Some(Note::SelfMotion(
                            "joint 3 is free (the tool point moves on a sphere or plane \
                             independent of theta_3)"
                                .into(),
                        ));
                        for k in 0..4 {
                            push3(-PI + 0.5 * PI * k as f64, 1, &mut n3);
                        }
                    }
                }
            }
            Family::ParallelAxes23 | Family::IntersectingAxes23 { .. } => {
                // C1 = c10 + c11 Y, C2 = c20 + c21 Y, |W|^2 = v0 + v1 Y + v2 Y^2, with
                // Y = |w|^2 (parallel axes: w_z constant) or Y = w_z (intersecting axes: w on
                // the sphere about (0, 0, h), |w|^2 = k + 2 h w_z).
                let (y, c11, c21, v0, v1, v2, y_tol) = match self.family {
                    Family::ParallelAxes23 => (wsq, 1.0, 0.0, -w0.z * w0.z, 1.0, 0.0, len_tol * self.scale),
                    Family::IntersectingAxes23 { h } => {
                        let k = wsq[0] - 2.0 * h * wz[0];
                        (wz, 2.0 * h + 2.0 * b.z, g.z, k, 2.0 * h, -1.0, len_tol)
                    }
                    _ => unreachable!(),
                };
                let c10 = c1[0] - c11 * y[0];
                let c20 = c2[0] - c21 * y[0];
                let u1sq = 4.0 * b.xy().norm_squared();
                let u2sq = g.xy().norm_squared();
                let d = 2.0 * b.xy().dot(&g.xy());
                let x = u1sq * u2sq - d * d;
                let qa = u2sq * c11 * c11 + u1sq * c21 * c21 - 2.0 * d * c11 * c21 - x * v2;
                let qb = 2.0 * u2sq * c10 * c11 + 2.0 * u1sq * c20 * c21
                    - 2.0 * d * (c10 * c21 + c11 * c20)
                    - x * v1;
                let qc = u2sq * c10 * c10 + u1sq * c20 * c20 - 2.0 * d * c10 * c20 - x * v0;
                let rho = y[1].hypot(y[2]);
                if rho <= y_tol {
                    note = Some(Note::SelfMotion("joint 3 is free (the tool point lies on axis 3)".into()));
                    for k in 0..4 {
                        push3(-PI + 0.5 * PI * k as f64, 1, &mut n3);
                    }
                } else {
                    let phi0 = y[2].atan2(y[1]);
                    let mut ys = [0.0; 2];
                    let ny = quadratic_roots(qa, qb, qc, &mut ys);
                    for &yy in &ys[..ny] {
                        let cx = (yy - y[0]) / rho;
                        if cx.abs() <= 1.0 + COS_SLACK {
                            let a = cx.clamp(-1.0, 1.0).acos();
                            push3(phi0 + a, if a > 0.0 { 1 } else { 2 }, &mut n3);
                            if a > 0.0 {
                                push3(phi0 - a, 1, &mut n3);
                            }
                        }
                    }
                }
            }
            Family::General => {
                let u1 = 2.0 * b.xy();
                let u2 = g.xy();
                let u1sq = u1.norm_squared();
                let u2sq = u2.norm_squared();
                let d = u1.dot(&u2);
                let x = u1sq * u2sq - d * d;
                let mut f: Trig2 = [0.0; 5];
                add_scaled(&mut f, &mul1(&c1, &c1), u2sq);
                add_scaled(&mut f, &mul1(&c2, &c2), u1sq);
                add_scaled(&mut f, &mul1(&c1, &c2), -2.0 * d);
                add_scaled(&mut f, &mul1(&wx, &wx), -x);
                add_scaled(&mut f, &mul1(&wy, &wy), -x);
                // Rounding bound of F: the magnitudes of the terms summed into it.
                let mag1 = |k: &Trig1| k[0].abs() + k[1].abs() + k[2].abs();
                let c1m = mag1(&wsq) + 2.0 * b.z.abs() * mag1(&wz) + b.norm_squared() + p0s.norm_squared();
                let c2m = g.z.abs() * mag1(&wz) + (self.p2.pos.z - self.lambda).abs() + p0s.z.abs();
                let fmag = u2sq * c1m * c1m
                    + u1sq * c2m * c2m
                    + 2.0 * d.abs() * c1m * c2m
                    + x.abs() * (mag1(&wx).powi(2) + mag1(&wy).powi(2));
                let mut roots = [0.0; 8];
                let mut mults = [1u8; 8];
                match trig2_roots(&f, QUARTIC_NOISE * fmag, &mut roots, &mut mults) {
                    Some(k) => {
                        for (&r, &m) in roots[..k].iter().zip(&mults[..k]) {
                            push3(r, m, &mut n3);
                        }
                    }
                    None => {
                        note = Some(Note::SelfMotion(
                            "joint 3 is free (the elimination polynomial vanishes identically)".into(),
                        ));
                        for k in 0..4 {
                            push3(-PI + 0.5 * PI * k as f64, 1, &mut n3);
                        }
                    }
                }
            }
        }

        let on_axis1 = p0.xy().norm() <= len_tol;
        if on_axis1 && note.is_none() {
            note = Some(Note::SelfMotion(
                "joint 1 is free (the target lies on axis 1); representatives with theta_1 = 0".into(),
            ));
        }
        for (&t3, &m) in th3[..n3].iter().zip(&m3[..n3]) {
            let (s3, c3) = t3.sin_cos();
            let ev = |k: &Trig1| k[0] + k[1] * c3 + k[2] * s3;
            let (ea1, eb1, ec1) = (ev(&a1), ev(&b1), ev(&c1));
            let (ea2, eb2, ec2) = (ev(&a2), ev(&b2), ev(&c2));
            let mut th2 = [0.0f64; 2];
            let mut n2 = 0;
            let mut tangent2 = false;
            match two_branch {
                Some(from_e1) => {
                    let (a, bb, c) = if from_e1 { (ea1, eb1, ec1) } else { (ea2, eb2, ec2) };
                    n2 = trig_eq(a, bb, c, &mut th2);
                    tangent2 = n2 == 1;
                }
                None => {
                    let det = ea1 * eb2 - ea2 * eb1;
                    if det != 0.0 && det.is_finite() {
                        let c = (-ec1 * eb2 + ec2 * eb1) / det;
                        let s = (-ea1 * ec2 + ea2 * ec1) / det;
                        th2[0] = s.atan2(c);
                        n2 = 1;
                    }
                }
            }
            for &t2 in &th2[..n2] {
                let w = w0 + wc * c3 + ws * s3;
                let v = self.p2.pos + self.p2.rot * rotz(t2, &w);
                let t1 =
                    if on_axis1 { 0.0 } else { (v.x * p0.y - v.y * p0.x).atan2(v.x * p0.x + v.y * p0.y) };
                out.push([t1, t2, t3]);
                mult.push(if tangent2 { m.max(2) } else { m });
            }
        }
        if out.is_empty() && note.is_none() {
            note = Some(Note::Unreachable);
        }
        note
    }

    /// Every solution (rad, wrapped to `(-pi, pi]`, distinct at `settings.tol_dedupe`) that
    /// puts the tool point of `robot` at the world point `p` (m) with residual at most
    /// `settings.tol_residual` (m). `robot` must be the robot this geometry was built from.
    pub fn solve(&self, robot: &Robot, p: &Vector3<f64>, settings: &IkSettings) -> ThreeRSolutions {
        let mut cand = Vec::with_capacity(8);
        let mut cand_mult = Vec::with_capacity(8);
        let mut note = self.candidates(p, &mut cand, &mut cand_mult);
        let target = Target::Position(*p);
        let raw: Vec<[f64; 3]> = cand
            .iter()
            .map(|th| {
                std::array::from_fn(|k| {
                    let (s, o) = self.joint[k];
                    wrap_to_pi((th[k] - o) * s)
                })
            })
            .collect();
        // In the general family every candidate is one root (or one multiple root) of the
        // quartic, distinct from the others by construction: none is merged with another. The
        // other families and self-motion representatives can repeat a solution.
        let dedupe = self.family != Family::General || note.is_some();
        let mut q_out: Vec<[f64; 3]> = Vec::with_capacity(cand.len());
        let mut res_out: Vec<f64> = Vec::with_capacity(cand.len());
        let mut multiplicity: Vec<u8> = Vec::with_capacity(cand.len());
        for (i, q0) in raw.iter().enumerate() {
            // Polishing refines a root, it never moves a candidate onto another one's root:
            // the polished point must stay within half the distance to the nearest other
            // candidate, else the unpolished candidate is kept when it meets the tolerance.
            let reach = 0.5
                * raw
                    .iter()
                    .enumerate()
                    .filter(|&(j, _)| j != i)
                    .map(|(_, o)| torus_distance(o, q0))
                    .fold(f64::INFINITY, f64::min);
            let mut q = *q0;
            let r = match newton::polish(robot, &target, &mut q, settings) {
                Some(r) if torus_distance(&q, q0) < reach => r,
                _ => {
                    q = *q0;
                    let r = newton::residual(robot, &target, &q);
                    if r > settings.tol_residual {
                        continue;
                    }
                    r
                }
            };
            for x in q.iter_mut() {
                *x = wrap_to_pi(*x);
            }
            let m = cand_mult[i];
            match dedupe
                .then(|| q_out.iter().position(|o| torus_distance(o, &q) <= settings.tol_dedupe))
                .flatten()
            {
                Some(j) => {
                    multiplicity[j] = multiplicity[j].max(m);
                    if r < res_out[j] {
                        q_out[j] = q;
                        res_out[j] = r;
                    }
                }
                None => {
                    q_out.push(q);
                    res_out.push(r);
                    multiplicity.push(m);
                }
            }
        }
        if q_out.is_empty() && note.is_none() {
            note = Some(Note::Unreachable);
        }
        if !q_out.is_empty() && note == Some(Note::Unreachable) {
            note = None;
        }
        ThreeRSolutions { q: q_out, multiplicity, note }
    }
}

/// Every IK solution of a 3R positioning robot for the world tool point `p` (m).
///
/// # Returns
/// Distinct solutions (rad) wrapped to `(-pi, pi]`, each reproducing `p` to
/// `settings.tol_residual` (m) after Newton polishing; an empty list with
/// [`Note::Unreachable`] outside the workspace. Returns an empty set with a note when the robot
/// does not have 3 joints. See the module documentation for the method.
///
/// # Example
/// ```
/// use cuspidal::ik::{three_r, IkSettings};
/// use cuspidal::robot::bundled;
/// let r = bundled("orth3r").unwrap();
/// let q = [0.3, -1.2, 2.0];
/// let p = cuspidal::kinematics::fk(&r, &q).pos;
/// let sols = three_r::solve_3r(&r, &p, &IkSettings::default());
/// assert!(sols.q.iter().any(|s| cuspidal::math::torus_distance(s, &q) < 1e-8));
/// assert!(sols.q.len() == 2 || sols.q.len() == 4);
/// ```
pub fn solve_3r(robot: &Robot, p: &Vector3<f64>, settings: &IkSettings) -> ThreeRSolutions {
    match ThreeR::new(robot) {
        Some(g) => g.solve(robot, p, settings),
        None => ThreeRSolutions {
            q: Vec::new(),
            multiplicity: Vec::new(),
            note: Some(Note::SelfMotion(format!("not a 3-joint robot ({} joints)", robot.dof()))),
        },
    }
}

#[inline]
fn rotz(t: f64, w: &Vector3<f64>) -> Vector3<f64> {
    let (s, c) = t.sin_cos();
    Vector3::new(c * w.x - s * w.y, s * w.x + c * w.y, w.z)
}

#[inline]
fn lin2(a: f64, x: &Trig1, b: f64, y: &Trig1) -> Trig1 {
    [a * x[0] + b * y[0], a * x[1] + b * y[1], a * x[2] + b * y[2]]
}

/// Product of two degree-1 trigonometric polynomials, in harmonic form.
#[inline]
fn mul1(p: &Trig1, q: &Trig1) -> Trig2 {
    [
        p[0] * q[0] + 0.5 * (p[1] * q[1] + p[2] * q[2]),
        p[0] * q[1] + p[1] * q[0],
        p[0] * q[2] + p[2] * q[0],
        0.5 * (p[1] * q[1] - p[2] * q[2]),
        0.5 * (p[1] * q[2] + p[2] * q[1]),
    ]
}

#[inline]
fn add_scaled(acc: &mut Trig2, x: &Trig2, f: f64) {
    for k in 0..5 {
        acc[k] += f * x[k];
    }
}

/// Solutions `theta` (rad) of `a cos(theta) + b sin(theta) + c = 0`: 0, 1 (tangent) or 2.
fn trig_eq(a: f64, b: f64, c: f64, out: &mut [f64; 2]) -> usize {
    let rho = a.hypot(b);
    if rho == 0.0 || !rho.is_finite() {
        return 0;
    }
    let x = -c / rho;
    if x.abs() > 1.0 + COS_SLACK {
        return 0;
    }
    let phi = b.atan2(a);
    let d = x.clamp(-1.0, 1.0).acos();
    out[0] = phi + d;
    if d > 0.0 {
        out[1] = phi - d;
        2
    } else {
        1
    }
}

enum TrigRoots {
    Roots([f64; 2], usize),
    None,
    All,
}

/// Roots of a degree-1 trigonometric polynomial; `tol` decides when it is constant / zero.
fn trig1_roots(k: &Trig1, tol: f64) -> TrigRoots {
    let rho = k[1].hypot(k[2]);
    if rho <= tol {
        return if k[0].abs() <= tol { TrigRoots::All } else { TrigRoots::None };
    }
    let mut r = [0.0; 2];
    let n = trig_eq(k[1], k[2], k[0], &mut r);
    TrigRoots::Roots(r, n)
}

/// Real roots `theta` (rad) of a degree-2 trigonometric polynomial, via the quartic in
/// `x = tan((theta - phi) / 2)` with the shift `phi` that maximises the leading coefficient.
/// Roots that double precision cannot tell apart are one root with its multiplicity in
/// `mult` (see [`quartic_root_clusters`]). `None` when `f` vanishes identically.
/// `noise` bounds the rounding error of `F` (any `theta`).
fn trig2_roots(f: &Trig2, noise: f64, out: &mut [f64; 8], mult: &mut [u8; 8]) -> Option<usize> {
    let fmax = f.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    if fmax == 0.0 || !fmax.is_finite() {
        return if fmax == 0.0 { None } else { Some(0) };
    }
    // Sample F at k pi / 4 and put the largest |F| at x = infinity.
    let h = std::f64::consts::FRAC_1_SQRT_2;
    let cs: [(f64, f64); 8] =
        [(1.0, 0.0), (h, h), (0.0, 1.0), (-h, h), (-1.0, 0.0), (-h, -h), (0.0, -1.0), (h, -h)];
    let mut best = (0usize, -1.0f64);
    for (k, &(c, s)) in cs.iter().enumerate() {
        let c2 = c * c - s * s;
        let s2 = 2.0 * s * c;
        let v = (f[0] + f[1] * c + f[2] * s + f[3] * c2 + f[4] * s2).abs();
        if v > best.1 {
            best = (k, v);
        }
    }
    if best.1 <= 1e-14 * fmax {
        // |F| tiny at 8 points of a degree-2 trigonometric polynomial: F = 0 identically.
        return None;
    }
    let theta_star = best.0 as f64 * PI / 4.0;
    let phi = theta_star - PI;
    let (s1, c1) = phi.sin_cos();
    let (s2, c2) = (2.0 * phi).sin_cos();
    let a0 = f[0];
    let a1 = f[1] * c1 + f[2] * s1;
    let b1 = f[2] * c1 - f[1] * s1;
    let a2 = f[3] * c2 + f[4] * s2;
    let b2 = f[4] * c2 - f[3] * s2;
    // (1 + x^2)^2 F(phi + 2 atan x), ascending powers.
    let p = [a0 + a1 + a2, 2.0 * b1 + 4.0 * b2, 2.0 * a0 - 6.0 * a2, 2.0 * b1 - 4.0 * b2, a0 - a1 + a2];
    let mut xs = [0.0; 8];
    let n = quartic_root_clusters(&p, noise, &mut xs, mult);
    for (o, x) in out.iter_mut().zip(&xs[..n]) {
        *o = phi + 2.0 * x.atan();
    }
    Some(n)
}

/// Horner evaluation of `sum c[i] x^i` and its derivative.
#[inline]
fn horner(c: &[f64], x: f64) -> (f64, f64) {
    let mut p = 0.0;
    let mut dp = 0.0;
    for &ci in c.iter().rev() {
        dp = dp * x + p;
        p = p * x + ci;
    }
    (p, dp)
}

/// `sum |c[i]| |x|^i`, the magnitude of the terms of a polynomial at `x`.
#[inline]
fn term_scale(c: &[f64], x: f64) -> f64 {
    let ax = x.abs();
    c.iter().rev().fold(0.0, |acc, ci| acc * ax + ci.abs())
}

/// Real roots of `qa y^2 + qb y + qc` (stable formula); a slightly negative discriminant
/// gives the double root as a candidate. Degenerates to the linear case when `qa` vanishes.
fn quadratic_roots(qa: f64, qb: f64, qc: f64, out: &mut [f64; 2]) -> usize {
    let m = qa.abs().max(qb.abs()).max(qc.abs());
    if m == 0.0 || !m.is_finite() {
        return 0;
    }
    if qa.abs() <= 1e-14 * m {
        if qb.abs() <= 1e-14 * m {
            return 0;
        }
        out[0] = -qc / qb;
        return 1;
    }
    let disc = qb * qb - 4.0 * qa * qc;
    if disc < 0.0 {
        if disc >= -NEAR_ROOT_TOL * (qb * qb + (4.0 * qa * qc).abs()) {
            out[0] = -qb / (2.0 * qa);
            return 1;
        }
        return 0;
    }
    let sq = disc.sqrt();
    let qq = -0.5 * (qb + if qb >= 0.0 { sq } else { -sq });
    out[0] = qq / qa;
    if qq != 0.0 {
        out[1] = qc / qq;
        2
    } else {
        out[1] = 0.0;
        1
    }
}

/// Safeguarded Newton for a root of `c` in `[lo, hi]` where `flo = f(lo)` and `fhi = f(hi)`
/// differ in sign, started at the secant point.
fn bracketed_root(c: &[f64], lo: f64, hi: f64, flo: f64, fhi: f64) -> f64 {
    // Orient so that f(neg) < 0 < f(pos).
    let (mut neg, mut pos) = if flo < 0.0 { (lo, hi) } else { (hi, lo) };
    let sec = lo - flo * (hi - lo) / (fhi - flo);
    let mut x = if sec > lo && sec < hi { sec } else { 0.5 * (lo + hi) };
    for _ in 0..100 {
        let (f, df) = horner(c, x);
        // At the rounding floor of the evaluation: x is a root to working accuracy.
        if f == 0.0 || f.abs() <= 4.0 * f64::EPSILON * term_scale(c, x) {
            return x;
        }
        if f < 0.0 {
            neg = x;
        } else {
            pos = x;
        }
        let (a, b) = if neg < pos { (neg, pos) } else { (pos, neg) };
        let nx = x - f / df;
        let xn = if df != 0.0 && nx > a && nx < b { nx } else { 0.5 * (a + b) };
        // x = tan(theta / 2) with |x| of order 1 (the largest |F| is put at infinity): an
        // absolute tolerance of a few ulps of max(|x|, 1) is far below what the final Newton
        // polish on the full equations corrects.
        let tol = 4.0 * f64::EPSILON * x.abs().max(1.0);
        if (xn - x).abs() <= tol || b - a <= tol {
            return xn;
        }
        x = xn;
    }
    x
}

/// Real roots of a polynomial of degree `c.len() - 1 <= 4` with `c[deg] != 0`, in `[-bound,
/// bound]`, sorted; roots are isolated between the critical points (sign changes only).
fn poly_real_roots(c: &[f64], bound: f64, out: &mut [f64; 8]) -> usize {
    let deg = c.len() - 1;
    match deg {
        0 => 0,
        1 => {
            out[0] = -c[0] / c[1];
            1
        }
        _ => {
            let mut dc = [0.0; 4];
            for i in 0..deg {
                dc[i] = (i + 1) as f64 * c[i + 1];
            }
            let mut crit = [0.0; 8];
            let nc = if deg == 2 {
                crit[0] = -dc[0] / dc[1];
                1
            } else {
                poly_real_roots(&dc[..deg], bound, &mut crit)
            };
            let mut pts = [0.0; 10];
            let mut np = 0;
            pts[np] = -bound;
            np += 1;
            for &x in &crit[..nc] {
                if x > -bound && x < bound {
                    pts[np] = x;
                    np += 1;
                }
            }
            pts[np] = bound;
            np += 1;
            let mut n = 0;
            let mut f = [0.0; 10];
            for (fk, &x) in f.iter_mut().zip(&pts[..np]) {
                *fk = horner(c, x).0;
            }
            for k in 1..np {
                let (lo, hi) = (pts[k - 1], pts[k]);
                let (f_prev, f_hi) = (f[k - 1], f[k]);
                if f_prev == 0.0 {
                    if n < out.len() {
                        out[n] = lo;
                        n += 1;
                    }
                } else if f_prev * f_hi < 0.0 && n < out.len() {
                    out[n] = bracketed_root(c, lo, hi, f_prev, f_hi);
                    n += 1;
                }
            }
            let f_prev = f[np - 1];
            if f_prev == 0.0 && n < out.len() {
                out[n] = pts[np - 1];
                n += 1;
            }
            n
        }
    }
}

/// Real roots of the quartic `sum p[i] x^i` (`p[4] != 0`) with their multiplicities, sorted.
///
/// The line is cut at the critical points of the quartic (roots of its derivative). A critical
/// point whose value is below the rounding level `noise` of `F` (times `(1 + x^2)^2`, plus the
/// quartic's own rounding) is zero in double
/// precision ("low"). A run of intervals joined by `L` low critical points is one cluster: for
/// `L = 0` a single monotone interval, one simple root when its end values differ in sign; for
/// `L >= 1` one multiple root at the mean of its low critical points, of multiplicity `L + 1`
/// or `L` (whichever has the parity of the sign change across the run: a fold pair or a touch
/// is 2, a cusp triple 3), or a simple root when that is 1. The multiplicities therefore add
/// up to an even number at most 4, every simple root is bracketed (Newton converges to it),
/// and no extremum between two resolved roots is ever a candidate.
fn quartic_root_clusters(p: &[f64; 5], noise: f64, out: &mut [f64; 8], mult: &mut [u8; 8]) -> usize {
    let lead = p[4];
    if lead == 0.0 || !lead.is_finite() {
        return 0;
    }
    // Rounding level of the quartic at x: that of F times (1 + x^2)^2, and that of the
    // coefficients themselves.
    let noise_at = |x: f64| noise * (1.0 + x * x).powi(2) + 8.0 * f64::EPSILON * term_scale(p, x);
    let bound = 1.01 * (1.0 + p[..4].iter().fold(0.0f64, |m, x| m.max((x / lead).abs())));
    let dc = [p[1], 2.0 * p[2], 3.0 * p[3], 4.0 * p[4]];
    let ddc = [dc[1], 2.0 * dc[2], 3.0 * dc[3]];
    // Cut points: the critical points and the inflection points (a critical pair that double
    // precision cannot resolve is found as the inflection point between them).
    let mut crit = [0.0; 8];
    let nc = poly_real_roots(&dc, bound, &mut crit);
    let mut infl = [0.0; 8];
    let ni = poly_real_roots(&ddc, bound, &mut infl);
    let mut sorted = [0.0; 8];
    let ns = (nc + ni).min(sorted.len());
    sorted[..nc].copy_from_slice(&crit[..nc]);
    sorted[nc..ns].copy_from_slice(&infl[..ns - nc]);
    sorted[..ns].sort_by(f64::total_cmp);
    let mut pts = [0.0; 10];
    let mut np = 0;
    pts[np] = -bound;
    np += 1;
    for &x in &sorted[..ns] {
        if x > pts[np - 1] && x < bound && np < pts.len() - 1 {
            pts[np] = x;
            np += 1;
        }
    }
    pts[np] = bound;
    np += 1;
    let mut f = [0.0; 10];
    let mut low = [false; 10];
    for k in 0..np {
        f[k] = horner(p, pts[k]).0;
        low[k] = k > 0 && k < np - 1 && f[k].abs() <= noise_at(pts[k]);
    }
    let mut n = 0;
    let mut k = 0;
    while k < np - 1 && n < out.len() {
        let mut e = k + 1;
        while e < np - 1 && low[e] {
            e += 1;
        }
        let l = e - k - 1;
        let odd = f[k] * f[e] < 0.0;
        let mut m = if l == 0 {
            usize::from(odd)
        } else if (l + 1) % 2 == usize::from(odd) {
            l + 1
        } else {
            l
        };
        // A low point where the first two derivatives vanish too is a triple root (a cusp).
        let flat = |x: f64| {
            horner(&dc, x).0.abs() <= 1e-13 * term_scale(&dc, x)
                && horner(&ddc, x).0.abs() <= 1e-6 * term_scale(&ddc, x)
        };
        if odd && m < 3 && (k + 1..e).any(|i| flat(pts[i])) {
            m = 3;
        }
        if m == 1 {
            // The one sign change of the run: a bracketed simple root (or an exact zero).
            let x = (k..e)
                .find(|&i| f[i] * f[i + 1] < 0.0)
                .map(|i| bracketed_root(p, pts[i], pts[i + 1], f[i], f[i + 1]))
                .or_else(|| (k + 1..e).find(|&i| f[i] == 0.0).map(|i| pts[i]));
            if let Some(x) = x {
                out[n] = x;
                mult[n] = 1;
                n += 1;
            }
        } else if m >= 2 {
            out[n] = pts[k + 1..e].iter().sum::<f64>() / l as f64;
            mult[n] = m.min(4) as u8;
            n += 1;
        }
        k = e;
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics;
    use crate::robot::bundled;
    use rand::{Rng, SeedableRng};

    #[test]
    fn quartic_roots_of_known_polynomials() {
        // (x - 1)(x + 2)(x - 0.5)(x - 3) = x^4 - 2.5 x^3 - 4 x^2 + 8.5 x - 3; 1e-13 abs.
        let p = [-3.0, 8.5, -4.0, -2.5, 1.0];
        let mut r = [0.0; 8];
        let mut m = [0u8; 8];
        let n = quartic_root_clusters(&p, 0.0, &mut r, &mut m);
        assert!(m[..n].iter().all(|&x| x == 1));
        let mut v: Vec<f64> = r[..n].to_vec();
        v.sort_by(|a, b| a.partial_cmp(b).unwrap());
        assert_eq!(v.len(), 4, "{v:?}");
        for (a, b) in v.iter().zip([-2.0, 0.5, 1.0, 3.0]) {
            assert!((a - b).abs() < 1e-13, "{v:?}");
        }
        // x^4 + 1 has no real root.
        assert_eq!(quartic_root_clusters(&[1.0, 0.0, 0.0, 0.0, 1.0], 0.0, &mut r, &mut m), 0);
        // (x - 1)^2 (x^2 + 1): one double root.
        let p = [1.0, -2.0, 2.0, -2.0, 1.0];
        let n = quartic_root_clusters(&p, 0.0, &mut r, &mut m);
        assert!(n == 1 && m[0] == 2 && (r[0] - 1.0).abs() < 1e-7, "{:?} {:?}", &r[..n], &m[..n]);
        // (x - 1)^3 (x + 1): a triple root and a simple one.
        let p = [-1.0, 2.0, 0.0, -2.0, 1.0];
        let n = quartic_root_clusters(&p, 0.0, &mut r, &mut m);
        assert_eq!(&m[..n], &[1, 3], "{:?}", &r[..n]);
        assert!((r[0] + 1.0).abs() < 1e-12 && (r[1] - 1.0).abs() < 1e-4, "{:?}", &r[..n]);
        // (x - 1)(x - 1 - 1e-4)(x^2 + 1): two resolved simple roots, nothing between them.
        let (a, b) = (1.0, 1.0 + 1e-4);
        let p = [a * b, -(a + b), 1.0 + a * b, -(a + b), 1.0];
        let n = quartic_root_clusters(&p, 0.0, &mut r, &mut m);
        assert_eq!(&m[..n], &[1, 1], "{:?}", &r[..n]);
    }

    #[test]
    fn trig2_roots_include_pi() {
        // F(theta) = (cos theta + 1) * 1 + ... choose F = cos(theta) - cos(pi - 0.3)... roots at
        // theta = pi exactly: F = (1 + cos theta) - 0.5 sin^2 theta... use the product
        // (cos theta + 1)(cos theta - 0.2) = cos^2 + 0.8 cos - 0.2 -> harmonics.
        let f: Trig2 = [0.5 - 0.2, 0.8, 0.0, 0.5, 0.0];
        let mut r = [0.0; 8];
        let n = trig2_roots(&f, 0.0, &mut r, &mut [1; 8]).unwrap();
        assert!(r[..n].iter().any(|x| angle_err(*x, PI) < 1e-7), "{:?}", &r[..n]);
        assert!(r[..n].iter().any(|x| angle_err(*x, 0.2f64.acos()) < 1e-12));
        assert!(r[..n].iter().any(|x| angle_err(*x, -(0.2f64.acos())) < 1e-12));
    }

    fn angle_err(a: f64, b: f64) -> f64 {
        crate::math::angle_distance(a, b)
    }

    #[test]
    fn families_of_bundled_robots() {
        let o = ThreeR::new(&bundled("orth3r").unwrap()).unwrap();
        assert_eq!(o.family(), Family::General);
        let n = ThreeR::new(&bundled("nonorth3r").unwrap()).unwrap();
        assert_eq!(n.family(), Family::General);
    }

    #[test]
    fn round_trip_orth3r_small() {
        // Seed 11, 500 configurations: IK of the FK contains the configuration (1e-8 rad).
        let r = bundled("orth3r").unwrap();
        let s = IkSettings::default();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for _ in 0..500 {
            let q: [f64; 3] = std::array::from_fn(|_| rng.random_range(-PI..PI));
            let p = kinematics::fk(&r, &q).pos;
            let sols = solve_3r(&r, &p, &s);
            assert!(sols.q.iter().any(|x| torus_distance(x, &q) < 1e-8), "q = {q:?}, sols = {:?}", sols.q);
        }
    }

    /// Profiling and timing loop: `ik::solve` and `solve_3r` on 1,000 seeded orth3r poses
    /// (prints us per call, minimum over 20 rounds); run with `cargo test --release --lib
    /// profile_3r -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn profile_3r() {
        for name in ["orth3r", "nonorth3r"] {
            let r = bundled(name).unwrap();
            let s = IkSettings::default();
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
            let ps: Vec<Vector3<f64>> = (0..1000)
                .map(|_| {
                    let q: [f64; 3] = std::array::from_fn(|_| rng.random_range(-PI..PI));
                    kinematics::fk(&r, &q).pos
                })
                .collect();
            let time = |f: &dyn Fn(&Vector3<f64>)| {
                (0..20)
                    .map(|_| {
                        let t0 = std::time::Instant::now();
                        for p in &ps {
                            f(p);
                        }
                        t0.elapsed().as_secs_f64() * 1e6 / ps.len() as f64
                    })
                    .fold(f64::INFINITY, f64::min)
            };
            let t_solve = time(&|p| {
                std::hint::black_box(crate::ik::solve(&r, &crate::ik::Target::Position(*p), &s).unwrap());
            });
            let t_3r = time(&|p| {
                std::hint::black_box(solve_3r(&r, p, &s));
            });
            let g = ThreeR::new(&r).unwrap();
            let t_cand = time(&|p| {
                let (mut v, mut m) = (Vec::with_capacity(8), Vec::with_capacity(8));
                std::hint::black_box(g.candidates(p, &mut v, &mut m));
            });
            println!("{name}: ik::solve {t_solve:.3} us, solve_3r {t_3r:.3} us, candidates {t_cand:.3} us");
        }
    }

    fn r_scale(r: &Robot) -> f64 {
        ThreeR::new(r).unwrap().scale
    }

    /// A random standard-DH position robot with continuous joints.
    fn random_3r(rng: &mut rand_chacha::ChaCha8Rng) -> Robot {
        let mut text = String::from("name = \"random3r\"\ntask = \"position\"\nconvention = \"dh\"\n");
        for _ in 0..3 {
            text.push_str(&format!(
                "[[joints]]\na = {}\nd = {}\nalpha = {}\ncontinuous = true\nqd_max = 2.0\nqdd_max = 10.0\n\
                 jerk_max = 100.0\ntau_max = 300.0\nmass = 5.0\ncom = [0.0, 0.0, 0.0]\n\
                 inertia = [0.03, 0.0, 0.0, 0.03, 0.0, 0.03]\n",
                rng.random_range(0.2..1.5),
                rng.random_range(-1.0..1.5),
                rng.random_range(-3.0..3.0)
            ));
        }
        crate::robot::file::RobotFile::parse(&text, "random3r.toml").unwrap().build("random3r.toml").unwrap()
    }

    /// Issue 16.2: the reported case, a standard-DH robot `a = (1, 1.2, 0.8)`,
    /// `d = (0, 1.5, 0)`, `alpha = (-pi/2, pi/2, 0)`: two genuine solutions 1e-5 rad apart
    /// (det J = +-1.77e-5) and no third one between them.
    #[test]
    fn no_phantom_solution_between_a_near_double_root() {
        let mut text = String::from("name = \"phantom\"\ntask = \"position\"\nconvention = \"dh\"\n");
        for (a, d, alpha) in [(1.0, 0.0, "-pi/2"), (1.2, 1.5, "pi/2"), (0.8, 0.0, "0")] {
            text.push_str(&format!(
                "[[joints]]\na = {a}\nd = {d}\nalpha = \"{alpha}\"\ncontinuous = true\nqd_max = 2.0\n\
                 qdd_max = 10.0\njerk_max = 100.0\ntau_max = 300.0\nmass = 5.0\ncom = [0.0, 0.0, 0.0]\n\
                 inertia = [0.03, 0.0, 0.0, 0.03, 0.0, 0.03]\n"
            ));
        }
        let r = crate::robot::file::RobotFile::parse(&text, "p.toml").unwrap().build("p.toml").unwrap();
        let q = [-2.274713685292257, -3.17228385154658, 7.7217499445792805];
        let p = kinematics::fk(&r, &q).pos;
        let sols = solve_3r(&r, &p, &IkSettings::default());
        assert_eq!(sols.q.len(), 4, "{:?}", sols.q);
        let dets: Vec<f64> = sols.q.iter().map(|s| kinematics::det_j(&r, s)).collect();
        let close: Vec<usize> = (0..4).filter(|&i| dets[i].abs() < 1e-4).collect();
        assert_eq!(close.len(), 2, "{dets:?}");
        assert!(dets[close[0]] * dets[close[1]] < 0.0, "the pair of a fold has both signs: {dets:?}");
    }

    /// Property (issue 16.2): over random 3R robots and poses walked onto `det J = 0` and moved
    /// off it by 1e-9..1e-4 rad, the solver returns at most 4 solutions counted with
    /// multiplicity, an even number, the generating configuration among them, every multi-start
    /// reference solution, and no two simple solutions closer than 1e-3 rad with the same det J
    /// sign (the two solutions of a near double root lie on both sides of the fold; a third
    /// candidate between them is a phantom).
    ///
    /// Matching tolerance: a simple solution matches within 1e-6 rad. A multiple root stands
    /// for a cluster that double precision cannot resolve (a fold pair up to ~1e-6 rad wide, a
    /// cusp triple up to ~1e-4), and the reference accepts residual 1e-10, which next to a fold
    /// (residual quadratic in the distance) allows ~1e-5 rad and next to a cusp (cubic) ~5e-4
    /// rad: a point matches a multiple root, or a solution with |det J| below 1e-5 scale^3,
    /// within 1e-3 rad.
    #[test]
    fn near_double_roots_never_give_phantom_solutions() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(16);
        let settings = IkSettings::default();
        let (mut poses, mut near_pairs, mut multiple) = (0, 0, 0);
        for _ in 0..150 {
            let r = random_3r(&mut rng);
            for _ in 0..4 {
                let mut q: Vec<f64> = (0..3).map(|_| rng.random_range(-PI..PI)).collect();
                // Newton onto det J = 0 along its gradient (finite differences).
                let mut on = false;
                for _ in 0..60 {
                    let d = kinematics::det_j(&r, &q);
                    if d.abs() < 1e-13 {
                        on = true;
                        break;
                    }
                    let g: Vec<f64> = (0..3)
                        .map(|k| {
                            let mut qp = q.clone();
                            qp[k] += 1e-7;
                            (kinematics::det_j(&r, &qp) - d) / 1e-7
                        })
                        .collect();
                    let g2: f64 = g.iter().map(|x| x * x).sum();
                    if g2 < 1e-12 {
                        break;
                    }
                    for k in 0..3 {
                        q[k] -= d * g[k] / g2;
                    }
                }
                if !on {
                    continue;
                }
                let step = 10f64.powf(rng.random_range(-9.0..-4.0));
                for x in q.iter_mut() {
                    *x += step * rng.random_range(-1.0..1.0);
                }
                let p = kinematics::fk(&r, &q).pos;
                let sols = solve_3r(&r, &p, &settings);
                poses += 1;
                let ctx = format!("robot {:?}, q {q:?}, solutions {:?}", r.dh, sols.q);
                let total: usize = sols.multiplicity.iter().map(|&m| m as usize).sum();
                assert_eq!(sols.multiplicity.len(), sols.q.len());
                assert!(total <= 4 && total.is_multiple_of(2), "{:?} {ctx}", sols.multiplicity);
                multiple += sols.multiplicity.iter().filter(|&&m| m > 1).count();
                let fold = 1e-5 * r_scale(&r).powi(3);
                // Distance from `x` to the nearest solution, and whether that one is a multiple
                // root or at the fold.
                let nearest = |x: &[f64]| {
                    let (d, i) = (0..sols.q.len())
                        .map(|i| (crate::math::torus_distance(&sols.q[i], x), i))
                        .fold((f64::MAX, 0), |a, b| if b.0 < a.0 { b } else { a });
                    let loose = sols.multiplicity[i] > 1 || kinematics::det_j(&r, &sols.q[i]).abs() < fold;
                    d < 1e-6 || (d < 1e-3 && loose)
                };
                assert!(!sols.q.is_empty() && nearest(&q), "generating configuration missed; {ctx}");
                for i in 0..sols.q.len() {
                    for j in i + 1..sols.q.len() {
                        let simple = sols.multiplicity[i] == 1 && sols.multiplicity[j] == 1;
                        if simple && crate::math::torus_distance(&sols.q[i], &sols.q[j]) < 1e-3 {
                            near_pairs += 1;
                            let (a, b) =
                                (kinematics::det_j(&r, &sols.q[i]), kinematics::det_j(&r, &sols.q[j]));
                            assert!(a * b < 0.0, "two close solutions of one sign: {a:e} {b:e}; {ctx}");
                        }
                    }
                }
                let reference =
                    crate::ik::newton::reference_solutions(&r, &Target::Position(p), 64, poses as u64, 1e-6);
                for rq in &reference {
                    assert!(nearest(rq), "reference solution {rq:?} missed; {ctx}");
                }
            }
        }
        println!("{poses} poses, {near_pairs} near pairs, {multiple} multiple roots");
        assert!(poses >= 300 && near_pairs >= 100, "{poses} poses, {near_pairs} near pairs");
    }
}
