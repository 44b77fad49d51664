//! Singular curves in joint space and the workspace section of 3R positioning robots.
//!
//! - [`singular_curves`]: the zero set of `det(D J)` on a 2D slice of joint space, by marching
//!   squares (segments in joint coordinates, rad).
//! - [`workspace_section`]: the `(rho, z)` half-plane through axis 1 (`z` along axis 1,
//!   `rho >= 0` the distance to it; every tool position is a rotation about axis 1 of one
//!   point of it, so `q1` drops out). It holds the *critical values* (images of the singular
//!   curves) and, per pixel, the number of IKS, counted as preimages: every cell of a torus
//!   grid over `(q2, q3)` is mapped to the plane (two triangles through the images of its
//!   corners) and rasterised; a pixel covered `c` times has `c` IKS (the map is a local
//!   diffeomorphism away from the singular curves; pixels within about one cell image of a
//!   critical curve may be off). With an aspect map, the same count is kept per component,
//!   giving the largest number of IKS that share one aspect (>= 2 where the robot is cuspidal).

use super::grid::GridMap;
use super::unionfind::NONE;
use super::{AspectError, AspectMap};
use crate::kinematics;
use crate::robot::{Robot, Task, MAX_JOINTS};
use nalgebra::Vector3;
use rayon::prelude::*;
use std::collections::HashMap;
use std::f64::consts::PI;

/// A segment `[(x0, y0), (x1, y1)]`.
pub type Segment = [[f64; 2]; 2];

/// Zero set of `det(D J)` over the rectangle `x in xr`, `y in yr` of joints `jx`, `jy`, the
/// other joints at `base` (all joints, rad), sampled on `nx x ny` squares.
#[allow(clippy::too_many_arguments)]
pub fn singular_curves(
    robot: &Robot,
    jx: usize,
    jy: usize,
    base: &[f64],
    xr: (f64, f64),
    yr: (f64, f64),
    nx: usize,
    ny: usize,
) -> Vec<Segment> {
    let n = robot.dof();
    let px = |i: usize| xr.0 + (xr.1 - xr.0) * i as f64 / nx as f64;
    let py = |j: usize| yr.0 + (yr.1 - yr.0) * j as f64 / ny as f64;
    let vals: Vec<f64> = (0..(nx + 1) * (ny + 1))
        .into_par_iter()
        .map(|p| {
            let (j, i) = (p / (nx + 1), p % (nx + 1));
            let mut q = [0.0; MAX_JOINTS];
            q[..n].copy_from_slice(&base[..n]);
            q[jx] = px(i);
            q[jy] = py(j);
            kinematics::scaled_det(robot, &q[..n])
        })
        .collect();
    let v = |i: usize, j: usize| vals[j * (nx + 1) + i];
    (0..ny)
        .into_par_iter()
        .flat_map_iter(|j| {
            let mut segs = Vec::new();
            for i in 0..nx {
                let c = [v(i, j), v(i + 1, j), v(i + 1, j + 1), v(i, j + 1)];
                let p = [[px(i), py(j)], [px(i + 1), py(j)], [px(i + 1), py(j + 1)], [px(i), py(j + 1)]];
                let mut pts: Vec<[f64; 2]> = Vec::with_capacity(4);
                for e in 0..4 {
                    let (a, b) = (c[e], c[(e + 1) % 4]);
                    if (a > 0.0) != (b > 0.0) {
                        let t = a / (a - b);
                        let (pa, pb) = (p[e], p[(e + 1) % 4]);
                        pts.push([pa[0] + t * (pb[0] - pa[0]), pa[1] + t * (pb[1] - pa[1])]);
                    }
                }
                match pts.len() {
                    2 => segs.push([pts[0], pts[1]]),
                    4 => {
                        // Saddle: pair by the sign of the centre.
                        let centre = 0.25 * (c[0] + c[1] + c[2] + c[3]);
                        if (centre > 0.0) == (c[0] > 0.0) {
                            segs.push([pts[0], pts[3]]);
                            segs.push([pts[1], pts[2]]);
                        } else {
                            segs.push([pts[0], pts[1]]);
                            segs.push([pts[2], pts[3]]);
                        }
                    }
                    _ => {}
                }
            }
            segs
        })
        .collect()
}

