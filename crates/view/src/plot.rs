//! Loss curves as PNG, with plotters: training and validation loss per epoch on a log scale.
//!
//! Text needs a TrueType font. plotters' pure-Rust `ab_glyph` path takes one from `MANIFOLD_FONT`
//! or a usual system location (DejaVu or Liberation Sans on Linux, Arial on macOS and Windows).
//! With none, the curve is drawn without labels, and the caller is told.

use std::path::Path;
use std::sync::OnceLock;

use plotters::prelude::*;

use crate::error::{Error, Result};

const FONT_PATHS: [&str; 6] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/System/Library/Fonts/Supplemental/Arial.ttf",
    "C:\\Windows\\Fonts\\arial.ttf",
];

/// Registers a system font with plotters once; whether one was found.
fn font() -> bool {
    static FOUND: OnceLock<bool> = OnceLock::new();
    *FOUND.get_or_init(|| {
        let from_env = std::env::var("MANIFOLD_FONT").ok();
        for path in from_env.iter().map(String::as_str).chain(FONT_PATHS) {
            if let Ok(bytes) = std::fs::read(path) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return true;
                }
            }
        }
        false
    })
}

/// One curve: a name and a value per epoch (non-finite values are left out).
pub struct Series<'a> {
    pub name: &'a str,
    pub values: &'a [f64],
}

/// Whether the picture has its labels (a font was found).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Labels {
    Drawn,
    Missing,
}

/// How many epoch ticks the x axis asks for: every epoch up to 12, then plotters' round steps.
fn epoch_labels(epochs: usize) -> usize {
    epochs.min(12)
}

/// The loss axis's ticks between `lo` and `hi` (positive): labelled ones at 1, 2 and 5 times a power of
/// ten, or at every digit when the range is too narrow for four of those (losses that settle within a
/// decade), or at the powers alone over many decades; and a light grid line at every digit. Plotters'
/// own log axis labelled only 0.010 and 0.020 on a run between 0.004 and 0.02.
fn loss_ticks(lo: f64, hi: f64) -> (Vec<f64>, Vec<f64>) {
    let at = |mantissas: &[f64]| -> Vec<f64> {
        let (first, last) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
        let mut out = Vec::new();
        for k in first..=last {
            for &m in mantissas {
                let v = m * 10f64.powi(k);
                if (lo..=hi).contains(&v) {
                    out.push(v);
                }
            }
        }
        out
    };
    let digits = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0];
    let tenths: Vec<f64> = (10..100).map(|m| f64::from(m) / 10.0).collect();
    let mut bold = at(&[1.0, 2.0, 5.0]);
    if bold.len() < 4 {
        bold = at(&digits);
    }
    if bold.len() < 3 {
        bold = at(&tenths); // a flat curve: its range spans less than one digit
    } else if bold.len() > 10 {
        bold = at(&[1.0]);
    }
    let light = at(&digits);
    (bold, light)
}

/// A tick's label with the decimals its two significant digits need: 0.004, 0.02, 1.1, 5, 20.
fn loss_label(v: f64) -> String {
    let decimals = (-(v.log10() + 1e-9).floor()).max(0.0) as usize + 1;
    let text = format!("{v:.decimals$}");
    text.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// Draws the series against epoch (1-based) on a log axis and writes a 900×500 PNG atomically.
pub fn loss_curve(path: &Path, title: &str, series: &[Series<'_>]) -> Result<Labels> {
    let fail = |e: String| Error::Render(format!("{}: {e}", path.display()));
    let finite = || series.iter().flat_map(|s| s.values.iter().copied().filter(|v| v.is_finite() && *v > 0.0));
    let lo = finite().fold(f64::INFINITY, f64::min);
    let hi = finite().fold(f64::NEG_INFINITY, f64::max);
    if !lo.is_finite() {
        return Err(fail("no positive, finite loss to plot".into()));
    }
    let chart = Chart { title, series, labels: font(), range: (lo * 0.8, hi * 1.25) };
    let (width, height) = (900u32, 500u32);
    let mut buffer = vec![0u8; (width * height * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buffer, (width, height)).into_drawing_area();
        chart.draw(&root).map_err(fail)?;
    }
    let mut pixmap = tiny_skia::Pixmap::new(width, height).ok_or_else(|| fail("image".into()))?;
    for (dst, src) in pixmap.pixels_mut().iter_mut().zip(buffer.chunks_exact(3)) {
        *dst = tiny_skia::ColorU8::from_rgba(src[0], src[1], src[2], 255).premultiply();
    }
    let png = pixmap.encode_png().map_err(|e| fail(e.to_string()))?;
    manifold_motion::fsutil::write_atomic(path, &png).map_err(|source| Error::Io { path: path.into(), source })?;
    Ok(if chart.labels { Labels::Drawn } else { Labels::Missing })
}

/// A loss plot: its series, its title and axis labels where a font was found, and the losses its
/// log axis spans.
struct Chart<'a> {
    title: &'a str,
    series: &'a [Series<'a>],
    labels: bool,
    range: (f64, f64),
}

