//! URDF import: the serial chain of revolute and continuous joints from the root link to a tip.
//!
//! Joint origins and axes are taken as written (axes need not be z). Fixed joints are folded
//! into the neighbouring constant transforms. Each moving link must have an `<inertial>` and
//! each revolute joint a `<limit>` with `lower`, `upper`, `velocity` and `effort`: a missing one
//! is an error, never a silent zero. URDF has no acceleration or jerk limits and no
//! characteristic length; they come from [`UrdfOptions`].
//!
//! XML is read with `roxmltree` rather than `urdf-rs` because the latter fills absent
//! `<inertial>` and `<limit>` elements with defaults, which hides exactly the omissions we
//! must report.

use super::error::RobotError;
use super::file::check_inertia;
use super::model::*;
use super::shapes::{CollisionSpec, LinkShape, ShapeKind};
use crate::math::Frame;
use nalgebra::{Matrix3, Rotation3, Vector3};
use serde::Deserialize;
use std::collections::HashMap;

/// Values a URDF cannot carry. Defaults are documented per field.
#[derive(Clone, Debug, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct UrdfOptions {
    /// Acceleration limit of every joint (rad/s^2). Default 10 (an assumption: URDF has none).
    pub qdd_max: f64,
    /// Jerk limit of every joint (rad/s^3). Default 100 (an assumption: URDF has none).
    pub jerk_max: f64,
    /// Characteristic length `L` (m) of the manipulability. Default 1.
    pub char_length: f64,
    /// Coulomb smoothing velocity (rad/s). Default 0.02.
    pub coulomb_smoothing: f64,
    /// Tip link name; default: the last link of the longest chain from the root.
    pub tip: Option<String>,
}

impl Default for UrdfOptions {
    fn default() -> Self {
        UrdfOptions { qdd_max: 10.0, jerk_max: 100.0, char_length: 1.0, coulomb_smoothing: 0.02, tip: None }
    }
}

struct UJoint {
    name: String,
    kind: String,
    parent: String,
    child: String,
    origin: Frame,
    axis: Vector3<f64>,
    limit: Option<(Option<f64>, Option<f64>, Option<f64>, Option<f64>)>,
    damping: f64,
    friction: f64,
}

struct ULink {
    inertial: Option<(Frame, f64, [f64; 6])>,
    /// `<collision>` shapes in the link frame (meshes are skipped).
    collision: Vec<(Frame, ShapeKind)>,
}

/// The supported `<collision>` geometries of a link: box, sphere, cylinder (about z) and
/// capsule (about z, a common extension). Meshes are skipped: such a link keeps its default
/// capsules when it has no other shape.
fn collision_of(l: roxmltree::Node, lname: &str, file: &str) -> Result<Vec<(Frame, ShapeKind)>, RobotError> {
    let mut out = Vec::new();
    for (k, c) in l.children().filter(|c| c.has_tag_name("collision")).enumerate() {
        let what = format!("link '{lname}' collision[{k}]");
        let origin = origin_of(c, file, &what)?;
        let Some(g) = c.children().find(|c| c.has_tag_name("geometry")) else { continue };
        let Some(e) = g.children().find(|c| c.is_element()) else { continue };
        let attr = |key: &str, n: usize| -> Result<Vec<f64>, RobotError> {
            let s = e.attribute(key).ok_or_else(|| {
                RobotError::from(crate::files::FileError::parse(
                    file,
                    format!("{what}: <{}> has no `{key}`", e.tag_name().name()),
                ))
            })?;
            let v = parse_floats(s, file, &format!("{what} {key}"), n)?;
            if v.iter().any(|&x| !(x > 0.0)) {
                return Err(RobotError::invalid(
                    file,
                    None,
                    &format!("{what}.{key}"),
                    format!("must be > 0, got `{s}`"),
                ));
            }
            Ok(v)
        };
        let shape = match e.tag_name().name() {
            "box" => {
                let s = attr("size", 3)?;
                ShapeKind::Box { half_extents: Vector3::new(s[0], s[1], s[2]) * 0.5 }
            }
            "sphere" => ShapeKind::Sphere { radius: attr("radius", 1)?[0] },
            "cylinder" => ShapeKind::Cylinder {
                radius: attr("radius", 1)?[0],
                half_length: 0.5 * attr("length", 1)?[0],
            },
            "capsule" => {
                let h = 0.5 * attr("length", 1)?[0];
                ShapeKind::Capsule {
                    a: Vector3::new(0.0, 0.0, -h),
                    b: Vector3::new(0.0, 0.0, h),
                    radius: attr("radius", 1)?[0],
                }
            }
            _ => continue,
        };
        out.push((origin, shape));
    }
    Ok(out)
}

