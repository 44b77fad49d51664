//! The physically sensible ranges of every number a robot, URDF, scene or family file carries.
//!
//! Every loader checks each value it reads against one of these ranges, with a message that
//! names the field (``r.toml: joint 'j2' (index 1): field `a`: must lie in [-1000, 1000] m, got
//! 1e300``). The ranges are wide enough for any real manipulator and narrow enough that the
//! kinematics, the grids and the OCP never meet an overflow, an infinite loop bound or a NaN:
//!
//! | quantity | range | fields |
//! | --- | --- | --- |
//! | length | `[-1e3, 1e3]` m | DH `a`, `d`; `xyz` of frames and shapes; `com`; capsule end points, hull points |
//! | size | `[1e-9, 1e3]` m | shape `radius`, `half_length`, `half_extents`; `char_length`; default capsule radius |
//! | angle | `[-1e3, 1e3]` rad | DH `alpha`, `offset`; `rpy`; joint limits `q_min`, `q_max` (URDF `lower`, `upper`) |
//! | velocity limit | `(0, 1e4]` rad/s | `qd_max`, URDF `velocity` |
//! | acceleration limit | `(0, 1e6]` rad/s^2 | `qdd_max` |
//! | jerk limit | `(0, 1e9]` rad/s^3 | `jerk_max` |
//! | torque limit | `(0, 1e7]` N m | `tau_max`, URDF `effort` |
//! | mass | `(0, 1e5]` kg | `mass` |
//! | inertia entry | `[-1e6, 1e6]` kg m^2 | `inertia` (and positive definite, see [`super::file::check_inertia`]) |
//! | friction | `[0, 1e6]` N m s/rad, N m | `viscous`, `coulomb`, URDF `damping`, `friction` |
//! | Coulomb smoothing | `[1e-9, 1e3]` rad/s | `coulomb_smoothing` |
//! | gravity component | `[-1e3, 1e3]` m/s^2 | `gravity` |
//! | clearance | `[0, 1e3]` m | scene `margin` |
//! | tolerance | `[1e-6, 1e3]` m | scene `tolerance` |
//!
//! NaN and infinities are never accepted, nor nonzero magnitudes below [`TINY`] (`1e-30`). Joint limits of `+-1e3` rad (159 turns) leave room for
//! multi-turn joints; a joint without stops is written `continuous = true`.
//!
//! Sizes of the files themselves: a URDF holds at most [`URDF_MAX_BYTES`] bytes, nests elements at
//! most [`XML_MAX_DEPTH`] deep and has at most [`XML_MAX_NODES`] nodes; a convex hull has at most
//! [`HULL_MAX_POINTS`] points; a robot, scene, experiment or family TOML holds at most
//! [`TOML_MAX_BYTES`] bytes.

use std::fmt;

/// An admissible interval of one kind of value, with its unit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    /// Lower end.
    pub lo: f64,
    /// The lower end itself is excluded (`(lo, hi]`).
    pub lo_open: bool,
    /// Upper end, included.
    pub hi: f64,
    /// Unit written after numbers in messages (may be empty).
    pub unit: &'static str,
}

impl Bounds {
    const fn closed(lo: f64, hi: f64, unit: &'static str) -> Bounds {
        Bounds { lo, lo_open: false, hi, unit }
    }

    const fn positive(hi: f64, unit: &'static str) -> Bounds {
        Bounds { lo: 0.0, lo_open: true, hi, unit }
    }

    /// Whether `x` lies in the interval (false for NaN).
    pub fn contains(&self, x: f64) -> bool {
        let above = if self.lo_open { x > self.lo } else { x >= self.lo };
        above && x <= self.hi
    }

    /// `Ok(x)` inside the interval, otherwise the reason (to go after the field name).
    pub fn check(&self, x: f64) -> Result<f64, String> {
        if !x.is_finite() {
            return Err(format!("{x} is not finite"));
        }
        if x != 0.0 && x.abs() < TINY {
            return Err(format!(
                "{x}: nonzero magnitudes below {TINY:e} are not physical (and underflow in products): write 0"
            ));
        }
        if self.contains(x) {
            return Ok(x);
        }
        let u = if self.unit.is_empty() { String::new() } else { format!(" {}", self.unit) };
        if self.lo_open && self.lo == 0.0 && x <= 0.0 {
            return Err(format!("must be > 0{u}, got {x}"));
        }
        if !self.lo_open && self.lo == 0.0 && x < 0.0 {
            return Err(format!("must be >= 0{u}, got {x}"));
        }
        Err(format!("must lie in {self}{u}, got {x}"))
    }
}

impl fmt::Display for Bounds {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let open = if self.lo_open { '(' } else { '[' };
        write!(f, "{open}{}, {}]", self.lo, self.hi)
    }
}

