//! Standard Denavit–Hartenberg parameters of a 6R chain, extracted from its joint axis lines.
//!
//! The canonical chain of a [`Robot`] (standard DH, modified DH or URDF alike) is rewritten as
//!
//! ```text
//! T(q) = base * A_1(q_1 + o_1) * ... * A_6(q_6 + o_6) * tool,
//! A_i(theta) = Rz(theta) Tz(d_i) Tx(a_i) Rx(alpha_i)
//! ```
//!
//! with DH frame `i` (`i = 0..5`) having its z axis on joint axis `i + 1` (direction including the
//! joint sign) and its x axis along the common normal of axes `i` and `i + 1`. Choices where the
//! convention leaves freedom:
//! - frame 0 is frame 1 at `q = 0` slid back along axis 1 to the foot of the common normal, so
//!   `d_1 = 0` and `o_1 = 0`;
//! - for parallel axes the common normal through the previous frame origin is taken (`d_i = 0`);
//! - for intersecting axes `x_i = z_{i-1} x z_i / |...|`, so `0 < alpha_i < pi`;
//! - `A_6 = Rz(theta_6)` (`a_6 = d_6 = alpha_6 = o_6 = 0`); `base` and `tool` take up the rest.

use crate::kinematics;
use crate::math::Frame;
use crate::robot::Robot;
use nalgebra::{Matrix3, Vector3};

/// Two unit axis directions with `|u x v|` below this are treated as parallel.
const PARALLEL_TOL: f64 = 1e-12;

/// Why a chain has no DH description usable by the 6R solver.
#[derive(Clone, Debug, PartialEq)]
pub enum DhError {
    /// The robot does not have 6 joints.
    NotSixJoints(usize),
    /// Two consecutive joint axes coincide (0-based index of the first).
    CoincidentAxes(usize),
}

/// Standard DH description of a 6R robot (lengths in m, angles in rad).
#[derive(Clone, Debug, PartialEq)]
pub struct DhChain {
    /// Link lengths `a_i`.
    pub a: [f64; 6],
    /// Link twists `alpha_i`.
    pub alpha: [f64; 6],
    /// Link offsets `d_i`.
    pub d: [f64; 6],
    /// Joint angle offsets: `theta_i = q_i + offset_i`.
    pub offset: [f64; 6],
    /// World pose of DH frame 0.
    pub base: Frame,
    /// Tool frame relative to DH frame 6.
    pub tool: Frame,
}

fn line_feet(
    p1: &Vector3<f64>,
    u1: &Vector3<f64>,
    p2: &Vector3<f64>,
    u2: &Vector3<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    let n = u1.cross(u2);
    let nn = n.norm_squared();
    let w = p2 - p1;
    let t1 = w.cross(u2).dot(&n) / nn;
    let t2 = w.cross(u1).dot(&n) / nn;
    (p1 + u1 * t1, p2 + u2 * t2)
}

fn frame_from(x: &Vector3<f64>, z: &Vector3<f64>, o: &Vector3<f64>) -> Frame {
    let y = z.cross(x);
    Frame::new(Matrix3::from_columns(&[*x, y, *z]), *o)
}

/// `Tz(d) Tx(a) Rx(alpha)`: the constant part of a DH link.
pub fn dh_const(a: f64, alpha: f64, d: f64) -> Frame {
    let mut f = Frame::rot_x(alpha);
    f.pos = Vector3::new(a, 0.0, d);
    f
}

