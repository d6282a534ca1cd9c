//! The five figures of `usf plot`, after the paper's Figs. 1–3, plus the energy distribution
//! and the speed-versus-accuracy chart. Every number drawn comes from a results folder or
//! from [`crate::theory`]; nothing is typed in.

use super::data::{Est, ScenePlot};
use super::{Drawn, FONT, Figure, PALETTE, Series};
use crate::theory::fluctuations::FluctuatingMoments;
use crate::theory::{Dim, Prediction};
use anyhow::Result;
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

/// A position in pixels.
type BackendCoord = (i32, i32);

const LABEL: i32 = 17;

/// Ticks at 1, 2 and 5 per decade within [lo, hi] (plotters' own log ticks label only the
/// decades when a panel spans a few of them, and nothing when it spans less than one).
fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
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
fn tick(v: &f64) -> String {
    if *v == 0.0 || !v.is_finite() {
        return "0".into();
    }
    let decimals = (2 - v.abs().log10().floor() as i32).max(0) as usize;
    let s = format!("{v:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}
const DESC: i32 = 19;
/// The fluctuating-moment theory's line: a purple outside the series' palette.
const MOMENTS: RGBColor = RGBColor(110, 40, 150);

/// The theory lines' colours for the k-th dimension a figure shows (paper's lines, the
/// fluctuating-moment line): black and purple, then grey and a light purple, so that the
/// lines of d = 2 and d = 3 can be told apart.
fn inks(k: usize) -> (RGBColor, RGBColor) {
    if k == 0 {
        (BLACK, MOMENTS)
    } else {
        (PALETTE[6], RGBColor(185, 150, 215))
    }
}
const CAPTION: i32 = 21;

fn no_data<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, what: &str) -> Result<()> {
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

fn legend_line(style: ShapeStyle) -> impl Fn(BackendCoord) -> PathElement<BackendCoord> {
    move |(x, y)| PathElement::new(vec![(x - 12, y), (x + 12, y)], style)
}

/// A legend entry of a dashed line: three dashes. (A macro, because the composed element's
/// type cannot be named in a function signature.)
macro_rules! legend_dashed {
    ($style:expr, $dash:expr) => {{
        let (style, dash): (ShapeStyle, i32) = ($style, $dash);
        move |(x, y): BackendCoord| {
            EmptyElement::at((x, y))
                + PathElement::new(vec![(-14, 0), (-14 + dash, 0)], style)
                + PathElement::new(vec![(-dash / 2, 0), (dash / 2, 0)], style)
                + PathElement::new(vec![(14 - dash, 0), (14, 0)], style)
        }
    }};
}

/// The figures' mesh: axis descriptions, fonts, faint grid lines, compact tick labels.
/// (A macro: the chart's coordinate types differ between figures.)
macro_rules! styled_mesh {
    ($chart:expr, $x_desc:expr, $y_desc:expr) => {
        $chart
            .configure_mesh()
            .x_desc($x_desc)
            .y_desc($y_desc)
            .label_style((FONT, LABEL))
            .axis_desc_style((FONT, DESC))
            .light_line_style(BLACK.mix(0.03))
            .bold_line_style(BLACK.mix(0.12))
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .draw()
            .drawn()?
    };
}

/// A plotted value at x with its 1σ bar [lo, hi] (asymmetric where the estimate's interval
/// is: the decay rate's).
#[derive(Clone, Copy, Debug)]
struct Pt {
    x: f64,
    y: f64,
    lo: f64,
    hi: f64,
}

impl Pt {
    fn symmetric(x: f64, y: f64, e: f64) -> Pt {
        Pt {
            x,
            y,
            lo: y - e,
            hi: y + e,
        }
    }

    fn shifted(self, dx: f64) -> Pt {
        Pt {
            x: self.x + dx,
            ..self
        }
    }
}

/// Points with vertical error bars and the series' marker; labelled once.
fn draw_points<'a, DB, CT>(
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

fn finish_legend<'a, DB, CT>(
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
fn alpha_range(alphas: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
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
fn prediction(alpha: f64, d: Dim) -> Option<Prediction> {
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
fn curve(dim: u32, range: (f64, f64), f: impl Fn(&Prediction) -> f64) -> Vec<(f64, f64)> {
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

fn dims(series: &[Series]) -> Vec<u32> {
    let mut d: Vec<u32> = series.iter().map(|s| s.dim).collect();
    d.sort_unstable();
    d.dedup();
    d
}

/// The homogeneous cooling state's prediction `f` as a thick grey line.
fn hcs_line(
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
fn has(series: &[Series], d: u32, hcs: bool) -> bool {
    series.iter().any(|s| s.dim == d && s.hcs == hcs)
}

fn dim_suffix(dims: &[u32], d: u32) -> String {
    if dims.len() > 1 {
        format!(", d = {d}")
    } else {
        String::new()
    }
}

/// A theory line in data coordinates: solid or dashed.
fn theory_line<'a, DB: DrawingBackend + 'a>(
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
type SeriesPoints<'s, 'a> = Vec<(&'s Series<'a>, Vec<Pt>)>;

/// Each series' point (α, value and its bar) of the scenes that have the quantity; `value`
/// gives the value and its bar's ends.
fn points<'s, 'a>(
    series: &'s [Series<'a>],
    value: impl Fn(&ScenePlot) -> Option<(f64, [f64; 2])>,
) -> SeriesPoints<'s, 'a> {
    series
        .iter()
        .map(|s| {
            let pts = s
                .scenes
                .iter()
                .filter_map(|p| {
                    value(p).map(|(y, [lo, hi])| Pt {
                        x: p.summary.alpha,
                        y,
                        lo,
                        hi,
                    })
                })
                .collect();
            (s, pts)
        })
        .collect()
}

/// A theory line: points, style, dash length (none: solid), legend label.
type Line = (Vec<(f64, f64)>, ShapeStyle, Option<i32>, String);

/// The lowest and highest y of the points with their error bars and of the lines.
fn extent(data: &SeriesPoints, lines: &[Line]) -> (f64, f64) {
    data.iter()
        .flat_map(|(_, p)| p.iter().flat_map(|q| [q.lo, q.hi]))
        .chain(lines.iter().flat_map(|l| l.0.iter().map(|p| p.1)))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), y| {
            (l.min(y), h.max(y))
        })
}

/// Whether an α chart with these many theory lines and series puts its legend in a strip
/// below it (more than 9 entries) rather than inside.
fn strip_legend(lines: usize, series: usize) -> bool {
    lines + series > 9
}

/// A quantity against α: theory lines under each series' points with error bars (figures 1
/// and 3).
struct AlphaFrame {
    caption: &'static str,
    y_desc: &'static str,
    alpha: (f64, f64),
    y: std::ops::Range<f64>,
    /// Where error bars are cut (0 for a rate).
    floor: f64,
    /// Where the legend goes; `None`: the corner with the fewest points.
    legend: Option<SeriesLabelPosition>,
}

impl AlphaFrame {
    fn draw<DB: DrawingBackend>(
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
            let rows = legend_layout(root, &strip_entries)?
                .last()
                .map_or(1, |p| p.1 + 1);
            let h = root.dim_in_pixel().1;
            let (a, b) = root.split_vertically(h - 18 - LEGEND_ROW * rows as u32);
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
fn emptiest_corner(
    alpha: (f64, f64),
    y: &std::ops::Range<f64>,
    data: &SeriesPoints,
    height: f64,
) -> SeriesLabelPosition {
    let height = height.clamp(0.2, 0.95);
    let (w, h) = (alpha.1 - alpha.0, y.end - y.start);
    let count = |right: bool, upper: bool| {
        data.iter()
            .flat_map(|(_, p)| p.iter())
            .filter(|q| {
                let fx = (q.x - alpha.0) / w;
                let fy = (q.y - y.start) / h;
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

/// Paper Fig. 1: N⟨ε²⟩ against α with the theory's lines.
pub struct NEps2<'a> {
    pub series: &'a [Series<'a>],
}

impl Figure for NEps2<'_> {
    fn stem(&self) -> &'static str {
        "fig1-n-eps2"
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        let data = points(self.series, |p| {
            p.summary
                .n_eps2
                .map(|e| (e.value, [e.value - e.error, e.value + e.error]))
        });
        let Some(range) = alpha_range(data.iter().flat_map(|(_, p)| p.iter().map(|q| q.x))) else {
            return no_data(root, "No N⟨ε²⟩ estimates in these results.");
        };
        let dims = dims(self.series);
        let mut lines: Vec<Line> = Vec::new();
        for (k, &d) in dims.iter().enumerate() {
            let (ink, moments) = inks(k);
            let sfx = dim_suffix(&dims, d);
            if has(self.series, d, true) {
                lines.push(hcs_line(d, range, |p| p.hcs_n_eps2, "4 a₃₃", &sfx));
            }
            if !has(self.series, d, false) {
                continue;
            }
            let ns = curve(d, range, |p| p.n_eps2_ns);
            let ns_u = curve(d, range, |p| p.n_eps2_untruncated);
            let g = curve(d, range, |p| p.n_eps2_eta_g);
            let g_u = curve(d, range, |p| p.n_eps2_eta_g_untruncated);
            let differ = |a: &[(f64, f64)], b: &[(f64, f64)]| {
                a.iter()
                    .zip(b)
                    .map(|(x, y)| (x.1 / y.1 - 1.0).abs())
                    .fold(0.0, f64::max)
            };
            let (dns, dg) = (differ(&ns, &ns_u), differ(&g, &g_u));
            lines.push((
                curve(d, range, |p| p.n_eps2_moments),
                moments.stroke_width(3),
                None,
                format!("fluctuating moment equations{sfx}"),
            ));
            lines.push((
                ns,
                ink.stroke_width(2),
                None,
                format!("Eq. (4.6), Navier–Stokes η{sfx}"),
            ));
            lines.push((
                g,
                ink.stroke_width(2),
                Some(10),
                format!("Eq. (4.6), Grad's η (rheological){sfx}"),
            ));
            // The O(a₂²) truncation of Eq. (4.6) matters only where the lines separate.
            if dns > 2e-3 {
                lines.push((
                    ns_u,
                    PALETTE[6].stroke_width(1),
                    None,
                    format!("Eq. (4.5) untruncated, Navier–Stokes η{sfx}"),
                ));
            }
            if dg > 2e-3 {
                lines.push((
                    g_u,
                    PALETTE[6].stroke_width(1),
                    Some(6),
                    format!("Eq. (4.5) untruncated, Grad's η{sfx}"),
                ));
            }
        }
        let (y0, y1) = extent(&data, &lines);
        let pad = (y1 - y0) * 0.06;
        let frame = AlphaFrame {
            caption: "Total energy fluctuations (paper Fig. 1)",
            y_desc: "N⟨ε²⟩  (units of ⟨e⟩²)",
            alpha: range,
            y: (y0 - pad).min(1.0)..y1 + pad,
            floor: f64::NEG_INFINITY,
            legend: None,
        };
        frame.draw(root, lines, &data)
    }
}

/// N⟨ε²⟩ of every sheared scene and of the paper's lines relative to the fluctuating
/// moment equations: where each theory holds, in percent, with the ±5% band.
pub struct TheoryRatio<'a> {
    pub series: &'a [Series<'a>],
}

impl Figure for TheoryRatio<'_> {
    fn stem(&self) -> &'static str {
        "fig6-theory-ratio"
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        let sheared: Vec<&Series> = self.series.iter().filter(|s| !s.hcs).collect();
        let data: SeriesPoints = sheared
            .iter()
            .map(|s| {
                let pts = s
                    .scenes
                    .iter()
                    .filter_map(|p| {
                        let e = p.summary.n_eps2?;
                        let th = prediction(p.summary.alpha, Dim::new(p.summary.dim).ok()?)?
                            .n_eps2_moments;
                        Some(Pt::symmetric(
                            p.summary.alpha,
                            100.0 * (e.value / th - 1.0),
                            100.0 * e.error / th,
                        ))
                    })
                    .collect();
                (*s, pts)
            })
            .collect();
        let Some(range) = alpha_range(data.iter().flat_map(|(_, p)| p.iter().map(|q| q.x))) else {
            return no_data(
                root,
                "No N⟨ε²⟩ estimates of sheared scenes in these results.",
            );
        };
        let dims = dims(self.series);
        let mut lines: Vec<Line> = Vec::new();
        let flat = |y: f64| vec![(range.0, y), (range.1, y)];
        lines.push((
            flat(0.0),
            MOMENTS.stroke_width(3),
            None,
            "fluctuating moment equations".into(),
        ));
        lines.push((flat(5.0), PALETTE[6].stroke_width(1), Some(4), "±5%".into()));
        lines.push((
            flat(-5.0),
            PALETTE[6].stroke_width(1),
            Some(4),
            String::new(),
        ));
        for (k, &d) in dims.iter().enumerate() {
            if !has(self.series, d, false) {
                continue;
            }
            let sfx = dim_suffix(&dims, d);
            let rel = |f: fn(&Prediction) -> f64| {
                curve(d, range, move |p| 100.0 * (f(p) / p.n_eps2_moments - 1.0))
            };
            let (ink, _) = inks(k);
            lines.push((
                rel(|p| p.n_eps2_ns),
                ink.stroke_width(2),
                None,
                format!("Eq. (4.6), Navier–Stokes η{sfx}"),
            ));
            lines.push((
                rel(|p| p.n_eps2_eta_g),
                ink.stroke_width(2),
                Some(10),
                format!("Eq. (4.6), Grad's η (rheological){sfx}"),
            ));
        }
        let (y0, y1) = extent(&data, &lines);
        // The data sit near 0 and the paper's lines fall towards small α: the legend goes
        // to the lower right, below where the lines rise towards α = 1.
        // (Room below only for a legend inside the chart.)
        let pad = (y1 - y0) * 0.06;
        let below = if strip_legend(lines.len(), data.len()) {
            1.0
        } else {
            2.5 + 4.0 * (dims.len() - 1) as f64
        };
        let frame = AlphaFrame {
            caption: "N⟨ε²⟩ against the fluctuating moment equations",
            y_desc: "N⟨ε²⟩ / fluctuating-moment value − 1  (%)",
            alpha: range,
            y: y0 - below * pad..y1 + pad,
            floor: f64::NEG_INFINITY,
            legend: Some(SeriesLabelPosition::LowerRight),
        };
        frame.draw(root, lines, &data)
    }
}

/// Paper Fig. 3: the decay rate of C*(s) against α, with ζ̄0 and the moment-equation rate.
pub struct DecayRate<'a> {
    pub series: &'a [Series<'a>],
}