fn parse_floats(s: &str, file: &str, what: &str, n: usize) -> Result<Vec<f64>, RobotError> {
    let v: Result<Vec<f64>, _> = s.split_whitespace().map(str::parse::<f64>).collect();
    match v {
        Ok(v) if v.len() == n && v.iter().all(|x| x.is_finite()) => Ok(v),
        _ => Err(RobotError::from(crate::files::FileError::parse(
            file,
            format!("{what}: expected {n} finite numbers, got `{s}`"),
        ))),
    }
}

fn origin_of(node: roxmltree::Node, file: &str, what: &str) -> Result<Frame, RobotError> {
    match node.children().find(|c| c.has_tag_name("origin")) {
        None => Ok(Frame::identity()),
        Some(o) => {
            let xyz = match o.attribute("xyz") {
                Some(s) => parse_floats(s, file, &format!("{what} origin xyz"), 3)?,
                None => vec![0.0; 3],
            };
            let rpy = match o.attribute("rpy") {
                Some(s) => parse_floats(s, file, &format!("{what} origin rpy"), 3)?,
                None => vec![0.0; 3],
            };
            Ok(Frame::from_xyz_rpy([xyz[0], xyz[1], xyz[2]], [rpy[0], rpy[1], rpy[2]]))
        }
    }
}

/// A rotation taking the z axis to the unit vector `a`.
fn z_to(a: &Vector3<f64>) -> Matrix3<f64> {
    let z = Vector3::z();
    match Rotation3::rotation_between(&z, a) {
        Some(r) => *r.matrix(),
        // a = -z: turn by pi about x.
        None => *Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI).matrix(),
    }
}

