//! Collision shapes of the links (geometry only; distances are computed in [`crate::collision`]).
//!
//! Links are numbered `0` (the fixed base, frame [`Robot::base`]) to `n` (the link moved by
//! joint `n`). The shapes of link `k >= 1` are placed in the rotated frame of joint `k`
//! ([`crate::kinematics::KinData::joint`]`[k - 1]`), those of link 0 in the world base frame.
//!
//! A link without explicit shapes carries *default capsules* along its DH segments: from the
//! origin of joint `k` along its z axis to the foot of the next joint's origin, then to that
//! origin (the `d` and `a` segments of a DH row; the next origin of the last link is the
//! flange). Segments shorter than 1e-9 m are dropped, so a link of zero length has no body.
//!
//! # Robot file
//! ```toml
//! [collision]
//! radius = 0.06              # default capsule radius (m), default 0.05
//! self_collision = true      # check non-adjacent link pairs, default true
//! allowed_pairs = [[2, 5]]   # link pairs never checked (0 = base)
//! [[collision.shapes]]       # explicit shapes replace link 3's default capsules
//! link = 3
//! shape = "box"              # sphere | capsule | box | cylinder | convex
//! half_extents = [0.1, 0.05, 0.05]
//! xyz = [0.0, 0.0, 0.1]      # pose in the link frame (where `com` is given), m and rad
//! rpy = [0.0, 0.0, 0.0]
//! ```
//! Shape fields: `radius` (sphere, capsule, cylinder), `half_length` (capsule and cylinder,
//! along the shape's z axis) or `a`, `b` (capsule end points), `half_extents` (box),
//! `points` (convex: the hull of at least 4 points, m).
//!
//! [`Robot::base`]: super::Robot::base

use super::error::RobotError;
use super::file::{FrameSpec, Num};
use super::limits::{self, Bounds};
use crate::math::Frame;
use nalgebra::{Point3, Vector3};
use serde::Deserialize;

/// A convex collision shape in its own frame (m).
#[derive(Clone, Debug, PartialEq)]
pub enum ShapeKind {
    /// A ball about the origin.
    Sphere {
        /// Radius (m).
        radius: f64,
    },
    /// The set of points within `radius` of the segment `a`-`b`.
    Capsule {
        /// First end point (m).
        a: Vector3<f64>,
        /// Second end point (m).
        b: Vector3<f64>,
        /// Radius (m).
        radius: f64,
    },
    /// A box centred at the origin.
    Box {
        /// Half side lengths along x, y, z (m).
        half_extents: Vector3<f64>,
    },
    /// A cylinder about the z axis, centred at the origin.
    Cylinder {
        /// Radius (m).
        radius: f64,
        /// Half length along z (m).
        half_length: f64,
    },
    /// The convex hull of points.
    ConvexHull {
        /// Points (m), at least 4 and not coplanar.
        points: Vec<Vector3<f64>>,
    },
}

/// A shape attached to a link.
#[derive(Clone, Debug, PartialEq)]
pub struct LinkShape {
    /// Link index: 0 = base, `k` = the link moved by joint `k` (1-based).
    pub link: usize,
    /// Pose of the shape in the link's body frame (see the module docs).
    pub pose: Frame,
    /// The shape.
    pub shape: ShapeKind,
}

/// The collision description of a robot.
#[derive(Clone, Debug, PartialEq)]
pub struct CollisionSpec {
    /// Explicit shapes. A link listed here carries only these; every other link carries default
    /// capsules along its DH segments.
    pub shapes: Vec<LinkShape>,
    /// Radius of the default capsules (m). Default 0.05.
    pub capsule_radius: f64,
    /// Check pairs of non-adjacent links. Default true.
    pub self_collision: bool,
    /// Link pairs `(k, l)` never checked against each other.
    pub allowed_pairs: Vec<(usize, usize)>,
}

impl Default for CollisionSpec {
    fn default() -> Self {
        CollisionSpec {
            shapes: Vec::new(),
            capsule_radius: 0.05,
            self_collision: true,
            allowed_pairs: Vec::new(),
        }
    }
}

/// A shape as written in a robot or scene file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShapeSpec {
    /// Robot files: the link index (0 = base). Not allowed in scene files.
    pub link: Option<usize>,
    /// Scene files: the obstacle's name. Not allowed in robot files.
    pub name: Option<String>,
    /// `sphere`, `capsule`, `box`, `cylinder` or `convex`.
    pub shape: String,
    /// Radius (m): sphere, capsule, cylinder.
    pub radius: Option<Num>,
    /// Half length along z (m): capsule, cylinder.
    pub half_length: Option<Num>,
    /// Capsule end points (m), instead of `half_length`.
    pub a: Option<Vec<Num>>,
    /// Capsule end points (m), instead of `half_length`.
    pub b: Option<Vec<Num>>,
    /// Box half side lengths (m).
    pub half_extents: Option<Vec<Num>>,
    /// Convex hull points (m).
    pub points: Option<Vec<Vec<Num>>>,
    /// Translation of the shape frame (m).
    pub xyz: Option<Vec<Num>>,
    /// Roll, pitch, yaw of the shape frame (rad).
    pub rpy: Option<Vec<Num>>,
}