/// The `(rho, z)` section of a 3R positioning robot's workspace.
#[derive(Clone, Debug)]
pub struct WorkspaceSection {
    /// `rho` range (m).
    pub rho: (f64, f64),
    /// `z` range (m).
    pub z: (f64, f64),
    /// Pixels along `rho`.
    pub nx: usize,
    /// Pixels along `z`.
    pub ny: usize,
    /// IKS count per pixel, `counts[iy * nx + ix]`, `iy = 0` at the lowest `z`.
    pub counts: Vec<u16>,
    /// Largest number of IKS in one component per pixel (0 without a map).
    pub same_aspect: Vec<u16>,
    /// Critical-value curves (images of the singular curves), `(rho, z)` segments (m).
    pub critical: Vec<Segment>,
    /// Singular curves in `(q2, q3)` (rad).
    pub joint_curves: Vec<Segment>,
    /// Point on axis 1 and its unit direction (world frame).
    pub axis1: (Vector3<f64>, Vector3<f64>),
}

impl WorkspaceSection {
    /// `(rho, z)` of a world position.
    pub fn project(&self, p: &Vector3<f64>) -> (f64, f64) {
        project(&self.axis1, p)
    }

    /// IKS count at `(rho, z)` (0 outside the section).
    pub fn count_at(&self, rho: f64, z: f64) -> u16 {
        let ix = ((rho - self.rho.0) / (self.rho.1 - self.rho.0) * self.nx as f64).floor();
        let iy = ((z - self.z.0) / (self.z.1 - self.z.0) * self.ny as f64).floor();
        if ix < 0.0 || iy < 0.0 || ix >= self.nx as f64 || iy >= self.ny as f64 {
            return 0;
        }
        self.counts[iy as usize * self.nx + ix as usize]
    }
}

fn project(axis: &(Vector3<f64>, Vector3<f64>), p: &Vector3<f64>) -> (f64, f64) {
    let d = p - axis.0;
    let z = d.dot(&axis.1);
    let rho = (d - axis.1 * z).norm();
    (rho, z)
}

/// Smallest and largest `width` (pixels along `rho`) of [`workspace_section`].
pub const WIDTH_RANGE: (usize, usize) = (16, 8192);

/// Smallest and largest grid resolution `res` (cells per joint over `(q2, q3)`) of
/// [`workspace_section`]; a smaller `res` is raised to the smallest.
pub const RESOLUTION_RANGE: (usize, usize) = (8, 8192);

/// Largest estimated memory of [`workspace_section`]'s pixel buffers (1 GiB), see
/// [`section_bytes`].
pub const MAX_SECTION_BYTES: u128 = 1 << 30;

/// Estimated memory (bytes) of the section's buffers: `(bands + 1)` copies of the `nx x ny`
/// `u16` counts, each with one count per tracked component (`components`, at most 32), plus
/// the `res x res` corner images (16 bytes each).
pub fn section_bytes(nx: usize, ny: usize, components: usize, bands: usize, res: usize) -> u128 {
    let px = nx as u128 * ny as u128;
    (bands as u128 + 1) * px * 2 * (1 + components as u128) + 16 * (res as u128) * (res as u128)
}

/// Check that `robot` has a `(rho, z)` workspace section: 3 joints and a position task.
///
/// Call it before building the map for the section: the map over all relevant joints of a 6R
/// is much larger than the one over `(q2, q3)`, and its size is not the problem.
///
/// # Errors
/// [`AspectError::Unsupported`] saying that the section needs a 3R position robot.
pub fn check_robot(robot: &Robot) -> Result<(), AspectError> {
    if robot.task != Task::Position || robot.dof() != 3 {
        let task = match robot.task {
            Task::Position => "position",
            Task::Pose => "pose",
        };
        return Err(AspectError::Unsupported(format!(
            "the (rho, z) workspace section needs a 3R position robot (3 joints, position task); `{}` has {} joints and a {task} task",
            robot.name,
            robot.dof()
        )));
    }
    Ok(())
}

