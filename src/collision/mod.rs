//! Collision bodies: link shapes placed by forward kinematics, static obstacles, self-collision,
//! signed distances with witness points and their gradient in joint space, and a conservative
//! check of straight joint-space segments.
//!
//! Geometry queries use parry (`parry3d-f64`, on the same nalgebra as the rest of the crate).
//!
//! # Bodies and pairs
//! The shapes of [`Robot::collision`] (explicit, or default capsules along the DH segments, see
//! [`crate::robot::shapes`]) become [`Body`]s; the obstacles of a [`Scene`] become
//! [`Obstacle`]s. The checked [`Pair`]s are every body against every obstacle, and, when
//! `self_collision` is on, every two bodies on *non-adjacent* links that are not in
//! `allowed_pairs`. Two links are adjacent when no link carrying a body lies between them (a
//! link of zero length, such as a wrist link whose DH row has `a = d = 0`, has no body, so its
//! neighbours, which touch at the joint, are adjacent).
//!
//! # Admissible configurations
//! `q` is collision-free when every pair is farther apart than the scene's `margin` (m):
//! `dist_p(q) > margin` ([`CollisionModel::is_free`]).
//!
//! # Segments (conservative advancement)
//! Along `q(t) = a + t (b - a)`, `t in [0, 1]`, the distance of pair `p` changes at most at the
//! rate `V_p = sum_j c_pj |b_j - a_j|`, where `c_pj` bounds the distance of the pair's moving
//! body from the axis of joint `j` (sum of the link lengths from joint `j` to the body's link plus
//! the body's bounding sphere; joints that move both bodies of a self pair do not count). After a
//! distance `d_p(t) > margin` the pair is safe until `t + (d_p(t) - margin + tol) / V_p`, so
//! between its samples `dist_p >= margin - tol` holds *everywhere* on the segment: no obstacle,
//! however thin, can be passed through (that would need a penetration deeper than the link
//! radius). Each pair is re-evaluated only when its safe interval ends, and a bounding-sphere
//! lower bound replaces the exact distance when it already covers the rest of the segment
//! ([`CollisionModel::check_segment`]).
//!
//! # Gradient
//! With witness points `p_a`, `p_b` and unit normal `n` from body `a` to body `b`, the signed
//! distance `d` has `dd/dq_j = n . (v_bj - v_aj)`, `v_xj = w_j x (p_x - o_j)` when joint `j` moves
//! body `x` and 0 otherwise (the translational Jacobian `J_p(q)` at the witness point;
//! [`CollisionModel::distance_gradient`], tested against central differences).
//!
//! [`Robot::collision`]: crate::robot::Robot::collision

pub mod scene;

pub use scene::{Scene, SceneObstacle};

use crate::kinematics::{self, KinData};
use crate::math::Frame;
use crate::robot::{Robot, RobotError, ShapeKind, MAX_JOINTS};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use parry3d_f64::shape::SharedShape;
use std::f64::consts::FRAC_PI_2;

/// Why a collision model could not be built.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CollisionError {
    /// A scene or robot file value is invalid.
    #[error(transparent)]
    File(#[from] RobotError),
    /// A shape parry cannot build (e.g. a degenerate convex hull).
    #[error("{0}")]
    Shape(String),
    /// A configuration has the wrong length.
    #[error("configuration has {got} values, robot has {expected} joints")]
    SizeMismatch {
        /// Values given.
        got: usize,
        /// Joints of the robot.
        expected: usize,
    },
}

/// A shape attached to a link.
#[derive(Clone)]
pub struct Body {
    /// Link index (0 = base, `k` = moved by joint `k`).
    pub link: usize,
    /// Pose in the link's body frame (rotated frame of joint `k`; the base frame for link 0).
    pub local: Isometry3<f64>,
    /// The parry shape.
    pub shape: SharedShape,
    /// Name for messages, e.g. `link 2 capsule 0`.
    pub label: String,
    /// Bounding-sphere centre in the link's body frame (m).
    center: Vector3<f64>,
    /// Bounding-sphere radius (m).
    radius: f64,
}