impl Figure for DecayRate<'_> {
    fn stem(&self) -> &'static str {
        "fig3-decay-rate"
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        let data = points(self.series, |p| {
            p.summary.decay_rate.as_ref().map(|f| (f.value, f.bar()))
        });
        let Some(range) = alpha_range(data.iter().flat_map(|(_, p)| p.iter().map(|q| q.x))) else {
            return no_data(root, "No decay-rate fits in these results.");
        };
        let dims = dims(self.series);
        let mut lines = Vec::new();
        for (k, &d) in dims.iter().enumerate() {
            let (ink, _) = inks(k);
            let sfx = dim_suffix(&dims, d);
            if has(self.series, d, true) {
                lines.push(hcs_line(d, range, |p| p.hcs_decay_rate, "ζ̄0/2", &sfx));
            }
            if !has(self.series, d, false) {
                continue;
            }
            lines.push((
                curve(d, range, |p| p.zeta0_bar),
                ink.stroke_width(2),
                None,
                format!("ζ̄0 (the paper's rate){sfx}"),
            ));
            lines.push((
                curve(d, range, |p| p.moment_rate),
                ink.stroke_width(2),
                Some(10),
                format!("slowest rate of the moment equations{sfx}"),
            ));
        }
        let y1 = data
            .iter()
            .flat_map(|(_, p)| p.iter().map(|q| q.hi))
            .chain(lines.iter().flat_map(|l| l.0.iter().map(|p| p.1)))
            .fold(0.0, f64::max);
        let frame = AlphaFrame {
            caption: "Decay rate of the energy correlation C*(s) (paper Fig. 3)",
            y_desc: "decay rate γ  (per unit s = v0 t/λ)",
            alpha: range,
            y: 0.0..y1 * 1.08,
            floor: 0.0,
            legend: None,
        };
        frame.draw(root, lines, &data)
    }
}

