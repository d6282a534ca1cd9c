//! What the figures share: the frame of an α chart, its theory lines, points with error
//! bars, legends (in a corner or in a strip below), tick labels and the mesh style. Each
//! figure is a file of its own beside this one.

use super::data::ScenePlot;
use super::{Drawn, FONT, PALETTE, Series};
use crate::theory::{Dim, Prediction};
use anyhow::Result;
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

/// A position in pixels.
pub(super) type BackendCoord = (i32, i32);

pub(super) const LABEL: i32 = 17;

/// Ticks at 1, 2 and 5 per decade within [lo, hi] (plotters' own log ticks label only the
/// decades when a panel spans a few of them, and nothing when it spans less than one).
pub(super) fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
    // No decade holds 0 or less (and one would never be left): no ticks.
    if !(lo > 0.0 && hi.is_finite()) {
        return Vec::new();
    }
    // Over many decades 1-2-5 labels run into each other: fewer per decade.
    let decades = (hi / lo).log10();
    let per_decade: &[f64] = if decades > 3.5 {
        &[1.0]
    } else if decades > 2.2 {
        &[1.0, 3.0]
    } else {
        &[1.0, 2.0, 5.0]
    };
    let mut out = Vec::new();
    let mut decade = 10f64.powf(lo.log10().floor());
    while decade <= hi {
        for &m in per_decade {
            let t = m * decade;
            if t >= lo && t <= hi {
                out.push(t);
            }
        }
        decade *= 10.0;
    }
    out
}

/// A tick label with three significant digits at most and no trailing zeros.
pub(super) fn tick(v: &f64) -> String {
    // A tick of a range through 0 can land a round-off away from it.
    if v.abs() < 1e-12 || !v.is_finite() {
        return "0".into();
    }
    // Three significant digits, more where three would round the tick onto a neighbour's
    // label (1.005 on an axis in steps of 0.005).
    let lead = v.abs().log10().floor() as i32;
    let s = (2..6)
        .map(|digits| {
            let decimals = (digits - lead).max(0) as usize;
            format!("{v:.decimals$}")
        })
        .find(|s| {
            s.parse::<f64>()
                .is_ok_and(|x| (x - v).abs() <= 1e-9 * v.abs())
        })
        .unwrap_or_else(|| format!("{v:.3e}"));
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}
pub(super) const DESC: i32 = 19;
/// The fluctuating-moment theory's line: a purple outside the series' palette.
pub(super) const MOMENTS: RGBColor = RGBColor(110, 40, 150);

/// The theory lines' colours for the k-th dimension a figure shows (paper's lines, the
/// fluctuating-moment line): black and purple, then grey and a light purple, so that the
/// lines of d = 2 and d = 3 can be told apart.
pub(super) fn inks(k: usize) -> (RGBColor, RGBColor) {
    if k == 0 {
        (BLACK, MOMENTS)
    } else {
        (PALETTE[6], RGBColor(185, 150, 215))
    }
}
pub(super) const CAPTION: i32 = 21;

pub(super) fn no_data<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, what: &str) -> Result<()> {
    let (w, h) = root.dim_in_pixel();
    root.draw(&Text::new(
        what.to_string(),
        (40, h as i32 / 2),
        (FONT, DESC).into_font(),
    ))
    .drawn()?;
    let _ = w;
    Ok(())
}

pub(super) fn legend_line(style: ShapeStyle) -> impl Fn(BackendCoord) -> PathElement<BackendCoord> {
    move |(x, y)| PathElement::new(vec![(x - 12, y), (x + 12, y)], style)
}

/// A legend entry of a dashed line: three dashes. (A macro, because the composed element's
/// type cannot be named in a function signature.)
macro_rules! legend_dashed {
    ($style:expr, $dash:expr) => {{
        let (style, dash): (ShapeStyle, i32) = ($style, $dash);
        move |(x, y): $crate::plot::frame::BackendCoord| {
            EmptyElement::at((x, y))
                + PathElement::new(vec![(-14, 0), (-14 + dash, 0)], style)
                + PathElement::new(vec![(-dash / 2, 0), (dash / 2, 0)], style)
                + PathElement::new(vec![(14 - dash, 0), (14, 0)], style)
        }
    }};
}
pub(super) use legend_dashed;

