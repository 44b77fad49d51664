//! The Raghavan–Roth / Manocha–Canny elimination, written numerically.
//!
//! # The closure loop
//! With DH links `A_i = Rz(theta_i) C_i`, `C_i = Tz(d_i) Tx(a_i) Rx(alpha_i)`, the IK equation
//! `A_1 ... A_6 = T` is the closed loop `Rz(theta_1) C_1 ... Rz(theta_6) C_6 T^-1 = I`. Any cyclic
//! shift of the loop, and its inverse (joints 6..1, angles `-theta`), has the same form
//!
//! ```text
//! Rz(phi_1) M_1 Rz(phi_2) M_2 Rz(phi_3) M_3 Rz(phi_4) M_4 Rz(phi_5) M_5 Rz(phi_6) M_6 = I
//! ```
//!
//! where the "roles" 1..6 are joints of the robot and one `M_k` contains the target. A
//! [`Formulation`] is one such choice. Then
//!
//! ```text
//! Rz(phi_3) M_3 Rz(phi_4) M_4 Rz(phi_5) M_5 = M_2^-1 Rz(-phi_2) M_1^-1 Rz(-phi_1) M_6^-1 Rz(-phi_6)
//! ```
//!
//! and the origin `p` and z axis `l` of both sides do not depend on `phi_6`.
//!
//! # The 14 equations
//! `p, l, p.p, p.l, p x l, (p.p) l - 2 (p.l) p` (Raghavan–Roth) are, on the left, trigonometric
//! polynomials of degree 1 in each of `phi_3, phi_4, phi_5` and, on the right, of degree 1 in each
//! of `phi_1, phi_2`. Instead of symbolic algebra their coefficients are obtained by exact
//! interpolation: the left side at 27 half-angle nodes (`t_k = -1, 0, 1`), the right side at 9
//! angle nodes (`0, 2pi/3, 4pi/3`). With `phi_k = delta_k + 2 atan(t_k)` (random offsets
//! `delta_k`: a Moebius reparameterisation, so that no solution sits at `t = infinity`) the left
//! side times `(1 + t_3^2)(1 + t_4^2)(1 + t_5^2)` is a polynomial of degree 2 in each `t_k`:
//!
//! ```text
//! L (14 x 27) [t3^a t4^b t5^c] = P (14 x 9) [1, c1, s1] (x) [1, c2, s2] * (1 + t3^2)(1 + t4^2)(1 + t5^2)
//! ```
//!
//! Moving the constant column of `P` to the left and multiplying by an orthonormal basis `N`
//! (6 x 14) of the left null space of the other 8 columns eliminates joints 1 and 2: six
//! equations in the 9 monomials `t4^b t5^c`, quadratic in `t3`. Multiplying them by `t4` (or
//! `t5`) gives 12 equations in 12 monomials: the matrix quadratic `(S2 t3^2 + S1 t3 + S0) v = 0`,
//! linearised to the 24 x 24 pencil `[0 I; -S0 -S1] - t3 [I 0; 0 S2]` and solved by QZ (faer).
//! Real eigenvalues give `phi_3`, their eigenvectors `v = [t4^b t5^c]` give `phi_4, phi_5`, the
//! least-squares solution of the 14 equations gives `(c1, s1, c2, s2)`, and the loop gives
//! `phi_6`.

#![allow(clippy::needless_range_loop)]

use super::dh::{dh_const, DhChain};
use super::eig::Lu;
use crate::math::Frame;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::gevd::{gevd_real, gevd_scratch, ComputeEigenvectors};
use faer::{Mat, Par};
use nalgebra::{SMatrix, SVector, Vector3};

type V3 = Vector3<f64>;
/// 14 x 27 left coefficients.
pub type Lhs = SMatrix<f64, 14, 27>;

/// The 14 Raghavan–Roth quantities of a point `p` and a unit direction `l`.
#[inline]
pub fn quantities(p: &V3, l: &V3) -> [f64; 14] {
    let pp = p.dot(p);
    let pl = p.dot(l);
    let c = p.cross(l);
    let v = l * pp - p * (2.0 * pl);
    [p.x, p.y, p.z, l.x, l.y, l.z, pp, pl, c.x, c.y, c.z, v.x, v.y, v.z]
}

/// A constant link of the loop, possibly containing the (DH-frame, scaled) target `T`:
/// `pre * X * post` with `X = I`, `T^-1` or `T`.
#[derive(Clone, Copy, Debug)]
pub struct Link {
    pre: Frame,
    target: i8,
    post: Frame,
}

impl Link {
    fn resolve(&self, t: &Frame, t_inv: &Frame) -> Frame {
        match self.target {
            0 => self.pre.mul(&self.post),
            -1 => self.pre.mul(t_inv).mul(&self.post),
            _ => self.pre.mul(t).mul(&self.post),
        }
    }
}

/// One role of the loop: the robot joint (0-based), the sign of its angle (`phi = sign * theta`)
/// and the link after it.
#[derive(Clone, Copy, Debug)]
pub struct Role {
    /// 0-based robot joint.
    pub joint: usize,
    /// `phi = sign * theta`.
    pub sign: f64,
    link: Link,
}

