//! Resumable, shardable sweeps over a robot [`Family`], writing one CSV row per robot.
//!
//! The CSV starts with a comment line `# family=<name> members=<N> shard=<i>/<n>` (then
//! ` settings=<fingerprint>` when written by [`run_sweep_tagged`]; `--resume` needs the whole
//! line to match) and a header
//! `index,<params...>,<result columns...>`. Rows are appended (and flushed) as robots finish, in
//! completion order; `--resume` reads the rows already present and skips those indices, so an
//! interrupted sweep resumes without repeating work (a torn last line is discarded, and rows of
//! robots that failed, `error: ...` in the first result column, are computed again). A shard
//! `i/n` (0-based) takes the members with `index % n == i`. [`merge`] joins shard files,
//! checking that every index appears exactly once and that the columns agree.

use super::family::Family;
use super::robot_scan::ScanReport;
use crate::robot::Robot;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;
use std::sync::Mutex;
use thiserror::Error;

/// Errors of sweeps and merges.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum SweepError {
    /// I/O on the output file.
    #[error("{file}: {cause}")]
    Io {
        /// File.
        file: String,
        /// Cause (named `cause`, not `source`: the message holds it, `{:#}` would repeat it).
        cause: std::io::Error,
    },
    /// Writing the output file failed.
    #[error(transparent)]
    File(#[from] crate::files::FileError),
    /// An existing or input CSV does not match this sweep.
    #[error("{file}: {reason}")]
    Mismatch {
        /// File.
        file: String,
        /// What differs.
        reason: String,
    },
    /// Another sweep holds the output's lock.
    #[error("{0}: another sweep is writing this file (wait for it to finish, or choose another --out)")]
    Locked(String),
    /// Bad shard specification.
    #[error("shard `{0}`: expected i/n with 0 <= i < n")]
    Shard(String),
}

/// A deterministic slice of a sweep: members with `index % count == index_of_shard`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// This shard (0-based, as scheduler array indices).
    pub index: usize,
    /// Number of shards.
    pub count: usize,
}

impl Shard {
    /// The whole sweep.
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// Parse `i/n`.
    pub fn parse(s: &str) -> Result<Shard, SweepError> {
        let (a, b) = s.split_once('/').ok_or_else(|| SweepError::Shard(s.into()))?;
        let index: usize = a.trim().parse().map_err(|_| SweepError::Shard(s.into()))?;
        let count: usize = b.trim().parse().map_err(|_| SweepError::Shard(s.into()))?;
        if count == 0 || index >= count {
            return Err(SweepError::Shard(s.into()));
        }
        Ok(Shard { index, count })
    }

    /// Whether member `idx` belongs to this shard.
    pub fn contains(&self, idx: usize) -> bool {
        idx % self.count == self.index
    }
}

/// Result columns of one robot: `(column name, value)` in a fixed order.
pub type Row = Vec<(String, String)>;

fn io(file: &Path) -> impl Fn(std::io::Error) -> SweepError + '_ {
    move |cause| SweepError::Io { file: file.display().to_string(), cause }
}

/// Whether a row of an existing output is kept on `--resume`: complete (as many columns as the
/// header, a numeric index) and not a failure (first result column `error: ...`, retried).
fn reusable(line: &str, ncols: usize, first_result: usize) -> bool {
    let cols: Vec<&str> = line.split(',').collect();
    cols.len() == ncols
        && cols[0].parse::<usize>().is_ok()
        && !cols.get(first_result).is_some_and(|c| c.starts_with("error:"))
}

/// The complete lines of a CSV text (each ended by a newline) and the torn tail after the last
/// newline (`""` when the text ends with one). A line without its newline was being written
/// when the writer stopped: its last value may be cut anywhere, so it is never read as a row.
fn complete_lines(text: &str) -> (Vec<&str>, &str) {
    let cut = text.rfind('\n').map_or(0, |k| k + 1);
    (text[..cut].lines().collect(), &text[cut..])
}