/// A static obstacle.
#[derive(Clone)]
pub struct Obstacle {
    /// Name from the scene file.
    pub name: String,
    /// World pose of the parry shape.
    pub pose: Isometry3<f64>,
    /// The parry shape.
    pub shape: SharedShape,
    center: Vector3<f64>,
    radius: f64,
}

/// The second member of a checked pair.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Other {
    /// A static obstacle (index into [`CollisionModel::obstacles`]).
    Obstacle(usize),
    /// A body on a later link (index into [`CollisionModel::bodies`]).
    Body(usize),
}

/// A checked pair: body `a` and `b`.
#[derive(Clone, Debug)]
pub struct Pair {
    /// Body index.
    pub a: usize,
    /// Obstacle or body on a later link.
    pub b: Other,
    /// `c_j` (m/rad): the distance changes at most by `sum_j c_j |dq_j|`.
    speed: [f64; MAX_JOINTS],
}

/// Signed distance of one pair with witness points and normal (world frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairContact {
    /// Pair index.
    pub pair: usize,
    /// Signed distance (m), negative when penetrating.
    pub distance: f64,
    /// Witness point on body `a` (m).
    pub point_a: Vector3<f64>,
    /// Witness point on `b` (m).
    pub point_b: Vector3<f64>,
    /// Unit normal from `a` towards `b`.
    pub normal: Vector3<f64>,
}

/// Result of a segment check.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SegmentClearance {
    /// Every pair keeps `dist > margin` at its samples (so `>= margin - tolerance` everywhere).
    pub free: bool,
    /// The pair found too close, if not free.
    pub blocking: Option<usize>,
    /// Parameter `t` in `[0, 1]` where it was found.
    pub at: f64,
    /// Smallest exact distance evaluated (m).
    pub min_distance: f64,
    /// Exact distance queries made.
    pub queries: usize,
}

/// The bodies of a robot, the obstacles of a scene and the pairs to check. Immutable, `Sync`.
#[derive(Clone)]
pub struct CollisionModel {
    robot: Robot,
    /// Link bodies.
    pub bodies: Vec<Body>,
    /// Obstacles.
    pub obstacles: Vec<Obstacle>,
    /// Checked pairs.
    pub pairs: Vec<Pair>,
    /// Clearance required at admissible configurations (m).
    pub margin: f64,
    /// Edge checks guarantee `distance >= margin - tolerance` between samples (m).
    pub tolerance: f64,
    /// Largest number of exact queries one segment check may use before it reports the
    /// segment blocked (conservatively). Default 200000.
    pub max_queries: usize,
    /// Scene name.
    pub scene_name: String,
}

impl std::fmt::Debug for CollisionModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CollisionModel")
            .field("robot", &self.robot.name)
            .field("scene", &self.scene_name)
            .field("bodies", &self.bodies.len())
            .field("obstacles", &self.obstacles.len())
            .field("pairs", &self.pairs.len())
            .field("margin", &self.margin)
            .field("tolerance", &self.tolerance)
            .finish()
    }
}

fn iso(f: &Frame) -> Isometry3<f64> {
    f.to_isometry()
}

fn parry_shape(k: &ShapeKind, what: &str) -> Result<(SharedShape, Isometry3<f64>), CollisionError> {
    let id = Isometry3::identity();
    Ok(match k {
        ShapeKind::Sphere { radius } => (SharedShape::ball(*radius), id),
        ShapeKind::Capsule { a, b, radius } => {
            (SharedShape::capsule(Point3::from(*a), Point3::from(*b), *radius), id)
        }
        ShapeKind::Box { half_extents: h } => (SharedShape::cuboid(h.x, h.y, h.z), id),
        // parry's cylinder is about y; turn it onto z (Rx(pi/2) takes y to z).
        ShapeKind::Cylinder { radius, half_length } => (
            SharedShape::cylinder(*half_length, *radius),
            Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_euler_angles(FRAC_PI_2, 0.0, 0.0),
            ),
        ),
        ShapeKind::ConvexHull { points } => {
            let pts: Vec<Point3<f64>> = points.iter().map(|p| Point3::from(*p)).collect();
            let s = SharedShape::convex_hull(&pts)
                .ok_or_else(|| CollisionError::Shape(format!("{what}: cannot build the convex hull")))?;
            (s, id)
        }
    })
}