/// Parse URDF text; `file` names the source in messages.
pub fn parse_urdf(text: &str, file: &str, opts: &UrdfOptions) -> Result<Robot, RobotError> {
    let perr = |m: String| RobotError::from(crate::files::FileError::parse(file, m));
    let doc = roxmltree::Document::parse(text).map_err(|e| perr(format!("not valid XML: {e}")))?;
    let root = doc.root_element();
    if !root.has_tag_name("robot") {
        return Err(perr(format!("root element is <{}>, expected <robot>", root.tag_name().name())));
    }
    let name = root.attribute("name").unwrap_or("urdf_robot").to_string();
    let mut links: HashMap<String, ULink> = HashMap::new();
    for l in root.children().filter(|c| c.has_tag_name("link")) {
        let lname = l.attribute("name").ok_or_else(|| perr("a <link> has no name".into()))?;
        let inertial = match l.children().find(|c| c.has_tag_name("inertial")) {
            None => None,
            Some(inn) => {
                let what = format!("link '{lname}' inertial");
                let origin = origin_of(inn, file, &what)?;
                let mass = inn
                    .children()
                    .find(|c| c.has_tag_name("mass"))
                    .and_then(|m| m.attribute("value"))
                    .ok_or_else(|| perr(format!("{what}: no <mass value=...>")))?;
                let mass = parse_floats(mass, file, &format!("{what} mass"), 1)?[0];
                let it = inn
                    .children()
                    .find(|c| c.has_tag_name("inertia"))
                    .ok_or_else(|| perr(format!("{what}: no <inertia>")))?;
                let mut v = [0.0; 6];
                for (k, key) in ["ixx", "ixy", "ixz", "iyy", "iyz", "izz"].iter().enumerate() {
                    let s =
                        it.attribute(*key).ok_or_else(|| perr(format!("{what}: <inertia> has no {key}")))?;
                    v[k] = parse_floats(s, file, &format!("{what} {key}"), 1)?[0];
                }
                Some((origin, mass, v))
            }
        };
        let collision = collision_of(l, lname, file)?;
        links.insert(lname.to_string(), ULink { inertial, collision });
    }
    let mut joints: Vec<UJoint> = Vec::new();
    for j in root.children().filter(|c| c.has_tag_name("joint")) {
        let jname = j.attribute("name").ok_or_else(|| perr("a <joint> has no name".into()))?.to_string();
        let kind =
            j.attribute("type").ok_or_else(|| perr(format!("joint '{jname}' has no type")))?.to_string();
        let get = |tag: &str| -> Result<String, RobotError> {
            j.children()
                .find(|c| c.has_tag_name(tag))
                .and_then(|c| c.attribute("link"))
                .map(str::to_string)
                .ok_or_else(|| perr(format!("joint '{jname}' has no <{tag} link=...>")))
        };
        let parent = get("parent")?;
        let child = get("child")?;
        let origin = origin_of(j, file, &format!("joint '{jname}'"))?;
        let axis = match j.children().find(|c| c.has_tag_name("axis")).and_then(|a| a.attribute("xyz")) {
            Some(s) => {
                let v = parse_floats(s, file, &format!("joint '{jname}' axis"), 3)?;
                Vector3::new(v[0], v[1], v[2])
            }
            None => Vector3::x(), // URDF default axis
        };
        let limit = j.children().find(|c| c.has_tag_name("limit")).map(|l| {
            let f = |k: &str| l.attribute(k).and_then(|s| s.trim().parse::<f64>().ok());
            (f("lower"), f("upper"), f("velocity"), f("effort"))
        });
        let dyn_ = j.children().find(|c| c.has_tag_name("dynamics"));
        let damping = dyn_.and_then(|d| d.attribute("damping")).and_then(|s| s.parse().ok()).unwrap_or(0.0);
        let friction = dyn_.and_then(|d| d.attribute("friction")).and_then(|s| s.parse().ok()).unwrap_or(0.0);
        joints.push(UJoint { name: jname, kind, parent, child, origin, axis, limit, damping, friction });
    }
    for j in &joints {
        for l in [&j.parent, &j.child] {
            if !links.contains_key(l) {
                return Err(perr(format!("joint '{}' names link '{l}', which does not exist", j.name)));
            }
        }
        if !matches!(j.kind.as_str(), "revolute" | "continuous" | "fixed") {
            return Err(perr(format!(
                "joint '{}' has type `{}`: only revolute, continuous and fixed joints are supported",
                j.name, j.kind
            )));
        }
    }
    // Root: the link that is nobody's child.
    let children: std::collections::HashSet<&str> = joints.iter().map(|j| j.child.as_str()).collect();
    let roots: Vec<&String> = links.keys().filter(|l| !children.contains(l.as_str())).collect();
    if roots.len() != 1 {
        return Err(perr(format!("expected one root link, found {}", roots.len())));
    }
    let root_link = roots[0].clone();
    // Path from the root to the tip.
    let by_parent = |p: &str| joints.iter().filter(move |j| j.parent == p).collect::<Vec<_>>();
    let mut path: Vec<&UJoint> = Vec::new();
    match &opts.tip {
        Some(tip) => {
            if !links.contains_key(tip) {
                return Err(perr(format!("tip link '{tip}' does not exist")));
            }
            let mut cur = tip.clone();
            while cur != root_link {
                let j = joints
                    .iter()
                    .find(|j| j.child == cur)
                    .ok_or_else(|| perr(format!("link '{cur}' has no parent")))?;
                path.push(j);
                cur = j.parent.clone();
            }
            path.reverse();
        }
        None => {
            // Longest chain by number of moving joints (then total joints), deterministic.
            fn walk<'a>(
                link: &str,
                by_parent: &dyn Fn(&str) -> Vec<&'a UJoint>,
                depth: usize,
            ) -> Result<Vec<&'a UJoint>, String> {
                if depth > 200 {
                    return Err("kinematic loop or chain deeper than 200 joints".into());
                }
                let mut best: Vec<&'a UJoint> = Vec::new();
                let mut kids = by_parent(link);
                kids.sort_by(|a, b| a.name.cmp(&b.name));
                for j in kids {
                    let mut p = vec![j];
                    p.extend(walk(&j.child, by_parent, depth + 1)?);
                    let moving = |v: &Vec<&UJoint>| v.iter().filter(|j| j.kind != "fixed").count();
                    if (moving(&p), p.len()) > (moving(&best), best.len()) {
                        best = p;
                    }
                }
                Ok(best)
            }
            path = walk(&root_link, &by_parent, 0).map_err(perr)?;
        }
    }
    let moving: Vec<&&UJoint> = path.iter().filter(|j| j.kind != "fixed").collect();
    let n = moving.len();
    let task = match n {
        3 => Task::Position,
        6 => Task::Pose,
        _ => {
            return Err(perr(format!(
                "the chain from '{root_link}' has {n} moving joints; 3 (position) or 6 (pose) are supported"
            )))
        }
    };
    let mut out_joints = Vec::with_capacity(n);
    let mut collision = CollisionSpec::default();
    if let Some(first) = path.first() {
        for (pose, shape) in links.get(&first.parent).map(|l| l.collision.clone()).unwrap_or_default() {
            collision.shapes.push(LinkShape { link: 0, pose, shape });
        }
    }
    let mut acc = Frame::identity(); // fixed transform since the last rotated joint frame
    let mut last_c_inv = Frame::identity(); // rotated joint frame -> child link frame
    for j in &path {
        if j.kind == "fixed" {
            acc = acc.mul(&j.origin);
            continue;
        }
        let i = out_joints.len();
        let loc = Some((i, j.name.as_str()));
        let norm = j.axis.norm();
        if !(norm > 1e-12) {
            return Err(RobotError::invalid(file, loc, "axis", "joint axis has zero length"));
        }
        let a = j.axis / norm;
        let c = Frame::new(z_to(&a), Vector3::zeros());
        // child link frame = parent * origin * Rot(a, q) = parent * origin * C * Rz(q) * C^-1
        let pre = last_c_inv.mul(&acc).mul(&j.origin).mul(&c);
        let c_inv = c.inverse();
        let continuous = j.kind == "continuous";
        let (lo, hi, vel, eff) = match j.limit {
            Some(l) => l,
            None if continuous => (None, None, None, None),
            None => return Err(RobotError::invalid(file, loc, "limit", "revolute joint without <limit>")),
        };
        let vel = vel.ok_or_else(|| RobotError::invalid(file, loc, "limit.velocity", "missing"))?;
        let eff = eff.ok_or_else(|| RobotError::invalid(file, loc, "limit.effort", "missing"))?;
        let (q_min, q_max) = if continuous {
            (f64::NEG_INFINITY, f64::INFINITY)
        } else {
            let lo = lo.ok_or_else(|| RobotError::invalid(file, loc, "limit.lower", "missing"))?;
            let hi = hi.ok_or_else(|| RobotError::invalid(file, loc, "limit.upper", "missing"))?;
            if lo >= hi {
                return Err(RobotError::invalid(
                    file,
                    loc,
                    "limit.lower",
                    format!("lower = {lo} must be below upper = {hi}"),
                ));
            }
            (lo, hi)
        };
        if vel <= 0.0 || eff <= 0.0 {
            return Err(RobotError::invalid(
                file,
                loc,
                "limit",
                format!("velocity ({vel}) and effort ({eff}) must be > 0"),
            ));
        }
        let link = &links[&j.child];
        for (pose, shape) in &link.collision {
            collision.shapes.push(LinkShape { link: i + 1, pose: c_inv.mul(pose), shape: shape.clone() });
        }
        let (iorig, mass, iv) = link.inertial.ok_or_else(|| {
            RobotError::invalid(file, loc, "inertial", format!("link '{}' has no <inertial>", j.child))
        })?;
        if !(mass > 0.0) {
            return Err(RobotError::invalid(
                file,
                loc,
                "inertial.mass",
                format!("link '{}': must be > 0 kg, got {mass}", j.child),
            ));
        }
        let i_local = Matrix3::new(iv[0], iv[1], iv[2], iv[1], iv[3], iv[4], iv[2], iv[4], iv[5]);
        let inertia = iorig.rot * i_local * iorig.rot.transpose();
        check_inertia(&inertia).map_err(|r| {
            RobotError::invalid(file, loc, "inertial.inertia", format!("link '{}': {r}", j.child))
        })?;
        out_joints.push(Joint {
            name: j.name.clone(),
            pre,
            sign: 1.0,
            offset: 0.0,
            limits: JointLimits {
                q_min,
                q_max,
                continuous,
                qd_max: vel,
                qdd_max: opts.qdd_max,
                jerk_max: opts.jerk_max,
                tau_max: eff,
            },
            link_frame: c_inv,
            inertial: Inertial { mass, com: iorig.pos, inertia },
            friction: Friction { viscous: j.damping, coulomb: j.friction, smoothing: opts.coulomb_smoothing },
        });
        last_c_inv = c_inv;
        acc = Frame::identity();
    }
    let flange = last_c_inv.mul(&acc);
    Ok(Robot {
        name,
        source: file.to_string(),
        task,
        joints: out_joints,
        base: Frame::identity(),
        flange,
        tool: Frame::identity(),
        char_length: opts.char_length,
        gravity: Vector3::new(0.0, 0.0, -9.81),
        dh: None,
        collision,
    })
}

/// Load a URDF file from disk.
pub fn load_urdf(path: &std::path::Path, opts: &UrdfOptions) -> Result<Robot, RobotError> {
    let file = path.display().to_string();
    let text = crate::files::read_to_string(path)?;
    parse_urdf(&text, &file, opts)
}
