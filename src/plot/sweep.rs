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

/// Index of column `name` of a sweep table.
fn column(table: &SweepTable, name: &str) -> Result<usize, PlotError> {
    table
        .header
        .iter()
        .position(|h| h == name)
        .ok_or_else(|| PlotError::Input(format!("no column `{name}` (columns: {})", table.header.join(", "))))
}

/// `--where` filters as (column index, value).
fn filter_columns(table: &SweepTable, filter: &[(String, f64)]) -> Result<Vec<(usize, f64)>, PlotError> {
    filter.iter().map(|(n, v)| column(table, n).map(|k| (k, *v))).collect()
}

/// The cells of a map whose points lie on an `x` by `y` grid.
struct Cells {
    /// Half cell sizes along x and y (parameter units).
    hx: f64,
    hy: f64,
    /// Axis ranges, half a cell beyond the outer points.
    xr: std::ops::Range<f64>,
    yr: std::ops::Range<f64>,
    /// Distinct x and y values.
    nx: usize,
    ny: usize,
}

/// The [`Cells`] of the points `(x, y)`; an error when there is no point, or when the points
/// do not fit on an `x` by `y` grid (other parameters vary too).
fn grid_cells(points: impl Iterator<Item = (f64, f64)> + Clone) -> Result<Cells, PlotError> {
    let n = points.clone().count();
    if n == 0 {
        return Err(PlotError::Input("no rows to draw".into()));
    }
    let mut xs: Vec<f64> = points.clone().map(|p| p.0).collect();
    let mut ys: Vec<f64> = points.map(|p| p.1).collect();
    for v in [&mut xs, &mut ys] {
        v.sort_by(f64::total_cmp);
        v.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
    }
    if xs.len() * ys.len() < n {
        return Err(PlotError::Input(format!(
            "{n} rows on a {} x {} grid: other parameters vary too (filter them with --where)",
            xs.len(),
            ys.len()
        )));
    }
    let spacing = |v: &[f64]| if v.len() > 1 { (v[v.len() - 1] - v[0]) / (v.len() - 1) as f64 } else { 1.0 };
    let (hx, hy) = (spacing(&xs) / 2.0, spacing(&ys) / 2.0);
    let xr = (xs[0] - hx)..(xs[xs.len() - 1] + hx);
    let yr = (ys[0] - hy)..(ys[ys.len() - 1] + hy);
    Ok(Cells { hx, hy, xr, yr, nx: xs.len(), ny: ys.len() })
}

/// A parameter value of a sweep CSV: a finite number (a hand-edited `NaN` or `inf` would make
/// the map's axes undefined), else an input error naming the value.
fn finite_value(s: &str) -> Result<f64, PlotError> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => Err(PlotError::Input(format!("`{s}` is not a finite number"))),
        Err(_) => Err(PlotError::Input(format!("`{s}` is not a number"))),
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
    let pos = |name: &str| column(table, name);
    let (kx, ky) = (pos(x)?, pos(y)?);
    let kf = filter_columns(table, filter)?;
    let num = finite_value;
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
    let Cells { hx, hy, xr, yr, nx, ny } = grid_cells(pts.iter().map(|p| (p.0, p.1)))?;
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
            format!("{} robots, {nx}x{ny} grid", pts.len()),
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

/// Viridis colour map at `t` in [0, 1] (piecewise linear through 6 anchors).
fn viridis(t: f64) -> RGBColor {
    const A: [(f64, f64, f64); 6] = [
        (68.0, 1.0, 84.0),
        (65.0, 68.0, 135.0),
        (42.0, 120.0, 142.0),
        (34.0, 168.0, 132.0),
        (122.0, 209.0, 81.0),
        (253.0, 231.0, 37.0),
    ];
    let x = t.clamp(0.0, 1.0) * (A.len() - 1) as f64;
    let k = (x.floor() as usize).min(A.len() - 2);
    let f = x - k as f64;
    let c = |a: f64, b: f64| (a + f * (b - a)).round() as u8;
    RGBColor(c(A[k].0, A[k + 1].0), c(A[k].1, A[k + 1].1), c(A[k].2, A[k + 1].2))
}