/// Default capsules of link `k` (see [`crate::robot::shapes`]): the L-shaped DH segments from
/// the link's origin to the next joint's origin (`next`, in the link's body frame).
fn default_segments(next: Vector3<f64>) -> Vec<(Vector3<f64>, Vector3<f64>)> {
    let o = Vector3::zeros();
    let f = Vector3::new(0.0, 0.0, next.z);
    let mut out = Vec::new();
    if f.norm() > 1e-9 {
        out.push((o, f));
    }
    if (next - f).norm() > 1e-9 {
        out.push((f, next));
    }
    out
}

impl CollisionModel {
    /// Build the bodies of `robot` and the obstacles of `scene` (an empty scene when `None`:
    /// self-collision only).
    pub fn new(robot: &Robot, scene: Option<&Scene>) -> Result<CollisionModel, CollisionError> {
        let n = robot.dof();
        let spec = &robot.collision;
        let mut bodies = Vec::new();
        for link in 0..=n {
            let explicit: Vec<_> = spec.shapes.iter().filter(|s| s.link == link).collect();
            if !explicit.is_empty() {
                for (i, s) in explicit.iter().enumerate() {
                    let label = format!("link {link} shape {i}");
                    let (shape, extra) = parry_shape(&s.shape, &label)?;
                    bodies.push((link, iso(&s.pose) * extra, shape, label));
                }
                continue;
            }
            let next = if link == 0 {
                robot.joints[0].pre.pos
            } else if link < n {
                robot.joints[link].pre.pos
            } else {
                robot.flange.pos
            };
            let segs = if link == 0 {
                // The base column: a straight segment to joint 1.
                if next.norm() > 1e-9 {
                    vec![(Vector3::zeros(), next)]
                } else {
                    vec![]
                }
            } else {
                default_segments(next)
            };
            for (i, (a, b)) in segs.into_iter().enumerate() {
                let shape = SharedShape::capsule(Point3::from(a), Point3::from(b), spec.capsule_radius);
                bodies.push((link, Isometry3::identity(), shape, format!("link {link} capsule {i}")));
            }
        }
        let bodies: Vec<Body> = bodies
            .into_iter()
            .map(|(link, local, shape, label)| {
                let bs = shape.compute_bounding_sphere(&local);
                Body { link, local, shape, label, center: bs.center.coords, radius: bs.radius }
            })
            .collect();
        let mut obstacles = Vec::new();
        if let Some(sc) = scene {
            for o in &sc.obstacles {
                let (shape, extra) = parry_shape(&o.shape, &format!("obstacle `{}`", o.name))?;
                let pose = iso(&o.pose) * extra;
                let bs = shape.compute_bounding_sphere(&pose);
                obstacles.push(Obstacle {
                    name: o.name.clone(),
                    pose,
                    shape,
                    center: bs.center.coords,
                    radius: bs.radius,
                });
            }
        }
        // reach[j][k]: bound of the distance from joint j's origin to joint k's origin (0-based).
        let len: Vec<f64> = (0..n).map(|m| robot.joints[m].pre.pos.norm()).collect();
        let reach = |j: usize, link: usize| -> f64 {
            // Link `link` (1-based) hangs at joint link-1.
            (j + 1..link).map(|m| len[m]).sum()
        };
        let speed_of = |body: &Body, from_joint: usize| -> [f64; MAX_JOINTS] {
            let mut c = [0.0; MAX_JOINTS];
            let ext = body.center.norm() + body.radius;
            for j in from_joint..body.link {
                c[j] = reach(j, body.link) + ext;
            }
            c
        };
        let mut pairs = Vec::new();
        for (a, body) in bodies.iter().enumerate() {
            if body.link == 0 {
                continue; // the base does not move relative to the obstacles
            }
            for o in 0..obstacles.len() {
                pairs.push(Pair { a, b: Other::Obstacle(o), speed: speed_of(body, 0) });
            }
        }
        if spec.self_collision {
            let bodied: Vec<usize> = {
                let mut l: Vec<usize> = bodies.iter().map(|b| b.link).collect();
                l.dedup();
                l
            };
            for (a, ba) in bodies.iter().enumerate() {
                for (b, bb) in bodies.iter().enumerate().skip(a + 1) {
                    let (ka, kb) = (ba.link, bb.link);
                    if kb <= ka {
                        continue;
                    }
                    let next = bodied.iter().copied().find(|&l| l > ka);
                    if next == Some(kb) || spec.allowed_pairs.contains(&(ka, kb)) {
                        continue;
                    }
                    pairs.push(Pair { a, b: Other::Body(b), speed: speed_of(bb, ka) });
                }
            }
        }
        let (margin, tolerance, scene_name) = match scene {
            Some(s) => (s.margin, s.tolerance, s.name.clone()),
            None => (0.0, Scene::default().tolerance, "none".into()),
        };
        Ok(CollisionModel {
            robot: robot.clone(),
            bodies,
            obstacles,
            pairs,
            margin,
            tolerance,
            max_queries: 200_000,
            scene_name,
        })
    }

