//! Normalised joint jerk and torque over time (paper Figs. 4, 7, 9): two stacked panels, one
//! curve per joint, values divided by their limits so that +-1 is the bound.

use super::{write_png, PlotError};
use plotters::prelude::*;
use std::path::Path;

/// Input of [`jerk_torque`].
#[derive(Clone, Debug)]
pub struct JerkTorqueFigure {
    /// Title above the top panel.
    pub title: String,
    /// Sample times (s).
    pub t: Vec<f64>,
    /// Per joint, the jerk divided by its limit at each sample (dimensionless).
    pub jerk: Vec<Vec<f64>>,
    /// Per joint, the torque divided by its limit at each sample (dimensionless).
    pub torque: Vec<Vec<f64>>,
}

fn err<E: std::fmt::Debug>(e: E) -> String {
    format!("{e:?}")
}

fn font(size: u32) -> TextStyle<'static> {
    ("sans-serif", size).into_font().color(&BLACK)
}

const COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// Draw the two-panel figure (1200 x 900 px) into `path` (PNG, written atomically). The legend
/// (one entry per joint, shared by both panels) stands right of the panels, outside the data.
pub fn jerk_torque(path: &Path, fig: &JerkTorqueFigure) -> Result<(), PlotError> {
    let ns = fig.t.len();
    if ns < 2 || fig.jerk.iter().chain(&fig.torque).any(|s| s.len() != ns) || fig.jerk.len() > COLORS.len() {
        return Err(PlotError::Input(format!("{} samples, series of other lengths or too many joints", ns)));
    }
    let t_end = fig.t[ns - 1].max(1e-9);
    write_png(path, 1200, 900, |root| {
        let title = super::minus_signs(&fig.title);
        let lines = super::wrap_text(root, &title, &font(24), 1160);
        let top = 12 + 30 * lines.len() as i32;
        for (k, l) in lines.iter().enumerate() {
            use plotters::style::text_anchor::{HPos, Pos, VPos};
            root.draw(&Text::new(
                l.clone(),
                (600, 10 + 30 * k as i32),
                font(24).pos(Pos::new(HPos::Center, VPos::Top)),
            ))
            .map_err(err)?;
        }
        let body = root.margin(top as u32, 0, 0, 0);
        let (plots, legend) = body.split_horizontally(1060);
        let panels = plots.split_evenly((2, 1));
        for (area, (series, label)) in
            panels.iter().zip([(&fig.jerk, "jerk / jerk_max"), (&fig.torque, "τ / τ_max")])
        {
            let mut chart = ChartBuilder::on(area)
                .margin(14)
                .x_label_area_size(50)
                .y_label_area_size(70)
                .build_cartesian_2d(0.0..t_end, -1.1..1.1)
                .map_err(err)?;
            chart
                .configure_mesh()
                .x_desc("t (s)")
                .y_desc(label)
                .label_style(font(18))
                .axis_desc_style(font(20))
                .x_label_formatter(&|v| super::num_label(*v, 1))
                .y_label_formatter(&|v| super::num_label(*v, 1))
                .draw()
                .map_err(err)?;
            for (i, s) in series.iter().enumerate() {
                chart
                    .draw_series(LineSeries::new(
                        fig.t.iter().copied().zip(s.iter().copied()),
                        COLORS[i].stroke_width(2),
                    ))
                    .map_err(err)?;
            }
            for lim in [-1.0, 1.0] {
                chart
                    .draw_series(LineSeries::new(
                        vec![(0.0, lim), (t_end, lim)],
                        BLACK.mix(0.5).stroke_width(1),
                    ))
                    .map_err(err)?;
            }
        }
        let mut y = 40;
        legend.draw(&Text::new("joints", (8, y), font(18))).map_err(err)?;
        y += 30;
        for i in 0..fig.jerk.len() {
            legend
                .draw(&PathElement::new(vec![(8, y + 9), (38, y + 9)], COLORS[i].stroke_width(3)))
                .map_err(err)?;
            legend.draw(&Text::new(format!("joint {}", i + 1), (46, y), font(16))).map_err(err)?;
            y += 26;
        }
        y += 10;
        legend
            .draw(&PathElement::new(vec![(8, y + 9), (38, y + 9)], BLACK.mix(0.5).stroke_width(1)))
            .map_err(err)?;
        legend.draw(&Text::new("limit ±1", (46, y), font(16))).map_err(err)?;
        Ok(())
    })
}
