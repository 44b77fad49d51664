//! Classification map of a sweep over two parameters (like the published maps of orthogonal 3R
//! robots in the `(d3, d4)` plane): one cell per robot, coloured by the map verdict and the cusp
//! verdict, disagreements marked.

use super::{write_png, PlotError};
use crate::scan::sweep::SweepTable;
use plotters::prelude::*;
use std::path::Path;

/// Class of one sweep row.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RowClass {
    /// Both verdicts cuspidal (or the map verdict alone, without a cusp verdict).
    Cuspidal,
    /// Both verdicts non-cuspidal (or the map verdict alone).
    NonCuspidal,
    /// Map cuspidal, cusp verdict not.
    MapOnly,
    /// Cusp verdict cuspidal, map verdict not (no verified nonsingular change found).
    CuspsOnly,
    /// Non-generic robot with a map verdict (the cusp criterion does not apply).
    NonGeneric(bool),
    /// The robot failed (error row).
    Error,
}

impl RowClass {
    fn color(self) -> RGBColor {
        match self {
            RowClass::Cuspidal => RGBColor(215, 48, 39),
            RowClass::NonCuspidal => RGBColor(69, 117, 180),
            RowClass::MapOnly => RGBColor(253, 174, 97),
            RowClass::CuspsOnly => RGBColor(171, 217, 233),
            RowClass::NonGeneric(true) => RGBColor(150, 80, 80),
            RowClass::NonGeneric(false) => RGBColor(90, 90, 140),
            RowClass::Error => RGBColor(160, 160, 160),
        }
    }

    /// Legend text of the class.
    fn label(self) -> &'static str {
        match self {
            RowClass::Cuspidal => "cuspidal (map and cusps agree)",
            RowClass::NonCuspidal => "non-cuspidal (map and cusps agree)",
            RowClass::MapOnly => "map cuspidal, no cusp found",
            RowClass::CuspsOnly => "cusps, no verified change",
            RowClass::NonGeneric(true) => "non-generic, map cuspidal",
            RowClass::NonGeneric(false) => "non-generic, map non-cuspidal",
            RowClass::Error => "error",
        }
    }

    /// Class of a row of `table` (columns `cuspidal_map`, `cuspidal_cusps`, `generic`).
    pub fn of(table: &SweepTable, row: &[String]) -> RowClass {
        let col = |name: &str| table.header.iter().position(|h| h == name).map(|k| row[k].as_str());
        let map = match col("cuspidal_map") {
            Some("true") => true,
            Some("false") => false,
            _ => return RowClass::Error,
        };
        match (col("cuspidal_cusps"), col("generic")) {
            (Some(c @ ("true" | "false")), Some("true")) => match (map, c == "true") {
                (true, true) => RowClass::Cuspidal,
                (false, false) => RowClass::NonCuspidal,
                (true, false) => RowClass::MapOnly,
                (false, true) => RowClass::CuspsOnly,
            },
            (Some("true" | "false"), Some("false")) => RowClass::NonGeneric(map),
            _ if map => RowClass::Cuspidal,
            _ => RowClass::NonCuspidal,
        }
    }
}

/// Axis label of a sweep parameter with its unit: DH lengths (`a*`, `d*`, `r*`) in m, angles
/// (`alpha*`, `theta*`, `offset*`) in rad; other names are left as they are.
pub fn param_axis_label(name: &str) -> String {
    let angle = ["alpha", "theta", "offset"].iter().any(|p| name.starts_with(p));
    let length = !angle
        && matches!(name.chars().next(), Some('a' | 'd' | 'r'))
        && name[1..].chars().all(|c| c.is_ascii_digit())
        && name.len() > 1;
    if angle {
        format!("{name} [rad]")
    } else if length {
        format!("{name} [m]")
    } else {
        name.to_string()
    }
}