/// The series whose curves figures 2 and 4 show: the one with the most fitted scenes,
/// MD first among equals.
fn showcase<'a, 'b>(series: &'b [Series<'a>]) -> Option<&'b Series<'a>> {
    series
        .iter()
        .filter(|s| s.scenes.iter().any(|p| p.summary.n_eps2.is_some()))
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
fn pick<'a>(scenes: &[&'a ScenePlot], wanted: &[f64]) -> Vec<&'a ScenePlot> {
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
struct Shown<'a> {
    series: Option<&'a Series<'a>>,
    scenes: Vec<&'a ScenePlot>,
}

impl<'a> Shown<'a> {
    fn new(series: &'a [Series<'a>], keep: impl Fn(&ScenePlot) -> bool, wanted: &[f64]) -> Self {
        let s = showcase(series);
        let scenes = s.map_or_else(Vec::new, |s| {
            let with: Vec<&ScenePlot> = s.scenes.iter().copied().filter(|p| keep(p)).collect();
            pick(&with, wanted)
        });
        Shown { series: s, scenes }
    }
}

/// Paper Fig. 2: C*(s) on a log scale for several α, with the fitted exponentials.
pub struct Correlation<'a>(Shown<'a>);

impl<'a> Correlation<'a> {
    pub fn new(series: &'a [Series<'a>]) -> Correlation<'a> {
        Correlation(Shown::new(
            series,
            |p| p.summary.decay_rate.is_some() && !p.correlation.is_empty(),
            &[0.7, 0.8, 0.9, 0.95],
        ))
    }
}

