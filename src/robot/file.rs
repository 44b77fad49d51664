//! The robot TOML format (`robots/*.toml`), documented in `robots/README.md`.
//!
//! Parsing is two-stage: serde reads the raw [`RobotFile`] (unknown keys rejected), then
//! [`RobotFile::build`] validates every value and produces the canonical [`Robot`].

use super::error::RobotError;
use super::limits::{self, Bounds};
use super::model::*;
use crate::math::Frame;
use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use serde::Deserialize;

/// A number or an expression such as `"-pi/2"`, `"2*pi"` or `"90deg"`.
#[derive(Clone, Debug, Deserialize)]
#[serde(untagged)]
pub enum Num {
    /// A plain number.
    Value(f64),
    /// An expression string.
    Expr(String),
}

impl Num {
    /// The value, checked to be finite and inside `bounds` (the error names `field`).
    pub fn eval(
        &self,
        file: &str,
        joint: Option<(usize, &str)>,
        field: &str,
        bounds: Bounds,
    ) -> Result<f64, RobotError> {
        let v = self.value().map_err(|r| RobotError::invalid(file, joint, field, r))?;
        bounds.check(v).map_err(|r| RobotError::invalid(file, joint, field, r))
    }

    /// The value, checked to be finite only; the reason otherwise.
    pub fn value(&self) -> Result<f64, String> {
        let v = match self {
            Num::Value(v) => *v,
            Num::Expr(s) => parse_num_expr(s)?,
        };
        if !v.is_finite() {
            return Err(format!("{v} is not finite"));
        }
        Ok(v)
    }
}

/// Read a number expression of a robot, scene or family file ([`crate::math::parse_number`]).
pub fn parse_num_expr(s: &str) -> Result<f64, String> {
    crate::math::parse_number(s)
}

/// A constant frame written as translation (m) and roll-pitch-yaw (rad).
#[derive(Clone, Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct FrameSpec {
    /// Translation (m).
    #[serde(default)]
    pub xyz: Option<Vec<Num>>,
    /// Roll, pitch, yaw (rad), `R = Rz(yaw) Ry(pitch) Rx(roll)`.
    #[serde(default)]
    pub rpy: Option<Vec<Num>>,
}

impl FrameSpec {
    pub(crate) fn build(&self, file: &str, field: &str) -> Result<Frame, RobotError> {
        let three = |v: &Option<Vec<Num>>, sub: &str, bounds: Bounds| -> Result<[f64; 3], RobotError> {
            let name = format!("{field}.{sub}");
            match v {
                None => Ok([0.0; 3]),
                Some(list) => {
                    if list.len() != 3 {
                        return Err(RobotError::invalid(
                            file,
                            None,
                            &name,
                            format!("expected 3 values, got {}", list.len()),
                        ));
                    }
                    let mut out = [0.0; 3];
                    for (o, n) in out.iter_mut().zip(list) {
                        *o = n.eval(file, None, &name, bounds)?;
                    }
                    Ok(out)
                }
            }
        };
        Ok(Frame::from_xyz_rpy(
            three(&self.xyz, "xyz", limits::LENGTH)?,
            three(&self.rpy, "rpy", limits::ANGLE)?,
        ))
    }
}

/// One `[[joints]]` entry.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointSpec {
    /// Joint name (default `j1`, `j2`, ...).
    pub name: Option<String>,
    /// DH `a` (m); `a_{i-1}` in the modified convention.
    pub a: Num,
    /// DH `alpha` (rad); `alpha_{i-1}` in the modified convention.
    pub alpha: Num,
    /// DH `d` (m).
    pub d: Num,
    /// Joint angle offset (rad), default 0.
    pub offset: Option<Num>,
    /// `theta = sign * q + offset`, default +1.
    pub sign: Option<f64>,
    /// Lower limit (rad); omit for continuous joints.
    pub q_min: Option<Num>,
    /// Upper limit (rad); omit for continuous joints.
    pub q_max: Option<Num>,
    /// No stops, periodic coordinate (default false).
    pub continuous: Option<bool>,
    /// Velocity limit (rad/s).
    pub qd_max: Num,
    /// Acceleration limit (rad/s^2).
    pub qdd_max: Num,
    /// Jerk limit (rad/s^3).
    pub jerk_max: Num,
    /// Torque limit (N m).
    pub tau_max: Num,
    /// Link mass (kg).
    pub mass: Num,
    /// Centre of mass in the link (DH) frame (m).
    pub com: Vec<Num>,
    /// Inertia about the COM, link-frame axes: `[ixx, ixy, ixz, iyy, iyz, izz]` (kg m^2).
    pub inertia: Vec<Num>,
    /// Viscous friction (N m s/rad), default 0.
    pub viscous: Option<Num>,
    /// Coulomb friction (N m), default 0.
    pub coulomb: Option<Num>,
}

