//! Figures as data (panels of series), drawn with plotters to PNG (bitmap backend) and SVG.
//! Text uses a bundled subset of DejaVu Sans (`assets/fonts/`, through plotters' ab_glyph
//! backend), so no system font or fontconfig is needed.

use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans-subset.ttf");

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Style {
    Line,
    Dashed,
    Points,
    /// Points with vertical bars from `lo` to `hi` (see [`Series::bars`]).
    ErrorBars,
    /// Bars from 0 to y, centred at x.
    Bars,
    /// Outlines of circles of radius `r` (see [`Series::bars`]: lo = radius) at each point.
    Circles,
    /// A closed outline through the points (a footprint).
    Outline,
    /// A thin grey line (a surface seen edge-on).
    Surface,
}

#[derive(Debug, Clone)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    /// For error bars: (lo, hi) per point; for circles: (radius, _).
    pub bars: Vec<(f64, f64)>,
    pub style: Style,
    /// Index into the palette (series that belong together share one).
    pub colour: usize,
}

impl Series {
    pub fn new(
        label: impl Into<String>,
        points: Vec<(f64, f64)>,
        style: Style,
        colour: usize,
    ) -> Series {
        Series {
            label: label.into(),
            points,
            bars: Vec::new(),
            style,
            colour,
        }
    }
}

/// A horizontal reference line (a limit, a criterion).
#[derive(Debug, Clone)]
pub struct HLine {
    pub label: String,
    pub y: f64,
}

#[derive(Debug, Clone, Default)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    pub hlines: Vec<HLine>,
    /// Names for integer x positions (bar charts).
    pub x_names: Vec<String>,
    /// Same scale on both axes (maps).
    pub equal_aspect: bool,
    /// y range forced to include this interval.
    pub y_include: Option<(f64, f64)>,
    /// y values are counts: integer ticks only.
    pub integer_y: bool,
    /// The least span of each axis (data units; 0: none): a motion of micrometres is drawn
    /// as the dot it is, not stretched to fill the panel.
    pub min_span: f64,
    /// Shown instead of a chart (e.g. "no failures"): the panel has nothing to plot.
    pub note: Option<String>,
}

/// A figure: a title and panels stacked in `columns` columns.
#[derive(Debug, Clone)]
pub struct Figure {
    /// File stem (`<name>.png`, `<name>.svg`).
    pub name: String,
    pub title: String,
    pub panels: Vec<Panel>,
    pub columns: usize,
    /// Pixels of one panel.
    pub panel_size: (u32, u32),
}

const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

fn colour(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

fn range(v: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for x in v.filter(|x| x.is_finite()) {
        lo = lo.min(x);
        hi = hi.max(x);
    }
    (lo <= hi).then_some((lo, hi))
}

/// The range widened by 5% each side; a range of one value (all zero, say) becomes that
/// value ± 10% of it, or ± 1 about zero, so the axis has ticks that differ.
fn pad((lo, hi): (f64, f64)) -> (f64, f64) {
    let scale = hi.abs().max(lo.abs());
    if hi - lo <= 1e-9 * scale.max(1e-300) {
        let c = (lo + hi) / 2.0;
        let half = if scale < 1e-12 { 1.0 } else { 0.1 * scale };
        return (c - half, c + half);
    }
    let d = hi - lo;
    (lo - 0.05 * d, hi + 0.05 * d)
}

/// A tick label for people: as many decimals as the tick spacing needs, no "-0".
pub fn tick(v: f64, step: f64) -> String {
    let decimals = if step > 0.0 && step.is_finite() {
        (-step.log10().floor()).clamp(0.0, 9.0) as usize
    } else {
        2
    };
    let s = format!("{v:.decimals$}");
    if s.trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        s.trim_start_matches('-').to_string()
    } else {
        s
    }
}

