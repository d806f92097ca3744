//! The report's figures as PNG: coverage and FCE per family, plan time per planner.
//!
//! plotters draws the axes, bars and boxes into an RGB buffer that `png` encodes. Text is set
//! in Noto Sans, compiled in from the `ttf-noto-sans` crate and rasterised by ab_glyph, so
//! neither the build nor a run needs a system font library or a font file. plotters' own
//! ab_glyph text (0.3.7) places each glyph without its side bearing, which spaces letters
//! unevenly, so every label here is set by [`label`], with bearings and kerning.

use std::ops::Range;
use std::sync::OnceLock;

use ab_glyph::{Font, FontRef, PxScale, ScaleFont};
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint};
use plotters::coord::Shift;
use plotters::prelude::*;

use super::report::{quantile, ObjectResult, Output, Row};
use super::Method;

/// Every figure's width, pixels.
const WIDTH: u32 = 960;
/// Legend entries per line of a figure's legend strip.
const LEGEND_COLUMNS: usize = 3;
/// Height of one line of the legend strip, pixels.
const LEGEND_LINE: u32 = 26;
/// Text sizes, pixels: the caption, axis names and family names, tick and value labels.
const TITLE_PX: f32 = 22.0;
const NAME_PX: f32 = 15.0;
const TICK_PX: f32 = 13.0;

/// One figure of the report, encoded.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// File name beside results.md.
    pub file: &'static str,
    /// What it shows: its caption and its alt text in results.md.
    pub title: &'static str,
    /// How to read it, for under it in results.md (may be empty).
    pub note: &'static str,
    /// Width and height, pixels.
    pub size: (u32, u32),
    /// The PNG file's bytes.
    pub png: Vec<u8>,
}

/// Why a figure could not be made.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The bundled font did not parse.
    #[error("the bundled font is not a TrueType font")]
    Font,
    /// plotters refused to draw.
    #[error("drawing: {0}")]
    Draw(String),
    /// The pixels could not be encoded.
    #[error("encoding PNG: {0}")]
    Encode(#[from] png::EncodingError),
}

impl<E: std::error::Error + Send + Sync> From<DrawingAreaErrorKind<E>> for PlotError {
    fn from(e: DrawingAreaErrorKind<E>) -> Self {
        PlotError::Draw(e.to_string())
    }
}

/// The three figures of a report: coverage and FCE per family, plan time per planner.
pub fn figures(per_family: &[Row], results: &[ObjectResult]) -> Result<Vec<Figure>, PlotError> {
    let font = font().ok_or(PlotError::Font)?;
    // plotters sets no text here, but its ab_glyph backend draws nothing unregistered.
    let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, ttf_noto_sans::REGULAR);
    Ok(vec![
        bar_figure(font, coverage_bars(per_family))?,
        bar_figure(font, fce_bars(per_family))?,
        latency_figure(font, results)?,
    ])
}

/// The bundled Noto Sans, parsed once.
fn font() -> Option<&'static FontRef<'static>> {
    static FONT: OnceLock<Option<FontRef<'static>>> = OnceLock::new();
    FONT.get_or_init(|| FontRef::try_from_slice(ttf_noto_sans::REGULAR).ok())
        .as_ref()
}

// ---------------------------------------------------------------------------------------------
// Text

/// Where a label's anchor point sits on its box: 0 left or top, 0.5 centre, 1 right or bottom.
#[derive(Debug, Clone, Copy)]
struct Anchor(f32, f32);

const TOP_CENTRE: Anchor = Anchor(0.5, 0.0);
const MIDDLE_RIGHT: Anchor = Anchor(1.0, 0.5);
const MIDDLE_LEFT: Anchor = Anchor(0.0, 0.5);

/// A line of text rasterised: the coverage of every pixel it covers, its box's top left at
/// the origin, and the box's width and height.
struct Raster {
    pixels: Vec<(i32, i32, f32)>,
    size: (f32, f32),
}