/// Where a shape spec sits, for error messages: `(file, prefix)` where the prefix names the
/// entry, e.g. ``collision.shapes[2].``.
fn bad(file: &str, at: &str, field: &str, reason: impl Into<String>) -> RobotError {
    RobotError::invalid(file, None, &format!("{at}{field}"), reason)
}

fn num(file: &str, at: &str, field: &str, v: &Num, bounds: Bounds) -> Result<f64, RobotError> {
    let x = v.value().map_err(|r| bad(file, at, field, r))?;
    bounds.check(x).map_err(|r| bad(file, at, field, r))
}

/// A body size ([`limits::SIZE`]).
fn positive(file: &str, at: &str, field: &str, v: &Option<Num>) -> Result<f64, RobotError> {
    let v = v.as_ref().ok_or_else(|| bad(file, at, field, "missing"))?;
    num(file, at, field, v, limits::SIZE)
}

/// Three coordinates, each within `bounds`.
fn vec3(file: &str, at: &str, field: &str, v: &[Num], bounds: Bounds) -> Result<Vector3<f64>, RobotError> {
    if v.len() != 3 {
        return Err(bad(file, at, field, format!("expected 3 values, got {}", v.len())));
    }
    Ok(Vector3::new(
        num(file, at, field, &v[0], bounds)?,
        num(file, at, field, &v[1], bounds)?,
        num(file, at, field, &v[2], bounds)?,
    ))
}

/// Why `points` do not span a convex body, or `Ok(())`: O(n) extreme-point test of the volume,
/// then parry's O(n log n) hull (the one the collision model builds) must succeed.
pub fn check_hull(points: &[Vector3<f64>]) -> Result<(), String> {
    if points.len() < 4 {
        return Err(format!("a convex hull needs at least 4 points, got {}", points.len()));
    }
    if points.len() > limits::HULL_MAX_POINTS {
        return Err(format!(
            "{} points is more than the {} a convex hull may have",
            points.len(),
            limits::HULL_MAX_POINTS
        ));
    }
    let coplanar = || "the points are coplanar: the hull has no volume".to_string();
    let farthest = |f: &dyn Fn(&Vector3<f64>) -> f64| -> (usize, f64) {
        points.iter().map(f).enumerate().fold((0, -1.0), |b, (i, d)| if d > b.1 { (i, d) } else { b })
    };
    let p0 = points[0];
    let (i1, d1) = farthest(&|p| (p - p0).norm());
    if !(d1 > 0.0) {
        return Err(coplanar());
    }
    let p1 = points[i1];
    let u = (p1 - p0) / d1;
    let (i2, d2) = farthest(&|p| (p - p0 - u * (p - p0).dot(&u)).norm());
    if !(d2 > 1e-9 * d1) {
        return Err(coplanar());
    }
    let nrm = (p1 - p0).cross(&(points[i2] - p0)).normalize();
    let (_, d3) = farthest(&|p| (p - p0).dot(&nrm).abs());
    // The extreme tetrahedron's volume d1 d2 d3 / 6 is within a constant factor of the hull's.
    if !(d3 > 1e-9 * d1) || !(d1 * d2 * d3 > 1e-12 * d1.powi(3)) {
        return Err(coplanar());
    }
    let pts: Vec<Point3<f64>> = points.iter().map(|p| Point3::from(*p)).collect();
    if parry3d_f64::shape::ConvexPolyhedron::from_convex_hull(&pts).is_none() {
        return Err("the convex hull of the points cannot be built (nearly degenerate points)".into());
    }
    Ok(())
}

