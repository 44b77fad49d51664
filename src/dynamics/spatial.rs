//! Minimal spatial (6D) algebra in world coordinates, after Featherstone, *Rigid Body Dynamics
//! Algorithms* (2008), ch. 2.
//!
//! A motion vector is `[w; v_O]` (rad/s; m/s): the angular velocity and the velocity of the body
//! point that coincides with the world origin. A force vector is `[n_O; f]` (N m; N): the moment
//! about the world origin and the force. Both are [`Vector6`], angular part first. The pairing
//! `m . f` is power (W).

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

/// Angular part (rows 0..3) of a spatial vector.
#[inline(always)]
pub fn top(x: &Vector6<f64>) -> Vector3<f64> {
    Vector3::new(x[0], x[1], x[2])
}

/// Linear part (rows 3..6) of a spatial vector.
#[inline(always)]
pub fn bottom(x: &Vector6<f64>) -> Vector3<f64> {
    Vector3::new(x[3], x[4], x[5])
}

/// Stack an angular and a linear part.
#[inline(always)]
pub fn join(a: &Vector3<f64>, b: &Vector3<f64>) -> Vector6<f64> {
    Vector6::new(a.x, a.y, a.z, b.x, b.y, b.z)
}

/// Motion cross product `m x n = [w x n_w; w x n_v + v x n_w]` for `m = [w; v]`.
#[inline(always)]
pub fn cross_m(m: &Vector6<f64>, n: &Vector6<f64>) -> Vector6<f64> {
    let (w, v) = (top(m), bottom(m));
    let (nw, nv) = (top(n), bottom(n));
    join(&w.cross(&nw), &(w.cross(&nv) + v.cross(&nw)))
}

/// Force cross product `m x* f = [w x f_n + v x f_f; w x f_f]` for `m = [w; v]`, `f = [f_n; f_f]`.
#[inline(always)]
pub fn cross_f(m: &Vector6<f64>, f: &Vector6<f64>) -> Vector6<f64> {
    let (w, v) = (top(m), bottom(m));
    let (fnn, ff) = (top(f), bottom(f));
    join(&(w.cross(&fnn) + v.cross(&ff)), &w.cross(&ff))
}

/// A rigid body's mass properties in world coordinates.
#[derive(Clone, Copy, Debug)]
pub struct BodyInertia {
    /// Mass (kg).
    pub mass: f64,
    /// Centre of mass, world (m).
    pub com: Vector3<f64>,
    /// Inertia about the centre of mass, world axes (kg m^2).
    pub inertia: Matrix3<f64>,
}

impl BodyInertia {
    /// `Y m`: the momentum (or inertial force) of the body for the motion vector `m`:
    /// `[Ic w + c x (mass v_c); mass v_c]` with `v_c = v_O + w x c`.
    #[inline(always)]
    pub fn apply(&self, m: &Vector6<f64>) -> Vector6<f64> {
        let w = top(m);
        let vc = (bottom(m) + w.cross(&self.com)) * self.mass;
        join(&(self.inertia * w + self.com.cross(&vc)), &vc)
    }

    /// The 6x6 spatial inertia `Y` about the world origin:
    /// `[[Ic + mass [c]x [c]x^T, mass [c]x], [mass [c]x^T, mass 1]]`.
    pub fn matrix(&self) -> Matrix6<f64> {
        let c = self.com;
        let m = self.mass;
        let cx = crate::math::skew(&c);
        let mut y = Matrix6::zeros();
        let mcx = cx * m;
        y.fixed_view_mut::<3, 3>(0, 0).copy_from(&(self.inertia + mcx * cx.transpose()));
        y.fixed_view_mut::<3, 3>(0, 3).copy_from(&mcx);
        y.fixed_view_mut::<3, 3>(3, 0).copy_from(&mcx.transpose());
        y.fixed_view_mut::<3, 3>(3, 3).copy_from(&Matrix3::from_diagonal_element(m));
        y
    }
}

/// `[m x]^T Y` for a motion vector `m = [w; v]` and a 6x6 matrix `Y`, using the block structure
/// `[m x] = [[ [w]x, 0 ], [ [v]x, [w]x ]]`.
#[inline]
pub fn crossm_t_mul(m: &Vector6<f64>, y: &Matrix6<f64>) -> Matrix6<f64> {
    // [m x]^T = [[ [w]x^T, [v]x^T ], [ 0, [w]x^T ]] = -[[ [w]x, [v]x ], [ 0, [w]x ]].
    let w = top(m);
    let v = bottom(m);
    let mut out = Matrix6::zeros();
    for c in 0..6 {
        let col = y.column(c);
        let a = Vector3::new(col[0], col[1], col[2]);
        let b = Vector3::new(col[3], col[4], col[5]);
        let t = -(w.cross(&a) + v.cross(&b));
        let u = -w.cross(&b);
        out[(0, c)] = t.x;
        out[(1, c)] = t.y;
        out[(2, c)] = t.z;
        out[(3, c)] = u.x;
        out[(4, c)] = u.y;
        out[(5, c)] = u.z;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn motion_matrix(m: &Vector6<f64>) -> Matrix6<f64> {
        let mut x = Matrix6::zeros();
        let wx = crate::math::skew(&top(m));
        x.fixed_view_mut::<3, 3>(0, 0).copy_from(&wx);
        x.fixed_view_mut::<3, 3>(3, 3).copy_from(&wx);
        x.fixed_view_mut::<3, 3>(3, 0).copy_from(&crate::math::skew(&bottom(m)));
        x
    }

    #[test]
    fn cross_products_match_matrices() {
        // Featherstone: m x* = -(m x)^T; the pairing is invariant: (a x m).f + m.(a x* f) = 0.
        let a = Vector6::new(0.3, -0.2, 0.5, 1.0, -0.7, 0.4);
        let m = Vector6::new(-0.1, 0.9, 0.2, 0.3, 0.6, -1.2);
        let f = Vector6::new(2.0, -1.0, 0.5, -0.3, 0.8, 1.1);
        let x = motion_matrix(&a);
        assert!((cross_m(&a, &m) - x * m).norm() < 1e-14);
        assert!((cross_f(&a, &f) + x.transpose() * f).norm() < 1e-14);
        assert!((cross_m(&a, &m).dot(&f) + m.dot(&cross_f(&a, &f))).abs() < 1e-14);
        let body = BodyInertia {
            mass: 2.5,
            com: Vector3::new(0.4, -0.3, 0.9),
            inertia: Matrix3::new(0.3, 0.01, -0.02, 0.01, 0.25, 0.03, -0.02, 0.03, 0.2),
        };
        let y = body.matrix();
        assert!((y - y.transpose()).norm() < 1e-14);
        assert!((body.apply(&m) - y * m).norm() < 1e-13);
        assert!((crossm_t_mul(&a, &y) - x.transpose() * y).norm() < 1e-13);
    }
}
