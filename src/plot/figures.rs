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
/// curves and labels on top: twenty distinct ones, so a map with up to 40 listed components
/// (20 of each sign) repeats no colour.
const POS_COLORS: [RGBColor; 20] = [
    RGBColor(158, 202, 225),
    RGBColor(161, 217, 155),
    RGBColor(188, 189, 220),
    RGBColor(102, 194, 164),
    RGBColor(107, 174, 214),
    RGBColor(199, 233, 192),
    RGBColor(141, 160, 203),
    RGBColor(127, 205, 187),
    RGBColor(218, 218, 235),
    RGBColor(120, 198, 121),
    RGBColor(198, 219, 239),
    RGBColor(158, 154, 200),
    RGBColor(65, 182, 196),
    RGBColor(204, 236, 230),
    RGBColor(117, 107, 177),
    RGBColor(171, 217, 233),
    RGBColor(173, 221, 142),
    RGBColor(49, 163, 84),
    RGBColor(208, 209, 230),
    RGBColor(33, 113, 181),
];
/// Colours of negative-sign components (oranges, reds, yellows, pinks): twenty distinct ones.
const NEG_COLORS: [RGBColor; 20] = [
    RGBColor(253, 174, 107),
    RGBColor(252, 146, 114),
    RGBColor(254, 217, 118),
    RGBColor(250, 159, 181),
    RGBColor(241, 105, 19),
    RGBColor(253, 208, 162),
    RGBColor(231, 138, 195),
    RGBColor(254, 196, 79),
    RGBColor(244, 109, 67),
    RGBColor(255, 237, 160),
    RGBColor(229, 196, 148),
    RGBColor(252, 187, 161),
    RGBColor(217, 95, 14),
    RGBColor(251, 106, 74),
    RGBColor(254, 178, 76),
    RGBColor(221, 52, 151),
    RGBColor(188, 128, 189),
    RGBColor(215, 181, 216),
    RGBColor(204, 76, 2),
    RGBColor(255, 255, 178),
];
/// How many components of one sign get their own colour; the others are drawn grey.
pub const COLORS_PER_SIGN: usize = 20;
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
                POS_COLORS.get(p - 1).copied().unwrap_or(OTHER)
            } else {
                n += 1;
                NEG_COLORS.get(n - 1).copied().unwrap_or(OTHER)
            }
        })
        .collect()
}

/// One path's trace along its parameter: what holds along the path itself, whatever the slice
/// of the map the picture above it shows.
#[derive(Clone, Debug)]
pub struct PathTrace {
    /// Legend text.
    pub label: String,
    /// Path parameter per sample (time in s, or arc length in rad).
    pub t: Vec<f64>,
    /// `s det(D J)` per sample (`s` the sign at the path's start).
    pub sdet: Vec<f64>,
    /// Distance of each sample from the drawn slice (rad: the largest difference in a joint
    /// the slice fixes, wrapped where the joint is periodic).
    pub slice_distance: Vec<f64>,
}

/// Traces drawn under an aspect map whose picture is a slice (more than two relevant joints):
/// the true `s det(D J)` along each path and its distance from the slice.
#[derive(Clone, Debug)]
pub struct TraceStrip {
    /// Label of the path parameter (with unit).
    pub t_label: String,
    /// The threshold `eps` of the singularity-free condition `s det(D J) >= eps`.
    pub eps: f64,
    /// One trace per path.
    pub traces: Vec<PathTrace>,
}

/// The `det J = 0` line of the trace strip (grey: the first path is black).
const ZERO_LINE: RGBColor = RGBColor(150, 150, 150);

/// Height of the trace strip under an aspect map (px).
const STRIP_H: u32 = 380;

/// Draw the aspect map to `path` (PNG, 1200 x 860 px).
pub fn aspect_map(path: &Path, fig: &AspectFigure) -> Result<(), PlotError> {
    aspect_map_with_traces(path, fig, None)
}

