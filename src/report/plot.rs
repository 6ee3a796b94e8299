//! Line and scatter plots as PNG, for `bench --scaling` and `accuracy`: axes, labels, a title, a
//! legend, optional log axes and labelled points, drawn by `plotters` into an RGB buffer.
//!
//! Text goes through `ab_glyph` with DejaVu Sans embedded (the `dejavu` crate), so plotting needs
//! no system font library; the PNG is encoded by `output::image` and written atomically.

use std::ops::Range;
use std::path::Path;
use std::sync::Once;

use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::error::{Error, Result};

/// The font family every text element names; registered once with the embedded DejaVu Sans.
const FONT: &str = "sans-serif";

/// Colours that stay apart on white and for the common colour-vision deficiencies (Okabe & Ito).
pub const PALETTE: [RGBColor; 8] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(120, 120, 120),
    RGBColor(0, 0, 0),
];

/// How a series joins its points.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Line {
    None,
    Solid,
    Dashed,
}

/// The mark drawn at each point.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Marker {
    None,
    Circle,
    Triangle,
    Square,
    Cross,
    /// A large hollow circle, drawn around another marker to highlight it.
    Ring,
}

/// One named series. `labels` is empty or holds one label per point.
#[derive(Clone, Debug)]
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub labels: Vec<String>,
    pub line: Line,
    pub marker: Marker,
    /// An index into `PALETTE` (wrapping).
    pub color: usize,
}

impl Series {
    pub fn new(name: impl Into<String>, points: Vec<(f64, f64)>) -> Series {
        Series {
            name: name.into(),
            points,
            labels: Vec::new(),
            line: Line::Solid,
            marker: Marker::Circle,
            color: 0,
        }
    }

    pub fn line(mut self, line: Line) -> Series {
        self.line = line;
        self
    }

    pub fn marker(mut self, marker: Marker) -> Series {
        self.marker = marker;
        self
    }

    pub fn color(mut self, color: usize) -> Series {
        self.color = color;
        self
    }

    pub fn labels(mut self, labels: Vec<String>) -> Series {
        self.labels = labels;
        self
    }
}

/// A whole plot: one chart, its axes and its series.
#[derive(Clone, Debug)]
pub struct Plot {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub log_x: bool,
    pub log_y: bool,
    pub width: u32,
    pub height: u32,
    pub series: Vec<Series>,
}

impl Plot {
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Plot {
        Plot {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            log_x: false,
            log_y: false,
            width: 1200,
            height: 800,
            series: Vec::new(),
        }
    }
}

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bytes are a valid TrueType font shipped inside the crate; failure is a build defect.
        if plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular()).is_err()
        {
            panic!("embedded DejaVu Sans does not parse");
        }
    });
}

/// The points a log axis can show: positive and finite on every log axis, finite elsewhere.
fn drawable(p: &(f64, f64), log_x: bool, log_y: bool) -> bool {
    p.0.is_finite() && p.1.is_finite() && (!log_x || p.0 > 0.0) && (!log_y || p.1 > 0.0)
}

/// The data range of one axis, padded so that no point sits on the frame.
fn axis_range(values: impl Iterator<Item = f64>, log: bool) -> Range<f64> {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if !(lo <= hi) {
        return if log { 0.1..10.0 } else { 0.0..1.0 };
    }
    if log {
        // A factor of 1.6 either side keeps markers and labels clear of the frame.
        let (lo, hi) = if hi / lo < 10.0 {
            let mid = (lo * hi).sqrt();
            (mid.min(lo) / 3.2, mid.max(hi) * 3.2)
        } else {
            (lo / 1.6, hi * 1.6)
        };
        lo..hi
    } else {
        let span = if hi > lo { hi - lo } else { lo.abs().max(1.0) };
        (lo - 0.08 * span)..(hi + 0.08 * span)
    }
}

/// Renders the plot into 8-bit RGB bytes (`width * height * 3`).
pub fn render_rgb(plot: &Plot) -> Result<Vec<u8>> {
    if plot.width < 200 || plot.height < 150 || plot.width > 8192 || plot.height > 8192 {
        return Err(Error::input(format!(
            "plot size {}x{}: must be between 200x150 and 8192x8192",
            plot.width, plot.height
        )));
    }
    register_font();
    let mut buf = vec![255u8; plot.width as usize * plot.height as usize * 3];
    {
        let root =
            BitMapBackend::with_buffer(&mut buf, (plot.width, plot.height)).into_drawing_area();
        let pts = || {
            plot.series
                .iter()
                .flat_map(|s| s.points.iter())
                .filter(|p| drawable(p, plot.log_x, plot.log_y))
        };
        let xr = axis_range(pts().map(|p| p.0), plot.log_x);
        let yr = axis_range(pts().map(|p| p.1), plot.log_y);
        let r = match (plot.log_x, plot.log_y) {
            (false, false) => draw(&root, plot, xr, yr),
            (true, false) => draw(&root, plot, xr.log_scale(), yr),
            (false, true) => draw(&root, plot, xr, yr.log_scale()),
            (true, true) => draw(&root, plot, xr.log_scale(), yr.log_scale()),
        };
        r.map_err(|e| Error::input(format!("drawing the plot \"{}\" failed: {e}", plot.title)))?;
    }
    Ok(buf)
}