/// The fluctuating-moment theory of a sheared scene (it has none for the cooling state).
fn moments_correlation(series: &Series, p: &ScenePlot) -> Option<FluctuatingMoments> {
    if series.hcs {
        return None;
    }
    FluctuatingMoments::new(p.summary.alpha, Dim::new(p.summary.dim).ok()?).ok()
}

/// ln A of A e^{−γ s} over the fit window, from the measured C* there.
fn amplitude(p: &ScenePlot, rate: f64, window: [f64; 2]) -> Option<f64> {
    let logs: Vec<f64> = p
        .correlation
        .iter()
        .filter(|c| c[0] >= window[0] && c[0] <= window[1] && c[1] > 0.0)
        .map(|c| c[1].ln() + rate * c[0])
        .collect();
    (!logs.is_empty()).then(|| logs.iter().sum::<f64>() / logs.len() as f64)
}

impl Figure for Correlation<'_> {
    fn stem(&self) -> &'static str {
        "fig2-correlation"
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        let Some(series) = self.0.series.filter(|_| !self.0.scenes.is_empty()) else {
            return no_data(root, "No fitted C*(s) in these results.");
        };
        let x1 = self
            .0
            .scenes
            .iter()
            .filter_map(|p| p.summary.decay_rate.as_ref().map(|f| f.window[1] * 1.3))
            .chain(std::iter::once(0.0))
            .fold(0.0, f64::max);
        let y0 = self
            .0
            .scenes
            .iter()
            .filter_map(|p| {
                let f = p.summary.decay_rate.as_ref()?;
                let ln_a = amplitude(p, f.value, f.window)?;
                Some((ln_a - f.value * f.window[1]).exp() * 0.3)
            })
            .fold(1.0, f64::min)
            .max(1e-4);
        let mut chart = ChartBuilder::on(root)
            .caption(
                format!(
                    "Energy time correlation C*(s), {} (paper Fig. 2)",
                    series.label
                ),
                (FONT, CAPTION),
            )
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(70)
            .build_cartesian_2d(
                0.0..x1,
                (y0..1.1).log_scale().with_key_points(log_ticks(y0, 1.1)),
            )
            .drawn()?;
        styled_mesh!(chart, "s = v0 t / λ", "C*(s) = ⟨ε(s) ε(0)⟩ / ⟨ε²⟩");
        let mut drew_theory = false;
        for (k, p) in self.0.scenes.iter().enumerate() {
            let color = PALETTE[k % PALETTE.len()];
            let pts: Vec<(f64, f64, f64)> = p
                .correlation
                .iter()
                .filter(|c| c[0] <= x1 && c[1] > y0)
                .map(|c| (c[0], c[1], c[2]))
                .collect();
            chart
                .draw_series(pts.iter().map(|&(s, c, e)| {
                    ErrorBar::new_vertical(
                        s,
                        (c - e).max(y0),
                        c,
                        c + e,
                        color.mix(0.6).stroke_width(1),
                        4,
                    )
                }))
                .drawn()?;
            let f = p.summary.decay_rate.as_ref().expect("picked with a fit");
            chart
                .draw_series(
                    pts.iter()
                        .map(|&(s, c, _)| Circle::new((s, c), 3, color.filled())),
                )
                .drawn()?
                .label(format!("α = {}: γ = {}", p.summary.alpha, f.quoted()))
                .legend(move |(x, y)| Circle::new((x, y), 4, color.filled()));
            if let Some(theory) = moments_correlation(series, p) {
                drew_theory = true;
                let line: Vec<(f64, f64)> = (0..=80)
                    .map(|i| x1 * i as f64 / 80.0)
                    .map(|s| (s, theory.correlation(s)))
                    .filter(|&(_, c)| c > y0)
                    .collect();
                chart
                    .draw_series(DashedLineSeries::new(line, 8, 5, color.stroke_width(2)))
                    .drawn()?;
            }
            if let Some(ln_a) = amplitude(p, f.value, f.window) {
                let line = (0..=40).map(|i| {
                    let s = f.window[0] + (f.window[1] - f.window[0]) * i as f64 / 40.0;
                    (s, (ln_a - f.value * s).exp())
                });
                chart
                    .draw_series(LineSeries::new(line, BLACK.stroke_width(2)))
                    .drawn()?;
            }
        }
        chart
            .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
            .drawn()?
            .label("fitted A e^(−γ s) over its fit window")
            .legend(legend_line(BLACK.stroke_width(2)));
        if drew_theory {
            chart
                .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
                .drawn()?
                .label("fluctuating moment equations (no fit)")
                .legend(legend_dashed!(BLACK.stroke_width(2), 7));
        }
        finish_legend(&mut chart, SeriesLabelPosition::UpperRight)
    }
}