    /// The robot.
    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// A readable name of pair `p`, e.g. ``link 3 capsule 0 / obstacle `wall` ``.
    pub fn pair_name(&self, p: usize) -> String {
        let pair = &self.pairs[p];
        let a = &self.bodies[pair.a].label;
        match pair.b {
            Other::Obstacle(o) => format!("{a} / obstacle `{}`", self.obstacles[o].name),
            Other::Body(b) => format!("{a} / {}", self.bodies[b].label),
        }
    }

    /// World poses of the bodies at the joint frames `kin`.
    pub fn place(&self, kin: &KinData) -> Vec<Isometry3<f64>> {
        let mut frames = [Isometry3::identity(); MAX_JOINTS + 1];
        frames[0] = iso(&self.robot.base);
        for k in 0..kin.n {
            frames[k + 1] = iso(&kin.joint[k]);
        }
        self.bodies.iter().map(|b| frames[b.link] * b.local).collect()
    }

    fn other(
        &self,
        b: Other,
        placed: &[Isometry3<f64>],
    ) -> (Isometry3<f64>, &SharedShape, Vector3<f64>, f64) {
        match b {
            Other::Obstacle(o) => {
                let ob = &self.obstacles[o];
                (ob.pose, &ob.shape, ob.center, ob.radius)
            }
            Other::Body(i) => {
                let bd = &self.bodies[i];
                let c = self.link_frame(i, placed)(bd.center);
                (placed[i], &bd.shape, c, bd.radius)
            }
        }
    }

    /// The link frame's rotation+translation applied to a body-frame vector, via the body pose.
    fn link_frame(&self, i: usize, placed: &[Isometry3<f64>]) -> impl Fn(Vector3<f64>) -> Vector3<f64> {
        // placed[i] = link_frame * local, so link_frame = placed[i] * local^-1.
        let lf = placed[i] * self.bodies[i].local.inverse();
        move |v: Vector3<f64>| lf.transform_point(&Point3::from(v)).coords
    }

    /// Lower bound of pair `p`'s distance from bounding spheres (m), may be negative.
    fn sphere_bound(&self, p: usize, placed: &[Isometry3<f64>]) -> f64 {
        let pair = &self.pairs[p];
        let ba = &self.bodies[pair.a];
        let ca = self.link_frame(pair.a, placed)(ba.center);
        let (_, _, cb, rb) = self.other(pair.b, placed);
        (ca - cb).norm() - ba.radius - rb
    }

