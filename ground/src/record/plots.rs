//! PNG figures of a flight from the series its recorder collected:
//! `position.png` — position against the reference p_r per axis, three
//! panels x, y, z over sim time (the seed's Fig. 5) — and `q_hat.png` —
//! Q̂ over sim time (Fig. 6).
//!
//! Drawn with plotters' bitmap backend; text uses DejaVu Sans embedded in
//! the binary (the `dejavu` crate through plotters' `ab_glyph`), so no
//! system font library is needed. A figure without data is still drawn,
//! with empty axes and "(no data)" in its caption.

use super::Series;
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};
use std::ops::Range;
use std::path::Path;
use std::sync::OnceLock;

#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("the embedded font does not load")]
    Font,
    #[error("drawing {path}: {reason}")]
    Draw { path: String, reason: String },
}

const FONT: &str = "sans-serif";
/// The three axes' colours (the position's line).
pub(crate) const AXIS: [RGBColor; 3] =
    [RGBColor(220, 50, 50), RGBColor(40, 160, 40), RGBColor(50, 90, 220)];
/// The reference p_r's line, in every panel.
pub(crate) const REFERENCE: RGBColor = RGBColor(170, 0, 170);

fn font() -> Result<(), PlotError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED
        .get_or_init(|| register_font(FONT, FontStyle::Normal, dejavu::sans::regular()).is_ok());
    if ok {
        Ok(())
    } else {
        Err(PlotError::Font)
    }
}

/// `lo..hi` holding every value, padded by `pad` of its span (at least
/// `min_span` wide, never empty).
fn range(values: impl Iterator<Item = f64>, pad: f64, min_span: f64) -> Range<f64> {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
    if lo > hi {
        return 0.0..1.0;
    }
    let pad = ((hi - lo) * pad).max((min_span - (hi - lo)).max(0.0) / 2.0);
    (lo - pad)..(hi + pad)
}

fn finite(points: impl Iterator<Item = (f64, f64)>) -> Vec<(f64, f64)> {
    points.filter(|(t, v)| t.is_finite() && v.is_finite()).collect()
}

fn draw_error(path: &Path) -> impl Fn(String) -> PlotError + '_ {
    move |reason| PlotError::Draw { path: path.display().to_string(), reason }
}

/// Position (the axis colour) against the reference p_r (magenta) per axis.
pub fn position_png(path: &Path, series: &Series) -> Result<(), PlotError> {
    font()?;
    let err = draw_error(path);
    let e = |x: &dyn std::fmt::Display| err(x.to_string());
    let times = series.position.iter().map(|(t, _)| *t).chain(series.setpoint.iter().map(|s| s.0));
    let t = range(times, 0.0, 1.0);
    let root = BitMapBackend::new(path, (1200, 1000)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let title = if series.position.is_empty() {
        "Position and reference p_r (no data)"
    } else {
        "Position p and reference p_r (the seed's Fig. 5)"
    };
    let root = root.titled(title, (FONT, 26)).map_err(|x| e(&x))?;
    for (i, area) in root.split_evenly((3, 1)).iter().enumerate() {
        let name = ["x", "y", "z"][i];
        let p = finite(series.position.iter().map(|(t, p)| (*t, p[i])));
        let r = finite(series.setpoint.iter().map(|(t, p)| (*t, p[i])));
        let y = range(p.iter().chain(&r).map(|(_, v)| *v), 0.1, 0.2);
        let mut chart = ChartBuilder::on(area)
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(t.clone(), y)
            .map_err(|x| e(&x))?;
        chart
            .configure_mesh()
            .x_desc("sim time (s)")
            .y_desc(format!("{name} (m)"))
            .label_style((FONT, 16))
            .axis_desc_style((FONT, 18))
            .draw()
            .map_err(|x| e(&x))?;
        let color = AXIS[i];
        chart
            .draw_series(LineSeries::new(p, color.stroke_width(2)))
            .map_err(|x| e(&x))?
            .label(name)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(2))
            });
        chart
            .draw_series(LineSeries::new(r, REFERENCE.stroke_width(1)))
            .map_err(|x| e(&x))?
            .label(format!("{name} ref"))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], REFERENCE));
        chart
            .configure_series_labels()
            .label_font((FONT, 16))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(|x| e(&x))?;
    }
    root.present().map_err(|x| e(&x))
}

/// Q̂ over sim time.
pub fn q_hat_png(path: &Path, series: &Series) -> Result<(), PlotError> {
    font()?;
    let err = draw_error(path);
    let e = |x: &dyn std::fmt::Display| err(x.to_string());
    let q = finite(series.q_hat.iter().copied());
    let t = range(q.iter().map(|(t, _)| *t), 0.0, 1.0);
    let y = range(q.iter().map(|(_, v)| *v), 0.1, 1.0);
    let root = BitMapBackend::new(path, (1200, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    // "Q-hat": the font has no precomposed Q̂ and ab_glyph does not
    // compose the combining circumflex.
    let caption = if q.is_empty() { "Q-hat (no data)" } else { "Q-hat (the seed's Fig. 6)" };
    let mut chart = ChartBuilder::on(&root)
        .caption(caption, (FONT, 26))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(80)
        .build_cartesian_2d(t, y)
        .map_err(|x| e(&x))?;
    chart
        .configure_mesh()
        .x_desc("sim time (s)")
        .y_desc("Q-hat")
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 18))
        .draw()
        .map_err(|x| e(&x))?;
    chart.draw_series(LineSeries::new(q, AXIS[2].stroke_width(2))).map_err(|x| e(&x))?;
    root.present().map_err(|x| e(&x))
}