/// The distribution of √N ε for a few α against the Gaussian of the same variance.
pub struct Distribution<'a>(Shown<'a>);

impl<'a> Distribution<'a> {
    pub fn new(series: &'a [Series<'a>]) -> Distribution<'a> {
        Distribution(Shown::new(
            series,
            |p| p.summary.n_eps2.is_some() && !p.histogram.is_empty(),
            &[0.7, 0.8, 0.9, 0.97],
        ))
    }
}

fn est_text(name: &str, e: Option<Est>) -> String {
    e.map_or_else(
        || format!("{name}: —"),
        |e| format!("{name} = {:+.3} ± {:.3}", e.value, e.error),
    )
}

impl Figure for Distribution<'_> {
    fn stem(&self) -> &'static str {
        "fig4-distribution"
    }

    fn size(&self) -> (u32, u32) {
        (1100, 800)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        let Some(series) = self.0.series.filter(|_| !self.0.scenes.is_empty()) else {
            return no_data(root, "No energy histograms in these results.");
        };
        let root = root
            .titled(
                &format!(
                    "Distribution of √N ε, {}, against the Gaussian of the same variance",
                    series.label
                ),
                (FONT, CAPTION),
            )
            .drawn()?;
        let n = self.0.scenes.len();
        let panels = root.split_evenly(if n > 2 { (2, 2) } else { (1, n) });
        for (k, (p, panel)) in self.0.scenes.iter().zip(panels.iter()).enumerate() {
            let var = p.summary.n_eps2.expect("picked with an estimate").value;
            let sd = var.sqrt();
            let (x0, x1) = (-4.5 * sd, 4.5 * sd);
            let gauss =
                |x: f64| (-x * x / (2.0 * var)).exp() / (2.0 * std::f64::consts::PI * var).sqrt();
            let y1 = gauss(0.0) * 2.0;
            let y0 = gauss(4.5 * sd) * 0.5;
            let color = PALETTE[k % PALETTE.len()];
            let mut chart = ChartBuilder::on(panel)
                .caption(format!("α = {}", p.summary.alpha), (FONT, DESC))
                .margin(10)
                .x_label_area_size(45)
                .y_label_area_size(65)
                .build_cartesian_2d(x0..x1, (y0..y1).log_scale())
                .drawn()?;
            chart
                .configure_mesh()
                .x_desc("√N ε")
                .y_desc("probability density")
                .label_style((FONT, LABEL - 2))
                .axis_desc_style((FONT, LABEL))
                .light_line_style(BLACK.mix(0.03))
                .bold_line_style(BLACK.mix(0.12))
                .x_label_formatter(&tick)
                .y_label_formatter(&tick)
                .draw()
                .drawn()?;
            let pts: Vec<(f64, f64, f64)> = p
                .histogram
                .iter()
                .filter(|b| b.count > 0.0)
                .map(|b| (0.5 * (b.low + b.high), b.pdf, b.pdf / b.count.sqrt()))
                .filter(|&(x, y, _)| x > x0 && x < x1 && y > y0)
                .collect();
            chart
                .draw_series(pts.iter().map(|&(x, y, e)| {
                    ErrorBar::new_vertical(
                        x,
                        (y - e).max(y0),
                        y,
                        (y + e).min(y1),
                        color.stroke_width(1),
                        4,
                    )
                }))
                .drawn()?;
            chart
                .draw_series(
                    pts.iter()
                        .map(|&(x, y, _)| Circle::new((x, y), 3, color.filled())),
                )
                .drawn()?
                .label("measured")
                .legend(move |(x, y)| Circle::new((x, y), 4, color.filled()));
            let line = (0..=200).map(|i| {
                let x = x0 + (x1 - x0) * i as f64 / 200.0;
                (x, gauss(x))
            });
            chart
                .draw_series(LineSeries::new(line, BLACK.stroke_width(2)))
                .drawn()?
                .label(format!("Gaussian, variance N⟨ε²⟩ = {var:.3}"))
                .legend(legend_line(BLACK.stroke_width(2)));
            // Below the peak, between the tails: the one empty part of a log-scale bell.
            finish_legend(&mut chart, SeriesLabelPosition::LowerMiddle)?;
            let style = (FONT, LABEL - 1).into_font();
            let at = |row: f64| (x0 + 0.31 * (x1 - x0), y1 * (y0 / y1).powf(row));
            chart
                .draw_series([
                    Text::new(
                        est_text("skewness", p.summary.skewness),
                        at(0.56),
                        style.clone(),
                    ),
                    Text::new(
                        est_text("excess kurtosis", p.summary.excess_kurtosis),
                        at(0.63),
                        style.clone(),
                    ),
                ])
                .drawn()?;
        }
        Ok(())
    }
}

/// The speed-versus-accuracy chart: each model's relative error bars after its first
/// 4, 8, 16, ... trajectories against the CPU seconds they took, its 1/√t line, and its
/// bias against the most precise MD result for the same scene.
pub struct SpeedAccuracy<'a> {
    series: &'a [Series<'a>],
    alphas: Vec<f64>,
}