    /// Bound on the rate of change of pair `p`'s distance (m/s) when every joint `j` moves at
    /// most at `|qd_j| <= rate[j]` (rad/s): `sum_j c_pj rate_j` (see the module docs; the
    /// same bound as the segment check's).
    pub fn pair_speed(&self, p: usize, rate: &[f64]) -> f64 {
        self.pairs[p].speed.iter().zip(rate).map(|(c, r)| c * r.abs()).sum()
    }

    /// Exact distance of pair `p` (m, 0 when touching or penetrating).
    pub fn pair_distance(&self, p: usize, placed: &[Isometry3<f64>]) -> f64 {
        let pair = &self.pairs[p];
        let ba = &self.bodies[pair.a];
        let (pb, sb, _, _) = self.other(pair.b, placed);
        if let (Some((a0, a1, ra)), Some((b0, b1, rb))) =
            (as_segment(&ba.shape, &placed[pair.a]), as_segment(sb, &pb))
        {
            let (x, y) = closest_segment_points(a0, a1, b0, b1);
            return ((y - x).norm() - ra - rb).max(0.0);
        }
        parry3d_f64::query::distance(&placed[pair.a], &*ba.shape, &pb, &**sb).unwrap_or(0.0)
    }

    fn check_len(&self, q: &[f64]) -> Result<(), CollisionError> {
        if q.len() != self.robot.dof() {
            return Err(CollisionError::SizeMismatch { got: q.len(), expected: self.robot.dof() });
        }
        Ok(())
    }

    /// The first pair closer than the margin at `q`, or `None` when `q` is collision-free.
    /// `q.len()` must equal the robot's joint count (checked in debug builds).
    pub fn first_collision(&self, q: &[f64]) -> Option<usize> {
        debug_assert_eq!(q.len(), self.robot.dof());
        let kin = kinematics::forward(&self.robot, q);
        let placed = self.place(&kin);
        (0..self.pairs.len()).find(|&p| {
            self.sphere_bound(p, &placed) <= self.margin && self.pair_distance(p, &placed) <= self.margin
        })
    }

    /// Whether every pair is farther apart than the margin at `q` (rad).
    pub fn is_free(&self, q: &[f64]) -> bool {
        self.first_collision(q).is_none()
    }

    /// The smallest exact distance over all pairs (m) and its pair; `(inf, None)` without pairs.
    pub fn clearance(&self, q: &[f64]) -> Result<(f64, Option<usize>), CollisionError> {
        self.check_len(q)?;
        let kin = kinematics::forward(&self.robot, q);
        let placed = self.place(&kin);
        let mut best = (f64::INFINITY, None);
        for p in 0..self.pairs.len() {
            if self.sphere_bound(p, &placed) >= best.0 {
                continue;
            }
            let d = self.pair_distance(p, &placed);
            if d < best.0 {
                best = (d, Some(p));
            }
        }
        Ok(best)
    }

    /// Signed distances with witness points of every pair whose distance is below `cutoff` (m).
    pub fn contacts(&self, q: &[f64], cutoff: f64) -> Result<Vec<PairContact>, CollisionError> {
        self.check_len(q)?;
        let kin = kinematics::forward(&self.robot, q);
        let placed = self.place(&kin);
        let mut out = Vec::new();
        for p in 0..self.pairs.len() {
            if self.sphere_bound(p, &placed) > cutoff {
                continue;
            }
            if let Some(c) = self.pair_contact(p, &placed, cutoff) {
                out.push(c);
            }
        }
        Ok(out)
    }

