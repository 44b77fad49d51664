//! Robot families for sweeps: a base robot file and DH parameter ranges (a grid) or an explicit
//! list of parameter sets.
//!
//! ```toml
//! name = "orth3r_d3_d4"
//! base = "orth3r"            # bundled name or path (relative paths: relative to this file)
//!
//! [[grid]]                    # Cartesian product, first entry varies slowest
//! param = "a2"                # a<i>, d<i>, alpha<i>, offset<i> (1-based joint index,
//! from = 0.0                  # standard-DH rows of the base file)
//! to = 3.0
//! steps = 31
//!
//! [[grid]]
//! param = "a3"
//! from = 0.0
//! to = 3.0
//! steps = 31
//!
//! # or instead of [[grid]]:
//! # [[robots]]
//! # a2 = 1.0
//! # a3 = 2.0
//! ```
//!
//! Validation on load: `from`, `to` and listed values are finite and within the ranges of
//! [`crate::robot::limits`] (lengths `[-1e3, 1e3]` m for `a<i>`, `d<i>`; angles `[-1e3, 1e3]` rad
//! for `alpha<i>`, `offset<i>`), each error naming its field (`grid[1].to`, `robots[3].a2`); the
//! number of members (the product of `steps`, computed with checked arithmetic) is at most
//! [`MAX_FAMILY_SIZE`]. Each member is then built by the same validation as a robot file, so a
//! member that is not a valid robot is an error row of the sweep, never a panic.

use crate::robot::file::RobotFile;
use crate::robot::limits;
use crate::robot::{self, Convention, Robot};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use thiserror::Error;

/// Errors of family files.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum FamilyError {
    /// Unreadable file, not the schema, or an invalid value (naming the field).
    #[error(transparent)]
    File(#[from] crate::files::FileError),
    /// The base robot failed to load.
    #[error("{file}: base robot: {cause}")]
    Base {
        /// File.
        file: String,
        /// Cause.
        cause: robot::RobotError,
    },
}

/// Most members a family may have (a grid's product of `steps`, or the `[[robots]]` list).
/// Members are held in memory (about 60 bytes each at two parameters), so this bounds a
/// family at roughly 0.6 GB.
pub const MAX_FAMILY_SIZE: usize = 10_000_000;

/// The admissible values of a swept parameter: lengths for `a<i>`, `d<i>`, angles for
/// `alpha<i>`, `offset<i>` (see [`crate::robot::limits`]).
fn param_bounds(key: &str) -> limits::Bounds {
    match key {
        "a" | "d" => limits::LENGTH,
        _ => limits::ANGLE,
    }
}

/// One swept parameter range.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Range {
    /// Parameter name: `a<i>`, `d<i>`, `alpha<i>` or `offset<i>` (1-based joint).
    pub param: String,
    /// First value (m or rad).
    pub from: f64,
    /// Last value, included (m or rad).
    pub to: f64,
    /// Number of values (>= 1; 1 means `from` only). The product over the ranges is at most
    /// [`MAX_FAMILY_SIZE`].
    pub steps: usize,
}

/// A family file.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct FamilyFile {
    /// Family name (used in outputs).
    pub name: String,
    /// Base robot: bundled name or path.
    pub base: String,
    /// Grid ranges (Cartesian product).
    #[serde(default)]
    pub grid: Vec<Range>,
    /// Explicit parameter sets.
    #[serde(default)]
    pub robots: Vec<BTreeMap<String, f64>>,
}

/// A parsed family: the base file and the list of parameter sets.
#[derive(Clone, Debug)]
pub struct Family {
    /// Family name.
    pub name: String,
    /// Where it was read from.
    pub source: String,
    /// The base robot's raw file (kept to rebuild members with changed DH rows).
    base: RobotFile,
    /// Parameter names, in column order.
    pub params: Vec<String>,
    /// One value vector per member, in `params` order.
    pub members: Vec<Vec<f64>>,
}

fn parse_param(name: &str, n: usize) -> Option<(usize, &'static str)> {
    for key in ["alpha", "offset", "a", "d"] {
        if let Some(idx) = name.strip_prefix(key) {
            if let Ok(i) = idx.parse::<usize>() {
                if i >= 1 && i <= n {
                    return Some((i - 1, key));
                }
            }
        }
    }
    None
}

