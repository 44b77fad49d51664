//! The aspect-map and workspace-section figures.

use super::{pi_label, pi_ticks, write_png, PlotError};
use crate::aspects::unionfind::NONE;
use crate::aspects::workspace::{Segment, WorkspaceSection};
use plotters::coord::Shift;
use plotters::element::BitMapElement;
use plotters::prelude::*;
use std::path::Path;

/// A raster of component ids over a rectangle: `ids[iy * nx + ix]`, `iy = 0` at the bottom
/// (`y_range.0`), [`NONE`] where no component covers the point.
pub struct MapRaster<'a> {
    /// x range (rad).
    pub x_range: (f64, f64),
    /// y range (rad).
    pub y_range: (f64, f64),
    /// Raster width.
    pub nx: usize,
    /// Raster height.
    pub ny: usize,
    /// Component ids.
    pub ids: &'a [u32],
}

/// A legend entry of a component.
#[derive(Clone, Debug)]
pub struct LegendEntry {
    /// Component id.
    pub id: u32,
    /// Sign of `det J` (+1 / -1): picks the colour family; 0 for a region that is not an
    /// aspect (drawn dark grey, e.g. configurations in collision).
    pub sign: i8,
    /// Legend text.
    pub label: String,
}

/// A labelled point (an IKS, a pose).
#[derive(Clone, Debug)]
pub struct Marker {
    /// x (figure units).
    pub x: f64,
    /// y (figure units).
    pub y: f64,
    /// Label drawn next to it.
    pub label: String,
    /// Filled (true) or hollow.
    pub filled: bool,
}

/// A polyline with a legend label.
#[derive(Clone, Debug)]
pub struct Polyline {
    /// Pieces (split where a periodic coordinate wraps).
    pub pieces: Vec<Vec<(f64, f64)>>,
    /// Legend text.
    pub label: String,
}

/// The joint-space aspect map (paper Figs. 1a, 3a).
pub struct AspectFigure<'a> {
    /// Title.
    pub title: String,
    /// x-axis label (with unit).
    pub x_label: String,
    /// y-axis label (with unit).
    pub y_label: String,
    /// The component raster.
    pub raster: MapRaster<'a>,
    /// Components to colour and list (others are drawn grey).
    pub components: Vec<LegendEntry>,
    /// Singular curves (`det J = 0`).
    pub curves: &'a [Segment],
    /// Points to mark.
    pub markers: Vec<Marker>,
    /// Paths to draw.
    pub paths: Vec<Polyline>,
    /// Small print under the legend (domain, eps, resolution, mode).
    pub note: Vec<String>,
}

/// Colours of positive-sign components (blues, greens, purples), light enough for black
/// curves and labels on top.
const POS_COLORS: [RGBColor; 6] = [
    RGBColor(158, 202, 225),
    RGBColor(161, 217, 155),
    RGBColor(188, 189, 220),
    RGBColor(102, 194, 164),
    RGBColor(107, 174, 214),
    RGBColor(199, 233, 192),
];
/// Colours of negative-sign components (oranges, reds, yellows).
const NEG_COLORS: [RGBColor; 6] = [
    RGBColor(253, 174, 107),
    RGBColor(252, 146, 114),
    RGBColor(254, 217, 118),
    RGBColor(250, 159, 181),
    RGBColor(241, 105, 19),
    RGBColor(253, 208, 162),
];
const OTHER: RGBColor = RGBColor(215, 215, 215);
const PATH_COLORS: [RGBColor; 4] =
    [RGBColor(0, 0, 0), RGBColor(120, 0, 140), RGBColor(0, 90, 50), RGBColor(150, 40, 0)];

fn err<E: std::fmt::Debug>(e: E) -> String {
    format!("{e:?}")
}

fn font(size: u32) -> TextStyle<'static> {
    ("sans-serif", size).into_font().color(&BLACK)
}

/// Colour per legend entry, in order.
fn component_colors(entries: &[LegendEntry]) -> Vec<RGBColor> {
    let (mut p, mut n) = (0, 0);
    entries
        .iter()
        .map(|e| {
            if e.sign == 0 {
                // not an aspect: a region shaded for another reason (e.g. in collision)
                RGBColor(95, 95, 95)
            } else if e.sign > 0 {
                p += 1;
                POS_COLORS[(p - 1) % POS_COLORS.len()]
            } else {
                n += 1;
                NEG_COLORS[(n - 1) % NEG_COLORS.len()]
            }
        })
        .collect()
}