/// The whole robot file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotFile {
    /// Robot name.
    pub name: String,
    /// Free text (sources, assumptions).
    pub description: Option<String>,
    /// `position` (3 joints) or `pose` (6 joints).
    pub task: Task,
    /// `dh` (standard) or `mdh` (modified, Craig).
    pub convention: Convention,
    /// Characteristic length `L` (m) for `mu` of pose tasks; required for `pose`.
    pub char_length: Option<Num>,
    /// Gravity in the world frame (m/s^2), default `[0, 0, -9.81]`.
    pub gravity: Option<Vec<Num>>,
    /// Coulomb smoothing velocity `v_s` (rad/s) in `tanh(qd / v_s)`, default 0.02.
    pub coulomb_smoothing: Option<Num>,
    /// World pose of the base, default identity.
    pub base: Option<FrameSpec>,
    /// Tool frame relative to the last DH frame, default identity.
    pub tool: Option<FrameSpec>,
    /// The joints, base to tip.
    pub joints: Vec<JointSpec>,
    /// Collision bodies ([`super::shapes`]); default capsules of radius 0.05 m when absent.
    pub collision: Option<super::shapes::CollisionSection>,
}

/// Check that a 3x3 inertia tensor is symmetric positive definite and satisfies the triangle
/// inequality of its principal moments. Returns the reason when it does not.
pub fn check_inertia(i: &Matrix3<f64>) -> Result<(), String> {
    let eig = SymmetricEigen::new(*i);
    let mut ev: Vec<f64> = eig.eigenvalues.iter().copied().collect();
    ev.sort_by(|a, b| a.partial_cmp(b).unwrap());
    if ev[0] <= 0.0 {
        return Err(format!(
            "inertia is not positive definite (principal moments {:.6e}, {:.6e}, {:.6e})",
            ev[0], ev[1], ev[2]
        ));
    }
    let tol = 1e-9 * ev[2];
    if ev[0] + ev[1] < ev[2] - tol {
        return Err(format!(
            "principal moments {:.6e} + {:.6e} < {:.6e} violate the triangle inequality",
            ev[0], ev[1], ev[2]
        ));
    }
    Ok(())
}

impl RobotFile {
    /// Parse TOML text; `file` names the source in messages.
    pub fn parse(text: &str, file: &str) -> Result<RobotFile, RobotError> {
        limits::check_toml(text, file)?;
        toml::from_str(text)
            .map_err(|e| RobotError::from(crate::files::FileError::parse(file, e.to_string())))
    }