/// `text` at `px` pixels, each glyph at its kerned advance with its own side bearing.
fn raster(font: &FontRef<'static>, text: &str, px: f32) -> Raster {
    let font = font.as_scaled(PxScale::from(px));
    let (mut caret, mut previous, mut pixels) = (0.0f32, None, Vec::new());
    for c in text.chars() {
        let id = font.glyph_id(c);
        if let Some(p) = previous {
            caret += font.kern(p, id);
        }
        let glyph = id.with_scale_and_position(px, ab_glyph::point(caret, font.ascent()));
        if let Some(outline) = font.outline_glyph(glyph) {
            let min = outline.px_bounds().min;
            outline.draw(|x, y, v| pixels.push((min.x as i32 + x as i32, min.y as i32 + y as i32, v)));
        }
        caret += font.h_advance(id);
        previous = Some(id);
    }
    Raster {
        pixels,
        size: (caret, font.ascent() - font.descent()),
    }
}

/// Sets `text` in black on `area`, its `anchor` at `at` (image pixels, as a chart's
/// `backend_coord` gives them).
fn label(
    font: &FontRef<'static>,
    area: &Area,
    at: (i32, i32),
    text: &str,
    px: f32,
    anchor: Anchor,
) -> Result<(), PlotError> {
    let Raster { pixels, size: (w, h) } = raster(font, text, px);
    let (xs, ys) = area.get_pixel_range();
    let left = at.0 - xs.start - (anchor.0 * w).round() as i32;
    let top = at.1 - ys.start - (anchor.1 * h).round() as i32;
    for (x, y, v) in pixels {
        area.draw_pixel((left + x, top + y), &BLACK.mix(f64::from(v.min(1.0))))?;
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Axes

/// A linear axis with the ticks given: values or, for a categorical axis, slot `i` centred on
/// `i` and the first slot at the top, as a table reads.
#[derive(Clone)]
struct Axis {
    range: Range<f64>,
    ticks: Vec<f64>,
    downward: bool,
}

impl Axis {
    /// `0..=top` with ticks at round steps, about six of them.
    fn values(top: f64) -> Axis {
        let step = round_step(top / 5.0);
        let ticks = (0..)
            .map(|i| i as f64 * step)
            .take_while(|t| *t <= top * (1.0 + 1e-9))
            .collect();
        Axis {
            range: 0.0..top,
            ticks,
            downward: false,
        }
    }

    /// `n` slots, each labelled at its centre.
    fn slots(n: usize) -> Axis {
        Axis {
            range: -0.5..n.max(1) as f64 - 0.5,
            ticks: (0..n).map(|i| i as f64).collect(),
            downward: true,
        }
    }
}

/// The smallest of 1, 2, 5 times a power of ten at least `raw`.
fn round_step(raw: f64) -> f64 {
    let raw = raw.max(1e-6);
    let power = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * power)
        .find(|s| *s >= raw * (1.0 - 1e-9))
        .unwrap_or(10.0 * power)
}

/// A tick's label: no more decimals than the step between ticks needs.
fn tick_label(value: f64, ticks: &[f64]) -> String {
    let step = ticks.get(1).map_or(1.0, |t| t - ticks[0]);
    let decimals = (-step.log10()).ceil().max(0.0) as usize;
    format!("{value:.decimals$}")
}

impl Ranged for Axis {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, v: &f64, limit: (i32, i32)) -> i32 {
        let along = (v - self.range.start) / (self.range.end - self.range.start);
        // A y axis's limit runs from the bottom pixel to the top one.
        let (from, to) = if self.downward { (limit.1, limit.0) } else { limit };
        from + ((to - from) as f64 * along).round() as i32
    }

    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        // Bold grid lines at the ticks only: no light ones between them.
        if hint.weight().allow_light_points() {
            Vec::new()
        } else {
            self.ticks.clone()
        }
    }

    fn range(&self) -> Range<f64> {
        self.range.clone()
    }
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;
type Chart<'a, 'b> = ChartContext<'a, BitMapBackend<'b>, Cartesian2d<Axis, Axis>>;

/// What a chart's frame says: its caption, its value axis's name, its slots' names.
struct Frame<'a> {
    title: &'a str,
    axis: &'a str,
    names: &'a [String],
}