/// Draw the aspect map to `path` (PNG, 1200 x 860 px).
pub fn aspect_map(path: &Path, fig: &AspectFigure) -> Result<(), PlotError> {
    let r = &fig.raster;
    if r.ids.len() != r.nx * r.ny || r.nx == 0 || r.ny == 0 {
        return Err(PlotError::Input(format!("raster has {} ids for {} x {}", r.ids.len(), r.nx, r.ny)));
    }
    let colors = component_colors(&fig.components);
    let color_of = |id: u32| -> RGBColor {
        if id == NONE {
            return WHITE;
        }
        fig.components.iter().position(|e| e.id == id).map(|i| colors[i]).unwrap_or(OTHER)
    };
    write_png(path, 1200, 860, |root| {
        let (left, right) = root.split_horizontally(860);
        let mut chart = ChartBuilder::on(&left)
            .caption(&fig.title, font(26))
            .margin(16)
            .x_label_area_size(60)
            .y_label_area_size(76)
            .build_cartesian_2d(r.x_range.0..r.x_range.1, r.y_range.0..r.y_range.1)
            .map_err(err)?;
        let xt = pi_ticks(r.x_range.0, r.x_range.1, 9);
        let yt = pi_ticks(r.y_range.0, r.y_range.1, 9);
        // Raster at the plotting area's pixel size.
        let (px, py) = chart.plotting_area().get_pixel_range();
        let (w, h) = ((px.end - px.start) as u32, (py.end - py.start) as u32);
        let mut buf = vec![255u8; (w * h * 3) as usize];
        for yy in 0..h as usize {
            let iy = ((h as usize - 1 - yy) * r.ny) / h as usize;
            for xx in 0..w as usize {
                let ix = (xx * r.nx) / w as usize;
                let c = color_of(r.ids[iy * r.nx + ix]);
                let o = (yy * w as usize + xx) * 3;
                buf[o] = c.0;
                buf[o + 1] = c.1;
                buf[o + 2] = c.2;
            }
        }
        let elem = BitMapElement::with_owned_buffer((r.x_range.0, r.y_range.1), (w, h), buf)
            .ok_or_else(|| "bitmap buffer size".to_string())?;
        chart.draw_series(std::iter::once(elem)).map_err(err)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(0)
            .y_labels(0)
            .x_desc(fig.x_label.as_str())
            .y_desc(fig.y_label.as_str())
            .label_style(font(20))
            .axis_desc_style(font(22))
            .draw()
            .map_err(err)?;
        pi_tick_labels(root, &chart, &xt, &yt, r.x_range, r.y_range)?;
        // Light grid lines at the pi/2 ticks.
        let grid = RGBColor(120, 120, 120).mix(0.35);
        for &x in &xt {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(x, r.y_range.0), (x, r.y_range.1)],
                    grid,
                )))
                .map_err(err)?;
        }
        for &y in &yt {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(r.x_range.0, y), (r.x_range.1, y)],
                    grid,
                )))
                .map_err(err)?;
        }
        chart
            .draw_series(fig.curves.iter().map(|s| {
                PathElement::new(vec![(s[0][0], s[0][1]), (s[1][0], s[1][1])], BLACK.stroke_width(2))
            }))
            .map_err(err)?;
        for (i, p) in fig.paths.iter().enumerate() {
            let c = PATH_COLORS[i % PATH_COLORS.len()];
            for piece in &p.pieces {
                chart
                    .draw_series(DashedLineSeries::new(piece.iter().copied(), 10, 6, c.stroke_width(3)))
                    .map_err(err)?;
            }
        }
        draw_markers(&mut chart, &fig.markers)?;
        // Legend panel.
        let mut entries: Vec<(LegendKind, String)> = fig
            .components
            .iter()
            .zip(&colors)
            .map(|(e, c)| (LegendKind::Patch(*c), e.label.clone()))
            .collect();
        if fig.components.len() < 64 {
            entries.push((LegendKind::Patch(WHITE), "blocked (mu < eps)".into()));
        }
        entries.push((LegendKind::Line(BLACK), "singular curve det J = 0".into()));
        for (i, p) in fig.paths.iter().enumerate() {
            entries.push((LegendKind::Dashed(PATH_COLORS[i % PATH_COLORS.len()]), p.label.clone()));
        }
        if !fig.markers.is_empty() {
            entries.push((LegendKind::Dot, "IKS (filled: in start's component)".into()));
        }
        draw_legend(&right, &entries, &fig.note)
    })
}