/// Check the sizes of [`workspace_section`] before anything is computed.
///
/// # Errors
/// [`AspectError::InvalidSetting`] naming `width` when outside [`WIDTH_RANGE`] or
/// `resolution` when above the top of [`RESOLUTION_RANGE`].
pub fn check_sizes(res: usize, width: usize) -> Result<(), AspectError> {
    if !(WIDTH_RANGE.0..=WIDTH_RANGE.1).contains(&width) {
        return Err(AspectError::InvalidSetting {
            field: "width".into(),
            msg: format!("pixels along rho must lie in {}..={}, got {width}", WIDTH_RANGE.0, WIDTH_RANGE.1),
        });
    }
    if res > RESOLUTION_RANGE.1 {
        return Err(AspectError::InvalidSetting {
            field: "resolution".into(),
            msg: format!("grid cells per joint must be at most {}, got {res}", RESOLUTION_RANGE.1),
        });
    }
    Ok(())
}

/// Compute the section: a torus grid of `res x res` cells over `(q2, q3)`, rasterised into
/// `width` pixels along `rho` (the `z` pixel count follows from the aspect ratio). With `map`
/// (a grid over `(q2, q3)`), the per-aspect counts too.
///
/// # Errors
/// The robot is not a 3-joint position-task robot ([`check_robot`]); `width` or `res` outside
/// their ranges ([`check_sizes`]); buffers estimated above [`MAX_SECTION_BYTES`] (a tall,
/// narrow section: lower `width`).
pub fn workspace_section(
    robot: &Robot,
    map: Option<&GridMap>,
    res: usize,
    width: usize,
) -> Result<WorkspaceSection, AspectError> {
    check_robot(robot)?;
    check_sizes(res, width)?;
    let res = res.max(RESOLUTION_RANGE.0);
    if let Some(m) = map {
        let ax: Vec<usize> = m.axes().iter().map(|a| a.joint).collect();
        if ax != [1, 2] {
            return Err(AspectError::Unsupported("the aspect map must be over (q2, q3)".into()));
        }
    }
    let axis1 = robot.axis_lines_at_zero()[0];
    let h = 2.0 * PI / res as f64;
    let node =
        |i: usize, j: usize| -> (f64, f64) { (-PI + (i as f64 + 0.5) * h, -PI + (j as f64 + 0.5) * h) };
    let img: Vec<(f64, f64)> = (0..res * res)
        .into_par_iter()
        .map(|p| {
            let (i, j) = node(p / res, p % res);
            let pos = kinematics::fk(robot, &[0.0, i, j]).pos;
            project(&axis1, &pos)
        })
        .collect();
    let (mut r0, mut r1, mut z0, mut z1) =
        (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for &(r, z) in &img {
        r0 = r0.min(r);
        r1 = r1.max(r);
        z0 = z0.min(z);
        z1 = z1.max(z);
    }
    let pad = 0.05 * (r1 - r0).max(z1 - z0);
    let rho = (0.0f64.max(r0 - pad), r1 + pad);
    let zr = (z0 - pad, z1 + pad);
    let nx = width;
    let ratio = (zr.1 - zr.0) / (rho.1 - rho.0);
    if !ratio.is_finite() {
        return Err(AspectError::Unsupported(format!(
            "the workspace section of `{}` is degenerate (rho range {:?}, z range {:?})",
            robot.name, rho, zr
        )));
    }
    let ny_f = ((nx as f64) * ratio).round().max(16.0);
    let bands = rayon::current_num_threads().max(1) * 2;
    let tracked = map.map_or(0, |m| m.components().len().min(32));
    let est = section_bytes(nx, ny_f.min(1e12) as usize, tracked, bands, res);
    if ny_f > 1e12 || est > MAX_SECTION_BYTES {
        return Err(AspectError::InvalidSetting {
            field: "width".into(),
            msg: format!(
                "a section of {nx} x {ny_f} pixels needs about {} (at most {}); lower the width (CLI --width)",
                super::human_bytes(est),
                super::human_bytes(MAX_SECTION_BYTES)
            ),
        });
    }
    let ny = ny_f as usize;
    let to_px = |(r, z): (f64, f64)| -> (f64, f64) {
        ((r - rho.0) / (rho.1 - rho.0) * nx as f64, (z - zr.0) / (zr.1 - zr.0) * ny as f64)
    };
    // Component of each grid cell (by its centre), for the per-aspect counts.
    let big: Vec<u32> = match map {
        Some(m) => {
            let total: f64 = m.components().iter().map(|c| c.volume).sum();
            let mut comps = m.components();
            comps.sort_by(|a, b| b.volume.total_cmp(&a.volume));
            comps.iter().filter(|c| c.volume > 1e-4 * total).take(32).map(|c| c.id).collect()
        }
        None => Vec::new(),
    };
    let slot: HashMap<u32, usize> = big.iter().enumerate().map(|(s, &c)| (c, s)).collect();
    // Rasterise in parallel over bands of q2, each band into its own buffers.
    let per = res.div_ceil(bands);
    let parts: Vec<(Vec<u16>, Vec<u16>)> = (0..bands)
        .into_par_iter()
        .map(|b| {
            let mut counts = vec![0u16; nx * ny];
            let mut per_comp = vec![0u16; if big.is_empty() { 0 } else { nx * ny * big.len() }];
            for i in b * per..((b + 1) * per).min(res) {
                for j in 0..res {
                    let i1 = (i + 1) % res;
                    let j1 = (j + 1) % res;
                    let c = [img[i * res + j], img[i1 * res + j], img[i1 * res + j1], img[i * res + j1]];
                    let p: Vec<(f64, f64)> = c.iter().map(|&x| to_px(x)).collect();
                    let comp_slot = map.and_then(|m| {
                        let (a, bq) = node(i, j);
                        let id = m.component_at(&[a + 0.5 * h, bq + 0.5 * h]);
                        if id == NONE {
                            None
                        } else {
                            slot.get(&id).copied()
                        }
                    });
                    for tri in [[0usize, 1, 2], [0, 2, 3]] {
                        raster_triangle(p[tri[0]], p[tri[1]], p[tri[2]], nx, ny, |ix, iy| {
                            counts[iy * nx + ix] += 1;
                            if let Some(s) = comp_slot {
                                per_comp[s * nx * ny + iy * nx + ix] += 1;
                            }
                        });
                    }
                }
            }
            (counts, per_comp)
        })
        .collect();
    let mut counts = vec![0u16; nx * ny];
    let mut per_comp = vec![0u16; if big.is_empty() { 0 } else { nx * ny * big.len() }];
    for (c, pc) in parts {
        for (a, b) in counts.iter_mut().zip(c) {
            *a += b;
        }
        for (a, b) in per_comp.iter_mut().zip(pc) {
            *a += b;
        }
    }
    let mut same_aspect = vec![0u16; nx * ny];
    for s in 0..big.len() {
        for (p, v) in same_aspect.iter_mut().enumerate() {
            *v = (*v).max(per_comp[s * nx * ny + p]);
        }
    }
    let joint_curves =
        singular_curves(robot, 1, 2, &[0.0, 0.0, 0.0], (-PI, PI), (-PI, PI), res.min(1024), res.min(1024));
    let critical = joint_curves
        .par_iter()
        .map(|s| {
            let a = kinematics::fk(robot, &[0.0, s[0][0], s[0][1]]).pos;
            let b = kinematics::fk(robot, &[0.0, s[1][0], s[1][1]]).pos;
            let (ra, za) = project(&axis1, &a);
            let (rb, zb) = project(&axis1, &b);
            [[ra, za], [rb, zb]]
        })
        .collect();
    Ok(WorkspaceSection { rho, z: zr, nx, ny, counts, same_aspect, critical, joint_curves, axis1 })
}

/// Call `put(ix, iy)` for every pixel whose centre lies in the triangle (pixel units).
fn raster_triangle(
    a: (f64, f64),
    b: (f64, f64),
    c: (f64, f64),
    nx: usize,
    ny: usize,
    mut put: impl FnMut(usize, usize),
) {
    let area = (b.0 - a.0) * (c.1 - a.1) - (b.1 - a.1) * (c.0 - a.0);
    if area == 0.0 || !area.is_finite() {
        return;
    }
    let x0 = a.0.min(b.0).min(c.0).floor().max(0.0) as usize;
    let x1 = (a.0.max(b.0).max(c.0).ceil() as isize).min(nx as isize - 1);
    let y0 = a.1.min(b.1).min(c.1).floor().max(0.0) as usize;
    let y1 = (a.1.max(b.1).max(c.1).ceil() as isize).min(ny as isize - 1);
    if x1 < 0 || y1 < 0 {
        return;
    }
    let s = area.signum();
    let edge = |p: (f64, f64), q: (f64, f64), x: f64, y: f64| {
        s * ((q.0 - p.0) * (y - p.1) - (q.1 - p.1) * (x - p.0))
    };
    for iy in y0..=y1 as usize {
        let y = iy as f64 + 0.5;
        for ix in x0..=x1 as usize {
            let x = ix as f64 + 0.5;
            // Half-open rule: include one side of shared edges.
            let (e0, e1, e2) = (edge(a, b, x, y), edge(b, c, x, y), edge(c, a, x, y));
            if e0 >= 0.0 && e1 >= 0.0 && e2 >= 0.0 && (e0 > 0.0 || e1 > 0.0 || e2 > 0.0) {
                put(ix, iy);
            }
        }
    }
}

/// Replace the raster counts of `sec` by IK counts: at every pixel centre, the number of
/// solutions [`crate::ik::solve`] returns, and (with `map`) the largest number of them in one
/// component of the map (located by the cell containing each solution's `(q2, q3)`).
///
/// # Errors
/// The IK rejects the robot.
pub fn count_by_ik(
    sec: &mut WorkspaceSection,
    robot: &Robot,
    map: Option<&GridMap>,
) -> Result<(), AspectError> {
    use crate::ik::{solve, IkSettings, Target};
    let (o, w) = sec.axis1;
    let trial = if w.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
    let e = (trial - w * trial.dot(&w)).normalize();
    let (nx, ny) = (sec.nx, sec.ny);
    let (rho, zr) = (sec.rho, sec.z);
    let settings = IkSettings::default();
    // Probe once so a robot the IK rejects gives an error, not a blank picture.
    solve(robot, &Target::Position(o + e * 0.5 * (rho.0 + rho.1)), &settings)
        .map_err(|err| AspectError::Unsupported(format!("IK: {err}")))?;
    let res: Vec<(u16, u16)> = (0..nx * ny)
        .into_par_iter()
        .map(|p| {
            let (iy, ix) = (p / nx, p % nx);
            let r = rho.0 + (ix as f64 + 0.5) / nx as f64 * (rho.1 - rho.0);
            let z = zr.0 + (iy as f64 + 0.5) / ny as f64 * (zr.1 - zr.0);
            let pos = o + w * z + e * r;
            let Ok(sol) = solve(robot, &Target::Position(pos), &settings) else {
                return (0, 0);
            };
            let count = sol.solutions.len() as u16;
            let mut same = 0u16;
            if let Some(m) = map {
                let mut ids: Vec<u32> = sol
                    .solutions
                    .iter()
                    .map(|s| m.component_at(&[s.q[1], s.q[2]]))
                    .filter(|&c| c != NONE)
                    .collect();
                ids.sort_unstable();
                let mut run = 0u16;
                for i in 0..ids.len() {
                    run = if i > 0 && ids[i] == ids[i - 1] { run + 1 } else { 1 };
                    same = same.max(run);
                }
            }
            (count, same)
        })
        .collect();
    for (p, (c, s)) in res.into_iter().enumerate() {
        sec.counts[p] = c;
        if map.is_some() {
            sec.same_aspect[p] = s;
        }
    }
    Ok(())
}