/// The most precise MD result (by N⟨ε²⟩) for the same scene among all series.
fn reference<'a>(series: &[Series<'a>], p: &ScenePlot) -> Option<(&'a ScenePlot, String)> {
    series
        .iter()
        .filter(|s| s.model == "md")
        .flat_map(|s| {
            s.scenes
                .iter()
                .filter(|q| q.same_scene(p) && q.summary.n_eps2.is_some())
                .map(move |q| (*q, s.set.name.clone()))
        })
        .min_by(|a, b| {
            let e = |q: &ScenePlot| q.summary.n_eps2.map_or(f64::INFINITY, |e| e.error);
            e(a.0).total_cmp(&e(b.0))
        })
}

/// (|bias|, its error) of `e` against `r`, relative to `r`.
fn bias(e: Est, r: Est) -> (f64, f64) {
    (
        ((e.value - r.value) / r.value).abs(),
        (e.error.hypot(r.error) / r.value).abs(),
    )
}

impl<'a> SpeedAccuracy<'a> {
    pub fn new(series: &'a [Series<'a>]) -> SpeedAccuracy<'a> {
        // The α values that the most series have (the models compared side by side), at
        // most 4, spread over the range.
        let mut count: Vec<(f64, usize)> = Vec::new();
        for s in series {
            for p in s.scenes.iter().filter(|p| p.convergence.len() >= 2) {
                match count.iter_mut().find(|(a, _)| *a == p.summary.alpha) {
                    Some((_, n)) => *n += 1,
                    None => count.push((p.summary.alpha, 1)),
                }
            }
        }
        let most = count.iter().map(|c| c.1).max().unwrap_or(0);
        let mut alphas: Vec<f64> = count.iter().filter(|c| c.1 == most).map(|c| c.0).collect();
        alphas.sort_by(f64::total_cmp);
        if alphas.len() > 4 {
            let picked: Vec<f64> = (0..4).map(|k| alphas[k * (alphas.len() - 1) / 3]).collect();
            alphas = picked;
        }
        SpeedAccuracy { series, alphas }
    }
}

/// One quantity of the chart: what is read from a convergence point and a summary.
#[derive(Clone, Copy)]
enum Quantity {
    NEps2,
    Rate,
}

impl Quantity {
    fn of_point(self, c: &super::data::ConvergencePoint) -> Option<Est> {
        match self {
            Quantity::NEps2 => c.n_eps2,
            Quantity::Rate => c.decay_rate,
        }
    }
    fn of_scene(self, p: &ScenePlot) -> Option<Est> {
        match self {
            Quantity::NEps2 => p.summary.n_eps2,
            Quantity::Rate => p.summary.decay_rate.as_ref().map(|f| Est {
                value: f.value,
                error: f.error,
            }),
        }
    }
    fn name(self) -> &'static str {
        match self {
            Quantity::NEps2 => "rel. error of N⟨ε²⟩",
            Quantity::Rate => "rel. error of γ",
        }
    }
}

impl Figure for SpeedAccuracy<'_> {
    fn stem(&self) -> &'static str {
        "fig5-speed-accuracy"
    }

    fn size(&self) -> (u32, u32) {
        (1400, 850)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        if self.alphas.is_empty() {
            return no_data(
                root,
                "No per-trajectory records (partial.postcard) with ≥ 8 trajectories in these results.",
            );
        }
        let root = root
            .titled(
                "Speed against accuracy: error bar after the first 4, 8, 16, … trajectories vs their CPU seconds; dashed: bias against the most precise MD",
                (FONT, LABEL + 1),
            )
            .drawn()?;
        let (_, h) = root.dim_in_pixel();
        // One legend for all panels, below them, where it hides no point.
        let grey = PALETTE[6];
        let mut entries: Vec<(String, Swatch)> = self
            .series
            .iter()
            .filter(|s| s.scenes.iter().any(|p| !p.convergence.is_empty()))
            .map(|s| (s.label.clone(), Swatch::Marker(s.marker, s.color)))
            .collect();
        entries.push(("1/√t through the full run".into(), Swatch::Line(grey, 0)));
        // Bias lines exist only against a reference other than the scene itself.
        let biased = self.series.iter().any(|s| {
            s.scenes
                .iter()
                .any(|p| reference(self.series, p).is_some_and(|(r, _)| !std::ptr::eq(r, *p)))
        });
        if biased {
            entries.push(("|bias| (> 2σ)".into(), Swatch::Line(grey, 7)));
            entries.push((
                "2σ bound on an unresolved bias".into(),
                Swatch::Line(grey, 3),
            ));
        }
        let rows = legend_layout(&root, &entries)?
            .last()
            .map_or(1, |p| p.1 + 1);
        let (grid, strip) = root.split_vertically(h - 18 - LEGEND_ROW * rows as u32);
        let panels = grid.split_evenly((2, self.alphas.len()));
        for (row, q) in [Quantity::NEps2, Quantity::Rate].into_iter().enumerate() {
            for (col, &alpha) in self.alphas.iter().enumerate() {
                let panel = &panels[row * self.alphas.len() + col];
                self.panel(panel, q, alpha)?;
            }
        }
        legend_strip(&strip, &entries)
    }
}

/// What a legend entry shows: a series' marker, or a line (solid for dash 0, else dashed).
enum Swatch {
    Marker(super::Marker, RGBColor),
    Line(RGBColor, i32),
}

/// Height of one row of a legend strip, in pixels.
const LEGEND_ROW: u32 = 26;