/// Tick marks and labels at multiples of `pi/2` (plotters picks decimal ticks itself).
fn pi_tick_labels<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    chart: &ChartContext<
        '_,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    xt: &[f64],
    yt: &[f64],
    xr: (f64, f64),
    yr: (f64, f64),
) -> Result<(), String> {
    use plotters::style::text_anchor::{HPos, Pos, VPos};
    for &x in xt {
        let (px, py) = chart.backend_coord(&(x, yr.0));
        root.draw(&PathElement::new(vec![(px, py), (px, py + 7)], BLACK.stroke_width(1))).map_err(err)?;
        root.draw(&Text::new(pi_label(x), (px, py + 10), font(20).pos(Pos::new(HPos::Center, VPos::Top))))
            .map_err(err)?;
    }
    for &y in yt {
        let (px, py) = chart.backend_coord(&(xr.0, y));
        root.draw(&PathElement::new(vec![(px - 7, py), (px, py)], BLACK.stroke_width(1))).map_err(err)?;
        root.draw(&Text::new(pi_label(y), (px - 10, py), font(20).pos(Pos::new(HPos::Right, VPos::Center))))
            .map_err(err)?;
    }
    Ok(())
}

enum LegendKind {
    Patch(RGBColor),
    Line(RGBColor),
    Dashed(RGBColor),
    Dot,
}

fn draw_markers<DB: DrawingBackend>(
    chart: &mut ChartContext<
        '_,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    markers: &[Marker],
) -> Result<(), String> {
    for m in markers {
        let style = if m.filled { BLACK.filled() } else { BLACK.stroke_width(2) };
        chart.draw_series(std::iter::once(Circle::new((m.x, m.y), 6, style))).map_err(err)?;
        chart
            .draw_series(std::iter::once(
                EmptyElement::at((m.x, m.y)) + Text::new(m.label.clone(), (9, -22), font(20)),
            ))
            .map_err(err)?;
    }
    Ok(())
}

fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[(LegendKind, String)],
    note: &[String],
) -> Result<(), String> {
    let x0 = 10;
    let mut y = 70;
    area.draw(&Text::new("Legend", (x0, y - 36), ("sans-serif", 22).into_font())).map_err(err)?;
    for (kind, text) in entries.iter().take(30) {
        match kind {
            LegendKind::Patch(c) => {
                area.draw(&Rectangle::new([(x0, y), (x0 + 30, y + 18)], c.filled())).map_err(err)?;
                area.draw(&Rectangle::new([(x0, y), (x0 + 30, y + 18)], BLACK.stroke_width(1)))
                    .map_err(err)?;
            }
            LegendKind::Line(c) => {
                area.draw(&PathElement::new(vec![(x0, y + 9), (x0 + 30, y + 9)], c.stroke_width(2)))
                    .map_err(err)?;
            }
            LegendKind::Dashed(c) => {
                for s in [0, 12, 24] {
                    area.draw(&PathElement::new(
                        vec![(x0 + s, y + 9), (x0 + s + 7, y + 9)],
                        c.stroke_width(3),
                    ))
                    .map_err(err)?;
                }
            }
            LegendKind::Dot => {
                area.draw(&Circle::new((x0 + 15, y + 9), 6, BLACK.filled())).map_err(err)?;
            }
        }
        area.draw(&Text::new(text.clone(), (x0 + 40, y), font(17))).map_err(err)?;
        y += 30;
    }
    y += 16;
    for line in note {
        area.draw(&Text::new(line.clone(), (x0, y), font(15))).map_err(err)?;
        y += 22;
    }
    Ok(())
}

/// Colour of a workspace pixel: by IKS count, darker where two or more IKS share an aspect.
fn count_color(count: u16, same: u16) -> RGBColor {
    match (count, same >= 2) {
        (0, _) => WHITE,
        (1 | 2, false) => RGBColor(198, 219, 239),
        (1 | 2, true) => RGBColor(107, 174, 214),
        (3 | 4, false) => RGBColor(253, 224, 178),
        (3 | 4, true) => RGBColor(250, 170, 90),
        (5 | 6, false) => RGBColor(199, 233, 192),
        (5 | 6, true) => RGBColor(116, 196, 118),
        (_, false) => RGBColor(218, 218, 235),
        (_, true) => RGBColor(158, 154, 200),
    }
}