/// The figures' mesh: axis descriptions, fonts, faint grid lines, compact tick labels.
/// (A macro: the chart's coordinate types differ between figures.)
macro_rules! styled_mesh {
    ($chart:expr, $x_desc:expr, $y_desc:expr) => {
        $chart
            .configure_mesh()
            .x_desc($x_desc)
            .y_desc($y_desc)
            .label_style(($crate::plot::FONT, $crate::plot::frame::LABEL))
            .axis_desc_style(($crate::plot::FONT, $crate::plot::frame::DESC))
            .light_line_style(BLACK.mix(0.03))
            .bold_line_style(BLACK.mix(0.12))
            .x_label_formatter(&$crate::plot::frame::tick)
            .y_label_formatter(&$crate::plot::frame::tick)
            .draw()
            .drawn()?
    };
}
pub(super) use styled_mesh;

/// A plotted value at x with its 1σ bar [lo, hi] (asymmetric where the estimate's interval
/// is: the decay rate's).
#[derive(Clone, Copy, Debug)]
pub(super) struct Pt {
    pub(super) x: f64,
    pub(super) y: f64,
    pub(super) lo: f64,
    pub(super) hi: f64,
}

impl Pt {
    pub(super) fn symmetric(x: f64, y: f64, e: f64) -> Pt {
        Pt {
            x,
            y,
            lo: y - e,
            hi: y + e,
        }
    }

    pub(super) fn shifted(self, dx: f64) -> Pt {
        Pt {
            x: self.x + dx,
            ..self
        }
    }
}

/// Points with vertical error bars and the series' marker; labelled once.
pub(super) fn draw_points<'a, DB, CT>(
    chart: &mut ChartContext<'a, DB, CT>,
    s: &Series,
    points: &[Pt],
    floor: f64,
    label: bool,
) -> Result<()>
where
    DB: DrawingBackend + 'a,
    CT: CoordTranslate<From = (f64, f64)>,
{
    let style = s.color.filled();
    chart
        .draw_series(points.iter().map(|p| {
            ErrorBar::new_vertical(p.x, p.lo.max(floor), p.y, p.hi, s.color.stroke_width(2), 8)
        }))
        .drawn()?;
    let marker = s.marker;
    let outline = marker.outline(5);
    let anno = chart
        .draw_series(
            points
                .iter()
                .map(|p| EmptyElement::at((p.x, p.y)) + Polygon::new(outline.clone(), style)),
        )
        .drawn()?;
    if label {
        anno.label(s.label.clone())
            .legend(move |c| Polygon::new(marker.outline_at(c, 5), style));
    }
    Ok(())
}

pub(super) fn finish_legend<'a, DB, CT>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
) -> Result<()>
where
    DB: DrawingBackend + 'a,
    CT: CoordTranslate,
{
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .label_font((FONT, LABEL))
        .draw()
        .drawn()
}

/// The α range of the data, padded, within (0, 1].
pub(super) fn alpha_range(alphas: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (lo, hi) = alphas.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), a| {
        (l.min(a), h.max(a))
    });
    if !lo.is_finite() {
        return None;
    }
    let pad = ((hi - lo) * 0.05).max(0.01);
    Some(((lo - pad).max(0.0), (hi + pad).min(1.0)))
}