/// Renders the plot as PNG bytes.
pub fn png(plot: &Plot) -> Result<Vec<u8>> {
    let rgb = render_rgb(plot)?;
    crate::output::image::encode_png(plot.width, plot.height, &rgb)
}

/// Renders the plot and writes it to `path` as PNG, atomically.
pub fn write_png(path: &Path, plot: &Plot) -> Result<()> {
    crate::output::image::write_atomic(path, &png(plot)?)
}

type DrawResult<'a> = std::result::Result<(), Box<dyn std::error::Error + 'a>>;

fn draw<'a, X, Y>(
    root: &DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>,
    plot: &Plot,
    x: X,
    y: Y,
) -> DrawResult<'a>
where
    X: AsRangedCoord<Value = f64>,
    Y: AsRangedCoord<Value = f64>,
    X::CoordDescType: ValueFormatter<f64>,
    Y::CoordDescType: ValueFormatter<f64>,
{
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(root)
        .caption(&plot.title, (FONT, 26))
        .margin(16)
        .x_label_area_size(56)
        .y_label_area_size(88)
        .build_cartesian_2d(x, y)?;
    chart
        .configure_mesh()
        .x_desc(&plot.x_label)
        .y_desc(&plot.y_label)
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 18))
        .x_label_formatter(&|v| tick(*v, plot.log_x))
        .y_label_formatter(&|v| tick(*v, plot.log_y))
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(200, 200, 200))
        .draw()?;

    let (log_x, log_y) = (plot.log_x, plot.log_y);
    for s in &plot.series {
        let color = PALETTE[s.color % PALETTE.len()];
        let pts: Vec<(f64, f64)> = s
            .points
            .iter()
            .copied()
            .filter(|p| drawable(p, log_x, log_y))
            .collect();
        let stroke = color.stroke_width(2);
        match s.line {
            Line::Solid => {
                chart.draw_series(LineSeries::new(pts.clone(), stroke))?;
            }
            Line::Dashed => {
                chart.draw_series(DashedLineSeries::new(pts.clone(), 8, 5, stroke))?;
            }
            Line::None => {}
        }
        let filled = color.filled();
        match s.marker {
            Marker::None => {}
            Marker::Circle => {
                chart.draw_series(pts.iter().map(|&p| Circle::new(p, 5, filled)))?;
            }
            Marker::Triangle => {
                chart.draw_series(pts.iter().map(|&p| TriangleMarker::new(p, 7, filled)))?;
            }
            Marker::Square => {
                chart
                    .draw_series(pts.iter().map(|&p| {
                        EmptyElement::at(p) + Rectangle::new([(-5, -5), (5, 5)], filled)
                    }))?;
            }
            Marker::Cross => {
                chart.draw_series(pts.iter().map(|&p| Cross::new(p, 6, color.stroke_width(3))))?;
            }
            Marker::Ring => {
                chart.draw_series(
                    pts.iter()
                        .map(|&p| Circle::new(p, 10, color.stroke_width(2))),
                )?;
            }
        }
    }

    let taken = label_points(root, &chart, plot)?;
    legend(root, &chart, plot, &taken)?;
    root.present()?;
    Ok(())
}

/// The legend's sample of a series, `(x, y)` its left end: a short stroke of its line with its
/// marker in the middle.
fn draw_glyph<'a>(
    root: &DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>,
    (x, y): (i32, i32),
    line: Line,
    marker: Marker,
    color: RGBColor,
) -> DrawResult<'a> {
    let stroke = color.stroke_width(2);
    let mid = (x + GLYPH_W / 2, y);
    match line {
        Line::None => {}
        Line::Solid => root.draw(&PathElement::new(vec![(x, y), (x + GLYPH_W, y)], stroke))?,
        Line::Dashed => {
            for k in 0..3 {
                let x0 = x + k * 11;
                root.draw(&PathElement::new(vec![(x0, y), (x0 + 6, y)], stroke))?;
            }
        }
    }
    let filled = color.filled();
    match marker {
        Marker::None => {}
        Marker::Circle => root.draw(&Circle::new(mid, 5, filled))?,
        Marker::Triangle => root.draw(&TriangleMarker::new(mid, 7, filled))?,
        Marker::Square => root.draw(&Rectangle::new(
            [(mid.0 - 5, y - 5), (mid.0 + 5, y + 5)],
            filled,
        ))?,
        Marker::Cross => root.draw(&Cross::new(mid, 6, color.stroke_width(3)))?,
        Marker::Ring => root.draw(&Circle::new(mid, 10, stroke))?,
    }
    Ok(())
}