    /// Validate and convert to the canonical model.
    pub fn build(&self, file: &str) -> Result<Robot, RobotError> {
        let n = self.joints.len();
        limits::check_name(&self.name).map_err(|r| RobotError::invalid(file, None, "name", r))?;
        if let Some(d) = &self.description {
            limits::check_text(d).map_err(|r| RobotError::invalid(file, None, "description", r))?;
        }
        if n != self.task.dof() {
            return Err(RobotError::invalid(
                file,
                None,
                "joints",
                format!("task `{:?}` needs {} joints, the file has {n}", self.task, self.task.dof())
                    .to_lowercase(),
            ));
        }
        let char_length = match (&self.char_length, self.task) {
            (Some(l), _) => l.eval(file, None, "char_length", limits::SIZE)?,
            (None, Task::Pose) => {
                return Err(RobotError::invalid(
                    file,
                    None,
                    "char_length",
                    "missing: pose robots need a characteristic length (m) for the manipulability",
                ))
            }
            (None, Task::Position) => 1.0,
        };
        let gravity = match &self.gravity {
            None => Vector3::new(0.0, 0.0, -9.81),
            Some(g) => {
                if g.len() != 3 {
                    return Err(RobotError::invalid(
                        file,
                        None,
                        "gravity",
                        format!("expected 3 values, got {}", g.len()),
                    ));
                }
                Vector3::new(
                    g[0].eval(file, None, "gravity", limits::GRAVITY)?,
                    g[1].eval(file, None, "gravity", limits::GRAVITY)?,
                    g[2].eval(file, None, "gravity", limits::GRAVITY)?,
                )
            }
        };
        let smoothing = match &self.coulomb_smoothing {
            None => 0.02,
            Some(v) => v.eval(file, None, "coulomb_smoothing", limits::SMOOTHING)?,
        };
        let base = self.base.clone().unwrap_or_default().build(file, "base")?;
        let tool = self.tool.clone().unwrap_or_default().build(file, "tool")?;

        let mut rows = Vec::with_capacity(n);
        let mut joints = Vec::with_capacity(n);
        for (i, js) in self.joints.iter().enumerate() {
            let name = js.name.clone().unwrap_or_else(|| format!("j{}", i + 1));
            let loc = Some((i, name.as_str()));
            limits::check_name(&name)
                .map_err(|r| RobotError::invalid(file, None, &format!("joints[{i}].name"), r))?;
            if joints.iter().any(|j: &Joint| j.name == name) {
                return Err(RobotError::invalid(
                    file,
                    loc,
                    "name",
                    format!("joint name '{name}' is used twice"),
                ));
            }
            let a = js.a.eval(file, loc, "a", limits::LENGTH)?;
            let alpha = js.alpha.eval(file, loc, "alpha", limits::ANGLE)?;
            let d = js.d.eval(file, loc, "d", limits::LENGTH)?;
            let offset = match &js.offset {
                Some(o) => o.eval(file, loc, "offset", limits::ANGLE)?,
                None => 0.0,
            };
            let sign = js.sign.unwrap_or(1.0);
            if sign != 1.0 && sign != -1.0 {
                return Err(RobotError::invalid(file, loc, "sign", format!("must be 1 or -1, got {sign}")));
            }
            let continuous = js.continuous.unwrap_or(false);
            let (q_min, q_max) = match (continuous, &js.q_min, &js.q_max) {
                (true, None, None) => (f64::NEG_INFINITY, f64::INFINITY),
                (true, _, _) => {
                    return Err(RobotError::invalid(
                        file,
                        loc,
                        "q_min",
                        "a continuous joint has no position limits: remove q_min/q_max",
                    ))
                }
                (false, Some(lo), Some(hi)) => {
                    let lo = lo.eval(file, loc, "q_min", limits::ANGLE)?;
                    let hi = hi.eval(file, loc, "q_max", limits::ANGLE)?;
                    if lo >= hi {
                        return Err(RobotError::invalid(
                            file,
                            loc,
                            "q_min",
                            format!("q_min = {lo} must be below q_max = {hi}"),
                        ));
                    }
                    (lo, hi)
                }
                (false, None, _) => {
                    return Err(RobotError::invalid(file, loc, "q_min", "missing (or set continuous = true)"))
                }
                (false, _, None) => {
                    return Err(RobotError::invalid(file, loc, "q_max", "missing (or set continuous = true)"))
                }
            };
            let limits = JointLimits {
                q_min,
                q_max,
                continuous,
                qd_max: js.qd_max.eval(file, loc, "qd_max", limits::VELOCITY)?,
                qdd_max: js.qdd_max.eval(file, loc, "qdd_max", limits::ACCELERATION)?,
                jerk_max: js.jerk_max.eval(file, loc, "jerk_max", limits::JERK)?,
                tau_max: js.tau_max.eval(file, loc, "tau_max", limits::TORQUE)?,
            };
            let mass = js.mass.eval(file, loc, "mass", limits::MASS)?;
            if js.com.len() != 3 {
                return Err(RobotError::invalid(
                    file,
                    loc,
                    "com",
                    format!("expected 3 values, got {}", js.com.len()),
                ));
            }
            let mut com = Vector3::zeros();
            for k in 0..3 {
                com[k] = js.com[k].eval(file, loc, "com", limits::LENGTH)?;
            }
            if js.inertia.len() != 6 {
                return Err(RobotError::invalid(
                    file,
                    loc,
                    "inertia",
                    format!("expected 6 values [ixx, ixy, ixz, iyy, iyz, izz], got {}", js.inertia.len()),
                ));
            }
            let mut iv = [0.0; 6];
            for k in 0..6 {
                iv[k] = js.inertia[k].eval(file, loc, "inertia", limits::INERTIA)?;
            }
            let inertia = Matrix3::new(iv[0], iv[1], iv[2], iv[1], iv[3], iv[4], iv[2], iv[4], iv[5]);
            check_inertia(&inertia).map_err(|r| RobotError::invalid(file, loc, "inertia", r))?;
            let nonneg = |v: &Option<Num>, field: &str| -> Result<f64, RobotError> {
                match v {
                    None => Ok(0.0),
                    Some(v) => v.eval(file, loc, field, limits::FRICTION),
                }
            };
            let friction = Friction {
                viscous: nonneg(&js.viscous, "viscous")?,
                coulomb: nonneg(&js.coulomb, "coulomb")?,
                smoothing,
            };
            rows.push(DhRow { a, alpha, d, offset });
            joints.push(Joint {
                name,
                pre: Frame::identity(),
                sign,
                offset,
                limits,
                link_frame: Frame::identity(),
                inertial: Inertial { mass, com, inertia },
                friction,
            });
        }
        // Canonical chain (see the module docs of `model`).
        let flange;
        match self.convention {
            Convention::Dh => {
                // T = Rz(th1) L1 Rz(th2) L2 ... ; L_i = Tz(d_i) Tx(a_i) Rx(alpha_i).
                let l: Vec<Frame> = rows.iter().map(dh_link).collect();
                for i in 0..n {
                    joints[i].pre = if i == 0 { Frame::identity() } else { l[i - 1] };
                    joints[i].link_frame = l[i];
                }
                flange = l[n - 1];
            }
            Convention::Mdh => {
                // T = Rx(al0) Tx(a0) Rz(th1) Tz(d1) Rx(al1) Tx(a1) Rz(th2) Tz(d2) ...
                for i in 0..n {
                    let rx_tx = Frame::rot_x(rows[i].alpha).mul(&Frame::translation(rows[i].a, 0.0, 0.0));
                    joints[i].pre =
                        if i == 0 { rx_tx } else { Frame::translation(0.0, 0.0, rows[i - 1].d).mul(&rx_tx) };
                    joints[i].link_frame = Frame::translation(0.0, 0.0, rows[i].d);
                }
                flange = Frame::translation(0.0, 0.0, rows[n - 1].d);
            }
        }
        let link_frames: Vec<Frame> = joints.iter().map(|j| j.link_frame).collect();
        let collision = self.collision.clone().unwrap_or_default().build(file, &link_frames)?;
        Ok(Robot {
            name: self.name.clone(),
            source: file.to_string(),
            task: self.task,
            joints,
            base,
            flange,
            tool,
            char_length,
            gravity,
            dh: Some((self.convention, rows)),
            collision,
        })
    }
}

/// The standard-DH link transform `Tz(d) Tx(a) Rx(alpha)`.
pub fn dh_link(r: &DhRow) -> Frame {
    Frame::translation(r.a, 0.0, r.d).mul(&Frame::rot_x(r.alpha))
}

/// Load a robot TOML file from disk.
pub fn load_toml(path: &std::path::Path) -> Result<Robot, RobotError> {
    let file = path.display().to_string();
    let text = limits::read_bounded(path, limits::TOML_MAX_BYTES)?;
    RobotFile::parse(&text, &file)?.build(&file)
}