/// Characters of `text` the bundled font has no glyph for (they would show as boxes).
pub fn missing_glyphs(text: &str) -> Vec<char> {
    use ab_glyph::Font;
    let Ok(font) = ab_glyph::FontRef::try_from_slice(FONT) else {
        return text.chars().collect();
    };
    let mut out: Vec<char> = text
        .chars()
        .filter(|c| !c.is_whitespace() && font.glyph_id(*c).0 == 0)
        .collect();
    out.dedup();
    out
}

/// Draws `text` centred at the top of `area` in the largest size from `max` down to `min`
/// px that fits its width, on two lines (split at a pause near the middle) when one does
/// not fit at `min`; returns the area below it.
fn titled<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    text: &str,
    max: u32,
    min: u32,
) -> Result<DrawingArea<DB, Shift>, String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let avail = area.dim_in_pixel().0.saturating_sub(16);
    let fits = |t: &str, size: u32| {
        area.estimate_text_size(t, &TextStyle::from(("sans-serif", size).into_font()))
            .map(|(w, _)| w <= avail)
            .unwrap_or(true)
    };
    if let Some(size) = (min..=max).rev().find(|s| fits(text, *s)) {
        return area.titled(text, ("sans-serif", size)).map_err(e);
    }
    let (a, b) = split_line(text);
    let size = (min.saturating_sub(2)..=max)
        .rev()
        .find(|s| fits(&a, *s) && fits(&b, *s))
        .unwrap_or(min.saturating_sub(2));
    let area = area.titled(&a, ("sans-serif", size)).map_err(e)?;
    area.titled(&b, ("sans-serif", size)).map_err(e)
}

/// Two lines of `text`, split after the pause (": ", "; ", ", ", " (", " ") nearest its
/// middle.
fn split_line(text: &str) -> (String, String) {
    let mid = text.chars().count() / 2;
    let mut best: Option<(usize, usize, usize)> = None; // (distance, byte index, rank)
    for (rank, pat) in [": ", "; ", ", ", " (", " "].iter().enumerate() {
        for (i, _) in text.match_indices(pat) {
            let at = if *pat == " (" { i } else { i + pat.len() - 1 };
            let d = text[..at].chars().count().abs_diff(mid);
            // A stronger pause may be a little further from the middle.
            let score = d + 4 * rank;
            if best.is_none_or(|b| score < b.0) {
                best = Some((score, at, rank));
            }
        }
    }
    match best {
        Some((_, at, _)) => (
            text[..at].trim_end().to_string(),
            text[at..].trim_start().to_string(),
        ),
        None => (text.to_string(), String::new()),
    }
}

/// The most points a series keeps (every k-th point beyond: a figure, not the data).
pub const MAX_POINTS: usize = 1200;

fn thin(s: &Series) -> Series {
    let k = s.points.len().div_ceil(MAX_POINTS).max(1);
    if k == 1 || s.style == Style::Bars {
        return s.clone();
    }
    let mut t = s.clone();
    t.points = s.points.iter().step_by(k).copied().collect();
    t.bars = s.bars.iter().step_by(k).copied().collect();
    t
}

