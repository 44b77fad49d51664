//! `cuspidal ik`: every inverse-kinematic solution of a position or pose.

use super::common::*;
use anyhow::{bail, Context, Result};
use clap::{ArgGroup, Args};
use cuspidal::ik::{self, IkSettings, Target};
use cuspidal::math::Frame;
use cuspidal::robot::Robot;
use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};
use serde_json::json;
use std::process::ExitCode;

/// Arguments of `cuspidal ik`.
#[derive(Args, Debug)]
#[command(group(
    ArgGroup::new("target").required(true).args(["position", "pose", "matrix", "quat", "from_q"])
))]
pub struct IkArgs {
    /// Robot file (.toml or .urdf) or bundled name.
    pub robot: String,
    /// Tool position `x,y,z` (m), for 3R positioning robots.
    #[arg(long, allow_hyphen_values = true)]
    pub position: Option<String>,
    /// Tool pose `x,y,z,rx,ry,rz` (m; rad, or deg with --deg), for 6R robots. Roll-pitch-yaw
    /// about fixed axes: R = Rz(rz) Ry(ry) Rx(rx) (URDF convention, as printed by `fk`).
    #[arg(long, allow_hyphen_values = true)]
    pub pose: Option<String>,
    /// Tool pose as a 4x4 homogeneous matrix, 16 values row-major (m). The rotation block is
    /// projected onto the nearest rotation when it is orthonormal to 1e-6.
    #[arg(long, allow_hyphen_values = true)]
    pub matrix: Option<String>,
    /// Tool pose `x,y,z,qw,qx,qy,qz` (m; unit quaternion, scalar first, normalised when its
    /// norm is within 1e-3 of 1).
    #[arg(long, allow_hyphen_values = true)]
    pub quat: Option<String>,
    /// The target reached by this configuration `q1,...,qn` (rad, or deg with --deg).
    #[arg(long = "from-q", allow_hyphen_values = true)]
    pub from_q: Option<String>,
    /// Angles of --pose and --from-q in degrees; joint values are printed in degrees (the JSON
    /// output stays in rad).
    #[arg(long)]
    pub deg: bool,
    /// Only the solutions wrapped to (-pi, pi], without the copies q + 2 pi k inside the limits.
    #[arg(long)]
    pub no_copies: bool,
    /// Machine-readable output: `{robot, target, solutions: [{q, det_j, sign, mu, residual,
    /// copies_of, within_limits}], reason}` (angles in rad).
    #[arg(long)]
    pub json: bool,
}

fn expect_len(v: &[f64], n: usize, flag: &str, what: &str) -> Result<()> {
    if v.len() != n {
        bail!("{flag}: expected {n} values ({what}), got {}", v.len());
    }
    Ok(())
}

/// Nearest rotation (polar decomposition) of a matrix that is orthonormal to 1e-6 with det > 0.
fn nearest_rotation(m: &Matrix3<f64>, flag: &str) -> Result<Matrix3<f64>> {
    let err = (m.transpose() * m - Matrix3::identity()).norm();
    if err > 1e-6 || m.determinant() <= 0.0 {
        bail!(
            "{flag}: the rotation block is not a rotation (|R^T R - I| = {err:.3e}, det = {:.6})",
            m.determinant()
        );
    }
    let svd = m.svd(true, true);
    let (u, vt) = (svd.u.context("svd")?, svd.v_t.context("svd")?);
    Ok(u * vt)
}

