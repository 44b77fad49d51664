//! Helpers shared by the commands: number lists, robot loading, JSON output.

use anyhow::{bail, Context, Result};
use cuspidal::robot::{self, Robot};

/// Parse a comma-separated list of numbers (`-0.5,1.2,3`); `pi` expressions are accepted.
/// With `deg`, values are degrees and are converted to radians.
pub fn parse_list(s: &str, what: &str, deg: bool) -> Result<Vec<f64>> {
    let mut out = Vec::new();
    for (k, tok) in s.split(',').enumerate() {
        let v = cuspidal::math::parse_number(tok).map_err(|why| {
            anyhow::anyhow!("{what}: entry {} (`{}`) is not a finite number ({why})", k + 1, tok.trim())
        })?;
        out.push(if deg { v.to_radians() } else { v });
    }
    Ok(out)
}

/// Load a robot by path or bundled name.
pub fn load_robot(name: &str) -> Result<Robot> {
    Ok(robot::load(name)?)
}

/// The collision model of `robot` with the scene file `scene` (obstacles and margin), or
/// `None` without a scene.
pub fn load_collision(
    robot: &Robot,
    scene: Option<&std::path::Path>,
) -> Result<Option<std::sync::Arc<cuspidal::collision::CollisionModel>>> {
    let Some(p) = scene else { return Ok(None) };
    let sc = cuspidal::collision::Scene::load(p)?;
    Ok(Some(std::sync::Arc::new(cuspidal::collision::CollisionModel::new(robot, Some(&sc))?)))
}

/// Parse the configuration of option `--q` for `robot`, checking its length.
pub fn parse_q(robot: &Robot, s: &str, deg: bool) -> Result<Vec<f64>> {
    parse_q_flag(robot, s, "--q", deg)
}

/// Print a value as pretty JSON to stdout.
pub fn print_json(v: &serde_json::Value) -> Result<()> {
    println!("{}", serde_json::to_string_pretty(v)?);
    Ok(())
}

/// Format a list of floats for humans.
pub fn fmt_list(v: &[f64], prec: usize) -> String {
    let parts: Vec<String> = v.iter().map(|x| format!("{x:.prec$}")).collect();
    format!("[{}]", parts.join(", "))
}

// `ik` and `connect` switch to it from their own copies of this parsing.
#[allow(dead_code)]
/// The target of a single-target command (`ik`, `connect`, ...): exactly one of a position, a
/// pose (roll-pitch-yaw, a 4x4 matrix or a quaternion) or the pose of a configuration.
#[derive(clap::Args, Debug, Clone)]
#[command(group(
    clap::ArgGroup::new("target").required(true).args(["position", "pose", "matrix", "quat", "from_q"])
))]
pub struct TargetArgs {
    /// Tool position `x,y,z` (m), for 3R positioning robots.
    #[arg(long, allow_hyphen_values = true, value_name = "X,Y,Z")]
    pub position: Option<String>,
    /// Tool pose `x,y,z,rx,ry,rz` (m; rad, or deg with --deg), for 6R robots. Roll-pitch-yaw
    /// about fixed axes: R = Rz(rz) Ry(ry) Rx(rx) (URDF convention, as printed by `fk`).
    #[arg(long, allow_hyphen_values = true, value_name = "X,Y,Z,RX,RY,RZ")]
    pub pose: Option<String>,
    /// Tool pose as a 4x4 homogeneous matrix, 16 values row-major (m). The rotation block is
    /// projected onto the nearest rotation when it is orthonormal to 1e-6.
    #[arg(long, allow_hyphen_values = true, value_name = "M11,...,M44")]
    pub matrix: Option<String>,
    /// Tool pose `x,y,z,qw,qx,qy,qz` (m; unit quaternion, scalar first, normalised when its
    /// norm is within 1e-3 of 1).
    #[arg(long, allow_hyphen_values = true, value_name = "X,Y,Z,QW,QX,QY,QZ")]
    pub quat: Option<String>,
    /// The target reached by this configuration `q1,...,qn` (rad, or deg with --deg).
    #[arg(long = "from-q", allow_hyphen_values = true, value_name = "Q")]
    pub from_q: Option<String>,
    /// Angles (rpy and configurations) in degrees.
    #[arg(long)]
    pub deg: bool,
}

fn expect_len(v: &[f64], n: usize, flag: &str, what: &str) -> Result<()> {
    if v.len() != n {
        bail!("{flag}: expected {n} values ({what}), got {}", v.len());
    }
    Ok(())
}