impl ShapeSpec {
    /// Validate into a shape and its pose. `at` prefixes field names in errors.
    pub fn build(&self, file: &str, at: &str) -> Result<(Frame, ShapeKind), RobotError> {
        let allowed: &[&str] = match self.shape.as_str() {
            "sphere" => &["radius"],
            "capsule" => &["radius", "half_length", "a", "b"],
            "box" => &["half_extents"],
            "cylinder" => &["radius", "half_length"],
            "convex" => &["points"],
            other => {
                return Err(bad(
                    file,
                    at,
                    "shape",
                    format!("unknown shape `{other}` (expected sphere, capsule, box, cylinder or convex)"),
                ))
            }
        };
        let present = [
            ("radius", self.radius.is_some()),
            ("half_length", self.half_length.is_some()),
            ("a", self.a.is_some()),
            ("b", self.b.is_some()),
            ("half_extents", self.half_extents.is_some()),
            ("points", self.points.is_some()),
        ];
        for (name, p) in present {
            if p && !allowed.contains(&name) {
                return Err(bad(file, at, name, format!("not a field of shape `{}`", self.shape)));
            }
        }
        let kind = match self.shape.as_str() {
            "sphere" => ShapeKind::Sphere { radius: positive(file, at, "radius", &self.radius)? },
            "capsule" => {
                let radius = positive(file, at, "radius", &self.radius)?;
                match (&self.half_length, &self.a, &self.b) {
                    (Some(_), None, None) => {
                        let h = positive(file, at, "half_length", &self.half_length)?;
                        ShapeKind::Capsule {
                            a: Vector3::new(0.0, 0.0, -h),
                            b: Vector3::new(0.0, 0.0, h),
                            radius,
                        }
                    }
                    (None, Some(a), Some(b)) => ShapeKind::Capsule {
                        a: vec3(file, at, "a", a, limits::LENGTH)?,
                        b: vec3(file, at, "b", b, limits::LENGTH)?,
                        radius,
                    },
                    _ => {
                        return Err(bad(
                            file,
                            at,
                            "half_length",
                            "a capsule needs either `half_length` or both `a` and `b`",
                        ))
                    }
                }
            }
            "box" => {
                let h =
                    self.half_extents.as_deref().ok_or_else(|| bad(file, at, "half_extents", "missing"))?;
                ShapeKind::Box { half_extents: vec3(file, at, "half_extents", h, limits::SIZE)? }
            }
            "cylinder" => ShapeKind::Cylinder {
                radius: positive(file, at, "radius", &self.radius)?,
                half_length: positive(file, at, "half_length", &self.half_length)?,
            },
            _ => {
                let pts = self.points.as_ref().ok_or_else(|| bad(file, at, "points", "missing"))?;
                if pts.len() > limits::HULL_MAX_POINTS {
                    return Err(bad(
                        file,
                        at,
                        "points",
                        format!("{} points is more than the {} allowed", pts.len(), limits::HULL_MAX_POINTS),
                    ));
                }
                let points: Vec<Vector3<f64>> = pts
                    .iter()
                    .map(|p| vec3(file, at, "points", p, limits::LENGTH))
                    .collect::<Result<_, _>>()?;
                check_hull(&points).map_err(|r| bad(file, at, "points", r))?;
                ShapeKind::ConvexHull { points }
            }
        };
        let pose = FrameSpec { xyz: self.xyz.clone(), rpy: self.rpy.clone() }
            .build(file, at.trim_end_matches('.'))?;
        Ok((pose, kind))
    }
}

/// The `[collision]` section of a robot file.
#[derive(Clone, Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct CollisionSection {
    /// Default capsule radius (m), default 0.05.
    pub radius: Option<Num>,
    /// Check non-adjacent link pairs, default true.
    pub self_collision: Option<bool>,
    /// Link pairs never checked.
    pub allowed_pairs: Option<Vec<[usize; 2]>>,
    /// Explicit shapes.
    pub shapes: Option<Vec<ShapeSpec>>,
}

impl CollisionSection {
    /// Validate against the chain: `link_frames[k - 1]` is link `k`'s inertial frame relative
    /// to its rotated joint frame (shapes are given in the inertial frame).
    pub fn build(&self, file: &str, link_frames: &[Frame]) -> Result<CollisionSpec, RobotError> {
        let n = link_frames.len();
        let mut spec = CollisionSpec::default();
        if let Some(r) = &self.radius {
            spec.capsule_radius = num(file, "collision.", "radius", r, limits::SIZE)?;
        }
        spec.self_collision = self.self_collision.unwrap_or(true);
        for (i, p) in self.allowed_pairs.iter().flatten().enumerate() {
            if p[0] > n || p[1] > n || p[0] == p[1] {
                return Err(bad(
                    file,
                    "collision.",
                    &format!("allowed_pairs[{i}]"),
                    format!("links must be two different indices in 0..={n}, got {:?}", p),
                ));
            }
            spec.allowed_pairs.push((p[0].min(p[1]), p[0].max(p[1])));
        }
        for (i, s) in self.shapes.iter().flatten().enumerate() {
            let at = format!("collision.shapes[{i}].");
            if s.name.is_some() {
                return Err(bad(file, &at, "name", "link shapes have no name (obstacles in scene files do)"));
            }
            let link = s.link.ok_or_else(|| bad(file, &at, "link", "missing: the link index (0 = base)"))?;
            if link > n {
                return Err(bad(file, &at, "link", format!("must lie in 0..={n} (0 = base), got {link}")));
            }
            let (pose, shape) = s.build(file, &at)?;
            let pose = if link == 0 { pose } else { link_frames[link - 1].mul(&pose) };
            spec.shapes.push(LinkShape { link, pose, shape });
        }
        Ok(spec)
    }
}