/// The prediction at (α, d), computed once per `usf plot`: every theory line of every
/// figure samples the same α grid, and in d = 3 a prediction (its fluctuating-moment part)
/// takes milliseconds.
pub(super) fn prediction(alpha: f64, d: Dim) -> Option<Prediction> {
    thread_local! {
        static MEMO: std::cell::RefCell<std::collections::HashMap<(u64, Dim), Option<Prediction>>> =
            Default::default();
    }
    MEMO.with(|m| {
        m.borrow_mut()
            .entry((alpha.to_bits(), d))
            .or_insert_with(|| Prediction::new(alpha, d).ok())
            .clone()
    })
}

/// A theory curve of α over a range, for dimension `dim`.
pub(super) fn curve(
    dim: u32,
    range: (f64, f64),
    f: impl Fn(&Prediction) -> f64,
) -> Vec<(f64, f64)> {
    let Ok(d) = Dim::new(dim) else {
        return Vec::new();
    };
    let n = 60;
    (0..=n)
        .map(|k| range.0 + (range.1 - range.0) * k as f64 / n as f64)
        .filter(|&a| a > 0.0 && a < 1.0)
        .filter_map(|a| prediction(a, d).map(|p| (a, f(&p))))
        .filter(|(_, y)| y.is_finite())
        .collect()
}

pub(super) fn dims(series: &[Series]) -> Vec<u32> {
    let mut d: Vec<u32> = series.iter().map(|s| s.dim).collect();
    d.sort_unstable();
    d.dedup();
    d
}

/// The homogeneous cooling state's prediction `f` as a thick grey line.
pub(super) fn hcs_line(
    dim: u32,
    range: (f64, f64),
    f: impl Fn(&Prediction) -> f64,
    name: &str,
    suffix: &str,
) -> Line {
    (
        curve(dim, range, f),
        PALETTE[6].stroke_width(3),
        None,
        format!("homogeneous cooling state, {name}{suffix}"),
    )
}

/// Whether any series of dimension `d` is (or is not) the homogeneous cooling state.
pub(super) fn has(series: &[Series], d: u32, hcs: bool) -> bool {
    series.iter().any(|s| s.dim == d && s.hcs == hcs)
}

pub(super) fn dim_suffix(dims: &[u32], d: u32) -> String {
    if dims.len() > 1 {
        format!(", d = {d}")
    } else {
        String::new()
    }
}

/// A theory line in data coordinates: solid or dashed.
pub(super) fn theory_line<'a, DB: DrawingBackend + 'a>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    points: Vec<(f64, f64)>,
    style: ShapeStyle,
    dash: Option<i32>,
    label: String,
) -> Result<()> {
    if points.is_empty() {
        return Ok(());
    }
    // An empty label draws the line without a legend entry.
    match (dash, label.is_empty()) {
        (None, true) => {
            chart.draw_series(LineSeries::new(points, style)).drawn()?;
        }
        (Some(d), true) => {
            chart
                .draw_series(DashedLineSeries::new(points, d, d / 2 + 2, style))
                .drawn()?;
        }
        (None, false) => {
            chart
                .draw_series(LineSeries::new(points, style))
                .drawn()?
                .label(label)
                .legend(legend_line(style));
        }
        (Some(d), false) => {
            chart
                .draw_series(DashedLineSeries::new(points, d, d / 2 + 2, style))
                .drawn()?
                .label(label)
                .legend(legend_dashed!(style, d.min(7)));
        }
    }
    Ok(())
}

/// Each series with its points against α.
pub(super) type SeriesPoints<'s, 'a> = Vec<(&'s Series<'a>, Vec<Pt>)>;

/// Each series' point (α, value and its bar) of the scenes that have the quantity; `value`
/// gives the value and its bar's ends.
pub(super) fn points<'s, 'a>(
    series: &'s [Series<'a>],
    value: impl Fn(&ScenePlot) -> Option<(f64, [f64; 2])>,
) -> SeriesPoints<'s, 'a> {
    points_of(series, |p| {
        value(p).map(|(y, [lo, hi])| Pt {
            x: p.summary.alpha,
            y,
            lo,
            hi,
        })
    })
}

