//! Robot descriptions: the canonical [`Robot`] model, its TOML and URDF loaders, and the
//! bundled robot library.

pub mod error;
pub mod file;
pub mod limits;
pub mod model;
pub mod shapes;
pub mod urdf;

pub use error::RobotError;
pub use model::*;
pub use shapes::{CollisionSpec, LinkShape, ShapeKind};

/// Bundled robot files, embedded at compile time: `(name, TOML text)`.
pub const BUNDLED: &[(&str, &str)] = &[
    ("orth3r", include_str!("../../robots/orth3r.toml")),
    ("nonorth3r", include_str!("../../robots/nonorth3r.toml")),
    ("ur10", include_str!("../../robots/ur10.toml")),
    ("crx10ial", include_str!("../../robots/crx10ial.toml")),
    ("jaco2n6", include_str!("../../robots/jaco2n6.toml")),
    ("jaco2s6", include_str!("../../robots/jaco2s6.toml")),
];

/// Names of the bundled robots.
pub fn bundled_names() -> Vec<&'static str> {
    BUNDLED.iter().map(|(n, _)| *n).collect()
}

/// A bundled robot by name (`orth3r`, `nonorth3r`, `ur10`, `crx10ial`, `jaco2n6`, `jaco2s6`).
pub fn bundled(name: &str) -> Result<Robot, RobotError> {
    let (_, text) = BUNDLED
        .iter()
        .find(|(n, _)| *n == name)
        .ok_or_else(|| RobotError::NotFound(name.to_string(), bundled_names().join(", ")))?;
    let file = format!("bundled:{name}");
    file::RobotFile::parse(text, &file)?.build(&file)
}

/// Load a robot from a path (`.toml` or `.urdf`) or a bundled name.
///
/// A path that exists is read as TOML, or as URDF when it ends in `.urdf` (using
/// [`urdf::UrdfOptions::default`]); otherwise the name is looked up in [`BUNDLED`].
pub fn load(name_or_path: &str) -> Result<Robot, RobotError> {
    let p = std::path::Path::new(name_or_path);
    if p.exists() {
        let is_urdf = p
            .extension()
            .map(|e| e.eq_ignore_ascii_case("urdf") || e.eq_ignore_ascii_case("xml"))
            .unwrap_or(false);
        if is_urdf {
            urdf::load_urdf(p, &urdf::UrdfOptions::default())
        } else {
            file::load_toml(p)
        }
    } else if name_or_path.ends_with(".toml") || name_or_path.ends_with(".urdf") {
        Err(RobotError::from(crate::files::FileError::Read {
            file: name_or_path.to_string(),
            cause: std::io::Error::new(std::io::ErrorKind::NotFound, "no such file"),
        }))
    } else {
        bundled(name_or_path)
    }
}