/// A chart on `area` with `x` across and `slots` down, its grid drawn and every label set.
fn chart<'a, 'b>(
    font: &FontRef<'static>,
    area: &'a Area<'b>,
    x: Axis,
    frame: &Frame,
) -> Result<Chart<'a, 'b>, PlotError> {
    let longest = frame.names.iter().map(|n| n.chars().count()).max().unwrap_or(0) as u32;
    let ticks = x.ticks.clone();
    let mut chart = ChartBuilder::on(area)
        .margin(12)
        .margin_top(48)
        .margin_right(28)
        .x_label_area_size(52)
        .y_label_area_size(20 + 8 * longest)
        .build_cartesian_2d(x, Axis::slots(frame.names.len()))?;
    chart
        .configure_mesh()
        .disable_y_mesh()
        .x_label_formatter(&|_| String::new())
        .y_label_formatter(&|_| String::new())
        .draw()?;
    let (xs, ys) = chart.plotting_area().get_pixel_range();
    let (left, _) = area.get_pixel_range();
    label(
        font,
        area,
        ((left.start + left.end) / 2, 12),
        frame.title,
        TITLE_PX,
        TOP_CENTRE,
    )?;
    for &t in &ticks {
        let (x, _) = chart.backend_coord(&(t, 0.0));
        label(
            font,
            area,
            (x, ys.end + 8),
            &tick_label(t, &ticks),
            TICK_PX,
            TOP_CENTRE,
        )?;
    }
    let centre = (xs.start + xs.end) / 2;
    label(font, area, (centre, ys.end + 28), frame.axis, NAME_PX, TOP_CENTRE)?;
    for (i, name) in frame.names.iter().enumerate() {
        let (_, y) = chart.backend_coord(&(0.0, i as f64));
        label(font, area, (xs.start - 10, y), name, NAME_PX, MIDDLE_RIGHT)?;
    }
    Ok(chart)
}

/// A legend strip: a swatch and a name per entry, `LEGEND_COLUMNS` to a line.
fn draw_legend(font: &FontRef<'static>, area: &Area, entries: &[(&str, RGBColor)]) -> Result<(), PlotError> {
    let column = (WIDTH as i32 - 40) / LEGEND_COLUMNS as i32;
    let (xs, ys) = area.get_pixel_range();
    for (i, (name, c)) in entries.iter().enumerate() {
        let x = 20 + column * (i % LEGEND_COLUMNS) as i32;
        let y = 14 + LEGEND_LINE as i32 * (i / LEGEND_COLUMNS) as i32;
        area.draw(&Rectangle::new([(x, y - 7), (x + 16, y + 7)], c.filled()))?;
        label(
            font,
            area,
            (xs.start + x + 24, ys.start + y),
            name,
            NAME_PX,
            MIDDLE_LEFT,
        )?;
    }
    Ok(())
}

/// Height of the legend strip under a figure with `entries` entries.
fn legend_height(entries: usize) -> u32 {
    12 + LEGEND_LINE * entries.div_ceil(LEGEND_COLUMNS) as u32
}

// ---------------------------------------------------------------------------------------------
// Bars per family

/// A colour per planner, in the order the report lists them (Tableau 10).
fn colour(method: Method) -> RGBColor {
    const PALETTE: [RGBColor; 6] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
    ];
    PALETTE[method as usize % PALETTE.len()]
}

/// The same colour washed towards white, for a raw output beside its published one.
fn pale(c: RGBColor) -> RGBColor {
    let wash = |v: u8| (v as u16 + 2 * 255).div_ceil(3) as u8;
    RGBColor(wash(c.0), wash(c.1), wash(c.2))
}

/// One series of a bar figure: a bar per family, in 0..=1 (None: nothing to measure).
struct Series {
    name: String,
    colour: RGBColor,
    values: Vec<Option<f64>>,
}

/// A horizontal bar figure: families down the side, a bar per series each.
struct Bars {
    file: &'static str,
    title: &'static str,
    note: &'static str,
    axis: &'static str,
    families: Vec<String>,
    series: Vec<Series>,
}

/// The families of the per-family rows, sorted.
fn families(per_family: &[Row]) -> Vec<String> {
    let mut names: Vec<String> = per_family.iter().filter_map(|r| r.family.clone()).collect();
    names.sort();
    names.dedup();
    names
}