/// Each series with the points `point` makes of its scenes (those it gives none are left
/// out): for figures whose abscissa is not α or whose bars are built otherwise.
pub(super) fn points_of<'s, 'a>(
    series: impl IntoIterator<Item = &'s Series<'a>>,
    point: impl Fn(&ScenePlot) -> Option<Pt>,
) -> SeriesPoints<'s, 'a>
where
    'a: 's,
{
    series
        .into_iter()
        .map(|s| (s, s.scenes.iter().filter_map(|p| point(p)).collect()))
        .collect()
}

/// A theory line: points, style, dash length (none: solid), legend label.
pub(super) type Line = (Vec<(f64, f64)>, ShapeStyle, Option<i32>, String);

/// The lowest and highest y of the points with their error bars and of the lines.
pub(super) fn extent(data: &SeriesPoints, lines: &[Line]) -> (f64, f64) {
    data.iter()
        .flat_map(|(_, p)| p.iter().flat_map(|q| [q.lo, q.hi]))
        .chain(lines.iter().flat_map(|l| l.0.iter().map(|p| p.1)))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), y| {
            (l.min(y), h.max(y))
        })
}

/// Whether an α chart with these many theory lines and series puts its legend in a strip
/// below it (more than 9 entries) rather than inside.
pub(super) fn strip_legend(lines: usize, series: usize) -> bool {
    lines + series > 9
}

/// A quantity against α: theory lines under each series' points with error bars (figures 1
/// and 3).
pub(super) struct AlphaFrame {
    pub(super) caption: &'static str,
    pub(super) y_desc: &'static str,
    pub(super) alpha: (f64, f64),
    pub(super) y: std::ops::Range<f64>,
    /// Where error bars are cut (0 for a rate).
    pub(super) floor: f64,
    /// Where the legend goes; `None`: the corner with the fewest points.
    pub(super) legend: Option<SeriesLabelPosition>,
}

impl AlphaFrame {
    pub(super) fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        lines: Vec<Line>,
        data: &SeriesPoints,
    ) -> Result<()> {
        let range = self.alpha;
        // More entries than fit beside the data (an overlay of both dimensions): the legend
        // goes below the chart, in a strip of its own.
        let strip_entries: Vec<(String, Swatch)> = if strip_legend(lines.len(), data.len()) {
            let rgb = |c: RGBAColor| RGBColor(c.0, c.1, c.2);
            lines
                .iter()
                .filter(|l| !l.3.is_empty())
                .map(|l| (l.3.clone(), Swatch::Line(rgb(l.1.color), l.2.unwrap_or(0))))
                .chain(
                    data.iter()
                        .map(|(s, _)| (s.label.clone(), Swatch::Marker(s.marker, s.color))),
                )
                .collect()
        } else {
            Vec::new()
        };
        let (area, strip) = if strip_entries.is_empty() {
            (root.clone(), None)
        } else {
            let (a, b) = with_strip(root, &strip_entries)?;
            (a, Some(b))
        };
        let mut chart = ChartBuilder::on(&area)
            .caption(self.caption, (FONT, CAPTION))
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(70)
            .build_cartesian_2d(range.0..range.1, self.y.clone())
            .drawn()?;
        styled_mesh!(chart, "restitution coefficient α", self.y_desc);
        let lines_count = lines.len();
        for (pts, style, dash, label) in lines {
            theory_line(&mut chart, pts, style, dash, label)?;
        }
        // Series side by side at the same α are shifted a few pixels apart.
        let n = data.len() as f64;
        let step = 0.008 * (range.1 - range.0);
        for (k, (s, pts)) in data.iter().enumerate() {
            let shift = step * (k as f64 - (n - 1.0) / 2.0);
            let pts: Vec<Pt> = pts.iter().map(|p| p.shifted(shift)).collect();
            if !pts.is_empty() {
                draw_points(&mut chart, s, &pts, self.floor, true)?;
            }
        }
        // Legend rows of about 21 pixels in a plot area of about 580.
        let entries = (lines_count + data.len()) as f64 * 21.0 / 580.0;
        if let Some(strip) = strip {
            return legend_strip(&strip, &strip_entries);
        }
        let legend = self
            .legend
            .clone()
            .unwrap_or_else(|| emptiest_corner(range, &self.y, data, entries));
        finish_legend(&mut chart, legend)
    }
}

