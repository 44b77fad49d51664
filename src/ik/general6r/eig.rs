//! Eigenvalues of a small dense real matrix: balancing, Hessenberg reduction by stabilised
//! elementary similarity transforms, and the Francis double-shift QR iteration (the classic
//! EISPACK `balanc` / `elmhes` / `hqr` sequence). Eigenvalues only, no allocation, bounded
//! iterations. Used for the 24 x 24 companion matrices of the 6R elimination, where it is
//! several times faster than a general-purpose eigensolver.
#![allow(clippy::needless_range_loop)]

/// Balance the leading `n x n` block of `a` in place (diagonal similarity by powers of 2, so
/// the result is exact).
fn balance<const N: usize>(a: &mut [[f64; N]; N], n: usize) {
    const RADIX: f64 = 2.0;
    const SQRDX: f64 = RADIX * RADIX;
    let mut done = false;
    let mut sweeps = 0;
    while !done && sweeps < 100 {
        done = true;
        sweeps += 1;
        for i in 0..n {
            let (mut r, mut c) = (0.0f64, 0.0f64);
            for j in 0..n {
                if j != i {
                    c += a[j][i].abs();
                    r += a[i][j].abs();
                }
            }
            if c != 0.0 && r != 0.0 {
                let mut g = r / RADIX;
                let mut f = 1.0;
                let s = c + r;
                while c < g {
                    f *= RADIX;
                    c *= SQRDX;
                }
                g = r * RADIX;
                while c > g {
                    f /= RADIX;
                    c /= SQRDX;
                }
                if (c + r) / f < 0.95 * s {
                    done = false;
                    let gi = 1.0 / f;
                    for j in 0..n {
                        a[i][j] *= gi;
                        a[j][i] *= f;
                    }
                }
            }
        }
    }
}

/// Reduce the leading `n x n` block of `a` to upper Hessenberg form in place (entries below the
/// subdiagonal set to 0).
fn hessenberg<const N: usize>(a: &mut [[f64; N]; N], n: usize) {
    for m in 1..n.saturating_sub(1) {
        let mut x = 0.0f64;
        let mut piv = m;
        for j in m..n {
            if a[j][m - 1].abs() > x.abs() {
                x = a[j][m - 1];
                piv = j;
            }
        }
        if piv != m {
            a.swap(piv, m);
            for row in a.iter_mut().take(n) {
                row.swap(piv, m);
            }
        }
        if x != 0.0 {
            for i in (m + 1)..n {
                let mut y = a[i][m - 1];
                if y != 0.0 {
                    y /= x;
                    a[i][m - 1] = y;
                    for j in m..n {
                        a[i][j] -= y * a[m][j];
                    }
                    for j in 0..n {
                        a[j][m] += y * a[j][i];
                    }
                }
            }
        }
    }
    for i in 2..n {
        for j in 0..i - 1 {
            a[i][j] = 0.0;
        }
    }
}