/// The planners of the rows, in the report's order.
fn methods(rows: &[Row]) -> Vec<Method> {
    let mut m: Vec<Method> = rows.iter().map(|r| r.method).collect();
    m.sort();
    m.dedup();
    m
}

/// `value` of `method`'s `output` row of each family.
fn per_family_values(
    per_family: &[Row],
    families: &[String],
    method: Method,
    output: Output,
    value: impl Fn(&Row) -> Option<f64>,
) -> Vec<Option<f64>> {
    families
        .iter()
        .map(|f| {
            per_family
                .iter()
                .find(|r| r.method == method && r.output == output && r.family.as_ref() == Some(f))
                .and_then(&value)
        })
        .collect()
}

/// Share of each family's objects with at least one published pair, per planner.
fn coverage_bars(per_family: &[Row]) -> Bars {
    let families = families(per_family);
    let series = methods(per_family)
        .into_iter()
        .map(|m| Series {
            name: m.name().to_owned(),
            colour: colour(m),
            values: per_family_values(per_family, &families, m, Output::Published, |r| {
                (r.objects > 0).then(|| r.objects_with_pairs as f64 / r.objects as f64)
            }),
        })
        .collect();
    Bars {
        file: "results-coverage.png",
        title: "Objects with published pairs, per family",
        note: "",
        axis: "objects with at least one published pair, %",
        families,
        series,
    }
}

/// FCE of each family's raw and published pairs, per planner.
fn fce_bars(per_family: &[Row]) -> Bars {
    let families = families(per_family);
    let series = methods(per_family)
        .into_iter()
        .flat_map(|m| {
            [(Output::Raw, pale(colour(m))), (Output::Published, colour(m))].map(|(output, colour)| Series {
                name: format!("{} {}", m.name(), output.name()),
                colour,
                values: per_family_values(per_family, &families, m, output, |r| r.fce),
            })
        })
        .collect();
    Bars {
        file: "results-fce.png",
        title: "FCE per family, raw and published",
        note: "Pale: the raw candidates judged; full: the published top_k.",
        axis: "pairs in force closure at the report's load, %",
        families,
        series,
    }
}

/// Draws a bar figure and encodes it.
fn bar_figure(font: &FontRef<'static>, bars: Bars) -> Result<Figure, PlotError> {
    let slot_px = (14 * bars.series.len() as u32 + 10).max(26);
    let chart_height = 112 + slot_px * bars.families.len().max(1) as u32;
    let size = (WIDTH, chart_height + legend_height(bars.series.len()));
    let png = render(size, |root| {
        let (area, legend) = root.split_vertically(chart_height);
        draw_bars(font, &area, &bars)?;
        let entries: Vec<(&str, RGBColor)> =
            bars.series.iter().map(|s| (s.name.as_str(), s.colour)).collect();
        draw_legend(font, &legend, &entries)
    })?;
    Ok(Figure {
        file: bars.file,
        title: bars.title,
        note: bars.note,
        size,
        png,
    })
}