/// The corner of an α chart whose box (45% of the width, `height` of the height: the
/// legend's) holds the fewest points, upper right first on a tie: where a legend hides the
/// least data.
pub(super) fn emptiest_corner(
    alpha: (f64, f64),
    y: &std::ops::Range<f64>,
    data: &SeriesPoints,
    height: f64,
) -> SeriesLabelPosition {
    let (w, h) = (alpha.1 - alpha.0, y.end - y.start);
    let fractions = data
        .iter()
        .flat_map(|(_, p)| p.iter())
        .map(|q| ((q.x - alpha.0) / w, (q.y - y.start) / h));
    emptiest_corner_of(fractions, height)
}

/// [`emptiest_corner`] of points given as fractions (0 to 1) of the plot's width and
/// height, however the axes map them (a log axis: fractions of the logarithm).
pub(super) fn emptiest_corner_of(
    fractions: impl Iterator<Item = (f64, f64)> + Clone,
    height: f64,
) -> SeriesLabelPosition {
    let height = height.clamp(0.2, 0.95);
    let count = |right: bool, upper: bool| {
        fractions
            .clone()
            .filter(|&(fx, fy)| {
                (if right { fx > 0.55 } else { fx < 0.45 })
                    && (if upper {
                        fy > 1.0 - height
                    } else {
                        fy < height
                    })
            })
            .count()
    };
    [
        (SeriesLabelPosition::UpperRight, count(true, true)),
        (SeriesLabelPosition::UpperLeft, count(false, true)),
        (SeriesLabelPosition::LowerLeft, count(false, false)),
        (SeriesLabelPosition::LowerRight, count(true, false)),
    ]
    .into_iter()
    .min_by_key(|c| c.1)
    .map(|c| c.0)
    .expect("four corners")
}

/// The series whose curves figures 2 and 4 show: of the first folder given (the study's;
/// the others are drawn beside it for comparison), the one with the most fitted scenes, MD
/// first among equals.
pub(super) fn showcase<'a, 'b>(series: &'b [Series<'a>]) -> Option<&'b Series<'a>> {
    let estimated = |s: &&Series| s.scenes.iter().any(|p| p.summary.n_eps2.is_some());
    let first = series.iter().find(estimated)?.set;
    series
        .iter()
        .filter(estimated)
        .filter(|s| std::ptr::eq(s.set, first))
        .max_by_key(|s| {
            (
                s.scenes
                    .iter()
                    .filter(|p| p.summary.decay_rate.is_some())
                    .count(),
                s.model == "md",
            )
        })
}

/// Up to `n` scenes closest to the wanted α values, distinct, by increasing α.
pub(super) fn pick<'a>(scenes: &[&'a ScenePlot], wanted: &[f64]) -> Vec<&'a ScenePlot> {
    let mut out: Vec<&ScenePlot> = Vec::new();
    for &w in wanted {
        let best = scenes
            .iter()
            .filter(|p| !out.iter().any(|q| std::ptr::eq(*q, **p)))
            .min_by(|a, b| {
                (a.summary.alpha - w)
                    .abs()
                    .total_cmp(&(b.summary.alpha - w).abs())
            });
        if let Some(b) = best {
            out.push(b);
        }
    }
    out.sort_by(|a, b| a.summary.alpha.total_cmp(&b.summary.alpha));
    out
}

/// The series a figure of curves shows (see [`showcase`]) and the few scenes of it drawn.
pub(super) struct Shown<'a> {
    pub(super) series: Option<&'a Series<'a>>,
    pub(super) scenes: Vec<&'a ScenePlot>,
}