/// The workspace section (paper Figs. 1b, 3b).
pub struct WorkspaceFigure<'a> {
    /// Title.
    pub title: String,
    /// The section.
    pub section: &'a WorkspaceSection,
    /// Points to mark (in `(rho, z)`, m).
    pub markers: Vec<Marker>,
    /// Small print under the legend.
    pub note: Vec<String>,
}

/// Draw the workspace section to `path` (PNG, width 1200 px, height from the aspect ratio).
pub fn workspace(path: &Path, fig: &WorkspaceFigure) -> Result<(), PlotError> {
    let s = fig.section;
    if s.counts.len() != s.nx * s.ny {
        return Err(PlotError::Input("section raster size".into()));
    }
    let ratio = (s.z.1 - s.z.0) / (s.rho.1 - s.rho.0);
    let chart_w = 860u32;
    let plot_w = chart_w - 16 * 2 - 76;
    let h = ((plot_w as f64 * ratio) as u32 + 60 + 16 * 2 + 50).clamp(520, 1400);
    write_png(path, 1200, h, |root| {
        let (left, right) = root.split_horizontally(chart_w);
        let mut chart = ChartBuilder::on(&left)
            .caption(&fig.title, font(26))
            .margin(16)
            .x_label_area_size(60)
            .y_label_area_size(76)
            .build_cartesian_2d(s.rho.0..s.rho.1, s.z.0..s.z.1)
            .map_err(err)?;
        let (px, py) = chart.plotting_area().get_pixel_range();
        let (w, hh) = ((px.end - px.start) as u32, (py.end - py.start) as u32);
        let mut buf = vec![255u8; (w * hh * 3) as usize];
        let mut seen = [[false; 2]; 9];
        for yy in 0..hh as usize {
            let iy = ((hh as usize - 1 - yy) * s.ny) / hh as usize;
            for xx in 0..w as usize {
                let ix = (xx * s.nx) / w as usize;
                let p = iy * s.nx + ix;
                let (c, sa) = (s.counts[p], s.same_aspect.get(p).copied().unwrap_or(0));
                seen[(c as usize).min(8)][(sa >= 2) as usize] = true;
                let col = count_color(c, sa);
                let o = (yy * w as usize + xx) * 3;
                buf[o] = col.0;
                buf[o + 1] = col.1;
                buf[o + 2] = col.2;
            }
        }
        let elem = BitMapElement::with_owned_buffer((s.rho.0, s.z.1), (w, hh), buf)
            .ok_or_else(|| "bitmap buffer size".to_string())?;
        chart.draw_series(std::iter::once(elem)).map_err(err)?;
        chart
            .configure_mesh()
            .light_line_style(RGBColor(150, 150, 150).mix(0.25))
            .bold_line_style(RGBColor(120, 120, 120).mix(0.35))
            .x_desc("ρ: distance to axis 1 [m]")
            .y_desc("z: along axis 1 [m]")
            .label_style(font(20))
            .axis_desc_style(font(22))
            .x_label_formatter(&|v| format!("{v:.1}"))
            .y_label_formatter(&|v| format!("{v:.1}"))
            .draw()
            .map_err(err)?;
        chart
            .draw_series(s.critical.iter().map(|g| {
                PathElement::new(vec![(g[0][0], g[0][1]), (g[1][0], g[1][1])], BLACK.stroke_width(2))
            }))
            .map_err(err)?;
        draw_markers(&mut chart, &fig.markers)?;
        let mut entries = Vec::new();
        for (c, row) in seen.iter().enumerate() {
            for (same, &present) in row.iter().enumerate() {
                if !present {
                    continue;
                }
                let text = match (c, same) {
                    (0, _) => "outside the workspace (0 IKS)".to_string(),
                    (8, _) => "8 or more IKS".to_string(),
                    (c, 1) if c >= 3 => format!("{c} IKS, >= 2 in one aspect"),
                    (c, 1) => format!("{c} IKS, both in one aspect"),
                    (c, _) => format!("{c} IKS"),
                };
                entries.push((LegendKind::Patch(count_color(c as u16, 2 * same as u16)), text));
            }
        }
        entries.push((LegendKind::Line(BLACK), "critical values (image of det J = 0)".into()));
        if !fig.markers.is_empty() {
            entries.push((LegendKind::Dot, "poses".into()));
        }
        draw_legend(&right, &entries, &fig.note)
    })
}