#[allow(dead_code)]
/// Nearest rotation (polar decomposition) of a matrix that is orthonormal to 1e-6 with det > 0.
fn nearest_rotation(m: &nalgebra::Matrix3<f64>, flag: &str) -> Result<nalgebra::Matrix3<f64>> {
    let err = (m.transpose() * m - nalgebra::Matrix3::identity()).norm();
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

/// A position `x,y,z` (position robots) or a pose `x,y,z,roll,pitch,yaw` (pose robots), as
/// the task of `robot` asks, from the value of option `flag`.
pub fn parse_task_target(robot: &Robot, text: &str, flag: &str, deg: bool) -> Result<cuspidal::ik::Target> {
    use cuspidal::robot::Task;
    let mut v = parse_list(text, flag, false)?;
    match robot.task {
        Task::Position => {
            expect_len(&v, 3, flag, "x,y,z in m: a position, for this 3R positioning robot")?;
            Ok(cuspidal::ik::Target::Position(nalgebra::Vector3::new(v[0], v[1], v[2])))
        }
        Task::Pose => {
            expect_len(&v, 6, flag, "x,y,z in m and roll,pitch,yaw: a pose, for this 6R robot")?;
            if deg {
                for x in &mut v[3..] {
                    *x = x.to_radians();
                }
            }
            Ok(cuspidal::ik::Target::Pose(cuspidal::math::Frame::from_xyz_rpy(
                [v[0], v[1], v[2]],
                [v[3], v[4], v[5]],
            )))
        }
    }
}

#[allow(dead_code)]
impl TargetArgs {
    /// The IK target these arguments name, checked against `robot` (lengths, rotation).
    pub fn target(&self, r: &Robot) -> Result<cuspidal::ik::Target> {
        use cuspidal::ik::Target;
        use cuspidal::math::Frame;
        use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};
        if let Some(s) = &self.position {
            let v = parse_list(s, "--position", false)?;
            expect_len(&v, 3, "--position", "x,y,z in m")?;
            return Ok(Target::Position(Vector3::new(v[0], v[1], v[2])));
        }
        if let Some(s) = &self.pose {
            let mut v = parse_list(s, "--pose", false)?;
            expect_len(&v, 6, "--pose", "x,y,z in m and roll,pitch,yaw")?;
            if self.deg {
                for x in &mut v[3..] {
                    *x = x.to_radians();
                }
            }
            return Ok(Target::Pose(Frame::from_xyz_rpy([v[0], v[1], v[2]], [v[3], v[4], v[5]])));
        }
        if let Some(s) = &self.matrix {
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
        if let Some(s) = &self.quat {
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
        if let Some(s) = &self.from_q {
            let q = parse_q_flag(r, s, "--from-q", self.deg)?;
            return Ok(Target::from_q(r, &q));
        }
        bail!("give one of --position, --pose, --matrix, --quat, --from-q")
    }
}

/// Parse the configuration given to option `flag` for `robot`, checking its length.
pub fn parse_q_flag(robot: &Robot, s: &str, flag: &str, deg: bool) -> Result<Vec<f64>> {
    let q = parse_list(s, flag, deg)?;
    if q.len() != robot.dof() {
        bail!("{flag}: robot `{}` has {} joints, got {} values", robot.name, robot.dof(), q.len());
    }
    Ok(q)
}

/// A progress bar on stderr counting `unit` (e.g. "pairs"), or `None` when `quiet` or when
/// stderr is not a terminal (logs and pipes get no bar).
pub fn progress_bar(unit: &str, quiet: bool) -> Option<indicatif::ProgressBar> {
    use std::io::IsTerminal;
    if quiet || !std::io::stderr().is_terminal() {
        return None;
    }
    let b = indicatif::ProgressBar::new(0);
    let style = indicatif::ProgressStyle::with_template(&format!(
        "{{bar:40}} {{pos}}/{{len}} {unit}  {{elapsed_precise}}  ETA {{eta}}"
    ))
    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar());
    b.set_style(style);
    Some(b)
}

/// A library progress observer that drives `bar` (none without a bar).
pub fn bar_progress(bar: &Option<indicatif::ProgressBar>) -> cuspidal::progress::Progress {
    match bar.clone() {
        Some(b) => cuspidal::progress::Progress::new(move |done, total| {
            b.set_length(total as u64);
            b.set_position(done as u64);
        }),
        None => Default::default(),
    }
}

/// A spinner on stderr with `what` and the elapsed time, ticking on its own, or `None` when
/// `quiet` or when stderr is not a terminal.
pub fn progress_spinner(what: &str, quiet: bool) -> Option<indicatif::ProgressBar> {
    use std::io::IsTerminal;
    if quiet || !std::io::stderr().is_terminal() {
        return None;
    }
    let b = indicatif::ProgressBar::new_spinner();
    let style = indicatif::ProgressStyle::with_template("{spinner} {msg}  {elapsed_precise}")
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_spinner());
    b.set_style(style);
    b.set_message(what.to_string());
    b.enable_steady_tick(std::time::Duration::from_millis(200));
    Some(b)
}
