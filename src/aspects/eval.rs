//! Allocation-free evaluation of `det(D J)` along grid rows.
//!
//! Along a grid row only the innermost map joint `r` (the last relevant joint) changes. The
//! chain before it is composed once per row ([`RowModel::row`]); every joint after it is held
//! fixed, so its axis, origin and the tool point are constant in the rotated frame of joint `r`
//! ([`RowModel`]). One evaluation then costs one `sin_cos`, a few 3-vector rotations and a
//! determinant:
//!
//! - position task: `det [w_j x (p - o_j)]_{j<3}` at the tool point `p`;
//! - pose task: the 6x6 determinant with the reference point moved to the origin of joint `r`
//!   (the determinant does not depend on the reference point), so the columns of joints up to
//!   `r` are constant along the row. When a single column varies (6R robots: joint 6), the
//!   determinant is a dot product with precomputed cofactors.
//!
//! The results equal [`kinematics::scaled_det`] up to rounding (tested below).
//!
//! [`kinematics::scaled_det`]: crate::kinematics::scaled_det

use crate::kinematics::det_scale;
use crate::robot::{Robot, Task, MAX_JOINTS};
use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

/// Constant data for the row evaluation of one robot with the joints after `inner` fixed.
#[derive(Clone, Debug)]
pub(crate) struct RowModel {
    n: usize,
    task: Task,
    scale: f64,
    inner: usize,
    sign_inner: f64,
    off_inner: f64,
    /// Axis (sign included) of joint `j > inner` in the rotated frame of `inner`.
    after_axis: [Vector3<f64>; MAX_JOINTS],
    /// Origin of joint `j > inner` in the rotated frame of `inner`.
    after_origin: [Vector3<f64>; MAX_JOINTS],
    /// Tool point in the rotated frame of `inner`.
    tool_local: Vector3<f64>,
}

/// A row evaluator: the chain before the inner joint composed for one row.
#[derive(Clone, Copy, Debug)]
pub(crate) struct RowEval<'a> {
    m: &'a RowModel,
    rot_pre: Matrix3<f64>,
    pos_pre: Vector3<f64>,
    axis: [Vector3<f64>; MAX_JOINTS],
    origin: [Vector3<f64>; MAX_JOINTS],
    /// Pose task: the columns of joints `<= inner` (reference point `pos_pre`).
    base6: Matrix6<f64>,
    /// Pose task with one varying column: its cofactors.
    cof: Option<Vector6<f64>>,
}

impl RowModel {
    /// `fixed` gives the values of the joints after `inner` (others are ignored).
    pub(crate) fn new(robot: &Robot, inner: usize, fixed: &[f64]) -> RowModel {
        let n = robot.dof();
        let ji = &robot.joints[inner];
        let mut after_axis = [Vector3::zeros(); MAX_JOINTS];
        let mut after_origin = [Vector3::zeros(); MAX_JOINTS];
        let mut t = crate::math::Frame::identity();
        for j in inner + 1..n {
            let jj = &robot.joints[j];
            t = t.mul(&jj.pre).mul_rot_z(jj.sign * fixed[j] + jj.offset);
            after_axis[j] = t.rot.column(2).into_owned() * jj.sign;
            after_origin[j] = t.pos;
        }
        let tool = t.mul(&robot.flange).mul(&robot.tool);
        RowModel {
            n,
            task: robot.task,
            scale: det_scale(robot),
            inner,
            sign_inner: ji.sign,
            off_inner: ji.offset,
            after_axis,
            after_origin,
            tool_local: tool.pos,
        }
    }

    /// The DH angle `sign * theta + offset` of the inner joint at joint value `theta`.
    #[inline]
    pub(crate) fn angle(&self, theta: f64) -> f64 {
        self.sign_inner * theta + self.off_inner
    }