impl<'a> Shown<'a> {
    pub(super) fn new(
        series: &'a [Series<'a>],
        keep: impl Fn(&ScenePlot) -> bool,
        wanted: &[f64],
    ) -> Self {
        let s = showcase(series);
        let scenes = s.map_or_else(Vec::new, |s| {
            let with: Vec<&ScenePlot> = s.scenes.iter().copied().filter(|p| keep(p)).collect();
            pick(&with, wanted)
        });
        Shown { series: s, scenes }
    }
}

/// What a legend entry shows: a series' marker, filled or hollow, or a line (solid for
/// dash 0, else dashed).
pub(super) enum Swatch {
    Marker(super::Marker, RGBColor),
    Hollow(super::Marker, RGBColor),
    Line(RGBColor, i32),
}

/// Height of one row of a legend strip, in pixels.
pub(super) const LEGEND_ROW: u32 = 26;

/// Where each legend entry goes: (x of its swatch, row), wrapping to a new row where the
/// next entry would run past the right edge.
pub(super) fn legend_layout<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[(String, Swatch)],
) -> Result<Vec<(i32, usize)>> {
    let font: TextStyle = (FONT, LABEL).into();
    let width = area.dim_in_pixel().0 as i32;
    let (mut x, mut row) = (30, 0);
    let mut out = Vec::new();
    for (label, _) in entries {
        let (w, _) = area.estimate_text_size(label, &font).drawn()?;
        let advance = 30 + w as i32 + 28;
        if x > 30 && x + advance - 28 > width - 10 {
            (x, row) = (30, row + 1);
        }
        out.push((x, row));
        x += advance;
    }
    Ok(out)
}

/// `area` split into a chart above and a strip below for a legend of `entries`.
pub(super) fn with_strip<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[(String, Swatch)],
) -> Result<(DrawingArea<DB, Shift>, DrawingArea<DB, Shift>)> {
    let rows = legend_layout(area, entries)?.last().map_or(1, |p| p.1 + 1);
    let h = area.dim_in_pixel().1;
    Ok(area.split_vertically(h - 18 - LEGEND_ROW * rows as u32))
}

/// A legend across a strip of its own, in as many rows as its entries need.
pub(super) fn legend_strip<DB: DrawingBackend>(
    strip: &DrawingArea<DB, Shift>,
    entries: &[(String, Swatch)],
) -> Result<()> {
    let font: TextStyle = (FONT, LABEL).into();
    for ((label, swatch), (x, row)) in entries.iter().zip(legend_layout(strip, entries)?) {
        let y = 20 + (LEGEND_ROW as usize * row) as i32;
        match *swatch {
            Swatch::Marker(m, c) => {
                strip
                    .draw(&Polygon::new(m.outline_at((x + 12, y), 5), c.filled()))
                    .drawn()?;
            }
            Swatch::Hollow(m, c) => {
                let outline = m.outline_at((x + 12, y), 5);
                strip
                    .draw(&Polygon::new(outline.clone(), WHITE.filled()))
                    .drawn()?;
                let mut ring = outline;
                ring.push(ring[0]);
                strip
                    .draw(&PathElement::new(ring, c.stroke_width(2)))
                    .drawn()?;
            }
            Swatch::Line(c, 0) => {
                strip
                    .draw(&PathElement::new(
                        vec![(x, y), (x + 24, y)],
                        c.stroke_width(1),
                    ))
                    .drawn()?;
            }
            Swatch::Line(c, dash) => {
                for k in (0..24).step_by((dash + 3) as usize) {
                    let end = (k + dash).min(24);
                    strip
                        .draw(&PathElement::new(
                            vec![(x + k, y), (x + end, y)],
                            c.stroke_width(2),
                        ))
                        .drawn()?;
                }
            }
        }
        strip
            .draw(&Text::new(label.clone(), (x + 30, y - 9), font.clone()))
            .drawn()?;
    }
    Ok(())
}