/// Which loop and which dialytic multiplier.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Choice {
    /// Use the inverse loop (joints 6..1).
    pub reversed: bool,
    /// Cyclic start: role 1 is loop element `start`.
    pub start: usize,
    /// Multiply by `t5` instead of `t4`.
    pub mult_t5: bool,
}

/// The loop in one role assignment, with the pose-independent data precomputed.
#[derive(Clone, Debug)]
pub struct Formulation {
    /// The choice this was built from.
    pub choice: Choice,
    /// Roles 1..6.
    pub roles: [Role; 6],
    /// Half-angle offsets of roles 3, 4, 5 (rad).
    pub delta: [f64; 3],
    /// Length scale (m) dividing every translation.
    pub scale: f64,
    lhs: Option<Box<Lhs>>,
    deflation: Option<Box<Deflation>>,
}

/// The pose-independent invariant subspace of the spurious eigenvalues `t3 = +-i`.
///
/// At `t3 = i` the factor `1 + t3^2` of the pose-dependent column vanishes, so the null space of
/// `S(i) = S0 - S2 + i S1` contains every monomial vector whose two dialytic windows lie in the
/// null space of the (robot-only) left coefficients at `t3 = i`: generically 4-dimensional, the
/// factor `(1 + t3^2)^4` of the determinant. For each null vector `x = a + i b` the companion
/// matrix has the eigenvector `[x; i x]`, so `V = span{[a; -b], [b; a]}` is a real invariant
/// subspace for every pose. With `[V W]` orthogonal, the other eigenvalues are those of
/// `W^T C W` (16 x 16 in the generic case).
#[derive(Clone, Debug)]
pub struct Deflation {
    /// Orthonormal basis of the complement of the spurious subspace (first `keep` columns),
    /// row-major.
    w: [[f64; 24]; 24],
    /// `W_t^T W_b` (top and bottom 12 rows of `W`), `keep x keep`.
    wtb: [[f64; 24]; 24],
    /// Dimension kept (24 - 2 * spurious nullity).
    pub keep: usize,
}

/// Row-major copy of a 12 x 12 matrix.
fn rows_of(m: &SMatrix<f64, 12, 12>) -> [[f64; 12]; 12] {
    std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)]))
}

fn scaled(f: &Frame, s: f64) -> Frame {
    Frame::new(f.rot, f.pos / s)
}

fn rz(phi: f64) -> Frame {
    Frame::rot_z(phi)
}

/// Half-angle node values t = -1, 0, 1 -> coefficients of t^0, t^1, t^2.
#[inline]
fn nodes_to_coeffs(g: [f64; 3]) -> [f64; 3] {
    [g[1], 0.5 * (g[2] - g[0]), 0.5 * (g[2] + g[0]) - g[1]]
}

const T_NODES: [f64; 3] = [-1.0, 0.0, 1.0];

impl Formulation {
    /// Build the formulation `choice` of a DH chain; `scale` (m) divides all lengths.
    pub fn new(dh: &DhChain, choice: Choice, delta: [f64; 3], scale: f64) -> Formulation {
        let c: Vec<Frame> = (0..6).map(|i| scaled(&dh_const(dh.a[i], dh.alpha[i], dh.d[i]), scale)).collect();
        let id = Frame::identity();
        // Loop elements in order.
        let mut elems = Vec::with_capacity(6);
        if !choice.reversed {
            for (i, ci) in c.iter().enumerate() {
                let link = if i < 5 {
                    Link { pre: *ci, target: 0, post: id }
                } else {
                    Link { pre: *ci, target: -1, post: id }
                };
                elems.push(Role { joint: i, sign: 1.0, link });
            }
        } else {
            for j in (0..6).rev() {
                let link = if j > 0 {
                    Link { pre: c[j - 1].inverse(), target: 0, post: id }
                } else {
                    Link { pre: id, target: 1, post: c[5].inverse() }
                };
                elems.push(Role { joint: j, sign: -1.0, link });
            }
        }
        let roles: [Role; 6] = std::array::from_fn(|k| elems[(choice.start + k) % 6]);
        let mut f = Formulation { choice, roles, delta, scale, lhs: None, deflation: None };
        if roles[2].link.target == 0 && roles[3].link.target == 0 && roles[4].link.target == 0 {
            let m = [
                roles[2].link.pre.mul(&roles[2].link.post),
                roles[3].link.pre.mul(&roles[3].link.post),
                roles[4].link.pre.mul(&roles[4].link.post),
            ];
            f.lhs = Some(Box::new(f.fit_lhs(&m)));
            f.deflation = f.spurious_deflation(dh).map(Box::new);
        }
        f
    }