/// Smallest nonzero magnitude of any value (a picometre is 1e-12 m): smaller ones such as
/// `"pi/1e308"` are refused rather than read, since products of a few of them underflow to
/// subnormal numbers and the eliminations of det J then divide by them.
pub const TINY: f64 = 1e-30;

/// Signed lengths and coordinates (m).
pub const LENGTH: Bounds = Bounds::closed(-1e3, 1e3, "m");
/// Sizes of bodies and the characteristic length (m).
pub const SIZE: Bounds = Bounds::closed(1e-9, 1e3, "m");
/// Angles: DH twists and offsets, roll-pitch-yaw, joint position limits (rad).
pub const ANGLE: Bounds = Bounds::closed(-1e3, 1e3, "rad");
/// Joint velocity limits (rad/s).
pub const VELOCITY: Bounds = Bounds::positive(1e4, "rad/s");
/// Joint acceleration limits (rad/s^2).
pub const ACCELERATION: Bounds = Bounds::positive(1e6, "rad/s^2");
/// Joint jerk limits (rad/s^3).
pub const JERK: Bounds = Bounds::positive(1e9, "rad/s^3");
/// Joint torque limits (N m).
pub const TORQUE: Bounds = Bounds::positive(1e7, "N m");
/// Link masses (kg).
pub const MASS: Bounds = Bounds::positive(1e5, "kg");
/// Entries of an inertia tensor (kg m^2).
pub const INERTIA: Bounds = Bounds::closed(-1e6, 1e6, "kg m^2");
/// Viscous and Coulomb friction coefficients (N m s/rad, N m).
pub const FRICTION: Bounds = Bounds::closed(0.0, 1e6, "");
/// Smoothing velocity of the Coulomb friction (rad/s).
pub const SMOOTHING: Bounds = Bounds::closed(1e-9, 1e3, "rad/s");
/// Components of the gravity vector (m/s^2).
pub const GRAVITY: Bounds = Bounds::closed(-1e3, 1e3, "m/s^2");
/// Clearance margins of scenes (m).
pub const MARGIN: Bounds = Bounds::closed(0.0, 1e3, "m");
/// Sampling tolerances of scene edge checks (m).
pub const TOLERANCE: Bounds = Bounds::closed(1e-6, 1e3, "m");

/// Largest URDF file (bytes) the loader reads.
pub const URDF_MAX_BYTES: usize = 32 << 20;
/// Deepest element nesting of a URDF (a URDF needs about 5 levels).
pub const XML_MAX_DEPTH: usize = 256;
/// Most XML nodes (elements, text, attributes' owners) of a URDF.
pub const XML_MAX_NODES: u32 = 2_000_000;
/// Largest TOML input file (bytes): robot, scene, experiment and family files.
pub const TOML_MAX_BYTES: usize = 16 << 20;
/// Most points of one convex hull shape.
pub const HULL_MAX_POINTS: usize = 100_000;
/// Longest name (robot, joint, link, obstacle), in characters.
pub const NAME_MAX_CHARS: usize = 256;

/// `Ok(())` when `name` is a printable name: not empty, at most [`NAME_MAX_CHARS`]
/// characters, and free of control characters (a name is printed to terminals and written to
/// CSV and JSON files). Otherwise the reason.
pub fn check_name(name: &str) -> Result<(), String> {
    if name.is_empty() {
        return Err("must not be empty".into());
    }
    if name.chars().count() > NAME_MAX_CHARS {
        return Err(format!("longer than {NAME_MAX_CHARS} characters"));
    }
    if let Some(c) = name.chars().find(|c| c.is_control()) {
        return Err(format!("{:?} contains the control character {:?}", name, c));
    }
    Ok(())
}

/// `Ok(())` when free text (a description) has no control characters other than new lines and
/// tabs. Otherwise the reason.
pub fn check_text(text: &str) -> Result<(), String> {
    match text.chars().find(|c| c.is_control() && *c != '\n' && *c != '\t' && *c != '\r') {
        Some(c) => Err(format!("contains the control character {c:?}")),
        None => Ok(()),
    }
}

/// Read a text file of at most `max` bytes (checked before reading), naming the file in errors.
pub fn read_bounded(path: &std::path::Path, max: usize) -> Result<String, crate::files::FileError> {
    let file = path.display().to_string();
    if let Ok(m) = std::fs::metadata(path) {
        if m.len() > max as u64 {
            return Err(crate::files::FileError::parse(
                file,
                format!("{} bytes is more than the {max} bytes a file of this kind may hold", m.len()),
            ));
        }
    }
    let text = crate::files::read_to_string(path)?;
    check_size(&text, &file, max)?;
    Ok(text)
}