/// Draw the cuspidality-margin map of `table` over parameters `x` and `y` into `path` (PNG,
/// 1240 x 860 px): one cell per robot, cuspidal robots coloured by `log10(margin)` (the
/// `margin` column: best min `s det(D J)` along a verified witness path, units of eps) on a
/// viridis scale over whole decades, `non-cuspidal` light grey, `undecided` dark grey with a
/// cross, failed rows pink. `filter` as in [`classification_map`].
///
/// Returns the number of robots drawn and the number with a margin.
///
/// # Errors
/// [`PlotError::Input`] when a column is missing (a sweep CSV written before the margin
/// search has no `verdict`/`margin` columns), a value is not a number, or the rows do not
/// lie on an `x` by `y` grid.
pub fn margin_map(
    path: &Path,
    table: &SweepTable,
    x: &str,
    y: &str,
    filter: &[(String, f64)],
    title: &str,
) -> Result<(usize, usize), PlotError> {
    let pos = |name: &str| column(table, name);
    let (kx, ky, kv, km) = (pos(x)?, pos(y)?, pos("verdict")?, pos("margin")?);
    let kf = filter_columns(table, filter)?;
    let num = finite_value;
    // (x, y, class) with class Some(margin) for cuspidal, None + verdict otherwise.
    let mut pts: Vec<(f64, f64, Result<f64, &str>)> = Vec::new();
    for row in table.rows.values() {
        if !kf.iter().all(|&(k, v)| num(&row[k]).is_ok_and(|x| (x - v).abs() <= 1e-9 * v.abs().max(1.0))) {
            continue;
        }
        let class = match (row[kv].as_str(), row[km].as_str()) {
            ("cuspidal", m) => Ok(num(m)?),
            ("non-cuspidal", _) => Err("non-cuspidal"),
            ("undecided", _) => Err("undecided"),
            _ => Err("error"),
        };
        pts.push((num(&row[kx])?, num(&row[ky])?, class));
    }
    let Cells { hx, hy, xr, yr, nx, ny } = grid_cells(pts.iter().map(|p| (p.0, p.1)))?;
    let logs: Vec<f64> =
        pts.iter().filter_map(|p| p.2.ok()).filter(|m| *m > 0.0).map(|m| m.log10()).collect();
    let with_margin = logs.len();
    let lo = logs.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = logs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let (lo, hi) =
        if with_margin == 0 { (-6.0, -3.0) } else { (lo.floor(), hi.ceil().max(lo.floor() + 1.0)) };
    let colour = |c: &Result<f64, &str>| match c {
        Ok(m) if *m > 0.0 => viridis((m.log10() - lo) / (hi - lo)),
        Ok(_) => viridis(0.0),
        Err("non-cuspidal") => RGBColor(225, 225, 225),
        Err("undecided") => RGBColor(70, 70, 70),
        Err(_) => RGBColor(240, 150, 200),
    };
    let count = |name: &str| pts.iter().filter(|p| p.2 == Err(name)).count();
    let font = |s: u32| ("sans-serif", s).into_font();
    let e = |e: &dyn std::fmt::Debug| format!("{e:?}");
    write_png(path, 1240, 860, |root| {
        let (left, right) = root.split_horizontally(860);
        let (xl, yl) = (param_axis_label(x), param_axis_label(y));
        let mut chart = super::value_chart(&left, title, (&xl, xr.clone()), (&yl, yr.clone()))?;
        chart
            .draw_series(pts.iter().map(|(px, py, c)| {
                Rectangle::new([(px - hx, py - hy), (px + hx, py + hy)], colour(c).filled())
            }))
            .map_err(|x| e(&x))?;
        for (px, py, c) in &pts {
            if *c == Err("undecided") {
                for (a, b) in [((-1.0, -1.0), (1.0, 1.0)), ((-1.0, 1.0), (1.0, -1.0))] {
                    chart
                        .draw_series(std::iter::once(PathElement::new(
                            vec![
                                (px + 0.6 * hx * a.0, py + 0.6 * hy * a.1),
                                (px + 0.6 * hx * b.0, py + 0.6 * hy * b.1),
                            ],
                            WHITE.stroke_width(2),
                        )))
                        .map_err(|x| e(&x))?;
                }
            }
        }
        right.draw(&Text::new("log10(margin)", (10, 30), font(22))).map_err(|x| e(&x))?;
        // Colour bar: 300 px from hi (top) to lo (bottom), a label per decade.
        let (top, h) = (70i32, 300i32);
        for k in 0..h {
            let t = 1.0 - k as f64 / (h - 1) as f64;
            right
                .draw(&Rectangle::new([(10, top + k), (40, top + k + 1)], viridis(t).filled()))
                .map_err(|x| e(&x))?;
        }
        let decades = (hi - lo).round() as i32;
        for d in 0..=decades {
            let yy = top + ((h - 1) as f64 * (1.0 - d as f64 / decades as f64)) as i32;
            right
                .draw(&Text::new(format!("1e{}", lo as i32 + d), (50, yy - 7), font(14)))
                .map_err(|x| e(&x))?;
        }
        let mut yy = top + h + 30;
        for (name, c) in [
            ("cuspidal (margin)", None),
            ("non-cuspidal", Some(Err("non-cuspidal"))),
            ("undecided (cusps, no witness)", Some(Err("undecided"))),
            ("error", Some(Err("error"))),
        ] {
            let n = match c {
                None => pts.iter().filter(|p| p.2.is_ok()).count(),
                Some(Err(k)) => count(k),
                Some(Ok(_)) => 0,
            };
            if n == 0 {
                continue;
            }
            let fill = c.map(|c| colour(&c)).unwrap_or(viridis(0.5));
            right.draw(&Rectangle::new([(10, yy), (40, yy + 18)], fill.filled())).map_err(|x| e(&x))?;
            right.draw(&Text::new(format!("{name} ({n})"), (50, yy), font(14))).map_err(|x| e(&x))?;
            yy += 28;
        }
        yy += 10;
        let mut lines = vec![
            format!("{} robots, {nx}x{ny} grid", pts.len()),
            "margin: best min s det(DJ) along".to_string(),
            "a verified witness path (units of eps)".to_string(),
        ];
        lines.extend(filter.iter().map(|(n, v)| format!("{n} = {v}")));
        for line in lines {
            right.draw(&Text::new(line, (10, yy), font(15))).map_err(|x| e(&x))?;
            yy += 22;
        }
        Ok(())
    })?;
    Ok((pts.len(), with_margin))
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