    /// Compose the chain before the inner joint at `q` (all joints; the inner joint's value is
    /// ignored).
    pub(crate) fn row<'a>(&'a self, robot: &Robot, q: &[f64]) -> RowEval<'a> {
        let mut t = robot.base;
        let mut axis = [Vector3::zeros(); MAX_JOINTS];
        let mut origin = [Vector3::zeros(); MAX_JOINTS];
        for j in 0..self.inner {
            let jj = &robot.joints[j];
            t = t.mul(&jj.pre).mul_rot_z(jj.sign * q[j] + jj.offset);
            axis[j] = t.rot.column(2).into_owned() * jj.sign;
            origin[j] = t.pos;
        }
        let pre = t.mul(&robot.joints[self.inner].pre);
        axis[self.inner] = pre.rot.column(2).into_owned() * self.sign_inner;
        origin[self.inner] = pre.pos;
        let mut ev = RowEval {
            m: self,
            rot_pre: pre.rot,
            pos_pre: pre.pos,
            axis,
            origin,
            base6: Matrix6::zeros(),
            cof: None,
        };
        if self.task == Task::Pose {
            let p = pre.pos;
            for j in 0..=self.inner.min(self.n - 1) {
                let w = axis[j];
                let v = w.cross(&(p - origin[j]));
                ev.base6.fixed_view_mut::<3, 1>(0, j).copy_from(&v);
                ev.base6.fixed_view_mut::<3, 1>(3, j).copy_from(&w);
            }
            if self.n == 6 && self.inner == 4 {
                // One varying column (joint 6): det = cof . column.
                let mut cof = Vector6::zeros();
                for r in 0..6 {
                    let mut mm = ev.base6;
                    let mut e = Vector6::zeros();
                    e[r] = 1.0;
                    mm.set_column(5, &e);
                    cof[r] = mm.determinant();
                }
                ev.cof = Some(cof);
            }
        }
        ev
    }
}

impl RowEval<'_> {
    /// `det(D J)` with the inner joint at `theta` (rad).
    #[inline]
    pub(crate) fn eval(&self, theta: f64) -> f64 {
        let (s, c) = self.m.angle(theta).sin_cos();
        self.eval_sc(s, c)
    }

    /// `det(D J)` given `sin` and `cos` of the inner joint's DH angle
    /// ([`RowModel::angle`]); rows share these, so callers can tabulate them.
    #[inline]
    pub(crate) fn eval_sc(&self, s: f64, c: f64) -> f64 {
        let m = self.m;
        let c0: Vector3<f64> = self.rot_pre.column(0).into_owned();
        let c1: Vector3<f64> = self.rot_pre.column(1).into_owned();
        let c2: Vector3<f64> = self.rot_pre.column(2).into_owned();
        let r0 = c0 * c + c1 * s;
        let r1 = c1 * c - c0 * s;
        let rot = |v: &Vector3<f64>| r0 * v.x + r1 * v.y + c2 * v.z;
        match m.task {
            Task::Position => {
                let p = self.pos_pre + rot(&m.tool_local);
                let mut cols = [Vector3::zeros(); 3];
                for (j, col) in cols.iter_mut().enumerate().take(m.n.min(3)) {
                    if j <= m.inner {
                        *col = self.axis[j].cross(&(p - self.origin[j]));
                    } else {
                        let w = rot(&m.after_axis[j]);
                        let o = self.pos_pre + rot(&m.after_origin[j]);
                        *col = w.cross(&(p - o));
                    }
                }
                cols[0].dot(&cols[1].cross(&cols[2])) * m.scale
            }
            Task::Pose => {
                if let Some(cof) = &self.cof {
                    let j = 5;
                    let w = rot(&m.after_axis[j]);
                    let v = rot(&m.after_origin[j].cross(&m.after_axis[j]));
                    let col = Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z);
                    return cof.dot(&col) * m.scale;
                }
                let mut jm = self.base6;
                for j in m.inner + 1..m.n {
                    // v_j = w_j x (pos_pre - o_j) = R (o_loc x a_loc).
                    let w = rot(&m.after_axis[j]);
                    let v = rot(&m.after_origin[j].cross(&m.after_axis[j]));
                    jm.fixed_view_mut::<3, 1>(0, j).copy_from(&v);
                    jm.fixed_view_mut::<3, 1>(3, j).copy_from(&w);
                }
                jm.determinant() * m.scale
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics;
    use crate::robot::bundled;
    use rand::{Rng, SeedableRng};

    /// The row evaluator agrees with `kinematics::scaled_det` (relative tolerance 1e-10 of the
    /// largest value seen) on every bundled robot, for every choice of inner joint, at 200
    /// random configurations (seed 7).
    #[test]
    fn row_eval_matches_kinematics() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for name in crate::robot::bundled_names() {
            let r = bundled(name).unwrap();
            let n = r.dof();
            for inner in 0..n {
                let mut worst: f64 = 0.0;
                let mut top: f64 = 1e-300;
                for _ in 0..200 {
                    let q: Vec<f64> = (0..n).map(|_| rng.random_range(-3.5..3.5)).collect();
                    let m = RowModel::new(&r, inner, &q);
                    let ev = m.row(&r, &q);
                    let a = ev.eval(q[inner]);
                    let b = kinematics::scaled_det(&r, &q);
                    worst = worst.max((a - b).abs());
                    top = top.max(b.abs());
                }
                assert!(worst <= 1e-10 * top, "{name} inner {inner}: {worst} vs {top}");
            }
        }
    }
}
