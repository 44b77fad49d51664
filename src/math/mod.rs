//! Small math utilities shared by every layer: rigid frames, rotations, angle wrapping,
//! torus distances, angle expressions in files and finite differences.
//!
//! Everything here is allocation-free and works on fixed-size nalgebra types.

use nalgebra::{Isometry3, Matrix3, Matrix4, Rotation3, Translation3, UnitQuaternion, Vector3};
use std::f64::consts::PI;

/// A rigid transform stored as a rotation matrix and a translation (m).
///
/// `Frame` is the working type of the kinematics: composing two frames costs one 3x3 product,
/// cheaper than the quaternion-based [`Isometry3`]. Convert with [`Frame::to_isometry`] and
/// [`Frame::from_isometry`] at API boundaries.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    /// Rotation matrix (orthonormal, det +1).
    pub rot: Matrix3<f64>,
    /// Translation (m).
    pub pos: Vector3<f64>,
}

impl Default for Frame {
    fn default() -> Self {
        Self::identity()
    }
}

impl Frame {
    /// The identity transform.
    pub fn identity() -> Self {
        Frame { rot: Matrix3::identity(), pos: Vector3::zeros() }
    }

    /// A frame from a rotation matrix and a translation (m).
    pub fn new(rot: Matrix3<f64>, pos: Vector3<f64>) -> Self {
        Frame { rot, pos }
    }

    /// Pure translation (m).
    pub fn translation(x: f64, y: f64, z: f64) -> Self {
        Frame { rot: Matrix3::identity(), pos: Vector3::new(x, y, z) }
    }

    /// Rotation about x by `a` (rad).
    pub fn rot_x(a: f64) -> Self {
        let (s, c) = a.sin_cos();
        Frame { rot: Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c), pos: Vector3::zeros() }
    }

    /// Rotation about z by `a` (rad).
    pub fn rot_z(a: f64) -> Self {
        let (s, c) = a.sin_cos();
        Frame { rot: Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0), pos: Vector3::zeros() }
    }

    /// Frame from a translation (m) and roll-pitch-yaw angles (rad), `R = Rz(yaw) Ry(pitch) Rx(roll)`
    /// (the URDF convention: fixed axes x, y, z).
    pub fn from_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Self {
        Frame { rot: rpy_to_matrix(rpy[0], rpy[1], rpy[2]), pos: Vector3::new(xyz[0], xyz[1], xyz[2]) }
    }

    /// Composition `self * other`.
    #[inline]
    pub fn mul(&self, other: &Frame) -> Frame {
        Frame { rot: self.rot * other.rot, pos: self.rot * other.pos + self.pos }
    }

    /// `self * Rz(theta)`, computed column-wise (cheaper than a full product).
    #[inline]
    pub fn mul_rot_z(&self, theta: f64) -> Frame {
        let (s, c) = theta.sin_cos();
        let x = self.rot.column(0).into_owned();
        let y = self.rot.column(1).into_owned();
        let mut rot = self.rot;
        rot.set_column(0, &(x * c + y * s));
        rot.set_column(1, &(y * c - x * s));
        Frame { rot, pos: self.pos }
    }

    /// The inverse transform.
    #[inline]
    pub fn inverse(&self) -> Frame {
        let rt = self.rot.transpose();
        Frame { rot: rt, pos: -(rt * self.pos) }
    }

    /// Apply the transform to a point (m).
    #[inline]
    pub fn apply(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rot * p + self.pos
    }

    /// Convert to an nalgebra isometry.
    pub fn to_isometry(&self) -> Isometry3<f64> {
        let r = Rotation3::from_matrix_unchecked(self.rot);
        Isometry3::from_parts(Translation3::from(self.pos), UnitQuaternion::from_rotation_matrix(&r))
    }

    /// Convert from an nalgebra isometry.
    pub fn from_isometry(iso: &Isometry3<f64>) -> Frame {
        Frame { rot: *iso.rotation.to_rotation_matrix().matrix(), pos: iso.translation.vector }
    }

    /// The 4x4 homogeneous matrix.
    pub fn to_matrix4(&self) -> Matrix4<f64> {
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.rot);
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.pos);
        m
    }

    /// Roll-pitch-yaw angles (rad) of the rotation, inverse of [`Frame::from_xyz_rpy`].
    pub fn rpy(&self) -> [f64; 3] {
        matrix_to_rpy(&self.rot)
    }

    /// Pose error between two frames: position difference (m) and the rotation angle (rad) of
    /// `self.rot^T * other.rot`.
    pub fn distance(&self, other: &Frame) -> (f64, f64) {
        let dp = (self.pos - other.pos).norm();
        let r = self.rot.transpose() * other.rot;
        (dp, rotation_angle(&r))
    }
}