    /// Signed distance and witnesses of pair `p`, when below `cutoff` (m). Capsule and ball
    /// pairs are solved exactly (closest points of segments); other shapes by parry (GJK/EPA).
    pub fn pair_contact(&self, p: usize, placed: &[Isometry3<f64>], cutoff: f64) -> Option<PairContact> {
        let pair = &self.pairs[p];
        let ba = &self.bodies[pair.a];
        let (pb, sb, _, _) = self.other(pair.b, placed);
        if let (Some((a0, a1, ra)), Some((b0, b1, rb))) =
            (as_segment(&ba.shape, &placed[pair.a]), as_segment(sb, &pb))
        {
            let (pa, pbp) = closest_segment_points(a0, a1, b0, b1);
            let d = pbp - pa;
            let len = d.norm();
            if len < 1e-12 {
                return None; // axes intersect: no defined normal
            }
            let normal = d / len;
            let distance = len - ra - rb;
            if distance > cutoff {
                return None;
            }
            return Some(PairContact {
                pair: p,
                distance,
                point_a: pa + normal * ra,
                point_b: pbp - normal * rb,
                normal,
            });
        }
        let c = parry3d_f64::query::contact(&placed[pair.a], &*ba.shape, &pb, &**sb, cutoff).ok()??;
        Some(PairContact {
            pair: p,
            distance: c.dist,
            point_a: c.point1.coords,
            point_b: c.point2.coords,
            normal: c.normal1.into_inner(),
        })
    }

    /// Gradient of the signed distance of `c.pair` with respect to `q` (m/rad, first `n`
    /// entries): `n . (J_p,b(p_b) - J_p,a(p_a))` at the witness points of `c`, computed at `q`.
    pub fn distance_gradient(&self, q: &[f64], c: &PairContact) -> [f64; MAX_JOINTS] {
        let kin = kinematics::forward(&self.robot, q);
        let pair = &self.pairs[c.pair];
        let la = self.bodies[pair.a].link;
        let lb = match pair.b {
            Other::Obstacle(_) => 0,
            Other::Body(b) => self.bodies[b].link,
        };
        let mut g = [0.0; MAX_JOINTS];
        for j in 0..kin.n {
            let w = kin.axis[j];
            let o = kin.joint[j].pos;
            let mut v = 0.0;
            if j < lb {
                v += c.normal.dot(&w.cross(&(c.point_b - o)));
            }
            if j < la {
                v -= c.normal.dot(&w.cross(&(c.point_a - o)));
            }
            g[j] = v;
        }
        g
    }

    /// Conservative check of the segment `a -> b` (all joints, rad); see the module docs.
    pub fn check_segment(&self, a: &[f64], b: &[f64]) -> SegmentClearance {
        let n = a.len();
        debug_assert_eq!(n, self.robot.dof());
        let mut delta = [0.0; MAX_JOINTS];
        for j in 0..n {
            delta[j] = b[j] - a[j];
        }
        let np = self.pairs.len();
        let speed: Vec<f64> =
            self.pairs.iter().map(|p| (0..n).map(|j| p.speed[j] * delta[j].abs()).sum::<f64>()).collect();
        let mut safe = vec![0.0f64; np];
        let mut out =
            SegmentClearance { free: true, blocking: None, at: 0.0, min_distance: f64::INFINITY, queries: 0 };
        let mut q = [0.0; MAX_JOINTS];
        loop {
            let mut t = f64::INFINITY;
            for &s in &safe {
                t = t.min(s);
            }
            if t >= 1.0 || np == 0 {
                return out;
            }
            for j in 0..n {
                q[j] = a[j] + t * delta[j];
            }
            let kin = kinematics::forward(&self.robot, &q[..n]);
            let placed = self.place(&kin);
            for p in 0..np {
                if safe[p] > t {
                    continue;
                }
                let v = speed[p];
                let remaining = 1.0 - t;
                let lb = self.sphere_bound(p, &placed);
                if lb > self.margin && (v == 0.0 || lb - self.margin + self.tolerance >= v * remaining) {
                    safe[p] = 1.0;
                    continue;
                }
                let d = self.pair_distance(p, &placed);
                out.queries += 1;
                out.min_distance = out.min_distance.min(d);
                if d <= self.margin || out.queries > self.max_queries {
                    out.free = false;
                    out.blocking = Some(p);
                    out.at = t;
                    return out;
                }
                safe[p] = if v == 0.0 { 1.0 } else { (t + (d - self.margin + self.tolerance) / v).min(1.0) };
            }
        }
    }
}