    /// The spurious subspace (see [`Deflation`]), from seeded sample poses; `None` if it is
    /// empty or not the same for every sample.
    fn spurious_deflation(&self, dh: &DhChain) -> Option<Deflation> {
        use nalgebra::Complex;
        type C = Complex<f64>;
        let sample = |seed: u64| -> SMatrix<C, 12, 12> {
            let mut x = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15);
            let mut t = Frame::identity();
            for i in 0..6 {
                x ^= x >> 29;
                x = x.wrapping_mul(0xbf58_476d_1ce4_e5b9);
                let th =
                    (x >> 11) as f64 / (1u64 << 53) as f64 * std::f64::consts::TAU - std::f64::consts::PI;
                t = t.mul(&dh.link(i, th));
            }
            let pen = self.pencil(&t);
            SMatrix::<C, 12, 12>::from_fn(|r, c| {
                C::new(pen.s[0][(r, c)] - pen.s[2][(r, c)], pen.s[1][(r, c)])
            })
        };
        let (m1, m2) = (sample(1), sample(2));
        let mut st = SMatrix::<C, 24, 12>::zeros();
        st.fixed_rows_mut::<12>(0).copy_from(&m1);
        st.fixed_rows_mut::<12>(12).copy_from(&m2);
        let svd = st.svd(false, true);
        let vt = svd.v_t?;
        let smax = svd.singular_values.max();
        let null: Vec<usize> = (0..12).filter(|&k| svd.singular_values[k] < 1e-10 * smax).collect();
        if null.is_empty() || null.len() > 6 {
            return None;
        }
        let xs: Vec<SVector<C, 12>> = null.iter().map(|&k| vt.row(k).adjoint()).collect();
        // Same null space for other poses?
        for seed in 3..7 {
            let m = sample(seed);
            let mn = m.norm();
            for x in &xs {
                if (m * x).norm() > 1e-10 * mn {
                    return None;
                }
            }
        }
        let d = xs.len();
        let mut basis = SMatrix::<f64, 24, 24>::zeros();
        for (j, x) in xs.iter().enumerate() {
            for i in 0..12 {
                basis[(i, 2 * j)] = x[i].re;
                basis[(12 + i, 2 * j)] = -x[i].im;
                basis[(i, 2 * j + 1)] = x[i].im;
                basis[(12 + i, 2 * j + 1)] = x[i].re;
            }
        }
        for c in 2 * d..24 {
            for r in 0..24 {
                basis[(r, c)] = ((1 + r * 11 + c * 17) as f64 * 0.754_877_666_2).fract() - 0.5;
            }
        }
        let qr = basis.qr();
        let r = qr.r();
        let rmax = (0..24).map(|i| r[(i, i)].abs()).fold(0.0, f64::max);
        if (0..2 * d).any(|i| r[(i, i)].abs() < 1e-8 * rmax) {
            return None;
        }
        let q = qr.q();
        let keep = 24 - 2 * d;
        // The complement (columns 2d..24), row-major, first.
        let mut w = [[0.0f64; 24]; 24];
        for (r, row) in w.iter_mut().enumerate() {
            for c in 0..keep {
                row[c] = q[(r, 2 * d + c)];
            }
        }
        let mut wtb = [[0.0f64; 24]; 24];
        for i in 0..keep {
            for j in 0..keep {
                wtb[i][j] = (0..12).map(|r| w[r][i] * w[12 + r][j]).sum();
            }
        }
        Some(Deflation { w, wtb, keep })
    }

    /// Dimension of the eigenproblem after removing the spurious eigenvalues (24 if none).
    pub fn eig_dim(&self) -> usize {
        self.deflation.as_ref().map_or(24, |d| d.keep)
    }

    /// Whether the left side is pose independent (precomputed).
    pub fn lhs_precomputed(&self) -> bool {
        self.lhs.is_some()
    }

    fn fit_lhs(&self, m: &[Frame; 3]) -> Lhs {
        // g[q][i][j][k]: quantity q times weights at node (i, j, k).
        let mut g = [[[[0.0f64; 3]; 3]; 3]; 14];
        let ang = |k: usize, i: usize| self.delta[k] + 2.0 * T_NODES[i].atan();
        let w = |i: usize| 1.0 + T_NODES[i] * T_NODES[i];
        for i in 0..3 {
            let f3 = rz(ang(0, i)).mul(&m[0]);
            for j in 0..3 {
                let f34 = f3.mul(&rz(ang(1, j))).mul(&m[1]);
                for k in 0..3 {
                    let f = f34.mul(&rz(ang(2, k))).mul(&m[2]);
                    let l: V3 = f.rot.column(2).into_owned();
                    let qv = quantities(&f.pos, &l);
                    let wt = w(i) * w(j) * w(k);
                    for (q, v) in qv.iter().enumerate() {
                        g[q][i][j][k] = v * wt;
                    }
                }
            }
        }
        let mut out = Lhs::zeros();
        for q in 0..14 {
            let mut h = g[q];
            // axis k (t5)
            for i in 0..3 {
                for j in 0..3 {
                    h[i][j] = nodes_to_coeffs(h[i][j]);
                }
            }
            // axis j (t4)
            for i in 0..3 {
                for k in 0..3 {
                    let c = nodes_to_coeffs([h[i][0][k], h[i][1][k], h[i][2][k]]);
                    for j in 0..3 {
                        h[i][j][k] = c[j];
                    }
                }
            }
            // axis i (t3)
            for j in 0..3 {
                for k in 0..3 {
                    let c = nodes_to_coeffs([h[0][j][k], h[1][j][k], h[2][j][k]]);
                    for i in 0..3 {
                        h[i][j][k] = c[i];
                    }
                }
            }
            for i in 0..3 {
                for j in 0..3 {
                    for k in 0..3 {
                        out[(q, 9 * i + 3 * j + k)] = h[i][j][k];
                    }
                }
            }
        }
        out
    }

    /// The resolved links `M_1..M_6` for a DH-frame target `t` (m, unscaled).
    pub fn links(&self, t: &Frame) -> [Frame; 6] {
        let ts = scaled(t, self.scale);
        let ti = ts.inverse();
        std::array::from_fn(|k| self.roles[k].link.resolve(&ts, &ti))
    }

    /// Eliminate joints 1, 2 and 6 for the DH-frame target `t` (the product `A_1 ... A_6`):
    /// the matrix quadratic in `t3` and what back-substitution needs.
    pub fn pencil(&self, t: &Frame) -> Pencil<'_> {
        let m = self.links(t);
        let lhs: Lhs = match &self.lhs {
            Some(l) => **l,
            None => self.fit_lhs(&[m[2], m[3], m[4]]),
        };
        // Right side: P (14 x 9), columns 3 i1 + i2, i in (1, cos, sin).
        let m1i = m[0].inverse();
        let m2i = m[1].inverse();
        let m6i = m[5].inverse();
        let nodes = [0.0, 2.0 * std::f64::consts::PI / 3.0, 4.0 * std::f64::consts::PI / 3.0];
        let mut g = [[[0.0f64; 3]; 3]; 14];
        for (i, a1) in nodes.iter().enumerate() {
            let f1 = m1i.mul(&rz(-a1)).mul(&m6i);
            for (j, a2) in nodes.iter().enumerate() {
                let f = m2i.mul(&rz(-a2)).mul(&f1);
                let l: V3 = f.rot.column(2).into_owned();
                let qv = quantities(&f.pos, &l);
                for q in 0..14 {
                    g[q][i][j] = qv[q];
                }
            }
        }
        let s3 = 3f64.sqrt();
        let dft = |v: [f64; 3]| {
            [(v[0] + v[1] + v[2]) / 3.0, (2.0 / 3.0) * (v[0] - 0.5 * (v[1] + v[2])), (v[1] - v[2]) / s3]
        };
        let mut p = SMatrix::<f64, 14, 9>::zeros();
        for q in 0..14 {
            let mut h = g[q];
            for row in h.iter_mut() {
                *row = dft(*row);
            }
            for j in 0..3 {
                let c = dft([h[0][j], h[1][j], h[2][j]]);
                for i in 0..3 {
                    h[i][j] = c[i];
                }
            }
            for i in 0..3 {
                for j in 0..3 {
                    p[(q, 3 * i + j)] = h[i][j];
                }
            }
        }
        let p0: SVector<f64, 14> = p.column(0).into_owned();
        // Left side minus the constant right column.
        let mut lp = lhs;
        for q in 0..14 {
            for a in [0, 2] {
                for b in [0, 2] {
                    for c in [0, 2] {
                        lp[(q, 9 * a + 3 * b + c)] -= p0[q];
                    }
                }
            }
        }
        // Full orthogonal basis: QR of [P' | fixed pseudo-random columns]. Its first 8 columns
        // are also the thin QR of P' (least squares for the eliminated monomials).
        let mut sq = SMatrix::<f64, 14, 14>::zeros();
        sq.fixed_columns_mut::<8>(0).copy_from(&p.fixed_columns::<8>(1));
        for r in 0..14 {
            for c in 0..6 {
                sq[(r, 8 + c)] = ((1 + r * 7 + c * 13) as f64 * 0.754_877_666_2).fract() - 0.5;
            }
        }
        let qr = sq.qr();
        let q_full = qr.q();
        let rr = qr.r();
        let rmax = (0..8).map(|i| rr[(i, i)].abs()).fold(0.0, f64::max);
        let rmin = (0..8).map(|i| rr[(i, i)].abs()).fold(f64::INFINITY, f64::min);
        let nmat: SMatrix<f64, 6, 14> = q_full.fixed_columns::<6>(8).transpose();
        let e: SMatrix<f64, 6, 27> = nmat * lp;
        // Dialytic 12 x 12 matrices S_a (a = power of t3).
        let mut sa = [SMatrix::<f64, 12, 12>::zeros(); 3];
        for (a, s) in sa.iter_mut().enumerate() {
            for r in 0..6 {
                for b in 0..3 {
                    for c in 0..3 {
                        let v = e[(r, 9 * a + 3 * b + c)];
                        if !self.choice.mult_t5 {
                            s[(r, 3 * b + c)] = v;
                            s[(6 + r, 3 * (b + 1) + c)] = v;
                        } else {
                            s[(r, 4 * b + c)] = v;
                            s[(6 + r, 4 * b + c + 1)] = v;
                        }
                    }
                }
            }
        }
        let norm = sa.iter().map(|s| s.norm()).fold(0.0, f64::max).max(1e-300);
        for s in sa.iter_mut() {
            *s /= norm;
        }
        Pencil {
            form: self,
            m,
            p0,
            q8: q_full.fixed_columns::<8>(0).into_owned(),
            r8: rr.fixed_view::<8, 8>(0, 0).into_owned(),
            p_rank_ratio: rmin / rmax.max(1e-300),
            s: sa,
        }
    }
}