fn draw_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, p: &Panel) -> Result<(), String> {
    let mut p = p.clone();
    p.series = p.series.iter().map(thin).collect();
    let p = &p;
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let area = &titled(area, &p.title, 17, 12)?;
    if let Some(note) = &p.note {
        let (w, h) = area.dim_in_pixel();
        let style = TextStyle::from(("sans-serif", 18).into_font())
            .color(&RGBColor(90, 90, 90))
            .pos(plotters::style::text_anchor::Pos::new(
                plotters::style::text_anchor::HPos::Center,
                plotters::style::text_anchor::VPos::Center,
            ));
        area.draw_text(note, &style, (w as i32 / 2, h as i32 / 2))
            .map_err(e)?;
        return Ok(());
    }
    let xs = p.series.iter().flat_map(|s| {
        s.points.iter().enumerate().flat_map(move |(i, pt)| {
            let r = if s.style == Style::Circles {
                s.bars.get(i).map(|b| b.0).unwrap_or(0.0)
            } else {
                0.0
            };
            [pt.0 - r, pt.0 + r]
        })
    });
    let mut xr = range(xs).unwrap_or((0.0, 1.0));
    if !p.x_names.is_empty() {
        xr = (-0.5, p.x_names.len() as f64 - 0.5);
    }
    let ys = p
        .series
        .iter()
        .flat_map(|s| {
            s.points.iter().enumerate().flat_map(move |(i, pt)| {
                let b = s.bars.get(i).copied();
                match (s.style, b) {
                    (Style::ErrorBars, Some((lo, hi))) => vec![pt.1, lo, hi],
                    (Style::Circles, Some((r, _))) => vec![pt.1 - r, pt.1 + r],
                    (Style::Bars, _) => vec![0.0, pt.1],
                    _ => vec![pt.1],
                }
            })
        })
        .chain(p.hlines.iter().map(|h| h.y))
        .chain(p.y_include.into_iter().flat_map(|(a, b)| [a, b]));
    let mut yr = range(ys).unwrap_or((0.0, 1.0));
    let widen = |(lo, hi): (f64, f64)| {
        let c = (lo + hi) / 2.0;
        let half = ((hi - lo) / 2.0).max(p.min_span / 2.0);
        (c - half, c + half)
    };
    if p.x_names.is_empty() {
        xr = pad(widen(xr));
    }
    yr = pad(widen(yr));
    // Where the legend goes; with data under it in every corner, headroom above the data.
    let (mut legend, crowded, legend_h) = legend_corner(p, xr, yr, area.dim_in_pixel());
    if crowded && !p.series.iter().all(|s| s.label.is_empty()) {
        yr.1 += legend_h * (1.0 + LEGEND_GAP);
        legend = SeriesLabelPosition::UpperRight;
    }
    if p.equal_aspect {
        // Widen the shorter range so one metre is as long on both axes.
        let (w, h) = area.dim_in_pixel();
        let (w, h) = ((w as f64 - 70.0).max(1.0), (h as f64 - 80.0).max(1.0));
        let (dx, dy) = (xr.1 - xr.0, yr.1 - yr.0);
        if dx / w > dy / h {
            let c = (yr.0 + yr.1) / 2.0;
            yr = (c - dx * h / w / 2.0, c + dx * h / w / 2.0);
        } else {
            let c = (xr.0 + xr.1) / 2.0;
            xr = (c - dy * w / h / 2.0, c + dy * w / h / 2.0);
        }
    }
    let mut chart = ChartBuilder::on(area)
        .margin(8)
        .x_label_area_size(if p.x_names.is_empty() { 38 } else { 70 })
        .y_label_area_size(62)
        .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
        .map_err(e)?;
    let names = p.x_names.clone();
    let (x_step, y_step) = ((xr.1 - xr.0) / 10.0, (yr.1 - yr.0) / 10.0);
    let integer_y = p.integer_y;
    let y_formatter = move |y: &f64| {
        if integer_y {
            let i = y.round();
            if (y - i).abs() < 1e-6 {
                format!("{i:.0}")
            } else {
                String::new()
            }
        } else {
            tick(*y, y_step)
        }
    };
    let x_formatter = move |x: &f64| tick(*x, x_step);
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(&p.x_label)
        .y_desc(&p.y_label)
        .label_style(("sans-serif", 12))
        .axis_desc_style(("sans-serif", 13))
        .light_line_style(RGBColor(240, 240, 240))
        .max_light_lines(1)
        .y_label_formatter(&y_formatter);
    let formatter = move |x: &f64| {
        let i = x.round();
        if (x - i).abs() < 1e-6 && i >= 0.0 {
            names.get(i as usize).cloned().unwrap_or_default()
        } else {
            String::new()
        }
    };
    if !p.x_names.is_empty() {
        mesh.x_labels(p.x_names.len() * 2 + 1)
            .x_label_formatter(&formatter);
    } else {
        mesh.x_label_formatter(&x_formatter);
    }
    mesh.draw().map_err(e)?;
    for s in &p.series {
        let c = colour(s.colour);
        let style = c.stroke_width(2);
        let pts = s.points.iter().copied();
        let anno = match s.style {
            Style::Line => chart.draw_series(LineSeries::new(pts, style)).map_err(e)?,
            Style::Dashed => chart
                .draw_series(DashedLineSeries::new(pts, 6, 4, c.stroke_width(1)))
                .map_err(e)?,
            Style::Points => chart
                .draw_series(pts.map(|p| Circle::new(p, 3, c.filled())))
                .map_err(e)?,
            Style::ErrorBars => {
                chart
                    .draw_series(s.points.iter().zip(&s.bars).map(|(p, (lo, hi))| {
                        ErrorBar::new_vertical(p.0, *lo, p.1, *hi, c.stroke_width(2), 8)
                    }))
                    .map_err(e)?;
                chart
                    .draw_series(pts.map(|p| Circle::new(p, 4, c.filled())))
                    .map_err(e)?
            }
            Style::Bars => chart
                .draw_series(pts.map(|(x, y)| {
                    Rectangle::new([(x - 0.35, 0.0), (x + 0.35, y)], c.mix(0.8).filled())
                }))
                .map_err(e)?,
            Style::Outline => {
                let mut ring = s.points.clone();
                ring.extend(s.points.first().copied());
                chart
                    .draw_series(std::iter::once(PathElement::new(ring, c.stroke_width(2))))
                    .map_err(e)?
            }
            Style::Surface => {
                let grey = RGBColor(110, 110, 110);
                chart
                    .draw_series(LineSeries::new(pts, grey.stroke_width(4)))
                    .map_err(e)?
            }
            Style::Circles => {
                // Outlines as polygons in data coordinates (a circle stays round on an
                // equal-aspect panel).
                chart
                    .draw_series(s.points.iter().zip(&s.bars).map(|(p, (r, _))| {
                        let ring: Vec<(f64, f64)> = (0..=36)
                            .map(|k| {
                                let a = k as f64 * std::f64::consts::TAU / 36.0;
                                (p.0 + r * a.cos(), p.1 + r * a.sin())
                            })
                            .collect();
                        PathElement::new(ring, c.stroke_width(2))
                    }))
                    .map_err(e)?
            }
        };
        if !s.label.is_empty() {
            let c = if s.style == Style::Surface {
                RGBColor(110, 110, 110)
            } else {
                c
            };
            anno.label(s.label.clone()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(3))
            });
        }
    }
    for (i, h) in p.hlines.iter().enumerate() {
        let c = RGBColor(90, 90, 90);
        let (x0, x1) = (xr.0, xr.1);
        chart
            .draw_series(DashedLineSeries::new(
                [(x0, h.y), (x1, h.y)],
                8,
                5,
                c.stroke_width(if i == 0 { 2 } else { 1 }),
            ))
            .map_err(e)?
            .label(h.label.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
    }
    if p.series.iter().any(|s| !s.label.is_empty()) || !p.hlines.is_empty() {
        chart
            .configure_series_labels()
            .position(legend)
            .label_font(("sans-serif", 11))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(180, 180, 180))
            .draw()
            .map_err(e)?;
    }
    Ok(())
}