/// Eigenvalues `(re, im)` of the leading `n x n` block of `a` (destroyed), in the first `n`
/// entries. Complex pairs are adjacent. `None` if the QR iteration did not converge within 60
/// iterations per eigenvalue or the block has non-finite entries.
pub fn eigenvalues<const N: usize>(a: &mut [[f64; N]; N], n: usize) -> Option<([f64; N], [f64; N])> {
    debug_assert!(n <= N);
    let n = n.min(N);
    if a.iter().take(n).any(|row| row.iter().take(n).any(|v| !v.is_finite())) {
        return None;
    }
    let mut wr = [0.0f64; N];
    let mut wi = [0.0f64; N];
    if n == 0 {
        return Some((wr, wi));
    }
    balance(a, n);
    hessenberg(a, n);
    let mut anorm = 0.0;
    for i in 0..n {
        for j in i.saturating_sub(1)..n {
            anorm += a[i][j].abs();
        }
    }
    let sign = |a: f64, b: f64| if b >= 0.0 { a.abs() } else { -a.abs() };
    let mut nn = n as isize - 1;
    let mut t = 0.0;
    while nn >= 0 {
        let mut its = 0;
        loop {
            let n = nn as usize;
            // Look for a single small subdiagonal element.
            let mut l = n;
            while l >= 1 {
                let mut s = a[l - 1][l - 1].abs() + a[l][l].abs();
                if s == 0.0 {
                    s = anorm;
                }
                if a[l][l - 1].abs() + s == s {
                    a[l][l - 1] = 0.0;
                    break;
                }
                l -= 1;
            }
            let mut x = a[n][n];
            if l == n {
                wr[n] = x + t;
                wi[n] = 0.0;
                nn -= 1;
                break;
            }
            let mut y = a[n - 1][n - 1];
            let mut w = a[n][n - 1] * a[n - 1][n];
            if l == n - 1 {
                let p = 0.5 * (y - x);
                let q = p * p + w;
                let mut z = q.abs().sqrt();
                x += t;
                if q >= 0.0 {
                    z = p + sign(z, p);
                    wr[n - 1] = x + z;
                    wr[n] = if z != 0.0 { x - w / z } else { x + z };
                    wi[n - 1] = 0.0;
                    wi[n] = 0.0;
                } else {
                    wr[n - 1] = x + p;
                    wr[n] = x + p;
                    wi[n - 1] = z;
                    wi[n] = -z;
                }
                nn -= 2;
                break;
            }
            if its == 60 {
                return None;
            }
            if its == 10 || its == 20 || its == 40 {
                // Exceptional shift.
                t += x;
                for i in 0..=n {
                    a[i][i] -= x;
                }
                let s = a[n][n - 1].abs() + a[n - 1][n - 2].abs();
                x = 0.75 * s;
                y = x;
                w = -0.4375 * s * s;
            }
            its += 1;
            // Form the shift and look for two consecutive small subdiagonal elements.
            let mut m = n - 2;
            let (mut p, mut q, mut r);
            loop {
                let z = a[m][m];
                let rr = x - z;
                let ss = y - z;
                p = (rr * ss - w) / a[m + 1][m] + a[m][m + 1];
                q = a[m + 1][m + 1] - z - rr - ss;
                r = a[m + 2][m + 1];
                let s = p.abs() + q.abs() + r.abs();
                p /= s;
                q /= s;
                r /= s;
                if m == l {
                    break;
                }
                let u = a[m][m - 1].abs() * (q.abs() + r.abs());
                let v = p.abs() * (a[m - 1][m - 1].abs() + z.abs() + a[m + 1][m + 1].abs());
                if u + v == v {
                    break;
                }
                m -= 1;
            }
            for i in (m + 2)..=n {
                a[i][i - 2] = 0.0;
                if i != m + 2 {
                    a[i][i - 3] = 0.0;
                }
            }
            // Double QR step on rows l..n and columns m..n.
            let mut k = m;
            while k < n {
                let mut xk = 1.0;
                if k != m {
                    p = a[k][k - 1];
                    q = a[k + 1][k - 1];
                    r = if k != n - 1 { a[k + 2][k - 1] } else { 0.0 };
                    xk = p.abs() + q.abs() + r.abs();
                    if xk != 0.0 {
                        p /= xk;
                        q /= xk;
                        r /= xk;
                    }
                }
                let s = sign((p * p + q * q + r * r).sqrt(), p);
                if s != 0.0 {
                    if k == m {
                        if l != m {
                            a[k][k - 1] = -a[k][k - 1];
                        }
                    } else {
                        a[k][k - 1] = -s * xk;
                    }
                    p += s;
                    let xx = p / s;
                    let yy = q / s;
                    let zz = r / s;
                    q /= p;
                    r /= p;
                    // Row transformation on rows k, k+1 (, k+2), columns k..=n.
                    let (head, tail) = a.split_at_mut(k + 1);
                    let rk = &mut head[k][k..=n];
                    if k != n - 1 {
                        let (r1, r2) = tail.split_at_mut(1);
                        let rk1 = &mut r1[0][k..=n];
                        let rk2 = &mut r2[0][k..=n];
                        for ((x0, x1), x2) in rk.iter_mut().zip(rk1.iter_mut()).zip(rk2.iter_mut()) {
                            let pp = *x0 + q * *x1 + r * *x2;
                            *x2 -= pp * zz;
                            *x1 -= pp * yy;
                            *x0 -= pp * xx;
                        }
                    } else {
                        let rk1 = &mut tail[0][k..=n];
                        for (x0, x1) in rk.iter_mut().zip(rk1.iter_mut()) {
                            let pp = *x0 + q * *x1;
                            *x1 -= pp * yy;
                            *x0 -= pp * xx;
                        }
                    }
                    // Column transformation on columns k, k+1 (, k+2), rows l..=mmin.
                    let mmin = if n < k + 3 { n } else { k + 3 };
                    for row in a[l..=mmin].iter_mut() {
                        if k != n - 1 {
                            let c = &mut row[k..k + 3];
                            let pp = xx * c[0] + yy * c[1] + zz * c[2];
                            c[2] -= pp * r;
                            c[1] -= pp * q;
                            c[0] -= pp;
                        } else {
                            let c = &mut row[k..k + 2];
                            let pp = xx * c[0] + yy * c[1];
                            c[1] -= pp * q;
                            c[0] -= pp;
                        }
                    }
                }
                k += 1;
            }
        }
    }
    Some((wr, wi))
}