impl Family {
    /// Read a family file.
    pub fn load(path: &std::path::Path) -> Result<Family, FamilyError> {
        let file = path.display().to_string();
        let text = limits::read_bounded(path, limits::TOML_MAX_BYTES)?;
        let dir = path.parent().unwrap_or(std::path::Path::new("."));
        Family::parse(&text, &file, dir)
    }

    /// Parse family TOML text; relative base paths resolve against `dir`.
    pub fn parse(text: &str, file: &str, dir: &std::path::Path) -> Result<Family, FamilyError> {
        limits::check_toml(text, file)?;
        let ff: FamilyFile =
            toml::from_str(text).map_err(|e| crate::files::FileError::parse(file, e.to_string()))?;
        let invalid = |field: &str, reason: String| {
            FamilyError::from(crate::files::FileError::invalid(file, field, reason))
        };
        // The base as a raw robot file.
        let (base_text, base_name) = if let Some((_, t)) = robot::BUNDLED.iter().find(|(n, _)| *n == ff.base)
        {
            (t.to_string(), format!("bundled:{}", ff.base))
        } else {
            let p = dir.join(&ff.base);
            let t = std::fs::read_to_string(&p)
                .map_err(|e| invalid("base", format!("`{}`: {e}", p.display())))?;
            (t, p.display().to_string())
        };
        let base = RobotFile::parse(&base_text, &base_name)
            .map_err(|cause| FamilyError::Base { file: file.into(), cause })?;
        base.build(&base_name).map_err(|cause| FamilyError::Base { file: file.into(), cause })?;
        if base.convention != Convention::Dh {
            return Err(invalid("base", "sweeps need a standard-DH base file".into()));
        }
        let n = base.joints.len();
        // The name becomes a file name (results/sweeps/<name>.csv) and a CSV comment token.
        if ff.name.is_empty()
            || ff.name == "."
            || ff.name == ".."
            || !ff.name.chars().all(|c| c.is_ascii_alphanumeric() || "_-.".contains(c))
        {
            return Err(invalid(
                "name",
                format!(
                    "`{}`: use letters, digits, `_`, `-` and `.` only (it names the output file)",
                    ff.name
                ),
            ));
        }
        if ff.grid.is_empty() == ff.robots.is_empty() {
            return Err(invalid(
                "grid",
                "give either [[grid]] ranges or [[robots]] entries (exactly one of them)".into(),
            ));
        }
        let (params, members) = if !ff.grid.is_empty() {
            let mut params = Vec::new();
            for (k, r) in ff.grid.iter().enumerate() {
                let field = format!("grid[{k}].param");
                let Some((_, key)) = parse_param(&r.param, n) else {
                    return Err(invalid(
                        &field,
                        format!("`{}` is not a<i>, d<i>, alpha<i> or offset<i> with 1 <= i <= {n}", r.param),
                    ));
                };
                if params.contains(&r.param) {
                    return Err(invalid(&field, format!("`{}` appears twice", r.param)));
                }
                if r.steps == 0 {
                    return Err(invalid(&format!("grid[{k}].steps"), "must be >= 1".into()));
                }
                for (end, x) in [("from", r.from), ("to", r.to)] {
                    param_bounds(key)
                        .check(x)
                        .map_err(|reason| invalid(&format!("grid[{k}].{end}"), reason))?;
                }
                params.push(r.param.clone());
            }
            // Checked: a product that overflows (or exceeds the maximum) is an error, never a
            // wrapped-around small family.
            let mut total: usize = 1;
            for (k, r) in ff.grid.iter().enumerate() {
                total = match total.checked_mul(r.steps) {
                    Some(t) if t <= MAX_FAMILY_SIZE => t,
                    _ => {
                        return Err(invalid(
                            &format!("grid[{k}].steps"),
                            format!(
                            "the grid has more than {MAX_FAMILY_SIZE} members (the most a family may have; \
                                 members are held in memory, about {:.0} MB for this grid): {}; \
                                 split it into several family files or use fewer steps",
                            ff.grid.iter().map(|r| r.steps as f64).product::<f64>()
                                * (24.0 + 8.0 * ff.grid.len() as f64)
                                / 1e6,
                            ff.grid.iter().map(|r| r.steps.to_string()).collect::<Vec<_>>().join(" x ")
                        ),
                        ))
                    }
                };
            }
            let mut members = Vec::with_capacity(total);
            for idx in 0..total {
                let mut rem = idx;
                let mut v = vec![0.0; ff.grid.len()];
                for (k, r) in ff.grid.iter().enumerate().rev() {
                    let i = rem % r.steps;
                    rem /= r.steps;
                    v[k] = if r.steps == 1 {
                        r.from
                    } else {
                        r.from + (r.to - r.from) * i as f64 / (r.steps - 1) as f64
                    };
                }
                members.push(v);
            }
            (params, members)
        } else {
            if ff.robots.len() > MAX_FAMILY_SIZE {
                return Err(invalid(
                    "robots",
                    format!(
                        "{} robots is more than the {MAX_FAMILY_SIZE} a family may have",
                        ff.robots.len()
                    ),
                ));
            }
            let params: Vec<String> = ff.robots[0].keys().cloned().collect();
            for p in &params {
                if parse_param(p, n).is_none() {
                    return Err(invalid(
                        "robots[0]",
                        format!("`{p}` is not a<i>, d<i>, alpha<i> or offset<i>"),
                    ));
                }
            }
            let mut members = Vec::new();
            for (k, m) in ff.robots.iter().enumerate() {
                let keys: Vec<String> = m.keys().cloned().collect();
                if keys != params {
                    return Err(invalid(
                        &format!("robots[{k}]"),
                        format!("has keys {keys:?}, expected {params:?} like robots[0]"),
                    ));
                }
                let mut v = Vec::with_capacity(params.len());
                for p in &params {
                    // Non-finite values are refused here; finite ones outside the physical
                    // range make that member an error row of the sweep (see `robot`).
                    if !m[p].is_finite() {
                        return Err(invalid(&format!("robots[{k}].{p}"), format!("{} is not finite", m[p])));
                    }
                    v.push(m[p]);
                }
                members.push(v);
            }
            (params, members)
        };
        Ok(Family { name: ff.name, source: file.into(), base, params, members })
    }