/// A capsule or a ball as a world segment and radius.
fn as_segment(s: &SharedShape, pose: &Isometry3<f64>) -> Option<(Vector3<f64>, Vector3<f64>, f64)> {
    if let Some(c) = s.as_capsule() {
        let a = pose.transform_point(&c.segment.a).coords;
        let b = pose.transform_point(&c.segment.b).coords;
        return Some((a, b, c.radius));
    }
    if let Some(b) = s.as_ball() {
        let c = pose.translation.vector;
        return Some((c, c, b.radius));
    }
    None
}

/// Closest points of the segments `p0-p1` and `q0-q1` (Ericson, Real-Time Collision Detection
/// 5.1.9), degenerate segments included.
fn closest_segment_points(
    p0: Vector3<f64>,
    p1: Vector3<f64>,
    q0: Vector3<f64>,
    q1: Vector3<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    let d1 = p1 - p0;
    let d2 = q1 - q0;
    let r = p0 - q0;
    let a = d1.dot(&d1);
    let e = d2.dot(&d2);
    let f = d2.dot(&r);
    let tiny = 1e-18;
    let (s, t);
    if a <= tiny && e <= tiny {
        return (p0, q0);
    }
    if a <= tiny {
        s = 0.0;
        t = (f / e).clamp(0.0, 1.0);
    } else {
        let c = d1.dot(&r);
        if e <= tiny {
            t = 0.0;
            s = (-c / a).clamp(0.0, 1.0);
        } else {
            let b = d1.dot(&d2);
            let den = a * e - b * b;
            let mut s0 = if den > tiny * a * e { ((b * f - c * e) / den).clamp(0.0, 1.0) } else { 0.0 };
            let mut t0 = (b * s0 + f) / e;
            if t0 < 0.0 {
                t0 = 0.0;
                s0 = (-c / a).clamp(0.0, 1.0);
            } else if t0 > 1.0 {
                t0 = 1.0;
                s0 = ((b - c) / a).clamp(0.0, 1.0);
            }
            s = s0;
            t = t0;
        }
    }
    (p0 + d1 * s, q0 + d2 * t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::bundled;
    use rand::{Rng, SeedableRng};

    fn wall_scene() -> Scene {
        Scene::parse(
            "margin = 0.0\n[[obstacles]]\nname = \"ball\"\nshape = \"sphere\"\nradius = 0.3\nxyz = [1.2, 0.4, 0.5]\n\
             [[obstacles]]\nname = \"box\"\nshape = \"box\"\nhalf_extents = [0.2, 0.3, 0.1]\nxyz = [-0.8, 0.6, 0.2]\nrpy = [0.3, 0.2, 0.1]\n\
             [[obstacles]]\nname = \"cyl\"\nshape = \"cylinder\"\nradius = 0.1\nhalf_length = 0.5\nxyz = [0.0, -1.0, 0.3]\n",
            "test",
        )
        .unwrap()
    }

    /// Default capsules follow the DH segments: nonorth3r has an `a` and a `d` segment on link
    /// 2 and 3, one on link 1, and no base body; non-adjacent links are paired unless allowed.
    #[test]
    fn default_bodies_and_pairs() {
        let r = bundled("nonorth3r").unwrap();
        let m = CollisionModel::new(&r, Some(&wall_scene())).unwrap();
        let per_link: Vec<usize> = (0..=3).map(|k| m.bodies.iter().filter(|b| b.link == k).count()).collect();
        assert_eq!(per_link, vec![0, 1, 2, 2]);
        let obstacle_pairs = m.pairs.iter().filter(|p| matches!(p.b, Other::Obstacle(_))).count();
        assert_eq!(obstacle_pairs, 5 * 3);
        // The bundled file allows the pair (1, 3), the only non-adjacent one.
        assert_eq!(m.pairs.len() - obstacle_pairs, 0);
        // Without it: link 1 with link 3 (1-2 and 2-3 are adjacent), 1 x 2 bodies.
        let mut r2 = r.clone();
        r2.collision.allowed_pairs.clear();
        let m2 = CollisionModel::new(&r2, Some(&wall_scene())).unwrap();
        assert_eq!(m2.pairs.len() - obstacle_pairs, 2);
    }

    /// The analytic gradient `n . (J_b - J_a)` matches central differences of the signed
    /// distance (step 1e-6 rad, tolerance 1e-4 m/rad + 1e-3 relative: parry's GJK witness
    /// points are accurate to about 1e-5; 5e-3 + 3e-2 relative against the cylinder, whose flat
    /// rim GJK resolves less sharply) for every pair within 1 m at 60 random configurations of
    /// nonorth3r and the CRX (seed 3).
    #[test]
    fn distance_gradient_matches_finite_differences() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let scene = wall_scene();
        let mut checked = 0;
        for name in ["nonorth3r", "crx10ial"] {
            let r = bundled(name).unwrap();
            let m = CollisionModel::new(&r, Some(&scene)).unwrap();
            let n = r.dof();
            for _ in 0..60 {
                let q: Vec<f64> = (0..n).map(|_| rng.random_range(-3.0..3.0)).collect();
                for c in m.contacts(&q, 1.0).unwrap() {
                    if c.distance < 0.02 {
                        continue; // witness points are unique (smooth distance) when separated
                    }
                    let g = m.distance_gradient(&q, &c);
                    let h = 1e-6;
                    for j in 0..n {
                        let mut qp = q.clone();
                        let mut qm = q.clone();
                        qp[j] += h;
                        qm[j] -= h;
                        let dp = m
                            .pair_contact(c.pair, &m.place(&kinematics::forward(&r, &qp)), 10.0)
                            .unwrap()
                            .distance;
                        let dm = m
                            .pair_contact(c.pair, &m.place(&kinematics::forward(&r, &qm)), 10.0)
                            .unwrap()
                            .distance;
                        let fd = (dp - dm) / (2.0 * h);
                        let (abs, rel) =
                            if m.pair_name(c.pair).contains("cyl") { (5e-3, 3e-2) } else { (1e-4, 1e-3) };
                        assert!(
                            (fd - g[j]).abs() <= abs + rel * fd.abs(),
                            "{name} {} joint {j}: fd {fd} analytic {}",
                            m.pair_name(c.pair),
                            g[j]
                        );
                        checked += 1;
                    }
                }
            }
        }
        assert!(checked > 200, "only {checked} gradient entries checked");
    }

    /// The speed bound holds: along random short segments, no pair's exact distance changes
    /// faster than `V_p` (seed 5, 300 segments on the CRX); the distances agree with parry.
    #[test]
    fn speed_bound_is_conservative() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let r = bundled("crx10ial").unwrap();
        let m = CollisionModel::new(&r, Some(&wall_scene())).unwrap();
        for _ in 0..300 {
            let a: Vec<f64> = (0..6).map(|_| rng.random_range(-3.0..3.0)).collect();
            let b: Vec<f64> = a.iter().map(|x| x + rng.random_range(-0.05..0.05)).collect();
            let pa = m.place(&kinematics::forward(&r, &a));
            let pb = m.place(&kinematics::forward(&r, &b));
            for (p, pair) in m.pairs.iter().enumerate() {
                let v: f64 = (0..6).map(|j| pair.speed[j] * (b[j] - a[j]).abs()).sum();
                let (da, db) = (m.pair_distance(p, &pa), m.pair_distance(p, &pb));
                assert!((da - db).abs() <= v + 1e-9, "{}: {da} -> {db}, bound {v}", m.pair_name(p));
                // The exact capsule distance agrees with parry's GJK (1e-4 m: GJK stops early on round shapes).
                let ba = &m.bodies[pair.a];
                let (po, so, _, _) = m.other(pair.b, &pa);
                let gjk = parry3d_f64::query::distance(&pa[pair.a], &*ba.shape, &po, &**so).unwrap();
                assert!((gjk - da).abs() <= 1e-4, "{}: exact {da} vs parry {gjk}", m.pair_name(p));
            }
        }
    }
}