/// LU factorisation with partial pivoting of a small dense matrix (row-major, in place).
#[derive(Clone, Copy, Debug)]
pub struct Lu<const N: usize> {
    a: [[f64; N]; N],
    perm: [usize; N],
    /// `min |u_ii| / max |u_ii|`: a cheap conditioning indicator (0 for a singular matrix).
    pub pivot_ratio: f64,
}

impl<const N: usize> Lu<N> {
    /// Factorise `a` (row-major).
    pub fn new(mut a: [[f64; N]; N]) -> Lu<N> {
        let mut perm = [0usize; N];
        for (i, p) in perm.iter_mut().enumerate() {
            *p = i;
        }
        let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
        for k in 0..N {
            let mut piv = k;
            let mut best = a[k][k].abs();
            for i in (k + 1)..N {
                if a[i][k].abs() > best {
                    best = a[i][k].abs();
                    piv = i;
                }
            }
            if piv != k {
                a.swap(piv, k);
                perm.swap(piv, k);
            }
            let d = a[k][k];
            lo = lo.min(d.abs());
            hi = hi.max(d.abs());
            if d != 0.0 {
                let inv = 1.0 / d;
                for i in (k + 1)..N {
                    let f = a[i][k] * inv;
                    a[i][k] = f;
                    if f != 0.0 {
                        let (top, bottom) = a.split_at_mut(i);
                        let rk = &top[k];
                        let ri = &mut bottom[0];
                        for j in (k + 1)..N {
                            ri[j] -= f * rk[j];
                        }
                    }
                }
            }
        }
        Lu { a, perm, pivot_ratio: if hi > 0.0 { lo / hi } else { 0.0 } }
    }

    /// Solve `A x = b`; `false` (and `b` unspecified) if a pivot is zero.
    pub fn solve(&self, b: &mut [f64; N]) -> bool {
        let mut x = [0.0f64; N];
        for i in 0..N {
            let mut s = b[self.perm[i]];
            for j in 0..i {
                s -= self.a[i][j] * x[j];
            }
            x[i] = s;
        }
        for i in (0..N).rev() {
            let mut s = x[i];
            for j in (i + 1)..N {
                s -= self.a[i][j] * x[j];
            }
            let d = self.a[i][i];
            if d == 0.0 {
                return false;
            }
            x[i] = s / d;
        }
        *b = x;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Same eigenvalues as nalgebra's Schur form on seeded random and companion-like matrices
    /// (sorted, to 1e-8 relative).
    #[test]
    fn lu_solves() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(19);
        let m = nalgebra::SMatrix::<f64, 12, 12>::from_fn(|_, _| rng.random_range(-1.0..1.0));
        let b = nalgebra::SVector::<f64, 12>::from_fn(|_, _| rng.random_range(-1.0..1.0));
        let mut a = [[0.0; 12]; 12];
        for i in 0..12 {
            for j in 0..12 {
                a[i][j] = m[(i, j)];
            }
        }
        let lu = Lu::new(a);
        let mut x: [f64; 12] = std::array::from_fn(|i| b[i]);
        assert!(lu.solve(&mut x));
        let xv = nalgebra::SVector::<f64, 12>::from_fn(|i, _| x[i]);
        assert!((m * xv - b).norm() < 1e-12);
        assert!(lu.pivot_ratio > 0.0 && lu.pivot_ratio <= 1.0);
    }

    #[test]
    fn matches_nalgebra() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17);
        for trial in 0..50 {
            let m = nalgebra::SMatrix::<f64, 24, 24>::from_fn(|i, j| {
                if trial % 2 == 1 && i < 12 {
                    if j == i + 12 {
                        1.0
                    } else {
                        0.0
                    }
                } else {
                    rng.random_range(-1.0..1.0) * 10f64.powi(rng.random_range(-2..3))
                }
            });
            let mut a = [[0.0; 24]; 24];
            for i in 0..24 {
                for j in 0..24 {
                    a[i][j] = m[(i, j)];
                }
            }
            let (wr, wi) = eigenvalues(&mut a, 24).unwrap();
            let mut mine: Vec<(f64, f64)> = wr.iter().zip(wi.iter()).map(|(a, b)| (*a, *b)).collect();
            let mut theirs: Vec<(f64, f64)> = m.complex_eigenvalues().iter().map(|z| (z.re, z.im)).collect();
            let key = |v: &(f64, f64)| (v.0 * 1e6).round() as i64 * 1_000_000 + (v.1 * 1e3).round() as i64;
            mine.sort_by_key(key);
            theirs.sort_by_key(key);
            let scale = theirs.iter().map(|v| v.0.hypot(v.1)).fold(1.0, f64::max);
            for (x, y) in mine.iter().zip(&theirs) {
                let d = (x.0 - y.0).hypot(x.1 - y.1);
                assert!(d < 1e-8 * scale, "trial {trial}: {x:?} vs {y:?}");
            }
        }
    }
}