/// Where each legend entry goes: (x of its swatch, row), wrapping to a new row where the
/// next entry would run past the right edge.
fn legend_layout<DB: DrawingBackend>(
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

/// A legend across a strip of its own, in as many rows as its entries need.
fn legend_strip<DB: DrawingBackend>(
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

/// What one series contributes to one panel.
struct PanelSeries<'s, 'a> {
    series: &'s Series<'a>,
    points: Vec<(f64, f64)>,
    /// (|bias|, error) against the reference, when there is one other than itself.
    bias: Option<(f64, f64)>,
}

impl SpeedAccuracy<'_> {
    fn panel<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        q: Quantity,
        alpha: f64,
    ) -> Result<()> {
        let mut rows: Vec<PanelSeries> = Vec::new();
        let mut reference_name = None;
        for s in self.series {
            let Some(p) = s.scenes.iter().find(|p| p.summary.alpha == alpha) else {
                continue;
            };
            let points: Vec<(f64, f64)> = p
                .convergence
                .iter()
                .filter_map(|c| q.of_point(c).map(|e| (c.cpu_seconds, e.relative_error())))
                .filter(|&(t, e)| t > 0.0 && e.is_finite() && e > 0.0)
                .collect();
            if points.is_empty() {
                continue;
            }
            let bias = reference(self.series, p).and_then(|(r, name)| {
                if std::ptr::eq(r, *p) {
                    return None;
                }
                reference_name = Some(name);
                Some(bias(q.of_scene(p)?, q.of_scene(r)?))
            });
            rows.push(PanelSeries {
                series: s,
                points,
                bias,
            });
        }
        let xs = rows.iter().flat_map(|r| r.points.iter().map(|p| p.0));
        let (t0, t1) = xs.fold((f64::INFINITY, 0.0f64), |(l, h), t| (l.min(t), h.max(t)));
        let floors = rows
            .iter()
            .filter_map(|r| r.bias)
            .map(|(b, e)| if b > 2.0 * e { b } else { 2.0 * e });
        let ys = rows
            .iter()
            .flat_map(|r| r.points.iter().map(|p| p.1))
            .chain(floors);
        let (e0, e1) = ys.fold((f64::INFINITY, 0.0f64), |(l, h), e| (l.min(e), h.max(e)));
        if !t0.is_finite() || !e0.is_finite() {
            return no_data(area, &format!("α = {alpha}: no estimates"));
        }
        let (x0, x1) = (t0 / 2.0, t1 * 4.0);
        let (y0, y1) = ((e0 / 2.0).max(1e-6), e1 * 2.0);
        let mut chart = ChartBuilder::on(area)
            .caption(
                format!(
                    "α = {alpha}{}",
                    reference_name.map_or(String::new(), |n| format!("  (bias vs md, {n})"))
                ),
                (FONT, LABEL),
            )
            .margin(8)
            .x_label_area_size(42)
            .y_label_area_size(62)
            .build_cartesian_2d(
                (x0..x1).log_scale().with_key_points(log_ticks(x0, x1)),
                (y0..y1).log_scale().with_key_points(log_ticks(y0, y1)),
            )
            .drawn()?;
        chart
            .configure_mesh()
            .x_labels(5)
            .x_desc("CPU seconds")
            .y_desc(q.name())
            .label_style((FONT, LABEL - 3))
            .axis_desc_style((FONT, LABEL - 1))
            .light_line_style(BLACK.mix(0.03))
            .bold_line_style(BLACK.mix(0.12))
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .draw()
            .drawn()?;
        for r in &rows {
            let s = r.series;
            let style = s.color.filled();
            let marker = s.marker;
            let outline = marker.outline(5);
            chart
                .draw_series(
                    r.points
                        .iter()
                        .map(|&c| EmptyElement::at(c) + Polygon::new(outline.clone(), style)),
                )
                .drawn()?;
            // The 1/√t line through the run's last point: where more CPU buys accuracy.
            // Clipped to the panel by hand: plotters clamps points outside the range to its
            // edge, which would bend the line.
            let (tl, el) = *r.points.last().expect("non-empty");
            let ta = x0.max(tl * (el / y1).powi(2));
            let tb = x1.min(tl * (el / y0).powi(2));
            if ta < tb {
                let line = [ta, tb].map(|t| (t, el * (tl / t).sqrt()));
                chart
                    .draw_series(LineSeries::new(line, s.color.stroke_width(1)))
                    .drawn()?;
            }
            if let Some((b, e)) = r.bias {
                let (level, dash) = if b > 2.0 * e { (b, 12) } else { (2.0 * e, 4) };
                chart
                    .draw_series(DashedLineSeries::new(
                        [(x0, level), (x1, level)],
                        dash,
                        5,
                        s.color.stroke_width(2),
                    ))
                    .drawn()?;
            }
        }
        Ok(())
    }
}

/// The detector of an inhomogeneous flow: the largest of each scene's lowest Fourier modes
/// over its homogeneous value (1), against α, or against N where a folder holds the same α
/// at several N; with the threshold beyond which summary.json flags the scene.
pub struct Structure<'a> {
    pub sets: &'a [super::data::ResultsSet],
    pub series: &'a [Series<'a>],
    pub by_n: bool,
}

