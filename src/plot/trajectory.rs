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

/// Draw the two-panel figure (1200 x 900 px) into `path` (PNG, written atomically).
pub fn jerk_torque(path: &Path, fig: &JerkTorqueFigure) -> Result<(), PlotError> {
    let ns = fig.t.len();
    if ns < 2 || fig.jerk.iter().chain(&fig.torque).any(|s| s.len() != ns) || fig.jerk.len() > COLORS.len() {
        return Err(PlotError::Input(format!("{} samples, series of other lengths or too many joints", ns)));
    }
    let t_end = fig.t[ns - 1].max(1e-9);
    write_png(path, 1200, 900, |root| {
        let panels = root.split_evenly((2, 1));
        for (p, (area, (series, label))) in
            panels.iter().zip([(&fig.jerk, "jerk / jerk_max"), (&fig.torque, "τ / τ_max")]).enumerate()
        {
            let mut b = ChartBuilder::on(area);
            b.margin(14).x_label_area_size(50).y_label_area_size(70);
            if p == 0 {
                b.caption(&fig.title, font(24));
            }
            let mut chart = b.build_cartesian_2d(0.0..t_end, -1.1..1.1).map_err(err)?;
            chart
                .configure_mesh()
                .x_desc("t (s)")
                .y_desc(label)
                .label_style(font(18))
                .axis_desc_style(font(20))
                .draw()
                .map_err(err)?;
            for (i, s) in series.iter().enumerate() {
                let c = COLORS[i];
                chart
                    .draw_series(LineSeries::new(
                        fig.t.iter().copied().zip(s.iter().copied()),
                        c.stroke_width(2),
                    ))
                    .map_err(err)?
                    .label(format!("joint {}", i + 1))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3)));
            }
            for lim in [-1.0, 1.0] {
                chart
                    .draw_series(LineSeries::new(
                        vec![(0.0, lim), (t_end, lim)],
                        BLACK.mix(0.5).stroke_width(1),
                    ))
                    .map_err(err)?;
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font(font(16))
                .position(SeriesLabelPosition::LowerRight)
                .draw()
                .map_err(err)?;
        }
        Ok(())
    })
}
