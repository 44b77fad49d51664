//! Experiment files: a named list of jobs, each one `cuspidal` command line.
//!
//! ```toml
//! name = "paper"                      # results go to results/<name>/
//! description = "free text"
//!
//! [vars]                              # optional text substitutions, used as {name} in commands
//! za = "1.2,0.3,0.5"
//!
//! [[jobs]]
//! name = "fig1a_orth3r_aspects"       # unique; the job's output directory results/<name>/<job>/
//! command = "aspects orth3r --domain torus --png {out}/aspects.png"
//! ```
//!
//! `{out}` is the job's output directory. Every command is parsed (by the CLI) before any job
//! runs, so a malformed file fails with nothing written.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use thiserror::Error;

/// Errors of experiment files.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum ExperimentError {
    /// Unreadable file, not the schema, or an invalid value (naming the field, e.g.
    /// `jobs[3].command`).
    #[error(transparent)]
    File(#[from] crate::files::FileError),
}

/// One job.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Job {
    /// Unique job name (letters, digits, `_`, `-`, `.`).
    pub name: String,
    /// The `cuspidal` command line, without the program name; `{out}` and `{vars}` expand.
    pub command: String,
    /// Exit code that counts as success (default 0). A job that demonstrates a negative answer
    /// (`infeasible`, `not_connected`, ... exit 1) sets `expect_exit = 1`; it then fails when
    /// the command exits 0 (or 2: bad input).
    #[serde(default)]
    pub expect_exit: i32,
}

/// An experiment file.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ExperimentConfig {
    /// Experiment name: results go to `results/<name>/`.
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// Text substitutions `{key}` in commands.
    #[serde(default)]
    pub vars: BTreeMap<String, String>,
    /// The jobs, run in order.
    pub jobs: Vec<Job>,
}

/// Names a job cannot take: the files `run` writes (or keeps) at the top of `results/<name>/`.
/// Compared case-insensitively (a case-insensitive file system would mix them up).
pub const RESERVED_JOB_NAMES: [&str; 3] = ["README.md", "summary.json", "timings.json"];

fn valid_name(s: &str) -> bool {
    !s.is_empty()
        && s.len() <= 128
        && s.chars().all(|c| c.is_ascii_alphanumeric() || "_-.".contains(c))
        && !s.starts_with('.')
}

impl ExperimentConfig {
    /// Read and validate an experiment file.
    pub fn load(path: &std::path::Path) -> Result<ExperimentConfig, ExperimentError> {
        let file = path.display().to_string();
        let text = crate::robot::limits::read_bounded(path, crate::robot::limits::TOML_MAX_BYTES)?;
        Self::parse(&text, &file)
    }