impl Figure for Structure<'_> {
    fn stem(&self) -> &'static str {
        "fig7-structure"
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        // Against N: one series per (folder, model, d, α, guard), by increasing N.
        let regrouped: Vec<Series> = if self.by_n {
            let mut out: Vec<Series> = Vec::new();
            for set in self.sets {
                let mut keys: Vec<(String, u32, u64, bool)> = Vec::new();
                for p in set.scenes.iter().filter(|p| p.summary.structure.is_some()) {
                    let s = &p.summary;
                    let k = (s.model.clone(), s.dim, s.alpha.to_bits(), s.guarded());
                    if !keys.contains(&k) {
                        keys.push(k);
                    }
                }
                for (model, dim, alpha, guarded) in keys {
                    let mut scenes: Vec<&ScenePlot> = set
                        .scenes
                        .iter()
                        .filter(|p| {
                            let s = &p.summary;
                            s.structure.is_some()
                                && s.model == model
                                && s.dim == dim
                                && s.alpha.to_bits() == alpha
                                && s.guarded() == guarded
                        })
                        .collect();
                    scenes.sort_by_key(|p| p.summary.particles);
                    let mut label = format!("{model}, d = {dim}, α = {}", f64::from_bits(alpha));
                    if self.sets.len() > 1 {
                        label = format!("{label} ({})", set.name);
                    }
                    if guarded {
                        label = format!("{label}, TC guard");
                    }
                    out.push(Series {
                        set,
                        marker: if dim == 2 {
                            super::Marker::Circle
                        } else {
                            super::Marker::Square
                        },
                        model,
                        dim,
                        hcs: false,
                        label,
                        color: PALETTE[out.len() % PALETTE.len()],
                        scenes,
                    });
                }
            }
            out
        } else {
            Vec::new()
        };
        let series = if self.by_n {
            &regrouped[..]
        } else {
            self.series
        };
        let x_of = |p: &ScenePlot| {
            if self.by_n {
                p.summary.particles as f64
            } else {
                p.summary.alpha
            }
        };
        let data: SeriesPoints = series
            .iter()
            .map(|s| {
                let pts = s
                    .scenes
                    .iter()
                    .filter_map(|p| {
                        let m = p.summary.structure.as_ref()?.max_ratio;
                        let e = if m.error.is_finite() { m.error } else { 0.0 };
                        Some(Pt::symmetric(x_of(p), m.value, e))
                    })
                    .collect::<Vec<_>>();
                (s, pts)
            })
            .filter(|(_, p)| !p.is_empty())
            .collect();
        let threshold = series
            .iter()
            .flat_map(|s| s.scenes.iter())
            .find_map(|p| p.summary.structure.as_ref().map(|s| s.threshold))
            .unwrap_or(3.0);
        let ys = data.iter().flat_map(|(_, p)| p.iter().map(|q| q.hi));
        let y1 = ys.fold(threshold, f64::max) * 2.0;
        let y0 = data
            .iter()
            .flat_map(|(_, p)| p.iter().map(|q| q.y))
            .fold(1.0, f64::min)
            * 0.5;
        let xs = data.iter().flat_map(|(_, p)| p.iter().map(|q| q.x));
        let (lo, hi) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), x| {
            (l.min(x), h.max(x))
        });
        if !lo.is_finite() {
            return no_data(root, "No Fourier modes in these results.");
        }
        let caption = "Inhomogeneity: the largest low Fourier mode over its homogeneous value";
        let y_desc = "largest mode ratio (1 = homogeneous)";
        let mut builder = ChartBuilder::on(root);
        let chart = builder
            .caption(caption, (FONT, CAPTION))
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(70);
        if self.by_n {
            let (x0, x1) = (lo / 1.5, hi * 1.5);
            let mut c = chart
                .build_cartesian_2d(
                    (x0..x1).log_scale().with_key_points(log_ticks(x0, x1)),
                    (y0..y1).log_scale().with_key_points(log_ticks(y0, y1)),
                )
                .drawn()?;
            styled_mesh!(c, "particles N (box side L ∝ N^(1/d) at fixed n)", y_desc);
            structure_lines(&mut c, (x0, x1), threshold)?;
            for (s, pts) in &data {
                draw_points(&mut c, s, pts, y0, true)?;
                c.draw_series(LineSeries::new(
                    pts.iter().map(|p| (p.x, p.y)),
                    s.color.stroke_width(1),
                ))
                .drawn()?;
            }
            finish_legend(&mut c, SeriesLabelPosition::UpperLeft)
        } else {
            let (x0, x1) = alpha_range([lo, hi].into_iter()).expect("finite extent");
            let mut c = chart
                .build_cartesian_2d(
                    x0..x1,
                    (y0..y1).log_scale().with_key_points(log_ticks(y0, y1)),
                )
                .drawn()?;
            styled_mesh!(c, "restitution coefficient α", y_desc);
            structure_lines(&mut c, (x0, x1), threshold)?;
            let n = data.len() as f64;
            let step = 0.008 * (x1 - x0);
            for (k, (s, pts)) in data.iter().enumerate() {
                let shift = step * (k as f64 - (n - 1.0) / 2.0);
                let pts: Vec<Pt> = pts.iter().map(|p| p.shifted(shift)).collect();
                draw_points(&mut c, s, &pts, y0, true)?;
            }
            finish_legend(&mut c, SeriesLabelPosition::UpperRight)
        }
    }
}

/// The homogeneous value 1 and the flag's threshold across a structure chart.
fn structure_lines<'a, DB, CT>(
    chart: &mut ChartContext<'a, DB, CT>,
    (x0, x1): (f64, f64),
    threshold: f64,
) -> Result<()>
where
    DB: DrawingBackend + 'a,
    CT: CoordTranslate<From = (f64, f64)>,
{
    chart
        .draw_series(LineSeries::new(
            [(x0, 1.0), (x1, 1.0)],
            BLACK.stroke_width(1),
        ))
        .drawn()?
        .label("homogeneous gas (1)")
        .legend(legend_line(BLACK.stroke_width(1)));
    let style = RGBColor(200, 0, 0).stroke_width(2);
    chart
        .draw_series(DashedLineSeries::new(
            [(x0, threshold), (x1, threshold)],
            10,
            6,
            style,
        ))
        .drawn()?
        .label(format!("flag threshold ({threshold})"))
        .legend(legend_dashed!(style, 8));
    Ok(())
}