/// Width of a legend glyph in pixels.
const GLYPH_W: i32 = 28;

/// Draws the legend box in the corner of the plotting area that covers the fewest markers and
/// labels (`taken`).
fn legend<'a, X, Y>(
    root: &DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>,
    chart: &ChartContext<'_, BitMapBackend<'a>, Cartesian2d<X, Y>>,
    plot: &Plot,
    taken: &[Rect],
) -> DrawResult<'a>
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    let entries: Vec<&Series> = plot.series.iter().filter(|s| !s.name.is_empty()).collect();
    if entries.is_empty() {
        return Ok(());
    }
    let style = TextStyle::from((FONT, 15).into_font()).color(&BLACK);
    let mut text_w = 0;
    let mut row_h = 22;
    for s in &entries {
        let (w, h) = root.estimate_text_size(&s.name, &style)?;
        text_w = text_w.max(w as i32);
        row_h = row_h.max(h as i32 + 6);
    }
    let (pad, gap) = (8, 8);
    let box_w = pad + GLYPH_W + gap + text_w + pad;
    let box_h = pad + row_h * entries.len() as i32 + pad - 6;
    let (ax, ay) = chart.plotting_area().get_pixel_range();
    let inset = 10;
    let corners = [
        (ax.end - inset - box_w, ay.start + inset),
        (ax.start + inset, ay.start + inset),
        (ax.end - inset - box_w, ay.end - inset - box_h),
        (ax.start + inset, ay.end - inset - box_h),
    ];
    let (x0, y0) = *corners
        .iter()
        .min_by_key(|&&(x, y)| {
            let r = (x, y, x + box_w, y + box_h);
            taken.iter().map(|t| overlap(&r, t)).sum::<i64>()
        })
        .expect("four corners");
    root.draw(&Rectangle::new(
        [(x0, y0), (x0 + box_w, y0 + box_h)],
        WHITE.mix(0.9).filled(),
    ))?;
    root.draw(&Rectangle::new(
        [(x0, y0), (x0 + box_w, y0 + box_h)],
        BLACK.stroke_width(1),
    ))?;
    for (k, s) in entries.iter().enumerate() {
        let cy = y0 + pad + row_h * k as i32 + (row_h - 6) / 2;
        let color = PALETTE[s.color % PALETTE.len()];
        draw_glyph(root, (x0 + pad, cy), s.line, s.marker, color)?;
        let (_, h) = root.estimate_text_size(&s.name, &style)?;
        root.draw(&Text::new(
            s.name.clone(),
            (x0 + pad + GLYPH_W + gap, cy - h as i32 / 2),
            style.clone(),
        ))?;
    }
    Ok(())
}