/// `Rz(yaw) Ry(pitch) Rx(roll)` (rad).
pub fn rpy_to_matrix(roll: f64, pitch: f64, yaw: f64) -> Matrix3<f64> {
    *Rotation3::from_euler_angles(roll, pitch, yaw).matrix()
}

/// Roll, pitch, yaw (rad) of a rotation matrix, `R = Rz(yaw) Ry(pitch) Rx(roll)`.
pub fn matrix_to_rpy(r: &Matrix3<f64>) -> [f64; 3] {
    let (a, b, c) = Rotation3::from_matrix_unchecked(*r).euler_angles();
    [a, b, c]
}

/// Angle (rad, in [0, pi]) of a rotation matrix, computed robustly near 0 and pi.
pub fn rotation_angle(r: &Matrix3<f64>) -> f64 {
    let s = 0.5 * Vector3::new(r[(2, 1)] - r[(1, 2)], r[(0, 2)] - r[(2, 0)], r[(1, 0)] - r[(0, 1)]).norm();
    let c = 0.5 * (r.trace() - 1.0);
    s.atan2(c)
}

/// Skew-symmetric matrix `[v]x` with `[v]x w = v x w`.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Wrap an angle (rad) to (-pi, pi].
#[inline]
pub fn wrap_to_pi(a: f64) -> f64 {
    let mut w = a.rem_euclid(2.0 * PI);
    if w > PI {
        w -= 2.0 * PI;
    }
    // rem_euclid maps -pi to pi, which is what we want: the interval is (-pi, pi].
    w
}

/// Distance (rad) between two angles on the circle, in [0, pi].
#[inline]
pub fn angle_distance(a: f64, b: f64) -> f64 {
    wrap_to_pi(a - b).abs()
}

/// Maximum per-joint circle distance (rad) between two configurations: the torus sup-distance.
pub fn torus_distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| angle_distance(*x, *y)).fold(0.0, f64::max)
}

/// Read a number expression (robot, scene and family files, command-line numbers): an optional sign, then numbers
/// and `pi` joined by `*` and `/`, then an optional `deg` suffix (the whole value is in degrees):
/// `"-pi/2"`, `"2*pi"`, `"0.5 * pi"`, `"90deg"`, `"-1.5e-3"`. Anything else is refused with the
/// reason, in particular trailing text (`"90degdeg"`, `"1 2"`), `inf`, `nan`, and results that
/// overflow (`"1e308*10"`) or divide by zero.
pub fn parse_number(s: &str) -> Result<f64, String> {
    let bad = |why: &str| format!("cannot read `{s}` as a number: {why}");
    let t = s.trim();
    let (body, deg) = match t.strip_suffix("deg") {
        Some(b) => (b.trim_end(), true),
        None => (t, false),
    };
    if body.is_empty() {
        return Err(bad("no number"));
    }
    let mut value = 1.0f64;
    let mut op = '*';
    let mut rest = body;
    let mut first = true;
    loop {
        rest = rest.trim_start();
        // An optional sign on each factor.
        let mut sign = 1.0;
        if let Some(r) = rest.strip_prefix('-') {
            sign = -1.0;
            rest = r.trim_start();
        } else if let Some(r) = rest.strip_prefix('+') {
            rest = r.trim_start();
        }
        let (factor, len) = if rest.starts_with("pi") {
            (std::f64::consts::PI, 2)
        } else {
            let b = rest.as_bytes();
            let mut i = 0;
            let digits = |i: &mut usize| {
                let s = *i;
                while *i < b.len() && b[*i].is_ascii_digit() {
                    *i += 1;
                }
                *i - s
            };
            let mut n = digits(&mut i);
            if i < b.len() && b[i] == b'.' {
                i += 1;
                n += digits(&mut i);
            }
            if n == 0 {
                return Err(bad(if first {
                    "expected a number or `pi`"
                } else {
                    "expected a number or `pi` after an operator"
                }));
            }
            if i < b.len() && (b[i] == b'e' || b[i] == b'E') {
                let mut j = i + 1;
                if j < b.len() && (b[j] == b'+' || b[j] == b'-') {
                    j += 1;
                }
                if digits(&mut j) == 0 {
                    return Err(bad("incomplete exponent"));
                }
                i = j;
            }
            let x: f64 = rest[..i].parse().map_err(|_| bad("not a number"))?;
            (x, i)
        };
        first = false;
        let f = sign * factor;
        match op {
            '*' => value *= f,
            _ => {
                if f == 0.0 {
                    return Err(bad("division by zero"));
                }
                value /= f
            }
        }
        rest = rest[len..].trim_start();
        match rest.chars().next() {
            None => break,
            Some(c @ ('*' | '/')) => {
                op = c;
                rest = &rest[1..];
            }
            Some(_) => return Err(bad(&format!("unexpected `{rest}`"))),
        }
    }
    let v = if deg { value.to_radians() } else { value };
    if !v.is_finite() {
        return Err(bad("the value overflows"));
    }
    Ok(v)
}