impl DhChain {
    /// Extract the DH description of a 6-joint robot from its axis lines at `q = 0`.
    pub fn from_robot(robot: &Robot) -> Result<DhChain, DhError> {
        let n = robot.dof();
        if n != 6 {
            return Err(DhError::NotSixJoints(n));
        }
        let lines = robot.axis_lines_at_zero();
        let t0 = kinematics::fk(robot, &[0.0; 6]);
        // Frames 1..5: z_i on axis i+1, x_i on the common normal (axes i, i+1), origin on axis i+1.
        let mut x = [Vector3::zeros(); 7];
        let mut z = [Vector3::zeros(); 7];
        let mut o = [Vector3::zeros(); 7];
        let mut foot = [Vector3::zeros(); 7]; // foot[i]: normal's foot on axis i (frame i-1's z)
        let mut prev_origin = lines[0].0;
        for i in 1..6 {
            let (p1, u1) = lines[i - 1];
            let (p2, u2) = lines[i];
            let nvec = u1.cross(&u2);
            let (f1, f2, xi);
            if nvec.norm() > PARALLEL_TOL {
                let (a1, a2) = line_feet(&p1, &u1, &p2, &u2);
                let w = a2 - a1;
                let dist = w.norm();
                let scale = 1.0 + p1.norm() + p2.norm();
                xi = if dist > 1e-14 * scale { w / dist } else { nvec.normalize() };
                f1 = a1;
                f2 = if dist > 1e-14 * scale { a2 } else { a1 };
            } else {
                let a1 = p1 + u1 * (prev_origin - p1).dot(&u1);
                let a2 = p2 + u2 * (a1 - p2).dot(&u2);
                let mut w = a2 - a1;
                w -= u1 * w.dot(&u1);
                let dist = w.norm();
                if dist <= 1e-12 * (1.0 + p1.norm() + p2.norm()) {
                    return Err(DhError::CoincidentAxes(i - 1));
                }
                xi = w / dist;
                f1 = a1;
                f2 = a1 + w;
            }
            foot[i] = f1;
            x[i] = xi;
            z[i] = u2;
            o[i] = f2;
            prev_origin = f2;
        }
        z[0] = lines[0].1;
        x[0] = x[1];
        o[0] = foot[1];
        z[6] = z[5];
        x[6] = x[5];
        o[6] = o[5];
        foot[6] = o[5];
        let mut a = [0.0; 6];
        let mut alpha = [0.0; 6];
        let mut d = [0.0; 6];
        let mut offset = [0.0; 6];
        for i in 1..=6 {
            d[i - 1] = (foot[i] - o[i - 1]).dot(&z[i - 1]);
            a[i - 1] = (o[i] - foot[i]).dot(&x[i]);
            alpha[i - 1] = z[i - 1].cross(&z[i]).dot(&x[i]).atan2(z[i - 1].dot(&z[i]));
            offset[i - 1] = x[i - 1].cross(&x[i]).dot(&z[i - 1]).atan2(x[i - 1].dot(&x[i]));
        }
        let base = frame_from(&x[0], &z[0], &o[0]);
        let f6 = frame_from(&x[6], &z[6], &o[6]);
        let tool = f6.inverse().mul(&t0);
        Ok(DhChain { a, alpha, d, offset, base, tool })
    }

    /// The DH link transform `A_i(theta)` (0-based `i`), `theta` the DH joint angle (rad).
    pub fn link(&self, i: usize, theta: f64) -> Frame {
        Frame::rot_z(theta).mul(&dh_const(self.a[i], self.alpha[i], self.d[i]))
    }

