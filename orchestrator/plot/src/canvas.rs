//! What every figure shares: the 1200×800 canvas, the embedded font, the
//! palette, text sizes, PNG encoding and axis-range helpers.

use std::fs::File;
use std::io::BufWriter;
use std::path::Path;
use std::sync::Once;

use anyhow::{Context, Result, anyhow};
use plotters::coord::ranged1d::ValueFormatter;
use plotters::coord::{CoordTranslate, Shift};
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};

use super::text::{Canvas, FONT};

/// Every figure's size, px: readable on a screen and in a document.
pub const SIZE: (u32, u32) = (1200, 800);

/// The family name the figures ask for; registered once per process.
pub const FAMILY: &str = "sans-serif";

pub type Area<'a> = DrawingArea<Canvas<'a>, Shift>;

fn register() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // plotters sizes text (legends, label areas) with this font; the
        // Canvas backend draws it. Only the regular face is embedded: plotters
        // falls back to it for bold and italic requests.
        if register_font(FAMILY, FontStyle::Normal, FONT).is_err() {
            panic!("the embedded DejaVu Sans is a valid TrueType font");
        }
    });
}

pub fn title_font() -> TextStyle<'static> {
    (FAMILY, 30).into_font().into()
}
pub fn axis_font() -> TextStyle<'static> {
    (FAMILY, 22).into_font().into()
}
pub fn tick_font() -> TextStyle<'static> {
    (FAMILY, 18).into_font().into()
}
pub fn legend_font() -> TextStyle<'static> {
    (FAMILY, 18).into_font().into()
}
pub fn note_font() -> TextStyle<'static> {
    (FAMILY, 17).into_font().color(&RGBColor(70, 70, 70))
}

/// Draw a figure into an RGB buffer and write it as a PNG at `path`.
pub fn render(path: &Path, draw: impl FnOnce(&Area) -> Result<()>) -> Result<()> {
    register();
    let (w, h) = SIZE;
    let mut buf = vec![0u8; (w * h * 3) as usize];
    {
        let root = Canvas::new(BitMapBackend::with_buffer(&mut buf, (w, h))).into_drawing_area();
        root.fill(&WHITE).map_err(draw_err)?;
        draw(&root).with_context(|| format!("drawing {}", path.display()))?;
        root.present().map_err(draw_err)?;
    }
    write_png(path, w, h, &buf)
}

/// plotters' errors borrow nothing but are not all `Sync`; keep the text.
pub fn draw_err<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow!("plotting: {e}")
}

