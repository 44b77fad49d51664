//! PNG figures, drawn with plotters into a bitmap and written atomically.
//!
//! The font is DejaVu Sans, embedded in the binary (`assets/DejaVuSans.ttf`) and registered
//! once as `"sans-serif"` ([`ensure_font`]); no system font lookup (fontconfig) is needed.
//! Every PNG is drawn into a temporary file next to the target and renamed over it, so a crash
//! never leaves a half-written figure ([`write_png`]).
//!
//! - [`figures::aspect_map`]: joint-space aspect map (paper Figs. 1a, 3a): components coloured,
//!   singular curves, IKS and paths.
//! - [`sweep::classification_map`]: a sweep over two parameters, one cell per robot coloured by
//!   its verdicts.
//! - [`figures::workspace`]: `(rho, z)` workspace section (paper Figs. 1b, 3b): regions coloured
//!   by their number of IKS, critical-value curves.

pub mod figures;
pub mod slice;
pub mod sweep;
pub mod trajectory;

use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use std::sync::OnceLock;

/// The embedded font (DejaVu Sans, Bitstream Vera / DejaVu license).
pub const FONT_BYTES: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// Errors while drawing or writing a figure.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlotError {
    /// The embedded font could not be registered.
    #[error("the embedded font could not be registered")]
    Font,
    /// Drawing failed.
    #[error("drawing `{file}` failed: {msg}")]
    Draw {
        /// Target file.
        file: String,
        /// plotters' message.
        msg: String,
    },
    /// Writing or renaming failed.
    #[error(transparent)]
    File(#[from] crate::files::FileError),
    /// The figure's input is unusable.
    #[error("bad figure input: {0}")]
    Input(String),
}

static FONT_OK: OnceLock<bool> = OnceLock::new();

/// Register the embedded font as `"sans-serif"` (once per process).
pub fn ensure_font() -> Result<(), PlotError> {
    let ok = *FONT_OK.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT_BYTES).is_ok()
            && plotters::style::register_font("sans-serif", FontStyle::Bold, FONT_BYTES).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(PlotError::Font)
    }
}

/// A chart on `area` with numeric axes (tick labels with two decimals, no grid lines, the
/// figures' fonts): the frame of the slice and sweep classification pictures.
pub(crate) fn value_chart<'a, 'b>(
    area: &'a DrawingArea<BitMapBackend<'b>, Shift>,
    title: &str,
    x: (&str, std::ops::Range<f64>),
    y: (&str, std::ops::Range<f64>),
) -> Result<
    ChartContext<
        'a,
        BitMapBackend<'b>,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    String,
> {
    let font = |s: u32| ("sans-serif", s).into_font();
    let e = |e: &dyn std::fmt::Debug| format!("{e:?}");
    let mut chart = ChartBuilder::on(area)
        .caption(title, font(24))
        .margin(16)
        .x_label_area_size(56)
        .y_label_area_size(70)
        .build_cartesian_2d(x.1, y.1)
        .map_err(|x| e(&x))?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(x.0)
        .y_desc(y.0)
        .label_style(font(18))
        .axis_desc_style(font(22))
        .x_label_formatter(&|v| format!("{v:.2}"))
        .y_label_formatter(&|v| format!("{v:.2}"))
        .draw()
        .map_err(|x| e(&x))?;
    Ok(chart)
}

/// Draw a `w x h` PNG with `draw` and write it to `path` atomically (temporary file in the same
/// directory, then rename). Creates the parent directory.
pub fn write_png<F>(path: &Path, w: u32, h: u32, draw: F) -> Result<(), PlotError>
where
    F: FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> Result<(), String>,
{
    ensure_font()?;
    let file = path.display().to_string();
    // The temporary keeps the `.png` extension: the encoder picks the format from it.
    crate::files::write_atomic_with(path, |tmp| {
        let root = BitMapBackend::new(tmp, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| format!("{e:?}"))?;
        draw(&root)?;
        root.present().map_err(|e| format!("{e:?}"))
    })
    .map_err(|e| match e {
        Ok(fe) => PlotError::File(fe),
        Err(msg) => PlotError::Draw { file, msg },
    })
}

/// Label for a multiple of `pi/2` (`-2π`, `-3π/2`, ..., `2π`), else a decimal.
pub fn pi_label(v: f64) -> String {
    let k = v / (std::f64::consts::PI / 2.0);
    if (k - k.round()).abs() > 1e-6 {
        return format!("{v:.2}");
    }
    match k.round() as i64 {
        0 => "0".into(),
        2 => "π".into(),
        -2 => "−π".into(),
        1 => "π/2".into(),
        -1 => "−π/2".into(),
        k if k % 2 == 0 => format!("{}{}π", if k < 0 { "−" } else { "" }, (k / 2).abs()),
        k => format!("{}{}π/2", if k < 0 { "−" } else { "" }, k.abs()),
    }
}

/// Tick positions at multiples of `pi/2` covering `[lo, hi]` (at most `max` of them; coarser
/// multiples of `pi` when there are too many).
pub fn pi_ticks(lo: f64, hi: f64, max: usize) -> Vec<f64> {
    let mut step = std::f64::consts::PI / 2.0;
    loop {
        let a = (lo / step).ceil() as i64;
        let b = (hi / step).floor() as i64;
        if ((b - a + 1) as usize) <= max || step > 100.0 {
            return (a..=b).map(|k| k as f64 * step).collect();
        }
        step *= 2.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels() {
        use std::f64::consts::PI;
        assert_eq!(pi_label(0.0), "0");
        assert_eq!(pi_label(PI), "π");
        assert_eq!(pi_label(-PI / 2.0), "−π/2");
        assert_eq!(pi_label(2.0 * PI), "2π");
        assert_eq!(pi_label(-3.0 * PI / 2.0), "−3π/2");
        assert_eq!(pi_ticks(-PI, PI, 9).len(), 5);
    }

    #[test]
    fn writes_atomically() {
        let dir = std::env::temp_dir().join(format!("cuspidal-plot-{}", std::process::id()));
        let p = dir.join("t.png");
        write_png(&p, 120, 80, |root| {
            root.draw(&Text::new("π q2", (10, 10), ("sans-serif", 16).into_font()))
                .map_err(|e| format!("{e:?}"))?;
            Ok(())
        })
        .unwrap();
        let bytes = std::fs::read(&p).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        let left: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
        assert_eq!(left.len(), 1, "no temporary file left behind");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