/// Turn the command-line target into an IK target of the robot's task.
fn parse_target(r: &Robot, a: &IkArgs) -> Result<Target> {
    if let Some(s) = &a.position {
        let v = parse_list(s, "--position", false)?;
        expect_len(&v, 3, "--position", "x,y,z in m")?;
        return Ok(Target::Position(Vector3::new(v[0], v[1], v[2])));
    }
    if let Some(s) = &a.pose {
        let mut v = parse_list(s, "--pose", false)?;
        expect_len(&v, 6, "--pose", "x,y,z in m and roll,pitch,yaw")?;
        if a.deg {
            for x in &mut v[3..] {
                *x = x.to_radians();
            }
        }
        return Ok(Target::Pose(Frame::from_xyz_rpy([v[0], v[1], v[2]], [v[3], v[4], v[5]])));
    }
    if let Some(s) = &a.matrix {
        let v = parse_list(s, "--matrix", false)?;
        expect_len(&v, 16, "--matrix", "a 4x4 matrix, row-major")?;
        let last = [v[12], v[13], v[14], v[15]];
        if last.iter().zip([0.0, 0.0, 0.0, 1.0]).any(|(x, y)| (x - y).abs() > 1e-9) {
            bail!("--matrix: the last row must be 0,0,0,1, got {last:?}");
        }
        let m = Matrix3::new(v[0], v[1], v[2], v[4], v[5], v[6], v[8], v[9], v[10]);
        let rot = nearest_rotation(&m, "--matrix")?;
        return Ok(Target::Pose(Frame::new(rot, Vector3::new(v[3], v[7], v[11]))));
    }
    if let Some(s) = &a.quat {
        let v = parse_list(s, "--quat", false)?;
        expect_len(&v, 7, "--quat", "x,y,z in m and qw,qx,qy,qz")?;
        let q = Quaternion::new(v[3], v[4], v[5], v[6]);
        let n = q.norm();
        if (n - 1.0).abs() > 1e-3 {
            bail!("--quat: the quaternion norm is {n:.6}, expected 1 (within 1e-3)");
        }
        let rot = *UnitQuaternion::from_quaternion(q).to_rotation_matrix().matrix();
        return Ok(Target::Pose(Frame::new(rot, Vector3::new(v[0], v[1], v[2]))));
    }
    if let Some(s) = &a.from_q {
        let q = parse_list(s, "--from-q", a.deg)?;
        if q.len() != r.dof() {
            bail!("--from-q: robot `{}` has {} joints, got {} values", r.name, r.dof(), q.len());
        }
        return Ok(Target::from_q(r, &q));
    }
    bail!("give one of --position, --pose, --matrix, --quat, --from-q")
}

fn target_json(t: &Target) -> serde_json::Value {
    match t {
        Target::Position(p) => json!({"position": [p.x, p.y, p.z]}),
        Target::Pose(f) => {
            let m = f.to_matrix4();
            let rows: Vec<Vec<f64>> = (0..4).map(|i| (0..4).map(|j| m[(i, j)]).collect()).collect();
            json!({"position": [f.pos.x, f.pos.y, f.pos.z], "rpy": f.rpy(), "matrix": rows})
        }
    }
}