/// Draw the aspect map to `path` with, when `strip` is given, the paths' traces under it
/// (PNG, 1200 x 860 px, or 1200 x 1240 px with the strip).
pub fn aspect_map_with_traces(
    path: &Path,
    fig: &AspectFigure,
    strip: Option<&TraceStrip>,
) -> Result<(), PlotError> {
    let r = &fig.raster;
    if let Some(st) = strip {
        if st.traces.iter().any(|t| t.sdet.len() != t.t.len() || t.slice_distance.len() != t.t.len()) {
            return Err(PlotError::Input("trace series of different lengths".into()));
        }
    }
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
    let height = 860 + strip.map_or(0, |_| STRIP_H);
    write_png(path, 1200, height, |full| {
        let (root, bottom) = full.split_vertically(860);
        let root = &root;
        let (left, right) = root.split_horizontally(860);
        let title = super::minus_signs(&fig.title);
        let mut chart = ChartBuilder::on(&left)
            .caption(
                &title,
                font(if left.estimate_text_size(&title, &font(26)).map_or(0, |s| s.0) > 660 {
                    20
                } else {
                    26
                }),
            )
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
        let px_ids = resample_keep_rare(r.ids, r.nx, r.ny, w as usize, h as usize);
        for yy in 0..h as usize {
            for xx in 0..w as usize {
                let c = color_of(px_ids[yy * w as usize + xx]);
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
        if fig.components.len() >= COLORS_PER_SIGN
            || r.ids.iter().any(|&id| id != NONE && !fig.components.iter().any(|e| e.id == id))
        {
            entries.push((LegendKind::Patch(OTHER), "other components (not listed)".into()));
        }
        entries.push((LegendKind::Line(BLACK), "singular curve det J = 0".into()));
        for (i, p) in fig.paths.iter().enumerate() {
            entries.push((LegendKind::Dashed(PATH_COLORS[i % PATH_COLORS.len()]), p.label.clone()));
        }
        if fig.markers.iter().all(|m| m.label == "q0" || m.label == "qT") {
            if !fig.markers.is_empty() {
                entries.push((LegendKind::Dot, "start q0 and goal qT".into()));
            }
        } else {
            entries.push((LegendKind::Dot, "IKS (filled: in start's component)".into()));
        }
        draw_legend(&right, &entries, &fig.note)?;
        if let Some(st) = strip {
            draw_strip(&bottom, st)?;
        }
        Ok(())
    })
}

/// Resample a raster of ids (`nx x ny`, row 0 at the bottom) to `w x h` pixels (row 0 at the
/// top). Each pixel takes, among the source samples it covers, the id that is rarest in the
/// whole raster: a region thinner than a pixel (a sliver) still shows as at least one pixel
/// (a minimum stroke) instead of vanishing under nearest-neighbour sampling.
pub(crate) fn resample_keep_rare(ids: &[u32], nx: usize, ny: usize, w: usize, h: usize) -> Vec<u32> {
    let mut count: std::collections::HashMap<u32, usize> = std::collections::HashMap::new();
    for &id in ids {
        *count.entry(id).or_insert(0) += 1;
    }
    let mut out = vec![NONE; w * h];
    for yy in 0..h {
        // Pixel row yy (from the top) covers source rows [a, b) from the bottom.
        let r0 = h - 1 - yy;
        let (ya, yb) = ((r0 * ny) / h, (((r0 + 1) * ny).div_ceil(h)).max((r0 * ny) / h + 1).min(ny));
        for xx in 0..w {
            let (xa, xb) = ((xx * nx) / w, (((xx + 1) * nx).div_ceil(w)).max((xx * nx) / w + 1).min(nx));
            let mut best = ids[ya * nx + xa];
            for iy in ya..yb {
                for ix in xa..xb {
                    let id = ids[iy * nx + ix];
                    if count[&id] < count[&best] {
                        best = id;
                    }
                }
            }
            out[yy * w + xx] = best;
        }
    }
    out
}

/// The trace strip: `s det(D J)` along each path (with `eps` and 0), and each path's distance
/// from the slice drawn above.
fn draw_strip<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, st: &TraceStrip) -> Result<(), String> {
    let (left, right) = area.split_horizontally(860);
    let (top, bot) = left.split_vertically(STRIP_H / 2 + 10);
    let t_max = st.traces.iter().flat_map(|t| t.t.iter().copied()).fold(1e-9f64, f64::max);
    let t_min = st.traces.iter().flat_map(|t| t.t.iter().copied()).fold(t_max, f64::min).min(0.0);
    let d_hi = st.traces.iter().flat_map(|t| t.sdet.iter().copied()).fold(st.eps, f64::max);
    let d_lo = st.traces.iter().flat_map(|t| t.sdet.iter().copied()).fold(0.0f64, f64::min);
    let pad = 0.08 * (d_hi - d_lo).max(1e-12);
    let dist_hi =
        st.traces.iter().flat_map(|t| t.slice_distance.iter().copied()).fold(0.05f64, f64::max) * 1.1;
    let panels: [(&DrawingArea<DB, Shift>, &str, (f64, f64)); 2] =
        [(&top, "s det(DJ)", (d_lo - pad, d_hi + pad)), (&bot, "off the slice [rad]", (0.0, dist_hi))];
    for (k, (a, desc, yr)) in panels.into_iter().enumerate() {
        let mut b = ChartBuilder::on(a);
        b.margin_left(16).margin_right(16).margin_top(8).y_label_area_size(76);
        b.x_label_area_size(if k == 1 { 44 } else { 10 });
        let mut chart = b.build_cartesian_2d(t_min..t_max, yr.0..yr.1).map_err(err)?;
        let small = (yr.1 - yr.0) < 0.05;
        let y_fmt = move |v: &f64| {
            if small {
                super::minus_signs(&format!("{v:.1e}"))
            } else {
                super::num_label(*v, 2)
            }
        };
        let x_fmt = |v: &f64| super::num_label(*v, 1);
        let mut mesh = chart.configure_mesh();
        mesh.disable_mesh()
            .y_desc(desc)
            .label_style(font(15))
            .axis_desc_style(font(15))
            .y_labels(5)
            .y_label_formatter(&y_fmt)
            .x_label_formatter(&x_fmt);
        if k == 1 {
            mesh.x_desc(st.t_label.as_str());
        } else {
            mesh.x_labels(0);
        }
        mesh.draw().map_err(err)?;
        if k == 0 {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(t_min, 0.0), (t_max, 0.0)],
                    ZERO_LINE.stroke_width(2),
                )))
                .map_err(err)?;
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(t_min, st.eps), (t_max, st.eps)],
                    8,
                    5,
                    RGBColor(200, 0, 0).stroke_width(2),
                ))
                .map_err(err)?;
        }
        for (i, tr) in st.traces.iter().enumerate() {
            let c = PATH_COLORS[i % PATH_COLORS.len()];
            let ys = if k == 0 { &tr.sdet } else { &tr.slice_distance };
            chart
                .draw_series(LineSeries::new(tr.t.iter().copied().zip(ys.iter().copied()), c.stroke_width(2)))
                .map_err(err)?;
        }
    }
    let mut y = 20;
    let mut entries = vec![
        (
            LegendKind::Dashed(RGBColor(200, 0, 0)),
            format!("eps = {}", super::minus_signs(&format!("{:e}", st.eps))),
        ),
        (LegendKind::Line(ZERO_LINE), "det J = 0".to_string()),
    ];
    for (i, tr) in st.traces.iter().enumerate() {
        let (kmin, min) =
            tr.sdet
                .iter()
                .enumerate()
                .fold((0, f64::INFINITY), |m, (k, &v)| if v < m.1 { (k, v) } else { m });
        let far = tr.slice_distance.iter().copied().fold(0.0, f64::max);
        entries.push((
            LegendKind::Line(PATH_COLORS[i % PATH_COLORS.len()]),
            format!(
                "{}: min s det(DJ) {} at {} = {}; at most {} rad off the slice",
                tr.label,
                super::minus_signs(&format!("{min:.3e}")),
                st.t_label.split(' ').next().unwrap_or("t"),
                super::num_label(tr.t.get(kmin).copied().unwrap_or(0.0), 2),
                super::num_label(far, 2)
            ),
        ));
    }
    right.draw(&Text::new("Along the path", (10, y), ("sans-serif", 20).into_font())).map_err(err)?;
    y += 32;
    for (kind, text) in &entries {
        draw_legend_key(&right, kind, 10, y)?;
        for line in super::wrap_text(&right, text, &font(15), 270) {
            right.draw(&Text::new(line, (50, y), font(15))).map_err(err)?;
            y += 19;
        }
        y += 8;
    }
    Ok(())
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
    use plotters::style::text_anchor::{HPos, Pos, VPos};
    let (px, _) = chart.plotting_area().get_pixel_range();
    for m in markers {
        let style = if m.filled { BLACK.filled() } else { BLACK.stroke_width(2) };
        chart.draw_series(std::iter::once(Circle::new((m.x, m.y), 6, style))).map_err(err)?;
        // A label that would run past the right edge of the plot goes left of its marker.
        let (bx, _) = chart.backend_coord(&(m.x, m.y));
        let label = super::minus_signs(&m.label);
        let w = chart.plotting_area().estimate_text_size(&label, &font(20)).map_or(0, |s| s.0 as i32);
        let text = if bx + 9 + w > px.end {
            Text::new(label, (-9, -22), font(20).pos(Pos::new(HPos::Right, VPos::Top)))
        } else {
            Text::new(label, (9, -22), font(20))
        };
        chart.draw_series(std::iter::once(EmptyElement::at((m.x, m.y)) + text)).map_err(err)?;
    }
    Ok(())
}