impl Chart<'_> {
    /// The chart drawn onto `root`: the mesh, each series and, with labels, their legend.
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, plotters::coord::Shift>,
    ) -> std::result::Result<(), String> {
        let (lo, hi) = self.range;
        let epochs = self.series.iter().map(|s| s.values.len()).max().unwrap_or(1).max(2);
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let mut builder = ChartBuilder::on(root);
        builder.margin(20);
        if self.labels {
            builder.caption(self.title, ("sans-serif", 22)).x_label_area_size(40).y_label_area_size(70);
        }
        // Whole epochs on an integer axis: ticks fall on epochs only, never between them.
        let (bold, light) = loss_ticks(lo, hi);
        let loss_axis = (lo..hi).log_scale().with_key_points(bold).with_light_points(light);
        let mut chart = builder.build_cartesian_2d(1u32..epochs as u32, loss_axis).map_err(|e| e.to_string())?;
        let mut mesh = chart.configure_mesh();
        if self.labels {
            mesh.x_desc("epoch")
                .y_desc("loss")
                .x_labels(epoch_labels(epochs))
                .x_label_formatter(&|e| e.to_string())
                .y_label_formatter(&|v| loss_label(*v));
        } else {
            mesh.disable_x_axis().disable_y_axis();
        }
        mesh.draw().map_err(|e| e.to_string())?;
        let colours = [RGBColor(220, 110, 20), RGBColor(40, 110, 210), RGBColor(40, 160, 90)];
        for (k, s) in self.series.iter().enumerate() {
            let colour = colours[k % colours.len()];
            let points = s
                .values
                .iter()
                .enumerate()
                .filter(|(_, v)| v.is_finite() && **v > 0.0)
                .map(|(e, v)| ((e + 1) as u32, *v));
            let drawn =
                chart.draw_series(LineSeries::new(points, colour.stroke_width(2))).map_err(|e| e.to_string())?;
            if self.labels {
                drawn
                    .label(s.name)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
            }
        }
        if self.labels {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(|e| e.to_string())?;
        }
        root.present().map_err(|e| e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use plotters::coord::ranged1d::Ranged;
    use plotters::coord::types::RangedCoordu32;

    /// The x axis's ticks are whole epochs, each labelled once: a 3-epoch run reads `1 2 3`, not
    /// `1 1 1 2 2 2 3`.
    #[test]
    fn epoch_ticks_are_whole_and_distinct() {
        for epochs in [2usize, 3, 7, 12, 25, 400] {
            let axis: RangedCoordu32 = (1u32..epochs as u32).into();
            let ticks = axis.key_points(super::epoch_labels(epochs));
            let mut labels: Vec<String> = ticks.iter().map(u32::to_string).collect();
            assert!(ticks.iter().all(|&t| (1..=epochs as u32).contains(&t)), "{epochs}: {ticks:?}");
            if epochs <= 12 {
                assert_eq!(ticks.len(), epochs, "every epoch of a short run is ticked: {ticks:?}");
            }
            labels.dedup();
            assert_eq!(labels.len(), ticks.len(), "{epochs} epochs: repeated labels {ticks:?}");
        }
    }

    /// The loss axis is labelled three to twelve times, inside its range, each label once: a run that
    /// settles within a decade (0.004–0.02), one that spikes (0.004–0.3), a long one over five decades,
    /// flat ones.
    #[test]
    fn loss_ticks_label_every_range_readably() {
        let ranges = [(0.0035, 0.026), (0.0035, 0.29), (2e-5, 3.0), (0.8, 1.25), (1.0, 1.5625), (12.0, 400.0)];
        for (lo, hi) in ranges {
            let (bold, light) = super::loss_ticks(lo, hi);
            assert!((3..=12).contains(&bold.len()), "{lo}–{hi}: {bold:?}");
            assert!(bold.iter().chain(&light).all(|v| (lo..=hi).contains(v)), "{lo}–{hi}: {bold:?} {light:?}");
            let mut labels: Vec<String> = bold.iter().map(|&v| super::loss_label(v)).collect();
            labels.dedup();
            assert_eq!(labels.len(), bold.len(), "{lo}–{hi}: repeated labels {labels:?}");
        }
        assert_eq!(super::loss_ticks(0.0035, 0.026).0.len(), 8, "0.004 … 0.009, 0.01, 0.02");
        let shown: Vec<String> = [0.004, 0.02, 0.1, 1.1, 5.0, 20.0, 0.0003].map(super::loss_label).to_vec();
        assert_eq!(shown, ["0.004", "0.02", "0.1", "1.1", "5", "20", "0.0003"]);
    }
}