    /// Parse and validate experiment TOML text.
    pub fn parse(text: &str, file: &str) -> Result<ExperimentConfig, ExperimentError> {
        crate::robot::limits::check_toml(text, file)?;
        let c: ExperimentConfig =
            toml::from_str(text).map_err(|e| crate::files::FileError::parse(file, e.to_string()))?;
        let invalid = |field: String, reason: String| {
            ExperimentError::from(crate::files::FileError::invalid(file, field, reason))
        };
        if !valid_name(&c.name) {
            return Err(invalid("name".into(), format!("`{}`: use letters, digits, _ - . only", c.name)));
        }
        crate::robot::limits::check_text(&c.description).map_err(|r| invalid("description".into(), r))?;
        for (k, v) in &c.vars {
            if let Some(ch) = k.chars().chain(v.chars()).find(|ch| ch.is_control()) {
                return Err(invalid(
                    format!("vars.{}", k.escape_debug()),
                    format!("contains the control character {ch:?}"),
                ));
            }
        }
        if c.jobs.is_empty() {
            return Err(invalid("jobs".into(), "no jobs".into()));
        }
        let mut seen = std::collections::HashSet::new();
        for (k, j) in c.jobs.iter().enumerate() {
            if !valid_name(&j.name) {
                return Err(invalid(
                    format!("jobs[{k}].name"),
                    format!("`{}`: use letters, digits, _ - . only", j.name),
                ));
            }
            if RESERVED_JOB_NAMES.iter().any(|r| r.eq_ignore_ascii_case(&j.name)) {
                return Err(invalid(
                    format!("jobs[{k}].name"),
                    format!(
                        "`{}` is reserved (results/<name>/ holds {})",
                        j.name,
                        RESERVED_JOB_NAMES.join(", ")
                    ),
                ));
            }
            if !(0..=255).contains(&j.expect_exit) {
                return Err(invalid(
                    format!("jobs[{k}].expect_exit"),
                    format!("must be an exit code in 0..=255, got {}", j.expect_exit),
                ));
            }
            if let Some(ch) = j.command.chars().find(|ch| ch.is_control() && !ch.is_whitespace()) {
                return Err(invalid(
                    format!("jobs[{k}].command"),
                    format!("contains the control character {ch:?}"),
                ));
            }
            if !seen.insert(j.name.clone()) {
                return Err(invalid(format!("jobs[{k}].name"), format!("`{}` is used twice", j.name)));
            }
            let words = c.expand(j, "OUT").map_err(|r| invalid(format!("jobs[{k}].command"), r))?;
            if words.is_empty() {
                return Err(invalid(format!("jobs[{k}].command"), "empty command".into()));
            }
            if matches!(words[0].as_str(), "run") {
                return Err(invalid(
                    format!("jobs[{k}].command"),
                    "an experiment cannot run experiments".into(),
                ));
            }
        }
        Ok(c)
    }

    /// The argument list of job `job` when the jobs' directories are under `root`: `{out}` is
    /// `root/<job name>`, `{job:NAME}` is `root/NAME` (an earlier job's directory, to read its
    /// outputs), and every `{key}` of `[vars]` is substituted. Words are split at white space.
    pub fn expand(&self, job: &Job, root: &str) -> Result<Vec<String>, String> {
        let dir = |name: &str| format!("{}/{name}", root.trim_end_matches('/'));
        let mut s = job.command.replace("{out}", &dir(&job.name));
        for (k, v) in &self.vars {
            s = s.replace(&format!("{{{k}}}"), v);
        }
        let mut out = String::with_capacity(s.len());
        let mut rest = s.as_str();
        while let Some(i) = rest.find('{') {
            out.push_str(&rest[..i]);
            let tail = &rest[i..];
            let Some(end) = tail.find('}') else {
                return Err(format!("unclosed placeholder `{tail}`"));
            };
            let ph = &tail[1..end];
            match ph.strip_prefix("job:") {
                Some(name) => {
                    let pos = self.jobs.iter().position(|j| j.name == name);
                    let me = self.jobs.iter().position(|j| std::ptr::eq(j, job) || j.name == job.name);
                    match (pos, me) {
                        (Some(p), Some(m)) if p < m => out.push_str(&dir(name)),
                        (Some(_), _) => {
                            return Err(format!(
                                "`{{job:{name}}}`: job `{name}` does not run before this one"
                            ))
                        }
                        (None, _) => return Err(format!("`{{job:{name}}}`: no job named `{name}`")),
                    }
                }
                None => return Err(format!("unknown placeholder `{{{ph}}}` (define it under [vars])")),
            }
            rest = &tail[end + 1..];
        }
        out.push_str(rest);
        Ok(out.split_whitespace().map(str::to_string).collect())
    }