/// The corner of the plot with the fewest data points under the legend's box (its size
/// estimated from its labels and the panel's `pixels`), for the legend; the upper right on
/// a tie.
fn legend_corner(
    p: &Panel,
    xr: (f64, f64),
    yr: (f64, f64),
    pixels: (u32, u32),
) -> (SeriesLabelPosition, bool, f64) {
    let labels: Vec<&str> = p
        .series
        .iter()
        .map(|s| s.label.as_str())
        .chain(p.hlines.iter().map(|h| h.label.as_str()))
        .filter(|l| !l.is_empty())
        .collect();
    let chars = labels.iter().map(|l| l.chars().count()).max().unwrap_or(0);
    let (box_w, box_h) = (
        LEGEND_CHAR_PX * chars as f64 + LEGEND_PAD_PX,
        LEGEND_ROW_PX * labels.len() as f64 + LEGEND_PAD_PX / 2.0,
    );
    let (plot_w, plot_h) = (
        (pixels.0 as f64 - 70.0).max(1.0),
        (pixels.1 as f64 - 60.0).max(1.0),
    );
    let (w, h) = (
        (box_w / plot_w).min(1.0) * (xr.1 - xr.0),
        (box_h / plot_h).min(1.0) * (yr.1 - yr.0),
    );
    let corners = [
        (SeriesLabelPosition::UpperRight, xr.1 - w, yr.1 - h),
        (SeriesLabelPosition::UpperLeft, xr.0, yr.1 - h),
        (SeriesLabelPosition::LowerRight, xr.1 - w, yr.0),
        (SeriesLabelPosition::LowerLeft, xr.0, yr.0),
    ];
    // Lines count along their length too (an outline has few corners).
    let mut pts: Vec<(f64, f64)> = Vec::new();
    for s in &p.series {
        pts.extend(&s.points);
        if matches!(
            s.style,
            Style::Line | Style::Dashed | Style::Outline | Style::Surface
        ) {
            let mut ring = s.points.clone();
            if s.style == Style::Outline {
                ring.extend(s.points.first().copied());
            }
            for seg in ring.windows(2) {
                let (a, b) = (seg[0], seg[1]);
                pts.extend((1..LEGEND_SAMPLES).map(|k| {
                    let u = k as f64 / LEGEND_SAMPLES as f64;
                    (a.0 + u * (b.0 - a.0), a.1 + u * (b.1 - a.1))
                }));
            }
        }
    }
    let inside = |x0: f64, y0: f64| {
        pts.iter()
            .filter(|(x, y)| *x >= x0 && *x <= x0 + w && *y >= y0 && *y <= y0 + h)
            .count()
            + p.hlines
                .iter()
                .filter(|l| l.y >= y0 && l.y <= y0 + h)
                .count()
                * 50
    };
    let mut best = (usize::MAX, SeriesLabelPosition::UpperRight);
    for (pos, x0, y0) in corners {
        let n = inside(x0, y0);
        if n < best.0 {
            best = (n, pos);
        }
    }
    (best.1, best.0 > 0, h)
}