fn draw_legend_key<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    kind: &LegendKind,
    x0: i32,
    y: i32,
) -> Result<(), String> {
    match kind {
        LegendKind::Patch(c) => {
            area.draw(&Rectangle::new([(x0, y), (x0 + 30, y + 16)], c.filled())).map_err(err)?;
            area.draw(&Rectangle::new([(x0, y), (x0 + 30, y + 16)], BLACK.stroke_width(1))).map_err(err)?;
        }
        LegendKind::Line(c) => {
            area.draw(&PathElement::new(vec![(x0, y + 8), (x0 + 30, y + 8)], c.stroke_width(2)))
                .map_err(err)?;
        }
        LegendKind::Dashed(c) => {
            for s in [0, 12, 24] {
                area.draw(&PathElement::new(vec![(x0 + s, y + 8), (x0 + s + 7, y + 8)], c.stroke_width(3)))
                    .map_err(err)?;
            }
        }
        LegendKind::Dot => {
            area.draw(&Circle::new((x0 + 15, y + 8), 6, BLACK.filled())).map_err(err)?;
        }
    }
    Ok(())
}

/// The legend panel: entries (wrapped to the panel's width), then the small print. Rows get
/// tighter when there are many entries; entries that still do not fit are counted in a last
/// line ("... and k more") instead of running off the image.
fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[(LegendKind, String)],
    note: &[String],
) -> Result<(), String> {
    let x0 = 10;
    let (aw, ah) = area.dim_in_pixel();
    let text_w = aw.saturating_sub(x0 as u32 + 40 + 8);
    let note_w = aw.saturating_sub(x0 as u32 + 8);
    let note_lines: Vec<String> =
        note.iter().flat_map(|l| super::wrap_text(area, &super::minus_signs(l), &font(15), note_w)).collect();
    let top = 70;
    let avail = ah as i32 - top - 16 - 22 * note_lines.len() as i32 - 8;
    let mut wrapped: Vec<Vec<String>> = Vec::new();
    let mut size = 17;
    let mut row = 30;
    for (fs, r) in [(17u32, 30i32), (16, 25), (15, 22), (14, 20)] {
        size = fs;
        row = r;
        wrapped = entries
            .iter()
            .map(|(_, t)| super::wrap_text(area, &super::minus_signs(t), &font(fs), text_w))
            .collect();
        let need: i32 = wrapped.iter().map(|w| r + (w.len() as i32 - 1) * (fs as i32 + 3)).sum();
        if need <= avail {
            break;
        }
    }
    let mut y = top;
    area.draw(&Text::new("Legend", (x0, y - 36), ("sans-serif", 22).into_font())).map_err(err)?;
    for (k, ((kind, _), lines)) in entries.iter().zip(&wrapped).enumerate() {
        let h = row + (lines.len() as i32 - 1) * (size as i32 + 3);
        if y + h > top + avail && k + 1 < entries.len() {
            area.draw(&Text::new(format!("... and {} more entries", entries.len() - k), (x0, y), font(size)))
                .map_err(err)?;
            y += row;
            break;
        }
        draw_legend_key(area, kind, x0, y)?;
        for (i, l) in lines.iter().enumerate() {
            area.draw(&Text::new(l.clone(), (x0 + 40, y + i as i32 * (size as i32 + 3)), font(size)))
                .map_err(err)?;
        }
        y += h;
    }
    y += 16;
    for line in note_lines {
        area.draw(&Text::new(line, (x0, y), font(15))).map_err(err)?;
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
        // Keys (count class, shared aspect) per section pixel, resampled so thin regions keep
        // at least one pixel.
        let keys: Vec<u32> = (0..s.nx * s.ny)
            .map(|p| {
                let (c, sa) = (s.counts[p], s.same_aspect.get(p).copied().unwrap_or(0));
                (c.min(8) as u32) * 2 + (sa >= 2) as u32
            })
            .collect();
        let px_keys = resample_keep_rare(&keys, s.nx, s.ny, w as usize, hh as usize);
        for yy in 0..hh as usize {
            for xx in 0..w as usize {
                let key = px_keys[yy * w as usize + xx];
                let (c, sa) = ((key / 2) as u16, 2 * (key % 2) as u16);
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
            .x_label_formatter(&|v| super::num_label(*v, 1))
            .y_label_formatter(&|v| super::num_label(*v, 1))
            .draw()
            .map_err(err)?;
        chart
            .draw_series(s.critical.iter().map(|g| {
                PathElement::new(vec![(g[0][0], g[0][1]), (g[1][0], g[1][1])], BLACK.stroke_width(2))
            }))
            .map_err(err)?;
        draw_markers(&mut chart, &fig.markers)?;
        // Legend: only the categories the section has, one entry per colour (counts that
        // share a colour are listed together), with their share of the workspace pixels.
        let _ = seen;
        let mut px = [[0usize; 2]; 9];
        for &k in &keys {
            px[(k / 2) as usize][(k % 2) as usize] += 1;
        }
        let inside: usize = px.iter().skip(1).flatten().sum();
        let mut entries = Vec::new();
        if px[0].iter().sum::<usize>() > 0 {
            entries.push((LegendKind::Patch(WHITE), "outside the workspace (0 IKS)".to_string()));
        }
        for same in 0..2 {
            for group in [1..3, 3..5, 5..7, 7..9] {
                let cs: Vec<usize> = group.clone().filter(|&c| px[c][same] > 0).collect();
                if cs.is_empty() {
                    continue;
                }
                let n: usize = cs.iter().map(|&c| px[c][same]).sum();
                let counts = cs
                    .iter()
                    .map(|&c| if c == 8 { "8+".to_string() } else { c.to_string() })
                    .collect::<Vec<_>>()
                    .join(" or ");
                let share = 100.0 * n as f64 / inside.max(1) as f64;
                let share = if share >= 0.1 { format!("{share:.1} %") } else { format!("{n} px") };
                let text = match (same, cs.iter().all(|&c| c <= 2)) {
                    (0, _) => format!("{counts} IKS ({share})"),
                    (_, true) => format!("{counts} IKS, both in one aspect ({share})"),
                    _ => format!("{counts} IKS, >= 2 in one aspect ({share})"),
                };
                entries.push((LegendKind::Patch(count_color(cs[0] as u16, 2 * same as u16)), text));
            }
        }
        entries.push((LegendKind::Line(BLACK), "critical values (image of det J = 0)".into()));
        if !fig.markers.is_empty() {
            entries.push((LegendKind::Dot, "poses".into()));
        }
        draw_legend(&right, &entries, &fig.note)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Issue 14.12: a map with 19 components (the nonorth3r limits box: 17 with det J > 0)
    /// gives each its own colour.
    #[test]
    fn nineteen_components_get_distinct_colours() {
        let entries: Vec<LegendEntry> = (0..19)
            .map(|i| LegendEntry { id: i, sign: if i < 17 { 1 } else { -1 }, label: String::new() })
            .collect();
        let c = component_colors(&entries);
        let mut seen: Vec<(u8, u8, u8)> = c.iter().map(|c| (c.0, c.1, c.2)).collect();
        seen.sort_unstable();
        seen.dedup();
        assert_eq!(seen.len(), 19);
        assert!(!c.contains(&OTHER));
    }

    /// Issue 14.12: a region one sample wide still covers a pixel after downsampling.
    #[test]
    fn slivers_keep_a_pixel() {
        let (nx, ny) = (100, 10);
        let mut ids = vec![1u32; nx * ny];
        for iy in 0..ny {
            ids[iy * nx + 37] = 2;
        }
        let out = resample_keep_rare(&ids, nx, ny, 30, 10);
        assert!(out.contains(&2), "the sliver vanished");
        assert!(out.iter().filter(|&&i| i == 2).count() <= 2 * 10);
        // Upsampling keeps every id.
        let out = resample_keep_rare(&ids, nx, ny, 250, 25);
        assert!(out.contains(&2) && out.contains(&1));
    }

    /// Legends fit their panel: many entries with long labels draw without error, and the
    /// picture keeps its size.
    #[test]
    fn long_legends_fit() {
        let dir = std::env::temp_dir().join(format!("cuspidal-fig-{}", std::process::id()));
        let png = dir.join("map.png");
        let ids: Vec<u32> = (0..40 * 40).map(|k| (k % 40 / 2) as u32).collect();
        let components: Vec<LegendEntry> = (0..20)
            .map(|i| LegendEntry {
                id: i,
                sign: if i % 2 == 0 { 1 } else { -1 },
                label: format!("#{i} a long legend label that has to wrap onto a second line"),
            })
            .collect();
        let paths: Vec<Polyline> = (0..7)
            .map(|i| Polyline {
                pieces: vec![vec![(0.0, 0.0), (1.0, 0.5 + 0.1 * i as f64)]],
                label: format!("path q0 -> IKS {i} (12.34 rad), a long one"),
            })
            .collect();
        let fig = AspectFigure {
            title: "Aspects of a robot with a title long enough to need a smaller font, q2-q3 slice".into(),
            x_label: "q2 [rad]".into(),
            y_label: "q3 [rad]".into(),
            raster: MapRaster { x_range: (-3.0, 3.0), y_range: (-3.0, 3.0), nx: 40, ny: 40, ids: &ids },
            components,
            curves: &[],
            markers: vec![Marker { x: 2.9, y: 0.0, label: "q0 = 1, 2, 3".into(), filled: true }],
            paths,
            note: vec!["slice at q4 = -1.218, q5 = 2.000".into(); 6],
        };
        let strip = TraceStrip {
            t_label: "t [s]".into(),
            eps: 1e-3,
            traces: vec![PathTrace {
                label: "p".into(),
                t: vec![0.0, 1.0],
                sdet: vec![0.1, 0.2],
                slice_distance: vec![0.0, 1.0],
            }],
        };
        aspect_map_with_traces(&png, &fig, Some(&strip)).unwrap();
        let bytes = std::fs::read(&png).unwrap();
        // PNG IHDR: width and height at bytes 16..24.
        let h = u32::from_be_bytes([bytes[20], bytes[21], bytes[22], bytes[23]]);
        assert_eq!(h, 860 + STRIP_H);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