/// Draw the classification map of `table` over parameters `x` and `y` (column names) into
/// `path` (PNG, 1200 px wide). Rows whose other parameters differ from `filter` (name, value)
/// pairs are left out; without a filter, every row must differ only in `x` and `y`.
///
/// Returns the number of robots drawn and the number whose verdicts agree.
pub fn classification_map(
    path: &Path,
    table: &SweepTable,
    x: &str,
    y: &str,
    filter: &[(String, f64)],
    title: &str,
) -> Result<(usize, usize), PlotError> {
    let pos = |name: &str| {
        table.header.iter().position(|h| h == name).ok_or_else(|| {
            PlotError::Input(format!("no column `{name}` (columns: {})", table.header.join(", ")))
        })
    };
    let (kx, ky) = (pos(x)?, pos(y)?);
    let kf: Vec<(usize, f64)> =
        filter.iter().map(|(n, v)| pos(n).map(|k| (k, *v))).collect::<Result<_, _>>()?;
    let num = |s: &str| s.parse::<f64>().map_err(|_| PlotError::Input(format!("`{s}` is not a number")));
    let mut pts = Vec::new();
    for row in table.rows.values() {
        let mut keep = true;
        for &(k, v) in &kf {
            if (num(&row[k])? - v).abs() > 1e-9 * v.abs().max(1.0) {
                keep = false;
            }
        }
        if keep {
            pts.push((num(&row[kx])?, num(&row[ky])?, RowClass::of(table, row)));
        }
    }
    if pts.is_empty() {
        return Err(PlotError::Input("no rows to draw".into()));
    }
    let mut xs: Vec<f64> = pts.iter().map(|p| p.0).collect();
    let mut ys: Vec<f64> = pts.iter().map(|p| p.1).collect();
    for v in [&mut xs, &mut ys] {
        v.sort_by(|a, b| a.partial_cmp(b).unwrap());
        v.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
    }
    if xs.len() * ys.len() < pts.len() {
        return Err(PlotError::Input(format!(
            "{} rows on a {} x {} grid: other parameters vary too (filter them with --where)",
            pts.len(),
            xs.len(),
            ys.len()
        )));
    }
    let spacing = |v: &[f64]| if v.len() > 1 { (v[v.len() - 1] - v[0]) / (v.len() - 1) as f64 } else { 1.0 };
    let (hx, hy) = (spacing(&xs) / 2.0, spacing(&ys) / 2.0);
    let xr = (xs[0] - hx)..(xs[xs.len() - 1] + hx);
    let yr = (ys[0] - hy)..(ys[ys.len() - 1] + hy);
    let agree = pts.iter().filter(|p| matches!(p.2, RowClass::Cuspidal | RowClass::NonCuspidal)).count();
    let generic = pts.iter().filter(|p| !matches!(p.2, RowClass::NonGeneric(_) | RowClass::Error)).count();
    let font = |s: u32| ("sans-serif", s).into_font();
    let e = |e: &dyn std::fmt::Debug| format!("{e:?}");
    write_png(path, 1240, 860, |root| {
        let (left, right) = root.split_horizontally(860);
        let (xl, yl) = (param_axis_label(x), param_axis_label(y));
        let mut chart = super::value_chart(&left, title, (&xl, xr.clone()), (&yl, yr.clone()))?;
        chart
            .draw_series(pts.iter().map(|&(px, py, c)| {
                Rectangle::new([(px - hx, py - hy), (px + hx, py + hy)], c.color().filled())
            }))
            .map_err(|x| e(&x))?;
        // Disagreements: a black cross.
        for &(px, py, c) in &pts {
            if matches!(c, RowClass::MapOnly | RowClass::CuspsOnly) {
                for (a, b) in [((-1.0, -1.0), (1.0, 1.0)), ((-1.0, 1.0), (1.0, -1.0))] {
                    chart
                        .draw_series(std::iter::once(PathElement::new(
                            vec![
                                (px + 0.6 * hx * a.0, py + 0.6 * hy * a.1),
                                (px + 0.6 * hx * b.0, py + 0.6 * hy * b.1),
                            ],
                            BLACK.stroke_width(2),
                        )))
                        .map_err(|x| e(&x))?;
                }
            }
        }
        let mut yy = 60;
        right.draw(&Text::new("Legend", (10, yy - 30), font(22))).map_err(|x| e(&x))?;
        for c in [
            RowClass::Cuspidal,
            RowClass::NonCuspidal,
            RowClass::MapOnly,
            RowClass::CuspsOnly,
            RowClass::NonGeneric(true),
            RowClass::NonGeneric(false),
            RowClass::Error,
        ] {
            let n = pts.iter().filter(|p| p.2 == c).count();
            if n == 0 {
                continue;
            }
            right.draw(&Rectangle::new([(10, yy), (40, yy + 18)], c.color().filled())).map_err(|x| e(&x))?;
            right.draw(&Text::new(format!("{} ({n})", c.label()), (50, yy), font(14))).map_err(|x| e(&x))?;
            yy += 28;
        }
        yy += 20;
        for line in [
            format!("{} robots, {}x{} grid", pts.len(), xs.len(), ys.len()),
            format!("verdicts agree on {agree}/{generic} generic robots"),
            "crosses: disagreement".to_string(),
        ] {
            right.draw(&Text::new(line, (10, yy), font(15))).map_err(|x| e(&x))?;
            yy += 22;
        }
        for (n, v) in filter {
            let unit = param_axis_label(n).strip_prefix(n.as_str()).unwrap_or("").replace(['[', ']'], "");
            let line = super::minus_signs(&format!("{n} = {v}{unit}"));
            right.draw(&Text::new(line, (10, yy), font(15))).map_err(|x| e(&x))?;
            yy += 22;
        }
        Ok(())
    })?;
    Ok((pts.len(), agree))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Issue 14.12: sweep-map axes carry units.
    #[test]
    fn axis_labels_have_units() {
        assert_eq!(param_axis_label("a2"), "a2 [m]");
        assert_eq!(param_axis_label("d3"), "d3 [m]");
        assert_eq!(param_axis_label("alpha1"), "alpha1 [rad]");
        assert_eq!(param_axis_label("offset2"), "offset2 [rad]");
        assert_eq!(param_axis_label("margin"), "margin");
    }
}
