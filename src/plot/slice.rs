//! A planar task-space slice (6R scans): pixels coloured by their number of IKS, darker where
//! two or more IKS share an aspect.

use super::{write_png, PlotError};
use plotters::prelude::*;
use std::path::Path;

/// The slice figure.
pub struct SliceFigure<'a> {
    /// Title.
    pub title: String,
    /// Horizontal axis label and range (m).
    pub x: (&'a str, f64, f64),
    /// Vertical axis label and range (m).
    pub y: (&'a str, f64, f64),
    /// Pixels per side.
    pub n: usize,
    /// Distinct IKS per pixel (row-major, row 0 at the lowest y).
    pub counts: &'a [u16],
    /// Largest number of IKS in one aspect per pixel.
    pub same_aspect: &'a [u16],
    /// A marked point (x, y) with its label.
    pub marker: Option<(f64, f64, String)>,
    /// Small print under the legend.
    pub note: Vec<String>,
}

fn color(count: u16, same: u16) -> RGBColor {
    let base: [(u8, u8, u8); 9] = [
        (255, 255, 255),
        (222, 235, 247),
        (198, 219, 239),
        (254, 230, 206),
        (253, 208, 162),
        (229, 245, 224),
        (199, 233, 192),
        (239, 237, 245),
        (218, 218, 235),
    ];
    let (r, g, b) = base[(count as usize).min(8)];
    if same >= 2 {
        RGBColor((r as f64 * 0.6) as u8, (g as f64 * 0.6) as u8, (b as f64 * 0.6) as u8)
    } else {
        RGBColor(r, g, b)
    }
}

/// Draw the slice (PNG, 1200 x 860 px).
pub fn task_slice(path: &Path, fig: &SliceFigure) -> Result<(), PlotError> {
    let n = fig.n;
    if fig.counts.len() != n * n || fig.same_aspect.len() != n * n {
        return Err(PlotError::Input("slice raster size".into()));
    }
    let font = |s: u32| ("sans-serif", s).into_font();
    let e = |e: &dyn std::fmt::Debug| format!("{e:?}");
    let (hx, hy) = ((fig.x.2 - fig.x.1) / n as f64, (fig.y.2 - fig.y.1) / n as f64);
    write_png(path, 1200, 860, |root| {
        let (left, right) = root.split_horizontally(860);
        let title = super::minus_signs(&fig.title);
        let mut chart =
            super::value_chart(&left, &title, (fig.x.0, fig.x.1..fig.x.2), (fig.y.0, fig.y.1..fig.y.2))?;
        let mut seen = std::collections::BTreeSet::new();
        chart
            .draw_series((0..n * n).map(|k| {
                let (iy, ix) = (k / n, k % n);
                let (c, s) = (fig.counts[k], fig.same_aspect[k]);
                seen.insert((c.min(8), (s >= 2) as u16));
                let x0 = fig.x.1 + ix as f64 * hx;
                let y0 = fig.y.1 + iy as f64 * hy;
                Rectangle::new([(x0, y0), (x0 + hx, y0 + hy)], color(c, s).filled())
            }))
            .map_err(|x| e(&x))?;
        if let Some((mx, my, label)) = &fig.marker {
            chart
                .draw_series(std::iter::once(Circle::new((*mx, *my), 6, BLACK.filled())))
                .map_err(|x| e(&x))?;
            chart
                .draw_series(std::iter::once(Text::new(label.clone(), (*mx + 2.0 * hx, *my), font(16))))
                .map_err(|x| e(&x))?;
        }
        let mut yy = 60;
        right.draw(&Text::new("Legend", (10, yy - 30), font(22))).map_err(|x| e(&x))?;
        for (c, s) in seen {
            let text = match (c, s) {
                (0, _) => "no IKS (outside, or IK failed)".to_string(),
                (8, 0) => "8 or more IKS".to_string(),
                (8, _) => "8 or more IKS, >= 2 in one aspect".to_string(),
                (c, 0) => format!("{c} IKS, each in its own aspect"),
                (c, _) => format!("{c} IKS, >= 2 in one aspect"),
            };
            right
                .draw(&Rectangle::new([(10, yy), (40, yy + 18)], color(c, 2 * s).filled()))
                .map_err(|x| e(&x))?;
            right
                .draw(&Rectangle::new([(10, yy), (40, yy + 18)], BLACK.stroke_width(1)))
                .map_err(|x| e(&x))?;
            let lines = super::wrap_text(&right, &text, &font(16).into(), 280);
            for (k, l) in lines.iter().enumerate() {
                right.draw(&Text::new(l.clone(), (50, yy + 19 * k as i32), font(16))).map_err(|x| e(&x))?;
            }
            yy += 28 + 19 * (lines.len() as i32 - 1);
        }
        yy += 20;
        // Notes wrapped to the panel, so none runs off the image.
        for line in &fig.note {
            for l in super::wrap_text(&right, &super::minus_signs(line), &font(15).into(), 320) {
                right.draw(&Text::new(l, (10, yy), font(15))).map_err(|x| e(&x))?;
                yy += 22;
            }
        }
        Ok(())
    })
}