/// A tick label: plain decimals from 0.01 to 1e5 (trailing zeros dropped), `1e-5` style
/// outside; on a log axis, from 1e3 up too, so that a decade axis reads 1e3, 1e4, 1e5.
fn tick(v: f64, log: bool) -> String {
    let a = v.abs();
    if v == 0.0 {
        return "0".into();
    }
    let hi = if log { 1e3 } else { 1e5 };
    if !(1e-2..hi).contains(&a) {
        let exp = a.log10().round();
        // plotters' log ticks mostly sit on 1·10^k; other values keep one decimal of mantissa.
        return if (a / 10f64.powf(exp) - 1.0).abs() < 1e-9 {
            format!("{}1e{}", if v < 0.0 { "-" } else { "" }, exp as i32)
        } else {
            format!("{v:.1e}")
        };
    }
    let s = format!("{v:.3}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// A rectangle in pixels: left, top, right, bottom.
type Rect = (i32, i32, i32, i32);

fn overlap(a: &Rect, b: &Rect) -> i64 {
    let w = (a.2.min(b.2) - a.0.max(b.0)).max(0) as i64;
    let h = (a.3.min(b.3) - a.1.max(b.1)).max(0) as i64;
    w * h
}

/// Writes each series' point labels next to their points, greedily choosing for each label the
/// first of several positions around its point that overlaps no marker and no earlier label.
fn label_points<'a, X, Y>(
    root: &DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>,
    chart: &ChartContext<'_, BitMapBackend<'a>, Cartesian2d<X, Y>>,
    plot: &Plot,
) -> std::result::Result<Vec<Rect>, Box<dyn std::error::Error + 'a>>
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    let font = (FONT, 14).into_font();
    let style = TextStyle::from(font.clone()).color(&BLACK);
    let (log_x, log_y) = (plot.log_x, plot.log_y);
    let area = chart.plotting_area();
    let (ax, ay) = area.get_pixel_range();
    let frame: Rect = (ax.start, ay.start, ax.end, ay.end);
    let mut taken: Vec<Rect> = plot
        .series
        .iter()
        .flat_map(|s| s.points.iter())
        .filter(|p| drawable(p, log_x, log_y))
        .map(|p| {
            let (px, py) = chart.backend_coord(p);
            (px - 6, py - 6, px + 6, py + 6)
        })
        .collect();
    for s in &plot.series {
        for (p, label) in s.points.iter().zip(&s.labels) {
            if label.is_empty() || !drawable(p, log_x, log_y) {
                continue;
            }
            let (px, py) = chart.backend_coord(p);
            let (w, h) = root.estimate_text_size(label, &style)?;
            let (w, h) = (w as i32, h as i32);
            let candidates = [
                (9, -h / 2),
                (-9 - w, -h / 2),
                (-w / 2, -9 - h),
                (-w / 2, 9),
                (9, -h - 4),
                (9, 4),
                (-9 - w, -h - 4),
                (-9 - w, 4),
                (9, -2 * h - 4),
                (9, h + 4),
                (-9 - w, -2 * h - 4),
                (-9 - w, h + 4),
            ];
            let score = |&(dx, dy): &(i32, i32)| {
                let r = (px + dx, py + dy, px + dx + w, py + dy + h);
                let outside = (w * h) as i64 - overlap(&r, &frame);
                let clash: i64 = taken.iter().map(|t| overlap(&r, t)).sum();
                clash + 4 * outside
            };
            let best = candidates
                .iter()
                .find(|c| score(c) == 0)
                .copied()
                .unwrap_or_else(|| {
                    *candidates
                        .iter()
                        .min_by_key(|c| score(c))
                        .expect("non-empty")
                });
            let at = (px + best.0, py + best.1);
            taken.push((at.0, at.1, at.0 + w, at.1 + h));
            root.draw(&Text::new(label.clone(), at, style.clone()))?;
        }
    }
    Ok(taken)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Plot {
        let mut p = Plot::new("test plot", "N", "time (ms)");
        p.log_x = true;
        p.log_y = true;
        p.width = 640;
        p.height = 420;
        p.series.push(Series::new(
            "a",
            vec![(1e3, 0.5), (1e4, 4.0), (1e5, 50.0), (1e6, 700.0)],
        ));
        p.series.push(
            Series::new("b", vec![(2e3, 1.0), (3e5, 30.0)])
                .line(Line::None)
                .marker(Marker::Triangle)
                .color(1)
                .labels(vec!["first".into(), "second".into()]),
        );
        p
    }

    #[test]
    fn plot_png_has_the_requested_size() {
        let dir = std::env::temp_dir().join(format!("wavetrace-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("p.png");
        write_png(&path, &sample()).unwrap();
        let img = image::open(&path).unwrap();
        assert_eq!((img.width(), img.height()), (640, 420));
        let rgb = img.to_rgb8();
        // Something besides the white background was drawn: axes, text, series.
        let dark = rgb
            .pixels()
            .filter(|p| p.0.iter().all(|&c| c < 100))
            .count();
        assert!(dark > 500, "only {dark} dark pixels: axes or text missing");
        let series_a = rgb.pixels().filter(|p| p.0 == [0, 114, 178]).count();
        assert!(series_a > 50, "series colour barely drawn: {series_a}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn plot_rejects_an_absurd_size() {
        let mut p = sample();
        p.width = 10;
        assert!(render_rgb(&p).is_err());
    }

    #[test]
    fn log_axis_skips_points_it_cannot_show() {
        let mut p = sample();
        p.series[0].points.push((0.0, 1.0));
        p.series[0].points.push((1e4, f64::NAN));
        let rgb = render_rgb(&p).unwrap();
        assert_eq!(rgb.len(), 640 * 420 * 3);
    }

    #[test]
    fn tick_labels_are_short() {
        assert_eq!(tick(1000.0, false), "1000");
        assert_eq!(tick(1000.0, true), "1e3");
        assert_eq!(tick(1e6, false), "1e6");
        assert_eq!(tick(1e-5, true), "1e-5");
        assert_eq!(tick(0.01, false), "0.01");
        assert_eq!(tick(1e-3, true), "1e-3");
        assert_eq!(tick(2e-7, true), "2.0e-7");
        assert_eq!(tick(0.25, false), "0.25");
        assert_eq!(tick(2.5, false), "2.5");
    }
}