/// Encode with the `png` crate directly: plotters' own encoder would bring
/// in the whole `image` crate, doubling the build time of the figures.
fn write_png(path: &Path, w: u32, h: u32, rgb: &[u8]) -> Result<()> {
    let file = File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut enc = png::Encoder::new(BufWriter::new(file), w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut writer = enc
        .write_header()
        .with_context(|| format!("writing {}", path.display()))?;
    writer
        .write_image_data(rgb)
        .with_context(|| format!("writing {}", path.display()))?;
    writer
        .finish()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Distinct, print-safe colours for UAVs (the common ten-colour cycle).
const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

pub fn agent_color(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// Target j (by position among the run's target ids): its colour in every
/// figure, the ten-colour cycle, so that targets are told apart at a
/// glance. A target is drawn as a pale band of it with a dark centre line
/// ([`tint`], [`shade`]), so it never reads as a UAV's thin line.
pub fn target_color(j: usize) -> RGBColor {
    PALETTE[j % PALETTE.len()]
}

/// `c` moved a fraction `f` of the way to white: an opaque tint (no alpha,
/// so a thick path does not darken where its segments overlap).
pub fn tint(c: RGBColor, f: f64) -> RGBColor {
    let m = |v: u8| (f64::from(v) + (255.0 - f64::from(v)) * f).round() as u8;
    RGBColor(m(c.0), m(c.1), m(c.2))
}

/// `c` darkened to a fraction `f` of its brightness.
pub fn shade(c: RGBColor, f: f64) -> RGBColor {
    let m = |v: u8| (f64::from(v) * f).round() as u8;
    RGBColor(m(c.0), m(c.1), m(c.2))
}

/// `[lo, hi]` of the finite values, or `None`.
pub fn extent(xs: impl IntoIterator<Item = f64>) -> Option<(f64, f64)> {
    xs.into_iter()
        .filter(|x| x.is_finite())
        .fold(None, |acc, x| match acc {
            None => Some((x, x)),
            Some((lo, hi)) => Some((lo.min(x), hi.max(x))),
        })
}

/// Pad a range by `frac` of its width on both sides; a point becomes a unit
/// range so that the axis still has ticks.
pub fn padded((lo, hi): (f64, f64), frac: f64) -> (f64, f64) {
    let w = hi - lo;
    if w <= f64::EPSILON * hi.abs().max(1.0) {
        let d = (lo.abs() * 0.05).max(1.0);
        return (lo - d, hi + d);
    }
    (lo - w * frac, hi + w * frac)
}

/// Widen the shorter side of x/y so one metre is as long on both axes in a
/// plotting area of `px` pixels: a map whose shapes are not distorted.
pub fn equal_aspect(x: (f64, f64), y: (f64, f64), px: (u32, u32)) -> ((f64, f64), (f64, f64)) {
    let (pw, ph) = (px.0.max(1) as f64, px.1.max(1) as f64);
    let (wx, wy) = (x.1 - x.0, y.1 - y.0);
    let scale = (wx / pw).max(wy / ph);
    let (nx, ny) = (scale * pw, scale * ph);
    let (cx, cy) = ((x.0 + x.1) / 2.0, (y.0 + y.1) / 2.0);
    (
        (cx - nx / 2.0, cx + nx / 2.0),
        (cy - ny / 2.0, cy + ny / 2.0),
    )
}

/// Tick labels with as many decimals as an axis spanning `span` needs
/// (plotters' default prints "2000.0" on a 3 km axis).
pub fn tick_fmt(span: f64) -> impl Fn(&f64) -> String {
    let step = span.abs() / 10.0;
    let decimals = if step >= 1.0 || step <= 0.0 || !step.is_finite() {
        0
    } else {
        (-step.log10().floor()) as usize
    };
    move |v: &f64| {
        let mut s = format!("{v:.decimals$}");
        // "8.0" says no more than "8".
        if s.contains('.') {
            s = s.trim_end_matches('0').trim_end_matches('.').to_string();
        }
        // "-0" reads as a bug.
        if s.trim_start_matches('-').chars().all(|c| c == '0') {
            "0".to_string()
        } else {
            s
        }
    }
}

/// Every figure's legend: the legend font in a translucent white box with a
/// grey border, at `pos`, `margin` px from the plot's edge.
pub fn draw_legend<'a, 'b: 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, Canvas<'b>, CT>,
    pos: SeriesLabelPosition,
    margin: u32,
) -> Result<()> {
    chart
        .configure_series_labels()
        .position(pos)
        .margin(margin)
        .label_font(legend_font())
        .background_style(WHITE.mix(0.9))
        .border_style(RGBColor(150, 150, 150))
        .draw()
        .map_err(draw_err)
}

/// Every chart's grid: tick labels by `fx` and `fy`, the axis and tick
/// fonts, light grey grid lines, and the axis captions (`x_desc` none where
/// a panel has no x caption).
pub fn draw_mesh<X, Y>(
    chart: &mut ChartContext<'_, Canvas<'_>, Cartesian2d<X, Y>>,
    fx: &dyn Fn(&X::ValueType) -> String,
    fy: &dyn Fn(&Y::ValueType) -> String,
    x_desc: Option<&str>,
    y_desc: &str,
) -> Result<()>
where
    X: Ranged + ValueFormatter<X::ValueType>,
    Y: Ranged + ValueFormatter<Y::ValueType>,
{
    let mut mesh = chart.configure_mesh();
    mesh.x_label_formatter(fx)
        .y_label_formatter(fy)
        .y_desc(y_desc)
        .axis_desc_style(axis_font())
        .label_style(tick_font())
        .light_line_style(RGBColor(235, 235, 235));
    if let Some(x) = x_desc {
        mesh.x_desc(x);
    }
    mesh.draw().map_err(draw_err)
}

/// A short legend swatch: a line segment in `style`.
pub fn swatch(style: ShapeStyle) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style)
}

/// A dashed legend swatch (baseline runs), as a closure for `.legend(..)`:
/// two short segments relative to the legend entry's anchor.
macro_rules! dashed_swatch {
    ($style:expr) => {{
        let st: ShapeStyle = $style;
        move |(x, y): (i32, i32)| {
            EmptyElement::at((x, y))
                + PathElement::new(vec![(0, 0), (9, 0)], st)
                + PathElement::new(vec![(15, 0), (24, 0)], st)
        }
    }};
}
pub(crate) use dashed_swatch;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equal_aspect_keeps_the_data_and_squares_the_scale() {
        let ((x0, x1), (y0, y1)) = equal_aspect((0.0, 100.0), (0.0, 10.0), (1000, 500));
        assert!(x0 <= 0.0 && x1 >= 100.0 && y0 <= 0.0 && y1 >= 10.0);
        let sx = (x1 - x0) / 1000.0;
        let sy = (y1 - y0) / 500.0;
        assert!((sx - sy).abs() < 1e-12);
    }

    #[test]
    fn ticks_have_the_decimals_the_axis_needs() {
        assert_eq!(tick_fmt(3000.0)(&2000.0), "2000");
        assert_eq!(tick_fmt(3000.0)(&-0.2), "0");
        assert_eq!(tick_fmt(1.4)(&0.2), "0.2");
        assert_eq!(tick_fmt(6.5)(&8.0), "8");
        assert_eq!(tick_fmt(6.5)(&2.5), "2.5");
        assert_eq!(tick_fmt(0.05)(&0.015), "0.015");
    }

    #[test]
    fn extent_and_padding() {
        assert_eq!(extent([3.0, f64::NAN, -1.0, 2.0]), Some((-1.0, 3.0)));
        assert_eq!(extent(Vec::<f64>::new()), None);
        let (lo, hi) = padded((5.0, 5.0), 0.1);
        assert!(lo < 5.0 && hi > 5.0);
        assert_eq!(padded((0.0, 10.0), 0.1), (-1.0, 11.0));
    }
}
