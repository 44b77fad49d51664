//! Helpers shared by the commands: number lists, robot loading, JSON output.

use anyhow::{bail, Context, Result};
use cuspidal::robot::{self, Robot};

/// Parse a comma-separated list of numbers (`-0.5,1.2,3`); `pi` expressions are accepted.
/// With `deg`, values are degrees and are converted to radians.
pub fn parse_list(s: &str, what: &str, deg: bool) -> Result<Vec<f64>> {
    let mut out = Vec::new();
    for (k, tok) in s.split(',').enumerate() {
        let v = cuspidal::math::parse_expr(tok)
            .with_context(|| format!("{what}: entry {} (`{}`) is not a finite number", k + 1, tok.trim()))?;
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

/// Parse a configuration for `robot`, checking its length.
pub fn parse_q(robot: &Robot, s: &str, deg: bool) -> Result<Vec<f64>> {
    let q = parse_list(s, "--q", deg)?;
    if q.len() != robot.dof() {
        bail!("--q: robot `{}` has {} joints, got {} values", robot.name, robot.dof(), q.len());
    }
    Ok(q)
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