    /// Number of members.
    pub fn len(&self) -> usize {
        self.members.len()
    }

    /// Whether the family is empty.
    pub fn is_empty(&self) -> bool {
        self.members.is_empty()
    }

    /// The base robot, unchanged (for settings that depend only on the robot's structure:
    /// joint count, joint types; every member shares them).
    pub fn base_robot(&self) -> Result<Robot, robot::RobotError> {
        self.base.build(&self.source)
    }

    /// Build member `idx` as a robot (its name is `family#idx`).
    pub fn robot(&self, idx: usize) -> Result<Robot, robot::RobotError> {
        let mut f = self.base.clone();
        let n = f.joints.len();
        for (p, &v) in self.params.iter().zip(&self.members[idx]) {
            let (j, key) = parse_param(p, n).expect("validated on load");
            // The same range check as the robot file's own field, named after the parameter.
            param_bounds(key).check(v).map_err(|r| {
                robot::RobotError::from(crate::files::FileError::invalid_at(
                    &self.source,
                    format!("member {idx}: "),
                    p,
                    r,
                ))
            })?;
            let num = robot::file::Num::Value(v);
            match key {
                "a" => f.joints[j].a = num,
                "d" => f.joints[j].d = num,
                "alpha" => f.joints[j].alpha = num,
                _ => f.joints[j].offset = Some(num),
            }
        }
        f.name = format!("{}#{idx}", self.name);
        f.build(&format!("{}#{idx}", self.source))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_enumerates_in_row_major_order() {
        let text = r#"
name = "t"
base = "orth3r"
[[grid]]
param = "a2"
from = 0.0
to = 1.0
steps = 3
[[grid]]
param = "a3"
from = 2.0
to = 3.0
steps = 2
"#;
        let f = Family::parse(text, "t.toml", std::path::Path::new(".")).unwrap();
        assert_eq!(f.len(), 6);
        assert_eq!(f.members[0], vec![0.0, 2.0]);
        assert_eq!(f.members[1], vec![0.0, 3.0]);
        assert_eq!(f.members[5], vec![1.0, 3.0]);
        let r = f.robot(5).unwrap();
        let (_, rows) = r.dh.as_ref().unwrap();
        assert_eq!(rows[1].a, 1.0);
        assert_eq!(rows[2].a, 3.0);
    }

    #[test]
    fn bad_family_files_name_the_field() {
        let cases = [
            ("name = \"t\"\nbase = \"orth3r\"\n[[grid]]\nparam = \"b2\"\nfrom = 0.0\nto = 1.0\nsteps = 2\n", "grid[0].param"),
            ("name = \"t\"\nbase = \"orth3r\"\n[[grid]]\nparam = \"a2\"\nfrom = 0.0\nto = 1.0\nsteps = 0\n", "steps"),
            ("name = \"t\"\nbase = \"orth3r\"\n", "grid"),
            ("name = \"t\"\nbase = \"nope\"\n[[robots]]\na2 = 1.0\n", "base"),
            ("name = \"t\"\nbase = \"orth3r\"\nextra = 1\n[[robots]]\na2 = 1.0\n", "extra"),
            ("name = \"t\"\nbase = \"orth3r\"\n[[robots]]\na2 = 1.0\n[[robots]]\na3 = 1.0\n", "robots[1]"),
            // The name becomes the default output file name: no path separators.
            ("name = \"../x\"\nbase = \"orth3r\"\n[[robots]]\na2 = 1.0\n", "field `name`"),
        ];
        for (text, word) in cases {
            let e = Family::parse(text, "t.toml", std::path::Path::new(".")).unwrap_err().to_string();
            assert!(e.contains(word) && e.contains("t.toml"), "`{e}` lacks `{word}`");
        }
    }

    fn grid2(steps1: &str, steps2: &str) -> String {
        format!(
            "name = \"t\"\nbase = \"orth3r\"\n[[grid]]\nparam = \"a2\"\nfrom = 0.1\nto = 1.0\nsteps = {steps1}\n\
             [[grid]]\nparam = \"a3\"\nfrom = 0.1\nto = 1.0\nsteps = {steps2}\n"
        )
    }

    /// 15.11: the grid size is computed with checked arithmetic and capped: two ranges of 2^32
    /// steps panicked (overflow to 0), `9223372036854775811` x 2 wrapped around to 6 members.
    #[test]
    fn grid_size_overflow_is_an_error_not_a_panic_or_a_wrap() {
        for (a, b) in [("4294967296", "4294967296"), ("9223372036854775807", "2"), ("10001", "1000")] {
            let r =
                std::panic::catch_unwind(|| Family::parse(&grid2(a, b), "t.toml", std::path::Path::new(".")));
            let e = r.expect("no panic").expect_err("refused").to_string();
            assert!(e.contains("steps") && e.contains(&MAX_FAMILY_SIZE.to_string()), "{a} x {b}: {e}");
        }
        // Beyond i64 the TOML parser refuses the integer itself, naming the key.
        let e = Family::parse(&grid2("9223372036854775811", "2"), "t.toml", std::path::Path::new("."))
            .unwrap_err()
            .to_string();
        assert!(e.contains("steps"), "{e}");
        assert_eq!(
            Family::parse(&grid2("100", "100"), "t.toml", std::path::Path::new(".")).unwrap().len(),
            10_000
        );
    }

    /// 15.10 and 15.18: range ends and listed values are finite and physically sensible, and
    /// the error names the end that is wrong (`to = inf` was blamed on `from`). A listed member
    /// outside the range is that member's error (a sweep's error row), naming the parameter.
    #[test]
    fn family_values_are_in_range_and_named() {
        let grid = |from: &str, to: &str| {
            format!("name = \"t\"\nbase = \"orth3r\"\n[[grid]]\nparam = \"a2\"\nfrom = {from}\nto = {to}\nsteps = 3\n")
        };
        let cases = [
            (grid("0.0", "inf"), "grid[0].to"),
            (grid("nan", "1.0"), "grid[0].from"),
            (grid("0.0", "1e200"), "grid[0].to"),
            ("name = \"t\"\nbase = \"orth3r\"\n[[robots]]\na2 = nan\n".to_string(), "robots[0].a2"),
        ];
        for (text, field) in cases {
            let e = Family::parse(&text, "t.toml", std::path::Path::new(".")).unwrap_err().to_string();
            assert!(e.contains(&format!("`{field}`")), "{field}: {e}");
        }
        // Finite values outside the range: the family loads, the member is an error naming
        // the parameter (a sweep writes it as an error row), its neighbours build.
        let text = "name = \"t\"\nbase = \"orth3r\"\n[[robots]]\nalpha2 = 1.0\n[[robots]]\nalpha2 = -1e300\n";
        let f = Family::parse(text, "t.toml", std::path::Path::new(".")).unwrap();
        assert!(f.robot(0).is_ok());
        let e = f.robot(1).unwrap_err().to_string();
        assert!(e.contains("member 1: field `alpha2`") && e.contains("[-1000, 1000] rad"), "{e}");
    }
}