/// Run `cuspidal ik`.
pub fn ik(a: IkArgs) -> Result<ExitCode> {
    let r = load_robot(&a.robot)?;
    let target = parse_target(&r, &a)?;
    let settings = IkSettings::default();
    let res = ik::solve(&r, &target, &settings)?;
    let sols =
        if a.no_copies { res.solutions.clone() } else { ik::try_with_copies(&r, &res.solutions, &settings)? };
    if a.json {
        print_json(&json!({
            "robot": r.name,
            "target": target_json(&target),
            "count": res.solutions.len(),
            "solutions": sols,
            "reason": res.reason,
        }))?;
        return Ok(ExitCode::SUCCESS);
    }
    match &target {
        Target::Position(p) => println!("target position [m]  {}", fmt_list(&[p.x, p.y, p.z], 6)),
        Target::Pose(f) => {
            println!("target position [m]  {}", fmt_list(&[f.pos.x, f.pos.y, f.pos.z], 6));
            println!("target rpy [rad]     {}  (R = Rz(yaw) Ry(pitch) Rx(roll))", fmt_list(&f.rpy(), 6));
        }
    }
    println!("{} solutions (distinct mod 2 pi) for robot `{}`", res.solutions.len(), r.name);
    if let Some(reason) = &res.reason {
        println!("note: {reason}");
    }
    if sols.is_empty() {
        return Ok(ExitCode::SUCCESS);
    }
    let unit = if a.deg { "deg" } else { "rad" };
    println!(
        "{:>4} {:>7} {:>6}  {:<w$} {:>13} {:>4} {:>11} {:>9}",
        "#",
        "copy of",
        "limits",
        format!("q [{unit}]"),
        "det J",
        "sign",
        "mu",
        "residual",
        w = 10 * r.dof() + 2
    );
    for (i, s) in sols.iter().enumerate() {
        let q: Vec<f64> = if a.deg { s.q.iter().map(|x| x.to_degrees()).collect() } else { s.q.clone() };
        let copy = s.copies_of.map(|k| k.to_string()).unwrap_or_else(|| "-".into());
        println!(
            "{:>4} {:>7} {:>6}  {:<w$} {:>13.6e} {:>4} {:>11.4e} {:>9.1e}",
            i,
            copy,
            if s.within_limits { "in" } else { "out" },
            fmt_list(&q, if a.deg { 3 } else { 5 }),
            s.det_j,
            s.sign,
            s.mu,
            s.residual,
            w = 10 * r.dof() + 2
        );
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(robot: &str) -> IkArgs {
        IkArgs {
            robot: robot.into(),
            position: None,
            pose: None,
            matrix: None,
            quat: None,
            from_q: None,
            deg: false,
            no_copies: false,
            json: false,
        }
    }

    #[test]
    fn pose_matrix_and_quaternion_agree() {
        let r = cuspidal::robot::bundled("crx10ial").unwrap();
        let f = Frame::from_xyz_rpy([0.4, -0.2, 0.6], [0.3, -1.1, 2.0]);
        let mut a = args("crx10ial");
        a.pose = Some("0.4,-0.2,0.6,0.3,-1.1,2.0".into());
        let Target::Pose(p) = parse_target(&r, &a).unwrap() else { panic!() };
        assert!((p.to_matrix4() - f.to_matrix4()).norm() < 1e-15);
        let m = f.to_matrix4();
        let mut a = args("crx10ial");
        a.matrix = Some((0..16).map(|k| format!("{:.17}", m[(k / 4, k % 4)])).collect::<Vec<_>>().join(","));
        let Target::Pose(pm) = parse_target(&r, &a).unwrap() else { panic!() };
        assert!((pm.to_matrix4() - m).norm() < 1e-14);
        let uq = f.to_isometry().rotation;
        let mut a = args("crx10ial");
        a.quat = Some(format!("0.4,-0.2,0.6,{:.17},{:.17},{:.17},{:.17}", uq.w, uq.i, uq.j, uq.k));
        let Target::Pose(pq) = parse_target(&r, &a).unwrap() else { panic!() };
        assert!((pq.to_matrix4() - m).norm() < 1e-14);
        let mut a = args("crx10ial");
        a.pose = Some("0.4,-0.2,0.6,17.188733853924695,-63.02535746439056,114.59155902616465".into());
        a.deg = true;
        let Target::Pose(pd) = parse_target(&r, &a).unwrap() else { panic!() };
        assert!((pd.to_matrix4() - m).norm() < 1e-12);
    }

    #[test]
    fn malformed_targets_are_errors() {
        let r = cuspidal::robot::bundled("crx10ial").unwrap();
        for (flag, v) in [
            ("pose", "1,2,3"),
            ("matrix", "1,0,0,0,0,1,0,0,0,0,1,0,0,0,0"),
            ("matrix", "1,0,0,0,0,1,0,0,0,0,-1,0,0,0,0,1"),
            ("matrix", "1,0,0,0,0,1,0,0,0,0,1,0,0,0,1,1"),
            ("quat", "0,0,0,2,0,0,0"),
            ("from_q", "0,0,0"),
        ] {
            let mut a = args("crx10ial");
            match flag {
                "pose" => a.pose = Some(v.into()),
                "matrix" => a.matrix = Some(v.into()),
                "quat" => a.quat = Some(v.into()),
                _ => a.from_q = Some(v.into()),
            }
            assert!(parse_target(&r, &a).is_err(), "{flag} {v}");
        }
    }
}