/// The eliminated system of one pose: `(S0 + S1 t3 + S2 t3^2) v = 0`, `v = [t4^b t5^c]`.
#[derive(Clone, Debug)]
pub struct Pencil<'f> {
    form: &'f Formulation,
    m: [Frame; 6],
    p0: SVector<f64, 14>,
    q8: SMatrix<f64, 14, 8>,
    r8: SMatrix<f64, 8, 8>,
    /// `min |R_ii| / max |R_ii|` of the QR of the 14 x 8 eliminated-monomial matrix.
    pub p_rank_ratio: f64,
    /// `S0, S1, S2` (12 x 12, normalised).
    pub s: [SMatrix<f64, 12, 12>; 3],
}

/// A root of the pencil: `psi3` (rad, `phi3 = delta3 + psi3`) and its null vector.
#[derive(Clone, Copy, Debug)]
pub struct Root {
    /// Half-angle parameter angle `psi3 = 2 atan(t3)` (rad).
    pub psi3: f64,
    /// Null vector `v` of `S(t3)` (monomials `t4^b t5^c`).
    pub v: SVector<f64, 12>,
    /// Exactly real eigenvalue (false: real part of a near-real complex pair, or a near-tangent
    /// minimum of the determinant).
    pub real: bool,
}

impl Pencil<'_> {
    /// `S(psi) cos^2(psi/2) = (S0 (1 + cos psi) + S1 sin psi + S2 (1 - cos psi)) / 2`, finite for
    /// every angle (the matrix at `t3 = tan(psi / 2)` up to a positive factor).
    #[inline]
    pub fn at_angle(&self, psi: f64) -> SMatrix<f64, 12, 12> {
        let (sn, cs) = psi.sin_cos();
        (self.s[0] * (1.0 + cs) + self.s[1] * sn + self.s[2] * (1.0 - cs)) * 0.5
    }

    /// `sigma_min / sigma_max` of the matrix at a fixed generic angle: near 0 for a singular
    /// pencil.
    pub fn regularity(&self) -> f64 {
        let sv = self.at_angle(0.3711).singular_values();
        sv.min() / sv.max().max(1e-300)
    }

    /// Roots by the generalized eigenproblem of the 24 x 24 companion pencil (faer QZ).
    ///
    /// Real eigenvalues, and complex pairs with `|Im| <= real_tol (|alpha| + |beta|)` (taken
    /// by their real part), are returned. `None` if the QZ did not converge.
    pub fn roots_qz(&self, real_tol: f64, out: &mut Vec<Root>) -> Option<()> {
        let n = 24;
        let mut am = Mat::<f64>::zeros(n, n);
        let mut bm = Mat::<f64>::zeros(n, n);
        for i in 0..12 {
            am[(i, 12 + i)] = 1.0;
            bm[(i, i)] = 1.0;
            for j in 0..12 {
                am[(12 + i, j)] = -self.s[0][(i, j)];
                am[(12 + i, 12 + j)] = -self.s[1][(i, j)];
                bm[(12 + i, 12 + j)] = self.s[2][(i, j)];
            }
        }
        let mut s_re = faer::diag::Diag::<f64>::zeros(n);
        let mut s_im = faer::diag::Diag::<f64>::zeros(n);
        let mut beta = faer::diag::Diag::<f64>::zeros(n);
        let mut ur = Mat::<f64>::zeros(n, n);
        let mut mem = MemBuffer::new(gevd_scratch::<f64>(
            n,
            ComputeEigenvectors::No,
            ComputeEigenvectors::Yes,
            Par::Seq,
            Default::default(),
        ));
        gevd_real(
            am.as_mut(),
            bm.as_mut(),
            s_re.as_mut(),
            s_im.as_mut(),
            beta.as_mut(),
            None,
            Some(ur.as_mut()),
            Par::Seq,
            MemStack::new(&mut mem),
            Default::default(),
        )
        .ok()?;
        let mut j = 0;
        while j < n {
            let (ar, ai, bt) = (s_re[j], s_im[j], beta[j]);
            let pair = ai != 0.0 && j + 1 < n;
            let mag = (ar * ar + ai * ai).sqrt();
            if ai == 0.0 || ai.abs() <= real_tol * (mag + bt.abs()) {
                // Eigenvector: first half for |t| <= 1, second half (t v) otherwise.
                let off = if ar.abs() <= bt.abs() { 0 } else { 12 };
                let v = SVector::<f64, 12>::from_fn(|i, _| ur[(off + i, j)]);
                out.push(Root { psi3: 2.0 * ar.atan2(bt), v, real: ai == 0.0 });
            }
            j += if pair { 2 } else { 1 };
        }
        Some(())
    }

    /// Null vector of the matrix at angle `psi` by one step of inverse iteration.
    pub fn null_vector(&self, psi: f64) -> SVector<f64, 12> {
        let a = self.at_angle(psi);
        let lu = Lu::new(rows_of(&a));
        let mut x: [f64; 12] = std::array::from_fn(|i| ((1 + 5 * i) as f64 * 0.618_033_988_7).fract() + 0.25);
        let ok = lu.solve(&mut x);
        let n = x.iter().map(|v| v * v).sum::<f64>().sqrt();
        if ok && n.is_finite() && n > 0.0 {
            return SVector::<f64, 12>::from_fn(|i, _| x[i] / n);
        }
        // Exactly singular LU: the null vector from the SVD.
        let svd = a.svd(false, true);
        let k = svd.singular_values.imin();
        match svd.v_t {
            Some(vt) => vt.row(k).transpose(),
            None => SVector::<f64, 12>::zeros(),
        }
    }

    /// Roots by the standard eigenproblem of a 24 x 24 companion matrix (Francis QR,
    /// [`super::eig`]), several times faster than the QZ at this size.
    ///
    /// Writing the matrix as `F(psi) = A + B cos psi + C sin psi`, the half-angle of
    /// `psi - psi0`, `u = tan((psi - psi0) / 2)`, gives `(1 + u^2) F = F(psi0 + pi) u^2 +
    /// 2 C' u + F(psi0)`; `psi0` is the one of 8 angles where the leading coefficient
    /// `F(psi0 + pi)` is best conditioned, so that it can be inverted and no root is at
    /// infinity. Real eigenvalues and complex ones with `|Im u| <= real_tol (1 + |u|)` (real
    /// part) are returned; null vectors by inverse iteration. Returns the pivot ratio of the
    /// leading coefficient used (near 0 for a nearly singular pencil), `None` if every leading
    /// coefficient is numerically singular (singular pencil) or the QR iteration failed.
    pub fn roots_eig(&self, real_tol: f64, out: &mut Vec<Root>) -> Option<f64> {
        self.roots_eig_loose(real_tol, real_tol, out).map(|(q, _)| q)
    }

    /// [`Pencil::roots_eig`], also counting the complex conjugate pairs that are nearly real
    /// at the looser tolerance `loose_tol` but not at `real_tol` (suspects: a near-double root
    /// split by rounding). Returns the pivot ratio and that count.
    pub fn roots_eig_loose(
        &self,
        real_tol: f64,
        loose_tol: f64,
        out: &mut Vec<Root>,
    ) -> Option<(f64, usize)> {
        let (q, psis, loose) = self.eig_angles(&self.s, true, real_tol, loose_tol)?;
        for (psi, real) in psis {
            out.push(Root { psi3: psi, v: self.null_vector(psi), real });
        }
        Some((q, loose))
    }

    /// The real root angles `(psi, exactly real)` of the quadratic with coefficients `s` (see
    /// [`Pencil::roots_eig`]), and the pivot ratio of the leading coefficient used.
    pub(crate) fn eig_angles(
        &self,
        s: &[SMatrix<f64, 12, 12>; 3],
        deflate: bool,
        real_tol: f64,
        loose_tol: f64,
    ) -> Option<(f64, Vec<(f64, bool)>, usize)> {
        use std::f64::consts::PI;
        let a = (s[0] + s[2]) * 0.5;
        let b = (s[0] - s[2]) * 0.5;
        let c = s[1] * 0.5;
        let mut best: Option<(f64, f64, Lu<12>)> = None;
        for k in 0..8 {
            let psi0 = 0.3 + PI * k as f64 / 8.0;
            let (sn, cs) = psi0.sin_cos();
            // F(psi0 + pi) = A - B cos psi0 - C sin psi0.
            let lu = Lu::new(rows_of(&(a - b * cs - c * sn)));
            let q = lu.pivot_ratio;
            if best.as_ref().is_none_or(|(bq, _, _)| q > *bq) {
                best = Some((q, psi0, lu));
            }
            if q > 1e-3 {
                break;
            }
        }
        let (q, psi0, lu) = best?;
        if q < 1e-13 {
            return None;
        }
        let (sn, cs) = psi0.sin_cos();
        let bp = b * cs + c * sn;
        let cp = c * cs - b * sn;
        let f0 = a + bp;
        let mut cm = [[0.0f64; 24]; 24];
        let deflation = if deflate { self.form.deflation.as_ref() } else { None };
        let n = match deflation {
            None => {
                // [K0 K1] = L^-1 [F(psi0), 2 C'] (monic quadratic u^2 + K1 u + K0), and the
                // companion matrix [0 I; -K0 -K1].
                let mut col = [0.0f64; 12];
                for j in 0..24 {
                    for i in 0..12 {
                        col[i] = if j < 12 { f0[(i, j)] } else { 2.0 * cp[(i, j - 12)] };
                    }
                    if !lu.solve(&mut col) {
                        return None;
                    }
                    for i in 0..12 {
                        cm[12 + i][j] = -col[i];
                    }
                }
                for i in 0..12 {
                    cm[i][12 + i] = 1.0;
                }
                24
            }
            Some(d) => {
                // T = W^T C W with C = [0 I; -L^-1 F(psi0), -L^-1 2C'], W = [W_t; W_b]:
                // T = W_t^T W_b - W_b^T L^-1 (F(psi0) W_t + 2 C' W_b).
                let k = d.keep;
                let w = &d.w;
                let mut x = [[0.0f64; 12]; 24]; // x[col][row]
                for c in 0..k {
                    let xc = &mut x[c];
                    for r in 0..12 {
                        let mut acc = 0.0;
                        for j in 0..12 {
                            acc += f0[(r, j)] * w[j][c] + 2.0 * cp[(r, j)] * w[12 + j][c];
                        }
                        xc[r] = acc;
                    }
                    if !lu.solve(xc) {
                        return None;
                    }
                }
                for i in 0..k {
                    for j in 0..k {
                        let mut acc = d.wtb[i][j];
                        for r in 0..12 {
                            acc -= w[12 + r][i] * x[j][r];
                        }
                        cm[i][j] = acc;
                    }
                }
                k
            }
        };
        let (wr, wi) = super::eig::eigenvalues(&mut cm, n)?;
        let mut psis = Vec::with_capacity(n);
        let mut loose = 0;
        for (re, im) in wr.iter().zip(wi.iter()).take(n) {
            if *im < 0.0 {
                continue; // one of each conjugate pair
            }
            let mag = re.hypot(*im);
            if *im == 0.0 || *im <= real_tol * (1.0 + mag) {
                psis.push((psi0 + 2.0 * re.atan(), *im == 0.0));
            } else if *im <= loose_tol * (1.0 + mag) {
                loose += 1;
            }
        }
        Some((q, psis, loose))
    }

    /// Roots of a (nearly) singular pencil, by a rank-completing perturbation (Hochstenbach,
    /// Mehl and Plestenjak, SIAM J. Matrix Anal. Appl. 40, 2019): with `k` the number of
    /// singular values below `1e-5 sigma_max` at generic angles (the deficiency of the normal
    /// rank), `S(t) + U (D0 + D1 t + D2 t^2) V^T` with seeded random `U, V` (12 x k,
    /// orthonormal) and diagonal `D_a` is regular and keeps the eigenvalues of the regular part.
    /// Its real eigenvalues are candidates; at each, the null space of the *original* matrix
    /// (`k` persistent directions plus the monomial vectors) is separated by
    /// [`Pencil::cluster_roots`]. Several times slower than [`Pencil::roots_eig`]; used only
    /// when that reports a nearly singular pencil.
    pub fn roots_singular(&self, real_tol: f64, out: &mut Vec<Root>) {
        let mut k = 12;
        for psi in [0.7, 2.1, -2.3] {
            let sv = self.at_angle(psi).singular_values();
            let smax = sv.max();
            k = k.min(sv.iter().filter(|x| **x < 1e-5 * smax).count());
        }
        let k = k.clamp(1, 4);
        let mut seed = 0x1234_5678_9abc_def1u64;
        let mut rnd = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let mut u = nalgebra::DMatrix::<f64>::from_fn(12, k, |_, _| rnd());
        let mut v = nalgebra::DMatrix::<f64>::from_fn(12, k, |_, _| rnd());
        u = u.qr().q();
        v = v.qr().q();
        let scale = self.s.iter().map(|m| m.norm()).fold(0.0, f64::max);
        let mut sp = self.s;
        for m in sp.iter_mut() {
            let d =
                nalgebra::DMatrix::<f64>::from_diagonal(&nalgebra::DVector::from_fn(k, |_, _| 1.0 + rnd()));
            let p = &u * d * v.transpose() * scale;
            for r in 0..12 {
                for c in 0..12 {
                    m[(r, c)] += p[(r, c)];
                }
            }
        }
        let Some((_, psis, _)) = self.eig_angles(&sp, false, real_tol, real_tol) else {
            return;
        };
        for (psi, _) in psis {
            let sv = self.at_angle(psi).singular_values();
            let smax = sv.max();
            let small = sv.iter().filter(|x| **x < 1e-6 * smax).count();
            self.cluster_roots(psi, small.max(k + 1).min(6), out);
        }
    }

    /// Roots of a cluster of `k` nearly equal eigenvalues around `psi` (rad) whose null
    /// vectors a single inverse iteration would mix: the `k` right singular vectors of the
    /// smallest singular values span (approximately) the `k` monomial vectors, which are
    /// separated by their shift structure `v[b + 1][c] = t4 v[b][c]` (and, separately,
    /// `v[b][c + 1] = t5 v[b][c]`): a `k x k` eigenproblem `pinv(B) S y = t y`. Every real
    /// solution is appended as a root at `psi`.
    pub fn cluster_roots(&self, psi: f64, k: usize, out: &mut Vec<Root>) {
        const KMAX: usize = 6;
        let k = k.min(KMAX);
        if k < 2 {
            return;
        }
        let a = self.at_angle(psi);
        let svd = a.svd(false, true);
        let Some(vt) = svd.v_t else {
            return;
        };
        let mut idx: Vec<usize> = (0..12).collect();
        idx.sort_by(|&i, &j| svd.singular_values[i].total_cmp(&svd.singular_values[j]));
        let vs: Vec<SVector<f64, 12>> = idx[..k].iter().map(|&i| vt.row(i).transpose()).collect();
        let (nb, nc) = if self.form.choice.mult_t5 { (3, 4) } else { (4, 3) };
        for shift_t5 in [false, true] {
            let mut pairs = Vec::with_capacity(12);
            for b in 0..nb {
                for c in 0..nc {
                    if !shift_t5 && b + 1 < nb {
                        pairs.push((nc * b + c, nc * (b + 1) + c));
                    }
                    if shift_t5 && c + 1 < nc {
                        pairs.push((nc * b + c, nc * b + c + 1));
                    }
                }
            }
            let m = pairs.len();
            let bm = nalgebra::DMatrix::<f64>::from_fn(m, k, |r, j| vs[j][pairs[r].0]);
            let sm = nalgebra::DMatrix::<f64>::from_fn(m, k, |r, j| vs[j][pairs[r].1]);
            let Ok(mm) = bm.svd(true, true).solve(&sm, 1e-12) else {
                continue;
            };
            let mut arr = [[0.0f64; KMAX]; KMAX];
            for i in 0..k {
                for j in 0..k {
                    arr[i][j] = mm[(i, j)];
                }
            }
            let Some((wr, wi)) = super::eig::eigenvalues(&mut arr, k) else {
                continue;
            };
            let scale = mm.norm().max(1e-300);
            for e in 0..k {
                if wi[e].abs() > 1e-6 * (scale + wr[e].abs()) {
                    continue;
                }
                let shifted = &mm - nalgebra::DMatrix::<f64>::identity(k, k) * wr[e];
                let sv = shifted.svd(false, true);
                let Some(yt) = sv.v_t else {
                    continue;
                };
                let y = yt.row(sv.singular_values.imin()).transpose();
                let mut v = SVector::<f64, 12>::zeros();
                for j in 0..k {
                    v += vs[j] * y[j];
                }
                out.push(Root { psi3: psi, v, real: false });
            }
        }
    }

    /// Back-substitute a root: `phi4, phi5` from the monomial vector, `(c1, s1, c2, s2)` from
    /// the least-squares solution of the 14 equations, `phi6` from the loop. Returns DH joint
    /// angles `theta` (rad) in robot joint order.
    pub fn back_substitute(&self, root: &Root) -> [f64; 6] {
        let f = self.form;
        let v = &root.v;
        let (nb, nc) = if f.choice.mult_t5 { (3, 4) } else { (4, 3) };
        let mon = |b: usize, c: usize| v[nc * b + c];
        // t4 = m[b+1][c] / m[b][c] and t5 = m[b][c+1] / m[b][c], best-conditioned pairs.
        let mut best4 = (0.0, 0.0, -1.0);
        let mut best5 = (0.0, 0.0, -1.0);
        for b in 0..nb {
            for c in 0..nc {
                let x0 = mon(b, c);
                if b + 1 < nb {
                    let x1 = mon(b + 1, c);
                    let w = x0 * x0 + x1 * x1;
                    if w > best4.2 {
                        best4 = (x0, x1, w);
                    }
                }
                if c + 1 < nc {
                    let x1 = mon(b, c + 1);
                    let w = x0 * x0 + x1 * x1;
                    if w > best5.2 {
                        best5 = (x0, x1, w);
                    }
                }
            }
        }
        let phi3 = f.delta[0] + root.psi3;
        let phi4 = f.delta[1] + 2.0 * best4.1.atan2(best4.0);
        let phi5 = f.delta[2] + 2.0 * best5.1.atan2(best5.0);
        let m = &self.m;
        let l345 = rz(phi3).mul(&m[2]).mul(&rz(phi4)).mul(&m[3]).mul(&rz(phi5)).mul(&m[4]);
        let l: V3 = l345.rot.column(2).into_owned();
        let qv = quantities(&l345.pos, &l);
        let rhs = SVector::<f64, 14>::from_fn(|q, _| qv[q] - self.p0[q]);
        let y = self.q8.transpose() * rhs;
        let x = self.r8.solve_upper_triangular(&y).unwrap_or_else(SVector::<f64, 8>::zeros);
        // x index: monomial (i1, i2) -> 3 i1 + i2 - 1, i in (1, cos, sin).
        let phi1 = x[5].atan2(x[2]);
        let phi2 = x[1].atan2(x[0]);
        let g = rz(phi1).mul(&m[0]).mul(&rz(phi2)).mul(&m[1]).mul(&l345);
        let r6 = g.inverse().mul(&m[5].inverse());
        let phi6 = r6.rot[(1, 0)].atan2(r6.rot[(0, 0)]);
        let phis = [phi1, phi2, phi3, phi4, phi5, phi6];
        let mut theta = [0.0; 6];
        for (k, role) in f.roles.iter().enumerate() {
            theta[role.joint] = role.sign * phis[k];
        }
        theta
    }
}
