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
pub mod mapview;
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
    /// The slice a picture should draw (`q4=1.0,q5=0.3`) is unusable: the message names the
    /// token and why.
    #[error("{0}")]
    Slice(String),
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
        .x_label_formatter(&|v| num_label(*v, 2))
        .y_label_formatter(&|v| num_label(*v, 2))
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

/// The minus sign of every figure label (U+2212), so tick labels, legends and notes agree.
pub const MINUS: char = '\u{2212}';

/// `v` with `decimals` decimals for a figure label: the typographic minus sign ([`MINUS`]),
/// and never a negative zero (`-0.0` is printed `0.0`).
pub fn num_label(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    // A value that rounds to zero prints without its sign.
    if s.trim_start_matches('-').chars().all(|c| c == '0' || c == '.') {
        return s.trim_start_matches('-').to_string();
    }
    s.replace('-', &MINUS.to_string())
}

/// `text` with every ASCII hyphen-minus that stands for a minus sign (before a digit, after a
/// space, `=`, `(` or the start) replaced by [`MINUS`]: numbers in notes and legends print
/// like the tick labels.
pub fn minus_signs(text: &str) -> String {
    let c: Vec<char> = text.chars().collect();
    let mut out = String::with_capacity(text.len());
    for (i, &ch) in c.iter().enumerate() {
        let before_ok = i == 0 || matches!(c[i - 1], ' ' | '=' | '(' | ',' | '[');
        let after_digit = c.get(i + 1).is_some_and(|d| d.is_ascii_digit() || *d == '.');
        out.push(if ch == '-' && before_ok && after_digit { MINUS } else { ch });
    }
    out
}

/// Break `text` into lines no wider than `max_px` when drawn in `style` on `area` (at spaces;
/// a single word wider than the limit is cut with an ellipsis), so no label runs off a figure.
pub(crate) fn wrap_text<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    text: &str,
    style: &TextStyle,
    max_px: u32,
) -> Vec<String> {
    let width = |s: &str| area.estimate_text_size(s, style).map(|(w, _)| w).unwrap_or(0);
    let mut lines: Vec<String> = Vec::new();
    let mut cur = String::new();
    for word in text.split(' ') {
        let cand = if cur.is_empty() { word.to_string() } else { format!("{cur} {word}") };
        if width(&cand) <= max_px || cur.is_empty() {
            cur = cand;
        } else {
            lines.push(std::mem::take(&mut cur));
            cur = word.to_string();
        }
    }
    lines.push(cur);
    for l in &mut lines {
        while width(l) > max_px && l.chars().count() > 2 {
            l.pop();
            l.pop();
            l.push('…');
        }
    }
    lines
}

/// Label for a multiple of `pi/2` (`-2π`, `-3π/2`, ..., `2π`), else a decimal.
pub fn pi_label(v: f64) -> String {
    let k = v / (std::f64::consts::PI / 2.0);
    if (k - k.round()).abs() > 1e-6 {
        return num_label(v, 2);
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
    use std::f64::consts::FRAC_PI_2 as PI_2;

    #[test]
    fn labels() {
        use std::f64::consts::PI;
        assert_eq!(pi_label(0.0), "0");
        assert_eq!(pi_label(PI), "π");
        assert_eq!(pi_label(-PI / 2.0), "−π/2");
        assert_eq!(pi_label(2.0 * PI), "2π");
        assert_eq!(pi_label(-3.0 * PI / 2.0), "−3π/2");
        assert_eq!(pi_ticks(-PI, PI, 9).len(), 5);
        assert_eq!(pi_label(-1.0), "\u{2212}1.00");
    }

    /// No tick says `-0.0`, and negative numbers use the same minus sign as the pi labels.
    #[test]
    fn no_negative_zero_and_one_minus_sign() {
        assert_eq!(num_label(-0.0, 1), "0.0");
        assert_eq!(num_label(-0.04, 1), "0.0");
        assert_eq!(num_label(-1e-17, 2), "0.00");
        assert_eq!(num_label(-0.2, 1), "\u{2212}0.2");
        assert_eq!(num_label(1.25, 2), "1.25");
        assert!(pi_label(-PI_2).starts_with(MINUS));
        assert_eq!(minus_signs("slice at q4 = -1.218, q5 = 2"), "slice at q4 = \u{2212}1.218, q5 = 2");
        assert_eq!(minus_signs("q0 -> qT, eps = 1e-3"), "q0 -> qT, eps = 1e-3");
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