/// Deepest nesting of arrays and inline tables in a TOML file (ours need 2).
pub const TOML_MAX_DEPTH: usize = 32;

/// `Err` naming `file` and the line when arrays or inline tables of the TOML `text` nest deeper
/// than [`TOML_MAX_DEPTH`]: a linear scan that skips strings and comments, run before the TOML
/// parser so that it never recurses deep enough to exhaust the stack.
pub fn check_toml_depth(text: &str, file: &str) -> Result<(), crate::files::FileError> {
    let b = text.as_bytes();
    let (mut i, mut depth, mut line) = (0usize, 0usize, 1usize);
    while i < b.len() {
        match b[i] {
            b'\n' => line += 1,
            b'#' => {
                while i + 1 < b.len() && b[i + 1] != b'\n' {
                    i += 1;
                }
            }
            q @ (b'"' | b'\'') => {
                if b[i..].starts_with(&[q, q, q]) {
                    i += 3;
                    while i < b.len() && !b[i..].starts_with(&[q, q, q]) {
                        if b[i] == b'\n' {
                            line += 1;
                        }
                        if q == b'"' && b[i] == b'\\' {
                            i += 1;
                        }
                        i += 1;
                    }
                    i += 2;
                } else {
                    i += 1;
                    while i < b.len() && b[i] != q && b[i] != b'\n' {
                        if q == b'"' && b[i] == b'\\' {
                            i += 1;
                        }
                        i += 1;
                    }
                    if i < b.len() && b[i] == b'\n' {
                        line += 1;
                    }
                }
            }
            b'[' | b'{' => {
                depth += 1;
                if depth > TOML_MAX_DEPTH {
                    return Err(crate::files::FileError::parse(
                        file,
                        format!("arrays or tables nested deeper than {TOML_MAX_DEPTH} levels (line {line})"),
                    ));
                }
            }
            b']' | b'}' => depth = depth.saturating_sub(1),
            _ => {}
        }
        i += 1;
    }
    Ok(())
}

/// `Err` naming `file` when `text` is longer than `max` bytes.
pub fn check_size(text: &str, file: &str, max: usize) -> Result<(), crate::files::FileError> {
    if text.len() > max {
        return Err(crate::files::FileError::parse(
            file,
            format!("{} bytes is more than the {max} bytes a file of this kind may hold", text.len()),
        ));
    }
    Ok(())
}

/// The checks every TOML loader runs before parsing: at most [`TOML_MAX_BYTES`] bytes and at
/// most [`TOML_MAX_DEPTH`] levels of nesting.
pub fn check_toml(text: &str, file: &str) -> Result<(), crate::files::FileError> {
    check_size(text, file, TOML_MAX_BYTES)?;
    check_toml_depth(text, file)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounds_reject_non_finite_and_out_of_range_values() {
        assert_eq!(LENGTH.check(0.5), Ok(0.5));
        assert!(LENGTH.check(1e300).unwrap_err().contains("[-1000, 1000] m"));
        assert!(LENGTH.check(f64::NAN).unwrap_err().contains("not finite"));
        assert!(VELOCITY.check(0.0).unwrap_err().contains("must be > 0"));
        assert!(VELOCITY.check(-0.0).is_err());
        assert!(FRICTION.check(-1.0).unwrap_err().contains(">= 0"));
        assert!(ANGLE.check(f64::INFINITY).is_err());
        assert!(SIZE.check(1e-300).is_err());
        assert!(ANGLE.check(std::f64::consts::PI / 1e308).unwrap_err().contains("write 0"));
        assert_eq!(ANGLE.check(-1.2246467991473532e-16), Ok(-1.2246467991473532e-16));
        assert_eq!(LENGTH.check(-0.0), Ok(-0.0));
    }

    #[test]
    fn toml_nesting_is_bounded_and_strings_do_not_count() {
        assert!(check_toml_depth("a = [[1, 2], [3]]\n[[joints]]\nb = \"[[[[[[\"\n", "t").is_ok());
        let deep = format!("a = {}{}\n", "[".repeat(100_000), "]".repeat(100_000));
        let e = check_toml_depth(&deep, "t.toml").unwrap_err().to_string();
        assert!(e.contains("t.toml") && e.contains("line 1"), "{e}");
        let s = format!("a = '''{}'''\n# {}\n", "[".repeat(100), "{".repeat(100));
        assert!(check_toml_depth(&s, "t").is_ok());
    }

    #[test]
    fn names_refuse_control_characters() {
        assert!(check_name("j1").is_ok());
        assert!(check_name("evil\u{1b}[31m").unwrap_err().contains("control"));
        assert!(check_name("").is_err());
        assert!(check_text("two\nlines").is_ok());
        assert!(check_text("bell\u{7}").is_err());
    }
}