/// px of one character, one row and the margins of the legend (11 px text).
const LEGEND_CHAR_PX: f64 = 6.0;
const LEGEND_ROW_PX: f64 = 14.0;
const LEGEND_PAD_PX: f64 = 40.0;
/// Share of the legend's height left between it and the data when it goes above them.
const LEGEND_GAP: f64 = 0.15;
/// Points counted along each segment of a line when placing the legend.
const LEGEND_SAMPLES: usize = 20;

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, f: &Figure) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let root = titled(&root, &f.title, 22, 15)?;
    let cols = f.columns.max(1);
    let rows = f.panels.len().div_ceil(cols).max(1);
    let areas = root.split_evenly((rows, cols));
    for (p, a) in f.panels.iter().zip(&areas) {
        draw_panel(a, p)?;
    }
    root.present().map_err(e)
}

/// Writes `<dir>/<name>.png` and `<dir>/<name>.svg`.
pub fn write(f: &Figure, dir: &Path) -> Result<Vec<PathBuf>, String> {
    register_font();
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let cols = f.columns.max(1) as u32;
    let rows = f.panels.len().div_ceil(f.columns.max(1)).max(1) as u32;
    let size = (f.panel_size.0 * cols, f.panel_size.1 * rows + 40);
    let png = dir.join(format!("{}.png", f.name));
    let svg = dir.join(format!("{}.svg", f.name));
    draw(BitMapBackend::new(&png, size).into_drawing_area(), f)
        .map_err(|e| format!("{}: {e}", png.display()))?;
    draw(SVGBackend::new(&svg, size).into_drawing_area(), f)
        .map_err(|e| format!("{}: {e}", svg.display()))?;
    Ok(vec![png, svg])
}
