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
use super::limits::{self, Bounds};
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
    /// `<limit>` attributes as written: lower, upper, velocity, effort.
    limit: Option<[Option<String>; 4]>,
    /// `<dynamics>` attributes as written: damping, friction.
    dynamics: [Option<String>; 2],
}

struct ULink {
    inertial: Option<(Frame, f64, [f64; 6])>,
    /// `<collision>` shapes in the link frame (meshes are skipped).
    collision: Vec<(Frame, ShapeKind)>,
}

/// An invalid value at `what` (e.g. `joint 'j2'`), field `field`.
fn at_err(file: &str, what: &str, field: &str, reason: impl Into<String>) -> RobotError {
    RobotError::File(crate::files::FileError::invalid_at(file, format!("{what}: "), field, reason))
}

/// Read one number attribute: `Ok(None)` when absent, an error saying "not a number" when it
/// does not parse, and the range error of `bounds` when it is out of range.
fn number(s: Option<&str>, bounds: Bounds) -> Result<Option<f64>, String> {
    let Some(s) = s else { return Ok(None) };
    let x: f64 = s.trim().parse().map_err(|_| format!("`{s}` is not a number"))?;
    bounds.check(x).map(Some)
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
            parse_floats(s, file, &what, key, n, limits::SIZE)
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

/// `n` white-space separated numbers of attribute `key` at `what`, each within `bounds`.
fn parse_floats(
    s: &str,
    file: &str,
    what: &str,
    key: &str,
    n: usize,
    bounds: Bounds,
) -> Result<Vec<f64>, RobotError> {
    let words: Vec<&str> = s.split_whitespace().collect();
    if words.len() != n {
        return Err(at_err(file, what, key, format!("expected {n} numbers, got `{s}`")));
    }
    words
        .iter()
        .map(|w| {
            number(Some(w), bounds).map(|x| x.unwrap_or_default()).map_err(|r| at_err(file, what, key, r))
        })
        .collect()
}

fn origin_of(node: roxmltree::Node, file: &str, what: &str) -> Result<Frame, RobotError> {
    match node.children().find(|c| c.has_tag_name("origin")) {
        None => Ok(Frame::identity()),
        Some(o) => {
            let xyz = match o.attribute("xyz") {
                Some(s) => parse_floats(s, file, what, "origin.xyz", 3, limits::LENGTH)?,
                None => vec![0.0; 3],
            };
            let rpy = match o.attribute("rpy") {
                Some(s) => parse_floats(s, file, what, "origin.rpy", 3, limits::ANGLE)?,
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

/// `Err((depth, line))` when elements of `text` nest deeper than `max`. A linear scan of the
/// tags that skips comments, CDATA, processing instructions and quoted attribute values, so the
/// XML parser never meets a document deep enough to exhaust the stack.
fn check_depth(text: &str, max: usize) -> Result<(), (usize, usize)> {
    let b = text.as_bytes();
    let mut i = 0;
    let mut depth = 0usize;
    let skip_to = |i: usize, pat: &str| text[i..].find(pat).map(|k| i + k + pat.len());
    while let Some(k) = text[i..].find('<') {
        i += k;
        let rest = &text[i..];
        let next = if rest.starts_with("<!--") {
            skip_to(i + 4, "-->")
        } else if rest.starts_with("<![CDATA[") {
            skip_to(i + 9, "]]>")
        } else if rest.starts_with("<?") {
            skip_to(i + 2, "?>")
        } else if rest.starts_with("<!") {
            skip_to(i + 2, ">")
        } else if rest.starts_with("</") {
            depth = depth.saturating_sub(1);
            skip_to(i + 2, ">")
        } else {
            let mut j = i + 1;
            let mut quote = 0u8;
            while j < b.len() {
                let c = b[j];
                if quote != 0 {
                    if c == quote {
                        quote = 0;
                    }
                } else if c == b'"' || c == b'\'' {
                    quote = c;
                } else if c == b'>' {
                    break;
                }
                j += 1;
            }
            if j >= b.len() {
                return Ok(()); // unterminated tag: the parser reports it
            }
            if b[j - 1] != b'/' {
                depth += 1;
                if depth > max {
                    let line = 1 + text[..i].bytes().filter(|&c| c == b'\n').count();
                    return Err((depth, line));
                }
            }
            Some(j + 1)
        };
        match next {
            Some(n) => i = n,
            None => return Ok(()),
        }
    }
    Ok(())
}

/// Parse URDF text; `file` names the source in messages.
///
/// The document must be at most [`limits::URDF_MAX_BYTES`] long, nest at most
/// [`limits::XML_MAX_DEPTH`] elements deep and hold at most [`limits::XML_MAX_NODES`] nodes.
/// Every link and joint name is unique and printable; every link has at most one parent joint
/// and the joints form a tree (no loops); every number is finite and in the range of
/// [`super::limits`], and a malformed number is reported as "not a number", naming the joint or
/// link and the attribute. The chain is found in time linear in the number of joints.
pub fn parse_urdf(text: &str, file: &str, opts: &UrdfOptions) -> Result<Robot, RobotError> {
    let perr = |m: String| RobotError::from(crate::files::FileError::parse(file, m));
    let opt = |field: &str, x: f64, b: Bounds| {
        b.check(x).map_err(|r| RobotError::invalid(file, None, &format!("options.{field}"), r))
    };
    opt("qdd_max", opts.qdd_max, limits::ACCELERATION)?;
    opt("jerk_max", opts.jerk_max, limits::JERK)?;
    opt("char_length", opts.char_length, limits::SIZE)?;
    opt("coulomb_smoothing", opts.coulomb_smoothing, limits::SMOOTHING)?;
    limits::check_size(text, file, limits::URDF_MAX_BYTES)?;
    check_depth(text, limits::XML_MAX_DEPTH).map_err(|(_, line)| {
        perr(format!("elements nested deeper than {} levels (line {line})", limits::XML_MAX_DEPTH))
    })?;
    let xml_opts = roxmltree::ParsingOptions { allow_dtd: false, nodes_limit: limits::XML_MAX_NODES };
    let doc = roxmltree::Document::parse_with_options(text, xml_opts).map_err(|e| match e {
        roxmltree::Error::NodesLimitReached => {
            perr(format!("not valid XML: more than {} nodes", limits::XML_MAX_NODES))
        }
        e => {
            // Most messages carry `row:col`; the others are about the end of the file.
            let pos = e.pos();
            let msg = e.to_string();
            if msg.contains(&pos.to_string()) {
                perr(format!("not valid XML: {msg}"))
            } else {
                perr(format!("not valid XML: {msg} (at the end of the file, line {})", text.lines().count()))
            }
        }
    })?;
    let line_of = |n: roxmltree::Node| doc.text_pos_at(n.range().start).row;
    let root = doc.root_element();
    if !root.has_tag_name("robot") {
        return Err(perr(format!(
            "root element is <{}> (line {}), expected <robot>",
            root.tag_name().name(),
            line_of(root)
        )));
    }
    let name = root.attribute("name").unwrap_or("urdf_robot").to_string();
    limits::check_name(&name).map_err(|r| RobotError::invalid(file, None, "robot name", r))?;
    let mut links: HashMap<String, ULink> = HashMap::new();
    for l in root.children().filter(|c| c.has_tag_name("link")) {
        let lname =
            l.attribute("name").ok_or_else(|| perr(format!("a <link> (line {}) has no name", line_of(l))))?;
        limits::check_name(lname).map_err(|r| RobotError::invalid(file, None, "link name", r))?;
        if links.contains_key(lname) {
            return Err(perr(format!("duplicate link name '{lname}'")));
        }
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
                let mass = parse_floats(mass, file, &what, "mass", 1, limits::MASS)?[0];
                let it = inn
                    .children()
                    .find(|c| c.has_tag_name("inertia"))
                    .ok_or_else(|| perr(format!("{what}: no <inertia>")))?;
                let mut v = [0.0; 6];
                for (k, key) in ["ixx", "ixy", "ixz", "iyy", "iyz", "izz"].iter().enumerate() {
                    let s =
                        it.attribute(*key).ok_or_else(|| perr(format!("{what}: <inertia> has no {key}")))?;
                    v[k] = parse_floats(s, file, &what, &format!("inertia.{key}"), 1, limits::INERTIA)?[0];
                }
                Some((origin, mass, v))
            }
        };
        let collision = collision_of(l, lname, file)?;
        links.insert(lname.to_string(), ULink { inertial, collision });
    }
    let mut joints: Vec<UJoint> = Vec::new();
    let mut joint_names: HashMap<String, usize> = HashMap::new();
    for j in root.children().filter(|c| c.has_tag_name("joint")) {
        let jname = j
            .attribute("name")
            .ok_or_else(|| perr(format!("a <joint> (line {}) has no name", line_of(j))))?
            .to_string();
        limits::check_name(&jname).map_err(|r| RobotError::invalid(file, None, "joint name", r))?;
        if joint_names.insert(jname.clone(), joints.len()).is_some() {
            return Err(perr(format!("duplicate joint name '{jname}'")));
        }
        let what = format!("joint '{jname}'");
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
        let origin = origin_of(j, file, &what)?;
        let axis = match j.children().find(|c| c.has_tag_name("axis")).and_then(|a| a.attribute("xyz")) {
            Some(s) => {
                let v = parse_floats(s, file, &what, "axis", 3, limits::LENGTH)?;
                Vector3::new(v[0], v[1], v[2])
            }
            None => Vector3::x(), // URDF default axis
        };
        let limit = j
            .children()
            .find(|c| c.has_tag_name("limit"))
            .map(|l| ["lower", "upper", "velocity", "effort"].map(|k| l.attribute(k).map(str::to_string)));
        let dyn_ = j.children().find(|c| c.has_tag_name("dynamics"));
        let dynamics = ["damping", "friction"].map(|k| dyn_.and_then(|d| d.attribute(k)).map(str::to_string));
        joints.push(UJoint { name: jname, kind, parent, child, origin, axis, limit, dynamics });
    }
    // The tree: each link has at most one parent joint.
    let mut parent_of: HashMap<&str, usize> = HashMap::new();
    let mut children_of: HashMap<&str, Vec<usize>> = HashMap::new();
    for (k, j) in joints.iter().enumerate() {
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
        if j.parent == j.child {
            return Err(perr(format!(
                "joint '{}' connects link '{}' to itself (a kinematic loop)",
                j.name, j.child
            )));
        }
        if let Some(&other) = parent_of.get(j.child.as_str()) {
            return Err(perr(format!(
                "link '{}' has two parent joints, '{}' and '{}' (a kinematic loop or a duplicated joint)",
                j.child, joints[other].name, j.name
            )));
        }
        parent_of.insert(j.child.as_str(), k);
        children_of.entry(j.parent.as_str()).or_default().push(k);
    }
    for kids in children_of.values_mut() {
        kids.sort_by(|&a, &b| joints[a].name.cmp(&joints[b].name));
    }
    // Loops: with one parent per link, walking up the parents from any link either reaches a
    // root or comes back. Each link is visited once (state 1: on the current walk, 2: done).
    let mut state: HashMap<&str, u8> = HashMap::new();
    let mut names: Vec<&str> = links.keys().map(String::as_str).collect();
    names.sort_unstable();
    for &start in &names {
        let mut walk = Vec::new();
        let mut cur = start;
        loop {
            match state.get(cur) {
                Some(2) => break,
                Some(_) => return Err(perr(format!("kinematic loop through link '{cur}'"))),
                None => {}
            }
            state.insert(cur, 1);
            walk.push(cur);
            match parent_of.get(cur) {
                Some(&j) => cur = joints[j].parent.as_str(),
                None => break,
            }
        }
        for l in walk {
            state.insert(l, 2);
        }
    }
    // Root: the link that is nobody's child.
    let roots: Vec<&str> = names.iter().copied().filter(|l| !parent_of.contains_key(l)).collect();
    if roots.len() != 1 {
        let shown: Vec<&str> = roots.iter().take(5).copied().collect();
        return Err(perr(format!("expected one root link, found {} ({})", roots.len(), shown.join(", "))));
    }
    let root_link = roots[0].to_string();
    // Path from the root to the tip.
    let mut path: Vec<&UJoint> = Vec::new();
    match &opts.tip {
        Some(tip) => {
            if !links.contains_key(tip) {
                return Err(perr(format!("tip link '{tip}' does not exist")));
            }
            let mut cur = tip.as_str();
            while let Some(&j) = parent_of.get(cur) {
                path.push(&joints[j]);
                cur = joints[j].parent.as_str();
            }
            path.reverse();
        }
        None => {
            // Longest chain by number of moving joints (then total joints); among equals the
            // first in depth-first order with children sorted by joint name. Iterative, linear.
            let mut best: (usize, usize, Option<usize>) = (0, 0, None);
            let mut stack: Vec<(usize, usize, usize)> = Vec::new(); // (joint, moving, total)
            let push_kids = |stack: &mut Vec<(usize, usize, usize)>, link: &str, m: usize, t: usize| {
                if let Some(kids) = children_of.get(link) {
                    for &k in kids.iter().rev() {
                        let mv = if joints[k].kind == "fixed" { 0 } else { 1 };
                        stack.push((k, m + mv, t + 1));
                    }
                }
            };
            push_kids(&mut stack, &root_link, 0, 0);
            while let Some((k, m, t)) = stack.pop() {
                if (m, t) > (best.0, best.1) {
                    best = (m, t, Some(k));
                }
                push_kids(&mut stack, &joints[k].child, m, t);
            }
            let mut cur = best.2;
            while let Some(k) = cur {
                path.push(&joints[k]);
                cur = parent_of.get(joints[k].parent.as_str()).copied();
            }
            path.reverse();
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
        // child link frame = parent * origin * C * Rz(q) * C^-1
        let pre = last_c_inv.mul(&acc).mul(&j.origin).mul(&c);
        let c_inv = c.inverse();
        let continuous = j.kind == "continuous";
        let attr = |v: &Option<String>, field: &str, b: Bounds| {
            number(v.as_deref(), b).map_err(|r| RobotError::invalid(file, loc, field, r))
        };
        let [lo, hi, vel, eff] = match &j.limit {
            Some(l) => l.clone(),
            None if continuous => [None, None, None, None],
            None => return Err(RobotError::invalid(file, loc, "limit", "revolute joint without <limit>")),
        };
        let vel = attr(&vel, "limit.velocity", limits::VELOCITY)?
            .ok_or_else(|| RobotError::invalid(file, loc, "limit.velocity", "missing"))?;
        let eff = attr(&eff, "limit.effort", limits::TORQUE)?
            .ok_or_else(|| RobotError::invalid(file, loc, "limit.effort", "missing"))?;
        let (q_min, q_max) = if continuous {
            (f64::NEG_INFINITY, f64::INFINITY)
        } else {
            let lo = attr(&lo, "limit.lower", limits::ANGLE)?
                .ok_or_else(|| RobotError::invalid(file, loc, "limit.lower", "missing"))?;
            let hi = attr(&hi, "limit.upper", limits::ANGLE)?
                .ok_or_else(|| RobotError::invalid(file, loc, "limit.upper", "missing"))?;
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
        let damping = attr(&j.dynamics[0], "dynamics.damping", limits::FRICTION)?.unwrap_or(0.0);
        let friction = attr(&j.dynamics[1], "dynamics.friction", limits::FRICTION)?.unwrap_or(0.0);
        let link = &links[&j.child];
        for (pose, shape) in &link.collision {
            collision.shapes.push(LinkShape { link: i + 1, pose: c_inv.mul(pose), shape: shape.clone() });
        }
        let (iorig, mass, iv) = link.inertial.ok_or_else(|| {
            RobotError::invalid(file, loc, "inertial", format!("link '{}' has no <inertial>", j.child))
        })?;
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
            friction: Friction { viscous: damping, coulomb: friction, smoothing: opts.coulomb_smoothing },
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
    let text = limits::read_bounded(path, limits::URDF_MAX_BYTES)?;
    parse_urdf(&text, &file, opts)
}
