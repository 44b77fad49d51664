//! Scene files: static obstacles in the world frame and a clearance margin.
//!
//! ```toml
//! name = "shelf"        # optional, default: the file name
//! margin = 0.01         # clearance (m) a configuration needs from every obstacle and between
//!                       # links, default 0
//! tolerance = 0.001     # edge checks guarantee a distance >= margin - tolerance between their
//!                       # samples (m), default 0.001
//! [[obstacles]]
//! name = "wall"
//! shape = "box"         # sphere | capsule | box | cylinder | convex (fields as in robot files)
//! half_extents = [0.5, 0.02, 0.5]
//! xyz = [0.8, 0.0, 0.5] # world pose, m and rad (R = Rz(yaw) Ry(pitch) Rx(roll))
//! rpy = [0.0, 0.0, 0.0]
//! ```
//! Every value is validated on load; an error names the file and the field, e.g.
//! ``scene.toml: field `obstacles[1].radius`: must be > 0, got -0.1``.

use crate::math::Frame;
use crate::robot::file::Num;
use crate::robot::limits;
use crate::robot::shapes::{ShapeKind, ShapeSpec};
use crate::robot::RobotError;
use serde::Deserialize;

/// One static obstacle.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneObstacle {
    /// Name (unique in the scene).
    pub name: String,
    /// World pose of the shape frame.
    pub pose: Frame,
    /// The shape.
    pub shape: ShapeKind,
}

/// A validated scene.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    /// Scene name.
    pub name: String,
    /// Where it was loaded from, for messages.
    pub source: String,
    /// Clearance (m) required between bodies at every admissible configuration. Default 0.
    pub margin: f64,
    /// Edge checks guarantee `distance >= margin - tolerance` between samples (m). Default 1e-3.
    pub tolerance: f64,
    /// The obstacles.
    pub obstacles: Vec<SceneObstacle>,
}

impl Default for Scene {
    fn default() -> Self {
        Scene {
            name: "empty".into(),
            source: String::new(),
            margin: 0.0,
            tolerance: 1e-3,
            obstacles: Vec::new(),
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneFile {
    name: Option<String>,
    margin: Option<Num>,
    tolerance: Option<Num>,
    #[serde(default)]
    obstacles: Vec<ShapeSpec>,
}

impl Scene {
    /// Parse and validate TOML text; `file` names the source in messages.
    pub fn parse(text: &str, file: &str) -> Result<Scene, RobotError> {
        limits::check_toml(text, file)?;
        let raw: SceneFile = toml::from_str(text)
            .map_err(|e| RobotError::from(crate::files::FileError::parse(file, e.to_string())))?;
        let mut scene = Scene {
            name: raw.name.clone().unwrap_or_else(|| {
                std::path::Path::new(file)
                    .file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_default()
            }),
            source: file.to_string(),
            ..Scene::default()
        };
        if let Some(n) = &raw.name {
            limits::check_name(n).map_err(|r| RobotError::invalid(file, None, "name", r))?;
        }
        if let Some(m) = &raw.margin {
            scene.margin = m.eval(file, None, "margin", limits::MARGIN)?;
        }
        if let Some(t) = &raw.tolerance {
            scene.tolerance = t.eval(file, None, "tolerance", limits::TOLERANCE)?;
        }
        for (i, o) in raw.obstacles.iter().enumerate() {
            let at = format!("obstacles[{i}].");
            if o.link.is_some() {
                return Err(RobotError::invalid(
                    file,
                    None,
                    &format!("{at}link"),
                    "obstacles are fixed in the world: remove `link`",
                ));
            }
            let name = o.name.clone().unwrap_or_else(|| format!("obstacle{i}"));
            limits::check_name(&name)
                .map_err(|r| RobotError::invalid(file, None, &format!("{at}name"), r))?;
            if scene.obstacles.iter().any(|p| p.name == name) {
                return Err(RobotError::invalid(
                    file,
                    None,
                    &format!("{at}name"),
                    format!("`{name}` is used twice"),
                ));
            }
            let (pose, shape) = o.build(file, &at)?;
            scene.obstacles.push(SceneObstacle { name, pose, shape });
        }
        Ok(scene)
    }

    /// Load a scene file.
    pub fn load(path: &std::path::Path) -> Result<Scene, RobotError> {
        let file = path.display().to_string();
        let text = limits::read_bounded(path, limits::TOML_MAX_BYTES)?;
        Scene::parse(&text, &file)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A valid scene parses with its values; bad values give errors that name the field.
    #[test]
    fn scene_validation_names_the_field() {
        let ok = "margin = 0.01\n[[obstacles]]\nname = \"wall\"\nshape = \"box\"\nhalf_extents = [0.1, 0.2, 0.3]\nxyz = [1, 0, 0]\n";
        let s = Scene::parse(ok, "t.toml").unwrap();
        assert_eq!(s.obstacles.len(), 1);
        assert_eq!(s.margin, 0.01);
        assert_eq!(s.obstacles[0].pose.pos.x, 1.0);
        let cases = [
            ("[[obstacles]]\nshape = \"sphere\"\nradius = -1\n", "obstacles[0].radius"),
            ("[[obstacles]]\nshape = \"box\"\nhalf_extents = [1, 2]\n", "obstacles[0].half_extents"),
            ("[[obstacles]]\nshape = \"cone\"\nradius = 1\n", "obstacles[0].shape"),
            ("[[obstacles]]\nshape = \"sphere\"\nradius = 1\nhalf_extents = [1, 1, 1]\n", "obstacles[0].half_extents"),
            ("margin = -0.1\n", "margin"),
            ("[[obstacles]]\nshape = \"sphere\"\nradius = 1\nxyz = [0, 0]\n", "obstacles[0].xyz"),
            ("[[obstacles]]\nname = \"a\"\nshape = \"sphere\"\nradius = 1\n[[obstacles]]\nname = \"a\"\nshape = \"sphere\"\nradius = 1\n", "obstacles[1].name"),
            ("[[obstacles]]\nshape = \"convex\"\npoints = [[0,0,0],[1,0,0],[0,1,0],[1,1,0]]\n", "obstacles[0].points"),
            ("[[obstacles]]\nshape = \"sphere\"\nradius = 1\nlink = 2\n", "obstacles[0].link"),
            // 15.10: absurd values are refused, naming the field.
            ("[[obstacles]]\nshape = \"sphere\"\nradius = 1e300\n", "obstacles[0].radius"),
            ("[[obstacles]]\nshape = \"sphere\"\nradius = 1\nxyz = [1e300, 0, 0]\n", "obstacles[0].xyz"),
            ("[[obstacles]]\nshape = \"sphere\"\nradius = 1\nrpy = [0, nan, 0]\n", "obstacles[0].rpy"),
            ("[[obstacles]]\nshape = \"box\"\nhalf_extents = [1, inf, 1]\n", "obstacles[0].half_extents"),
            ("margin = 1e308\n", "margin"),
            ("tolerance = 1e-300\n", "tolerance"),
            ("[[obstacles]]\nshape = \"sphere\"\nradius = \"1degdeg\"\n", "obstacles[0].radius"),
        ];
        for (text, field) in cases {
            let e = Scene::parse(text, "t.toml").unwrap_err().to_string();
            assert!(e.contains(&format!("`{field}`")), "{text:?}: {e}");
        }
        // Unknown keys are rejected by the parser.
        assert!(Scene::parse("marg = 1\n", "t.toml").is_err());
    }
}