/// The bars: each family's series side by side, each with its value at its end ("no pairs"
/// without pairs to measure).
fn draw_bars(font: &FontRef<'static>, area: &Area, bars: &Bars) -> Result<(), PlotError> {
    let frame = Frame {
        title: bars.title,
        axis: bars.axis,
        names: &bars.families,
    };
    let mut chart = chart(font, area, Axis::values(100.0), &frame)?;
    let band = 0.8 / bars.series.len().max(1) as f64;
    for (k, s) in bars.series.iter().enumerate() {
        for (i, v) in s.values.iter().enumerate() {
            let top = i as f64 - 0.4 + k as f64 * band;
            let end = 100.0 * v.unwrap_or(0.0);
            if v.is_some() {
                chart.draw_series([Rectangle::new([(0.0, top), (end, top + band)], s.colour.filled())])?;
            }
            let text = v.map_or("no pairs".to_owned(), |v| format!("{:.0}", 100.0 * v));
            let (x, y) = chart.backend_coord(&(end, top + band / 2.0));
            label(font, area, (x + 4, y), &text, TICK_PX, MIDDLE_LEFT)?;
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Plan time per planner

/// Each planner's plan times (sampling, verification, ranking) per object.
fn plan_times(results: &[ObjectResult]) -> Vec<(Method, Vec<f64>)> {
    let mut out: Vec<(Method, Vec<f64>)> = Vec::new();
    let mut by_method: Vec<&ObjectResult> = results.iter().collect();
    by_method.sort_by_key(|r| r.method);
    for r in by_method {
        match out.last_mut() {
            Some((m, times)) if *m == r.method => times.push(r.plan_time),
            _ => out.push((r.method, vec![r.plan_time])),
        }
    }
    out
}

/// Plan time per object, per planner: each object a dot, the quartiles a box, the median a
/// bar across it, the whiskers to the fastest and slowest object.
fn latency_figure(font: &FontRef<'static>, results: &[ObjectResult]) -> Result<Figure, PlotError> {
    const TITLE: &str = "Plan time per object, per planner";
    let times = plan_times(results);
    let names: Vec<String> = times.iter().map(|(m, _)| m.name().to_owned()).collect();
    let slowest = times
        .iter()
        .flat_map(|(_, t)| t.iter().copied())
        .fold(0.0, f64::max);
    let size = (WIDTH, 150 + 80 * times.len().max(1) as u32);
    let png = render(size, |root| {
        let frame = Frame {
            title: TITLE,
            axis: "seconds from the cloud to the published pairs (sampling, verification, ranking)",
            names: &names,
        };
        let top = round_step(slowest / 5.0) * (slowest / round_step(slowest / 5.0)).ceil();
        let mut chart = chart(font, root, Axis::values(top.max(1e-3)), &frame)?;
        for (k, (method, t)) in times.iter().enumerate() {
            draw_distribution(&mut chart, k as f64, t, colour(*method))?;
        }
        Ok(())
    })?;
    Ok(Figure {
        file: "results-latency.png",
        title: TITLE,
        note: "Box: quartiles; bar across it: median; whiskers: fastest and slowest object; dots: objects.",
        size,
        png,
    })
}

/// One planner's times around slot `y`: box, median, whiskers, then a dot per object spread
/// across the slot (a fixed spread, so the figure does not depend on a random draw).
fn draw_distribution(chart: &mut Chart, y: f64, times: &[f64], c: RGBColor) -> Result<(), PlotError> {
    let [low, q1, median, q3, high] = [0.0, 0.25, 0.5, 0.75, 1.0].map(|q| quantile(times, q));
    let line = c.stroke_width(2);
    chart.draw_series([Rectangle::new(
        [(q1, y - 0.25), (q3, y + 0.25)],
        c.mix(0.15).filled(),
    )])?;
    chart.draw_series([Rectangle::new([(q1, y - 0.25), (q3, y + 0.25)], line)])?;
    chart.draw_series([
        PathElement::new(vec![(median, y - 0.3), (median, y + 0.3)], c.stroke_width(3)),
        PathElement::new(vec![(low, y), (q1, y)], line),
        PathElement::new(vec![(q3, y), (high, y)], line),
        PathElement::new(vec![(low, y - 0.12), (low, y + 0.12)], line),
        PathElement::new(vec![(high, y - 0.12), (high, y + 0.12)], line),
    ])?;
    let spread = |i: usize| ((i as f64 * 0.618_034).fract() - 0.5) * 0.5;
    chart.draw_series(
        times
            .iter()
            .enumerate()
            .map(|(i, &t)| Circle::new((t, y + spread(i)), 3, BLACK.mix(0.6).filled())),
    )?;
    Ok(())
}

/// Draws on a white `size` bitmap and encodes it as an 8-bit RGB PNG.
fn render(size: (u32, u32), draw: impl FnOnce(&Area) -> Result<(), PlotError>) -> Result<Vec<u8>, PlotError> {
    let mut pixels = vec![255u8; size.0 as usize * size.1 as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, size).into_drawing_area();
        root.fill(&WHITE)?;
        draw(&root)?;
        root.present()?;
    }
    let mut png_bytes = Vec::new();
    let mut encoder = png::Encoder::new(&mut png_bytes, size.0, size.1);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_compression(png::Compression::Best);
    let mut writer = encoder.write_header()?;
    writer.write_image_data(&pixels)?;
    writer.finish()?;
    Ok(png_bytes)
}