/// [`parse_number`] without the reason: `None` for anything it refuses.
pub fn parse_expr(s: &str) -> Option<f64> {
    parse_number(s).ok()
}

/// Central finite difference of a scalar function along coordinate `i` with step `h`.
pub fn central_diff<F: FnMut(&[f64]) -> f64>(mut f: F, x: &[f64], i: usize, h: f64) -> f64 {
    let mut xp = [0.0; 16];
    let n = x.len();
    assert!(n <= 16, "central_diff supports at most 16 coordinates");
    xp[..n].copy_from_slice(x);
    xp[i] = x[i] + h;
    let fp = f(&xp[..n]);
    xp[i] = x[i] - h;
    let fm = f(&xp[..n]);
    (fp - fm) / (2.0 * h)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_interval() {
        assert_eq!(wrap_to_pi(PI), PI);
        assert!((wrap_to_pi(-PI) - PI).abs() < 1e-15);
        assert!((wrap_to_pi(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((wrap_to_pi(7.0) - (7.0 - 2.0 * PI)).abs() < 1e-12);
        assert!((angle_distance(3.1, -3.1) - (2.0 * PI - 6.2)).abs() < 1e-12);
    }

    #[test]
    fn expressions() {
        assert_eq!(parse_expr("-pi/2"), Some(-PI / 2.0));
        assert_eq!(parse_expr("2*pi"), Some(2.0 * PI));
        assert_eq!(parse_expr("1.55"), Some(1.55));
        assert!((parse_expr("90deg").unwrap() - PI / 2.0).abs() < 1e-15);
        assert_eq!(parse_expr("pi/"), None);
        assert_eq!(parse_expr("abc"), None);
        assert_eq!(parse_expr("nan"), None);
        assert_eq!(parse_expr(""), None);
    }

    #[test]
    fn frames_compose_and_invert() {
        let a = Frame::from_xyz_rpy([0.1, -0.2, 0.3], [0.4, -0.5, 0.6]);
        let b = Frame::from_xyz_rpy([-0.7, 0.8, 0.9], [1.0, 0.2, -1.3]);
        let ab = a.mul(&b);
        let m = a.to_matrix4() * b.to_matrix4();
        assert!((ab.to_matrix4() - m).norm() < 1e-14);
        let id = ab.mul(&ab.inverse());
        assert!((id.to_matrix4() - Matrix4::identity()).norm() < 1e-14);
        let rz = a.mul_rot_z(0.37);
        let rz2 = a.mul(&Frame::rot_z(0.37));
        assert!((rz.to_matrix4() - rz2.to_matrix4()).norm() < 1e-14);
        let rpy = a.rpy();
        assert!((rpy[0] - 0.4).abs() < 1e-12 && (rpy[1] + 0.5).abs() < 1e-12);
        let iso = a.to_isometry();
        assert!((Frame::from_isometry(&iso).to_matrix4() - a.to_matrix4()).norm() < 1e-14);
        let r = Frame::rot_x(PI - 1e-9).rot;
        assert!((rotation_angle(&r) - (PI - 1e-9)).abs() < 1e-12);
    }
}