/// Rows of a sweep CSV keyed by index; an index that appears twice with identical rows is kept
/// once, with different rows it is an error naming both lines (1-based line numbers).
fn rows_by_index<'a>(
    file: &Path,
    lines: impl Iterator<Item = (usize, &'a str)>,
) -> Result<(BTreeMap<usize, (usize, &'a str)>, bool), SweepError> {
    let mut rows: BTreeMap<usize, (usize, &'a str)> = BTreeMap::new();
    let mut duplicates = false;
    for (no, l) in lines {
        let first_col = l.split(',').next().unwrap_or("");
        let idx: usize = first_col.parse().map_err(|_| SweepError::Mismatch {
            file: file.display().to_string(),
            reason: format!("line {no}: bad index `{first_col}`"),
        })?;
        match rows.get(&idx) {
            Some(&(_, prev)) if prev == l => duplicates = true,
            Some(&(first, _)) => {
                return Err(SweepError::Mismatch {
                    file: file.display().to_string(),
                    reason: format!(
                        "index {idx} appears twice with different values (lines {first} and {no}); \
                         delete the wrong one"
                    ),
                })
            }
            None => {
                rows.insert(idx, (no, l));
            }
        }
    }
    Ok((rows, duplicates))
}

/// What `--resume` keeps of an existing output: the indices already computed, and the new
/// file text when it must be rewritten (a torn last line, failed rows or identical duplicate
/// rows to drop).
struct Existing {
    done: Vec<usize>,
    rewrite: Option<String>,
}

/// Read an existing sweep output for resuming, checking its comment line and header.
fn existing(path: &Path, comment: &str, header: &str, first_result: usize) -> Result<Existing, SweepError> {
    let text = std::fs::read_to_string(path).map_err(io(path))?;
    let (lines, tail) = complete_lines(&text);
    let mismatch = |reason: String| SweepError::Mismatch { file: path.display().to_string(), reason };
    let fresh = || Existing { done: Vec::new(), rewrite: Some(format!("{comment}\n{header}\n")) };
    // The comment names the family, its size, the shard and the settings: resuming another
    // family's, shard's or settings' file would mix their rows.
    match lines.first() {
        Some(&c) if c == comment => {}
        Some(&c) => {
            return Err(mismatch(format!(
                "cannot resume: its first line `{c}` differs from this sweep's `{comment}`"
            )))
        }
        // Killed while the first line was written: nothing else is there.
        None if comment.starts_with(tail) => return Ok(fresh()),
        None => {
            return Err(mismatch(format!(
                "cannot resume: its first line `{tail}` differs from this sweep's `{comment}`"
            )))
        }
    }
    match lines.get(1) {
        Some(&h) if h == header => {}
        Some(&h) => return Err(mismatch(format!("header `{h}` differs from this sweep's `{header}`"))),
        // Killed while the header was written.
        None if header.starts_with(tail) => return Ok(fresh()),
        None => return Err(mismatch(format!("header `{tail}` differs from this sweep's `{header}`"))),
    }
    let ncols = header.split(',').count();
    let body = lines.iter().enumerate().skip(2).map(|(k, l)| (k + 1, *l));
    let mut dropped = !tail.is_empty();
    let kept = body.filter(|(_, l)| {
        let ok = reusable(l, ncols, first_result);
        dropped |= !ok; // a failed robot or a malformed line: dropped and recomputed
        ok
    });
    let (rows, duplicates) = rows_by_index(path, kept)?;
    let done = rows.keys().copied().collect();
    let rewrite = (dropped || duplicates).then(|| {
        let mut keep = format!("{comment}\n{header}\n");
        let mut ordered: Vec<&(usize, &str)> = rows.values().collect();
        ordered.sort_unstable(); // file order: completion order is kept
        for (_, l) in ordered {
            keep.push_str(l);
            keep.push('\n');
        }
        keep
    });
    Ok(Existing { done, rewrite })
}

/// An exclusive advisory lock on a sweep output, held while the sweep appends to it: a second
/// sweep (or `--resume`) on the same file fails at once instead of writing duplicate rows.
/// The lock file is `.<name>.lock` beside the output; it stays (empty) after the sweep.
fn lock_output(out: &Path) -> Result<std::fs::File, SweepError> {
    let name = out.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let lock = out.with_file_name(format!(".{name}.lock"));
    let f = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&lock)
        .map_err(io(&lock))?;
    match f.try_lock() {
        Ok(()) => Ok(f),
        Err(std::fs::TryLockError::WouldBlock) => Err(SweepError::Locked(out.display().to_string())),
        Err(std::fs::TryLockError::Error(e)) => Err(io(&lock)(e)),
    }
}

/// Test hook: with `CUSPIDAL_FAULT=sweep-mid-row`, the sweep writes the first half of its
/// second row, flushes it and aborts (a kill in the middle of a write), for the fault tests.
fn fault_mid_row(line: &str, written: usize) -> Option<&str> {
    (written == 1 && std::env::var("CUSPIDAL_FAULT").is_ok_and(|v| v == "sweep-mid-row"))
        .then(|| &line[..line.len() / 2])
}

/// Run `verdict` on every member of `family` in `shard`, appending rows to `out`.
///
/// `columns` names the result columns `verdict` returns (in order). With `resume`, rows
/// already in `out` are kept and skipped; without it, `out` is overwritten. `progress` is called
/// after each robot with (done, total). Returns the number of robots computed in this call.
pub fn run_sweep<F>(
    family: &Family,
    columns: &[&str],
    verdict: F,
    out: &Path,
    shard: Shard,
    resume: bool,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<usize, SweepError>
where
    F: Fn(&Robot) -> Row + Sync,
{
    run_sweep_tagged(family, columns, verdict, out, shard, resume, None, progress)
}

/// A stable 16-hex-digit fingerprint of a settings text (FNV-1a 64; the same on every build and
/// platform), for [`run_sweep_tagged`].
pub fn fingerprint(text: &str) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in text.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{h:016x}")
}

/// [`run_sweep`] with a settings fingerprint written into the comment line
/// (`settings=<id>`, e.g. [`fingerprint`] of the serialised scan settings): `--resume` then
/// refuses a file computed with other settings, and [`merge`] refuses shards that differ.
#[allow(clippy::too_many_arguments)]
pub fn run_sweep_tagged<F>(
    family: &Family,
    columns: &[&str],
    verdict: F,
    out: &Path,
    shard: Shard,
    resume: bool,
    settings: Option<&str>,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<usize, SweepError>
where
    F: Fn(&Robot) -> Row + Sync,
{
    let header = std::iter::once("index".to_string())
        .chain(family.params.iter().cloned())
        .chain(columns.iter().map(|c| c.to_string()))
        .collect::<Vec<_>>()
        .join(",");
    let mut comment =
        format!("# family={} members={} shard={}/{}", family.name, family.len(), shard.index, shard.count);
    if let Some(id) = settings {
        comment.push_str(&format!(" settings={id}"));
    }
    if let Some(p) = out.parent() {
        if !p.as_os_str().is_empty() {
            std::fs::create_dir_all(p).map_err(io(p))?;
        }
    }
    let _lock = lock_output(out)?;
    let mut done: Vec<usize> = Vec::new();
    if resume && out.exists() {
        let ex = existing(out, &comment, &header, 1 + family.params.len())?;
        done = ex.done;
        if let Some(text) = ex.rewrite {
            // Without the torn line, the failed rows and repeated rows (atomically).
            crate::files::write_atomic(out, text.as_bytes())?;
        }
    } else {
        std::fs::write(out, format!("{comment}\n{header}\n")).map_err(io(out))?;
    }
    done.sort_unstable();
    let todo: Vec<usize> =
        (0..family.len()).filter(|&i| shard.contains(i) && done.binary_search(&i).is_err()).collect();
    let total = todo.len();
    let file = std::fs::OpenOptions::new().append(true).open(out).map_err(io(out))?;
    let writer = Mutex::new((file, 0usize, None::<std::io::Error>));
    todo.par_iter().for_each(|&idx| {
        let params: Vec<String> = family.members[idx].iter().map(|v| format!("{v}")).collect();
        let row = match family.robot(idx) {
            Ok(r) => verdict(&r),
            Err(e) => columns
                .iter()
                .enumerate()
                .map(|(k, c)| {
                    (
                        c.to_string(),
                        if k == 0 {
                            format!("error: {}", e.to_string().replace(',', ";"))
                        } else {
                            String::new()
                        },
                    )
                })
                .collect(),
        };
        debug_assert_eq!(row.len(), columns.len());
        let values: Vec<String> = row.into_iter().map(|(_, v)| v.replace(',', ";")).collect();
        let line = format!("{idx},{},{}\n", params.join(","), values.join(","));
        let mut w = writer.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(half) = fault_mid_row(&line, w.1) {
            let _ = w.0.write_all(half.as_bytes()).and_then(|_| w.0.flush());
            eprintln!("cuspidal: CUSPIDAL_FAULT=sweep-mid-row: aborting");
            std::process::abort();
        }
        if w.2.is_none() {
            if let Err(e) = w.0.write_all(line.as_bytes()).and_then(|_| w.0.flush()) {
                w.2 = Some(e);
            }
        }
        w.1 += 1;
        progress(w.1, total);
    });
    let (_, n, err) = writer.into_inner().unwrap_or_else(|p| p.into_inner());
    if let Some(e) = err {
        return Err(io(out)(e));
    }
    Ok(n)
}

/// A parsed sweep CSV: header columns and rows keyed by index.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepTable {
    /// Family name from the comment line.
    pub family: String,
    /// Number of family members from the comment line.
    pub members: usize,
    /// Settings fingerprint from the comment line (`settings=`), when the sweep wrote one.
    pub settings: Option<String>,
    /// Column names (first is `index`).
    pub header: Vec<String>,
    /// Rows by index (all columns as text, including the index).
    pub rows: BTreeMap<usize, Vec<String>>,
}

/// Read a sweep CSV.
pub fn read_table(path: &Path) -> Result<SweepTable, SweepError> {
    let text = std::fs::read_to_string(path).map_err(io(path))?;
    let file = path.display().to_string();
    let mut lines = text.lines();
    let comment = lines.next().unwrap_or("");
    let get = |key: &str| comment.split_whitespace().find_map(|t| t.strip_prefix(key)).map(str::to_string);
    let family = get("family=")
        .ok_or_else(|| SweepError::Mismatch { file: file.clone(), reason: "no `# family=` line".into() })?;
    let members: usize = get("members=").and_then(|m| m.parse().ok()).ok_or_else(|| {
        SweepError::Mismatch { file: file.clone(), reason: "no `members=` in the comment line".into() }
    })?;
    let settings = get("settings=");
    let header: Vec<String> = lines.next().unwrap_or("").split(',').map(str::to_string).collect();
    // A last line without its newline is torn (the writer was stopped inside it): not a row.
    let (complete, _) = complete_lines(&text);
    let body = complete.iter().enumerate().skip(2).map(|(k, l)| (k + 1, *l));
    let (found, _) = rows_by_index(path, body.filter(|(_, l)| l.split(',').count() == header.len()))?;
    let rows = found.into_iter().map(|(k, (_, l))| (k, l.split(',').map(str::to_string).collect())).collect();
    Ok(SweepTable { family, members, settings, header, rows })
}

/// Merge shard CSVs into one file sorted by index; every member must appear exactly once.
pub fn merge(inputs: &[&Path], out: &Path) -> Result<SweepTable, SweepError> {
    let mut merged: Option<SweepTable> = None;
    for p in inputs {
        let t = read_table(p)?;
        match &mut merged {
            None => merged = Some(t),
            Some(m) => {
                let file = p.display().to_string();
                if t.header != m.header || t.family != m.family || t.members != m.members {
                    return Err(SweepError::Mismatch {
                        file,
                        reason: "family, member count or columns differ from the first input".into(),
                    });
                }
                if t.settings != m.settings {
                    return Err(SweepError::Mismatch {
                        file,
                        reason: format!(
                            "computed with other settings (settings={}) than the first input (settings={})",
                            t.settings.as_deref().unwrap_or("?"),
                            m.settings.as_deref().unwrap_or("?")
                        ),
                    });
                }
                for (k, v) in t.rows {
                    if m.rows.insert(k, v).is_some() {
                        return Err(SweepError::Mismatch {
                            file,
                            reason: format!("index {k} appears in more than one input"),
                        });
                    }
                }
            }
        }
    }
    let m = merged.ok_or_else(|| SweepError::Mismatch {
        file: out.display().to_string(),
        reason: "no inputs".into(),
    })?;
    if let Some(k) = m.rows.keys().find(|&&k| k >= m.members) {
        return Err(SweepError::Mismatch {
            file: out.display().to_string(),
            reason: format!("index {k} is outside the family's 0..{} members", m.members),
        });
    }
    let missing: Vec<usize> = (0..m.members).filter(|i| !m.rows.contains_key(i)).take(10).collect();
    if !missing.is_empty() {
        return Err(SweepError::Mismatch {
            file: out.display().to_string(),
            reason: format!(
                "incomplete: {} of {} members present, first missing {missing:?}",
                m.rows.len(),
                m.members
            ),
        });
    }
    let tag = m.settings.as_ref().map(|id| format!(" settings={id}")).unwrap_or_default();
    let mut text =
        format!("# family={} members={} shard=0/1{tag}\n{}\n", m.family, m.members, m.header.join(","));
    for v in m.rows.values() {
        text.push_str(&v.join(","));
        text.push('\n');
    }
    crate::files::write_atomic(out, text.as_bytes())?;
    Ok(m)
}

/// The columns `scan --sweep` writes per robot, in order: the verdicts of a [`ScanReport`]
/// (see its fields for units; `change_fraction` and `seconds` with 4 decimals, `margin` in the
/// units of mu).
pub const SWEEP_COLUMNS: &[&str] = &[
    "cuspidal_map",
    "cuspidal_cusps",
    "cusps",
    "generic",
    "disagree",
    "components_pos",
    "components_neg",
    "max_iks",
    "max_iks_per_aspect",
    "change_fraction",
    "witness_position",
    "refinements",
    "mode",
    "seconds",
    "verdict",
    "margin",
    "margin_eps",
];

/// One sweep row from a scan report: a value (possibly empty) for each of [`SWEEP_COLUMNS`].
pub fn sweep_row(rep: &ScanReport) -> Row {
    let c = rep.cusp.as_ref();
    let vals = [
        rep.cuspidal.to_string(),
        c.map(|c| c.cuspidal.to_string()).unwrap_or_default(),
        c.map(|c| c.cusps.len().to_string()).unwrap_or_default(),
        c.map(|c| c.genericity.is_generic().to_string()).unwrap_or_default(),
        rep.disagreement.map(|d| d.to_string()).unwrap_or_default(),
        rep.components_pos.to_string(),
        rep.components_neg.to_string(),
        rep.max_iks.to_string(),
        rep.max_iks_per_aspect.to_string(),
        format!("{:.4}", rep.change_fraction),
        rep.witness
            .as_ref()
            .map(|w| format!("{:.4} {:.4} {:.4}", w.position[0], w.position[1], w.position[2]))
            .unwrap_or_default(),
        rep.refinements.to_string(),
        rep.mode.to_string(),
        format!("{:.4}", rep.seconds),
        rep.verdict.to_string(),
        rep.margin.map(|m| format!("{m:.4e}")).unwrap_or_default(),
        rep.margin_eps.map(|e| format!("{e:e}")).unwrap_or_default(),
    ];
    SWEEP_COLUMNS.iter().zip(vals).map(|(k, v)| (k.to_string(), v)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn family() -> Family {
        let text = "name = \"t\"\nbase = \"orth3r\"\n[[grid]]\nparam = \"a2\"\nfrom = 0.5\nto = 2.5\nsteps = 7\n[[grid]]\nparam = \"a3\"\nfrom = 0.5\nto = 2.0\nsteps = 3\n";
        Family::parse(text, "t.toml", Path::new(".")).unwrap()
    }

    fn verdict(r: &Robot) -> Row {
        let q = [0.1, 0.2, 0.3];
        vec![("det".into(), format!("{:.12}", crate::kinematics::det_j(r, &q)))]
    }

    #[test]
    fn shards_merge_to_the_full_sweep_and_resume_is_idempotent() {
        let dir = std::env::temp_dir().join(format!("cuspidal-sweep-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = family();
        let full = dir.join("full.csv");
        run_sweep(&f, &["det"], verdict, &full, Shard::ALL, false, &|_, _| {}).unwrap();
        let mut parts = Vec::new();
        for i in 0..3 {
            let p = dir.join(format!("s{i}.csv"));
            run_sweep(&f, &["det"], verdict, &p, Shard { index: i, count: 3 }, false, &|_, _| {}).unwrap();
            parts.push(p);
        }
        let merged = dir.join("merged.csv");
        let refs: Vec<&Path> = parts.iter().map(|p| p.as_path()).collect();
        let m = merge(&refs, &merged).unwrap();
        assert_eq!(m.rows, read_table(&full).unwrap().rows);
        // Missing shard: merge refuses.
        assert!(merge(&refs[..2], &dir.join("bad.csv")).is_err());
        // A row index beyond the member count: merge refuses.
        let extra = dir.join("extra.csv");
        let mut text = std::fs::read_to_string(&parts[0]).unwrap();
        let (_, rest) = text.lines().nth(2).unwrap().split_once(',').unwrap();
        let row = format!("{},{rest}\n", f.len());
        text.push_str(&row);
        std::fs::write(&extra, text).unwrap();
        let r = merge(&[extra.as_path(), refs[1], refs[2]], &dir.join("bad.csv"));
        assert!(
            matches!(&r, Err(SweepError::Mismatch { reason, .. }) if reason.contains("outside")),
            "{r:?}"
        );
        // Duplicate shard: merge refuses.
        assert!(merge(&[refs[0], refs[0], refs[1], refs[2]], &dir.join("bad.csv")).is_err());
        // Interrupted sweep: keep the first 5 rows and a torn line, then resume.
        let text = std::fs::read_to_string(&full).unwrap();
        let kept: Vec<&str> = text.lines().take(2 + 5).collect();
        let partial = dir.join("partial.csv");
        std::fs::write(&partial, format!("{}\n17,2.5,1", kept.join("\n"))).unwrap();
        let n = run_sweep(&f, &["det"], verdict, &partial, Shard::ALL, true, &|_, _| {}).unwrap();
        assert_eq!(n, f.len() - 5);
        assert_eq!(read_table(&partial).unwrap().rows, read_table(&full).unwrap().rows);
        // Resuming a complete sweep computes nothing.
        assert_eq!(run_sweep(&f, &["det"], verdict, &partial, Shard::ALL, true, &|_, _| {}).unwrap(), 0);
        assert!(Shard::parse("3/3").is_err() && Shard::parse("1/0").is_err() && Shard::parse("x").is_err());
        // Resuming another shard's file is refused and leaves it as it was.
        let before = std::fs::read_to_string(&parts[0]).unwrap();
        let r = run_sweep(&f, &["det"], verdict, &parts[0], Shard { index: 1, count: 3 }, true, &|_, _| {});
        assert!(matches!(r, Err(SweepError::Mismatch { .. })), "{r:?}");
        assert_eq!(std::fs::read_to_string(&parts[0]).unwrap(), before);
        // Killed while the first line was written: the resumed file gets its comment and
        // header back and equals the full sweep.
        let torn = dir.join("torn.csv");
        std::fs::write(&torn, "# family=t mem").unwrap();
        assert_eq!(run_sweep(&f, &["det"], verdict, &torn, Shard::ALL, true, &|_, _| {}).unwrap(), f.len());
        assert_eq!(read_table(&torn).unwrap().rows, read_table(&full).unwrap().rows);
        // A failed robot's row (`error: ...`) is computed again on resume.
        let failed = dir.join("failed.csv");
        let text = std::fs::read_to_string(&full).unwrap();
        let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
        let (head, _) = lines[4].rsplit_once(',').unwrap();
        lines[4] = format!("{head},error: boom");
        std::fs::write(&failed, lines.join("\n") + "\n").unwrap();
        assert_eq!(run_sweep(&f, &["det"], verdict, &failed, Shard::ALL, true, &|_, _| {}).unwrap(), 1);
        assert_eq!(read_table(&failed).unwrap().rows, read_table(&full).unwrap().rows);
        // A settings fingerprint: resume and merge refuse rows computed with other settings.
        let (sa, sb) = (dir.join("sa.csv"), dir.join("sb.csv"));
        let (ia, ib) = (fingerprint("eps = 1e-3"), fingerprint("eps = 1e-4"));
        assert_ne!(ia, ib);
        // FNV-1a 64 test vectors: stable across builds.
        assert_eq!(
            (fingerprint("").as_str(), fingerprint("a").as_str()),
            ("cbf29ce484222325", "af63dc4c8601ec8c")
        );
        let a0 = Shard { index: 0, count: 2 };
        let a1 = Shard { index: 1, count: 2 };
        run_sweep_tagged(&f, &["det"], verdict, &sa, a0, false, Some(&ia), &|_, _| {}).unwrap();
        run_sweep_tagged(&f, &["det"], verdict, &sb, a1, false, Some(&ib), &|_, _| {}).unwrap();
        let r = run_sweep_tagged(&f, &["det"], verdict, &sb, a1, true, Some(&ia), &|_, _| {});
        assert!(matches!(r, Err(SweepError::Mismatch { .. })), "{r:?}");
        assert!(merge(&[sa.as_path(), sb.as_path()], &dir.join("bad.csv")).is_err());
        run_sweep_tagged(&f, &["det"], verdict, &sb, a1, false, Some(&ia), &|_, _| {}).unwrap();
        let m = merge(&[sa.as_path(), sb.as_path()], &dir.join("tagged.csv")).unwrap();
        assert_eq!(m.settings.as_deref(), Some(ia.as_str()));
        assert_eq!(read_table(&dir.join("tagged.csv")).unwrap().settings, m.settings);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// Resume after a cut inside the last column (no newline), with duplicate rows (two
    /// resumes at once before the lock existed), with a torn header; and a second sweep on a
    /// locked output.
    #[test]
    fn torn_rows_duplicates_and_locks() {
        let dir = std::env::temp_dir().join(format!("cuspidal-sweep-torn-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = family();
        let run = |p: &Path| run_sweep(&f, &["det"], verdict, p, Shard::ALL, true, &|_, _| {});
        let full = dir.join("full.csv");
        run_sweep(&f, &["det"], verdict, &full, Shard::ALL, false, &|_, _| {}).unwrap();
        let text = std::fs::read_to_string(&full).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        let want = read_table(&full).unwrap().rows;
        // `head -n 8 full.csv > cut.csv; truncate -s -3 cut.csv`: the sixth row loses its last
        // digits and its newline. It is not read as a row, and resume recomputes it.
        let cut = dir.join("cut.csv");
        let head = lines[..8].join("\n") + "\n";
        std::fs::write(&cut, &head[..head.len() - 3]).unwrap();
        let sixth: usize = lines[7].split(',').next().unwrap().parse().unwrap();
        assert!(!read_table(&cut).unwrap().rows.contains_key(&sixth), "a torn row is not a row");
        assert_eq!(run(&cut).unwrap(), f.len() - 5);
        assert_eq!(read_table(&cut).unwrap().rows, want);
        let rewritten = std::fs::read_to_string(&cut).unwrap();
        assert!(rewritten.lines().all(|l| l.starts_with('#') || l.split(',').count() == 4), "{rewritten}");
        // An identical duplicate collapses; the file is rewritten without it.
        let dup = dir.join("dup.csv");
        std::fs::write(&dup, format!("{text}{}\n", lines[4])).unwrap();
        assert_eq!(run(&dup).unwrap(), 0);
        assert_eq!(std::fs::read_to_string(&dup).unwrap().lines().count(), lines.len());
        assert_eq!(read_table(&dup).unwrap().rows, want);
        // A conflicting duplicate is an error naming both lines, for resume and for merge.
        let (idx, rest) = lines[4].split_once(',').unwrap();
        let (keep, _) = rest.rsplit_once(',').unwrap();
        let conflict = dir.join("conflict.csv");
        std::fs::write(&conflict, format!("{text}{idx},{keep},0.5\n")).unwrap();
        let n = lines.len() + 1;
        for r in [run(&conflict).map(|_| ()), read_table(&conflict).map(|_| ())] {
            let e = r.unwrap_err().to_string();
            assert!(e.contains(&format!("index {idx}")) && e.contains(&format!("lines 5 and {n}")), "{e}");
        }
        // Killed while the header was written: resumed from scratch.
        let torn = dir.join("torn.csv");
        std::fs::write(&torn, format!("{}\nindex,a2,a", lines[0])).unwrap();
        assert_eq!(run(&torn).unwrap(), f.len());
        assert_eq!(read_table(&torn).unwrap().rows, want);
        // A header that is complete but different is refused (another sweep's file).
        let other = dir.join("other.csv");
        std::fs::write(&other, format!("{}\nindex,a2,a4,det\n", lines[0])).unwrap();
        assert!(matches!(run(&other), Err(SweepError::Mismatch { .. })));
        // A second sweep on an output whose lock is held fails at once and changes nothing.
        let held = lock_output(&full).unwrap();
        let r = run_sweep(&f, &["det"], verdict, &full, Shard::ALL, false, &|_, _| {});
        assert!(matches!(&r, Err(SweepError::Locked(_))), "{r:?}");
        assert_eq!(std::fs::read_to_string(&full).unwrap(), text);
        drop(held);
        assert_eq!(run(&full).unwrap(), 0);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