    /// The jobs selected by `only` (comma-separated job names; each must name a job), or every
    /// job without a filter. An unknown name is an error listing the job names.
    pub fn select(&self, only: Option<&str>) -> Result<Vec<usize>, String> {
        let Some(only) = only else { return Ok((0..self.jobs.len()).collect()) };
        let mut pick = Vec::new();
        for name in only.split(',').map(str::trim).filter(|n| !n.is_empty()) {
            match self.jobs.iter().position(|j| j.name == name) {
                Some(k) if !pick.contains(&k) => pick.push(k),
                Some(_) => {}
                None => {
                    let names: Vec<&str> = self.jobs.iter().map(|j| j.name.as_str()).collect();
                    return Err(format!("--only: no job named `{name}` (jobs: {})", names.join(", ")));
                }
            }
        }
        if pick.is_empty() {
            return Err("--only: no job names given".into());
        }
        pick.sort_unstable();
        Ok(pick)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_expands() {
        let c = ExperimentConfig::parse(
            "name = \"t\"\n[vars]\nq = \"0.1,-0.2,0.3\"\n[[jobs]]\nname = \"a\"\ncommand = \"fk orth3r --q {q} --json\"\n",
            "t.toml",
        )
        .unwrap();
        assert_eq!(c.expand(&c.jobs[0], "x").unwrap(), vec!["fk", "orth3r", "--q", "0.1,-0.2,0.3", "--json"]);
        let c = ExperimentConfig::parse(
            "name = \"t\"\n[[jobs]]\nname = \"a\"\ncommand = \"fk orth3r --q 0,0,0 --png {out}/a.png\"\n\
             [[jobs]]\nname = \"b\"\ncommand = \"draw {job:a}/x.csv --png {out}/b.png\"\n",
            "t.toml",
        )
        .unwrap();
        assert_eq!(c.expand(&c.jobs[0], "r/").unwrap()[5], "r/a/a.png");
        assert_eq!(c.expand(&c.jobs[1], "r").unwrap()[1..], ["r/a/x.csv", "--png", "r/b/b.png"]);
        assert_eq!(c.select(Some("b")).unwrap(), [1]);
        assert!(c.select(Some("nomatch")).unwrap_err().contains("jobs: a, b"));
    }

    #[test]
    fn malformed_files_name_the_field() {
        let cases = [
            ("name = \"t\"\n", "jobs"),
            ("name = \"t\"\njobs = []\n", "jobs"),
            ("name = \"a b\"\n[[jobs]]\nname = \"a\"\ncommand = \"fk\"\n", "name"),
            ("name = \"t\"\n[[jobs]]\nname = \"a\"\ncommand = \"fk\"\n[[jobs]]\nname = \"a\"\ncommand = \"fk\"\n", "jobs[1].name"),
            ("name = \"t\"\n[[jobs]]\nname = \"a\"\ncommand = \"fk {nope}\"\n", "jobs[0].command"),
            ("name = \"t\"\n[[jobs]]\nname = \"a\"\ncommand = \"fk\"\ncolour = 1\n", "colour"),
            ("name = \"t\"\n[[jobs]]\nname = \"a\"\ncommand = \"run x.toml\"\n", "jobs[0].command"),
            ("name = \"t\"\n[[jobs]]\nname = \"README.md\"\ncommand = \"fk\"\n", "reserved"),
            ("name = \"t\"\n[[jobs]]\nname = \"Summary.JSON\"\ncommand = \"fk\"\n", "reserved"),
            ("name = \"t\"\n[[jobs]]\nname = \"a\"\ncommand = \"fk {job:b}\"\n[[jobs]]\nname = \"b\"\ncommand = \"fk\"\n", "does not run before"),
            ("name = \"t\"\n[[jobs]]\nname = \"a\"\ncommand = \"fk {job:zz}\"\n", "no job named"),
            ("name = \"t\"\n[[jobs]]\nname = \"a\"\ncommand = \"fk\"\nexpect_exit = 300\n", "jobs[0].expect_exit"),
            ("name = \"t\"\n[[jobs]]\nname = \"a\"\ncommand = \"fk \\u001b[2J\"\n", "jobs[0].command"),
            ("name = \"t\"\ndescription = \"x\\u0007\"\n[[jobs]]\nname = \"a\"\ncommand = \"fk\"\n", "description"),
        ];
        for (text, word) in cases {
            let e = ExperimentConfig::parse(text, "t.toml").unwrap_err().to_string();
            assert!(e.contains(word) && e.contains("t.toml"), "`{e}` lacks `{word}`");
        }
    }
}