    /// World tool pose at joint values `q` (rad), through the DH description.
    pub fn fk(&self, q: &[f64; 6]) -> Frame {
        let mut t = self.base;
        for (i, qi) in q.iter().enumerate() {
            t = t.mul(&self.link(i, qi + self.offset[i]));
        }
        t.mul(&self.tool)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::{bundled, file::RobotFile};
    use rand::{Rng, SeedableRng};

    fn check_fk(robot: &Robot, seed: u64) -> f64 {
        let dh = DhChain::from_robot(robot).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut worst: f64 = 0.0;
        for _ in 0..200 {
            let mut q = [0.0; 6];
            for qi in q.iter_mut() {
                *qi = rng.random_range(-7.0..7.0);
            }
            let (dp, dr) = dh.fk(&q).distance(&kinematics::fk(robot, &q));
            worst = worst.max(dp).max(dr);
        }
        worst
    }

    /// The extracted DH chain reproduces the canonical FK to 1e-12 (m, rad) on 200 seeded random
    /// configurations (seed 7), for every bundled 6R robot.
    #[test]
    fn dh_fk_agrees_bundled() {
        for name in ["crx10ial", "ur10", "jaco2n6", "jaco2s6"] {
            let r = bundled(name).unwrap();
            let e = check_fk(&r, 7);
            assert!(e < 1e-12, "{name}: {e}");
        }
    }

    /// A random base, tool and random rotations about the joint axes inside the `pre` frames
    /// (compensated by the offsets) change nothing: same FK to 1e-12 (seed 11).
    #[test]
    fn dh_fk_agrees_perturbed_chain() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for name in ["crx10ial", "jaco2n6"] {
            let mut r = bundled(name).unwrap();
            r.base = Frame::from_xyz_rpy([0.3, -0.2, 0.5], [0.4, -1.1, 2.0]);
            r.tool = Frame::from_xyz_rpy([0.01, 0.02, 0.1], [0.2, 0.3, -0.4]);
            for j in r.joints.iter_mut() {
                let s: f64 = rng.random_range(-3.0..3.0);
                j.pre = j.pre.mul(&Frame::rot_z(s));
                j.offset -= s;
                if rng.random_range(0.0..1.0) < 0.5 {
                    // A flipped joint sign makes another robot; the extraction must follow it.
                    j.sign = -j.sign;
                }
            }
            let e = check_fk(&r, 3);
            assert!(e < 1e-12, "{name}: {e}");
        }
    }

    /// A URDF robot (tests/data/ur10.urdf) gets a DH chain with the same FK.
    #[test]
    fn dh_fk_agrees_urdf() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/ur10.urdf");
        let r = crate::robot::urdf::load_urdf(std::path::Path::new(path), &Default::default()).unwrap();
        assert!(check_fk(&r, 13) < 1e-12);
    }

    /// The same robot written in modified DH gives the same standard DH table (CRX-10iA/L).
    #[test]
    fn dh_from_modified_dh() {
        let text = r#"
name = "crx_mdh"
task = "pose"
convention = "mdh"
char_length = 1.0
[tool]
xyz = [0.0, 0.0, -0.16]
"#;
        // MDH rows: (a_{i-1}, alpha_{i-1}, d_i, offset_i) from the standard table.
        let rows = [
            (0.0, "0", 0.245, "0"),
            (0.0, "-pi/2", 0.0, "-pi/2"),
            (0.71, "pi", 0.0, "0"),
            (0.0, "-pi/2", -0.54, "0"),
            (0.0, "pi/2", 0.15, "0"),
            (0.0, "-pi/2", 0.0, "0"),
        ];
        let mut s = text.to_string();
        for (i, (a, al, d, off)) in rows.iter().enumerate() {
            s.push_str(&format!(
                "[[joints]]\nname = \"j{i}\"\na = {a}\nalpha = \"{al}\"\nd = {d}\noffset = \"{off}\"\n\
                 q_min = -3\nq_max = 3\nqd_max = 1\nqdd_max = 1\njerk_max = 1\ntau_max = 1\nmass = 1\n\
                 com = [0, 0, 0]\ninertia = [0.1, 0, 0, 0.1, 0, 0.1]\n"
            ));
        }
        let r = RobotFile::parse(&s, "test").unwrap().build("test").unwrap();
        let std = bundled("crx10ial").unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for _ in 0..50 {
            let q: Vec<f64> = (0..6).map(|_| rng.random_range(-3.0..3.0)).collect();
            let (dp, dr) = kinematics::fk(&r, &q).distance(&kinematics::fk(&std, &q));
            assert!(dp < 1e-12 && dr < 1e-12, "mdh and dh differ: {dp} {dr}");
        }
        assert!(check_fk(&r, 9) < 1e-12);
        let a = DhChain::from_robot(&r).unwrap();
        let b = DhChain::from_robot(&std).unwrap();
        for i in 0..6 {
            assert!((a.a[i] - b.a[i]).abs() < 1e-12 && (a.d[i] - b.d[i]).abs() < 1e-12);
            assert!((a.alpha[i] - b.alpha[i]).abs() < 1e-12);
        }
    }
}
