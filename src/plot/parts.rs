//! N⟨ε²⟩ split into its self and distinct parts against the packing fraction φ, from the
//! TSVs `usf parts` writes (results/dense-parts): a column per (d, α), rows N⟨ε²⟩, the self
//! part and the distinct part, a colour per model, one line per model and box — filled
//! markers for the smallest box measured at each φ, hollow for the larger ones — so that what
//! the density does and what the box does are told apart.

use super::data::Est;
use super::frame::*;
use super::{Drawn, FONT, Figure, model_color};
use anyhow::{Context, Result, bail};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// One scene of a parts table.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    pub model: String,
    pub dim: u32,
    pub alpha: f64,
    pub phi: f64,
    pub particles: u64,
    pub box_side: f64,
    /// N⟨ε²⟩, the self part and the distinct part.
    pub parts: [Est; 3],
}

/// The rows of every `parts*.tsv` in `dir`, by the header's column names (columns added
/// after these are read past); `None` where the folder holds no parts table.
pub fn read(dir: &Path) -> Result<Option<Vec<Row>>> {
    // What is no folder at all is the run reader's to refuse, in its words.
    if !dir.is_dir() {
        return Ok(None);
    }
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension().is_some_and(|x| x == "tsv")
                && p.file_name()
                    .and_then(|n| n.to_str())
                    .is_some_and(|n| n.starts_with("parts"))
        })
        .collect();
    if files.is_empty() {
        return Ok(None);
    }
    files.sort();
    let mut rows = Vec::new();
    for f in &files {
        let text =
            std::fs::read_to_string(f).with_context(|| format!("reading {}", f.display()))?;
        rows.extend(parse(&text).with_context(|| format!("in {}", f.display()))?);
    }
    Ok(Some(rows))
}

fn parse(text: &str) -> Result<Vec<Row>> {
    let mut lines = text
        .lines()
        .filter(|l| !l.starts_with('#') && !l.is_empty());
    let Some(header) = lines.next() else {
        bail!("no header");
    };
    let names: Vec<&str> = header.split('\t').collect();
    let col = |name: &str| {
        names
            .iter()
            .position(|n| *n == name)
            .with_context(|| format!("no column {name}"))
    };
    let c = [
        "model",
        "d",
        "alpha",
        "phi",
        "N",
        "L_over_lambda",
        "n_eps2",
        "n_eps2_err",
        "self",
        "self_err",
        "distinct",
        "distinct_err",
    ]
    .map(col);
    let mut c2 = [0usize; 12];
    for (k, r) in c.into_iter().enumerate() {
        c2[k] = r?;
    }
    lines
        .enumerate()
        .map(|(i, line)| {
            let f: Vec<&str> = line.split('\t').collect();
            let num = |k: usize| -> Result<f64> {
                let s = f
                    .get(c2[k])
                    .with_context(|| format!("row {}: short", i + 1))?;
                let v: f64 = s
                    .parse()
                    .with_context(|| format!("row {}: {s:?} is not a number", i + 1))?;
                if !v.is_finite() {
                    bail!("row {}: {s} is not finite", i + 1);
                }
                Ok(v)
            };
            let est = |k: usize| -> Result<Est> {
                Ok(Est {
                    value: num(k)?,
                    error: num(k + 1)?,
                })
            };
            Ok(Row {
                model: f.get(c2[0]).context("short row")?.to_string(),
                dim: num(1)? as u32,
                alpha: num(2)?,
                phi: num(3)?,
                particles: num(4)? as u64,
                box_side: num(5)?,
                parts: [est(6)?, est(8)?, est(10)?],
            })
        })
        .collect()
}

pub struct Parts<'a> {
    pub rows: &'a [Row],
}

/// The models a table may hold, as the legend names them, in drawing order.
const MODELS: [(&str, &str); 4] = [
    ("md", "MD"),
    ("enskog", "Enskog DSMC"),
    ("spatial", "Enskog DSMC with positions"),
    ("dsmc", "Boltzmann DSMC"),
];

/// A row's box at its (d, α, φ): 0 for the fewest particles measured there by any model,
/// 1 for more.
fn larger_box(rows: &[Row], r: &Row) -> bool {
    rows.iter()
        .filter(|o| o.dim == r.dim && o.alpha == r.alpha && (o.phi - r.phi).abs() < 1e-3)
        .any(|o| o.particles < r.particles)
}

impl Parts<'_> {
    /// (d, α) columns: disks before spheres, the larger α first.
    fn columns(&self) -> Vec<(u32, f64)> {
        let mut v: Vec<(u32, f64)> = self.rows.iter().map(|r| (r.dim, r.alpha)).collect();
        v.sort_by(|a, b| a.0.cmp(&b.0).then(b.1.total_cmp(&a.1)));
        v.dedup();
        v
    }
}

const QUANTITIES: [(&str, &str); 3] = [
    ("N⟨ε²⟩", "N⟨ε²⟩"),
    ("self part (one particle's energy variance)", "self part"),
    (
        "distinct part (correlations between particles)",
        "distinct part",
    ),
];

impl Figure for Parts<'_> {
    fn stem(&self) -> String {
        "fig14-parts".into()
    }

    fn size(&self) -> (u32, u32) {
        (1800, 1700)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        let cols = self.columns();
        let (body, strip) = root.split_vertically(root.dim_in_pixel().1 - 60);
        let panels = body.split_evenly((QUANTITIES.len(), cols.len().max(1)));
        for (q, (title, y_desc)) in QUANTITIES.iter().enumerate() {
            for (k, &(d, alpha)) in cols.iter().enumerate() {
                self.panel(&panels[q * cols.len() + k], q, d, alpha, title, y_desc)?;
            }
        }
        self.strip(&strip)
    }
}

impl Parts<'_> {
    fn panel<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        q: usize,
        d: u32,
        alpha: f64,
        title: &str,
        y_desc: &str,
    ) -> Result<()> {
        let rows: Vec<&Row> = self
            .rows
            .iter()
            .filter(|r| r.dim == d && r.alpha == alpha)
            .collect();
        if rows.is_empty() {
            return no_data(root, "No scenes.");
        }
        let x1 = rows.iter().map(|r| r.phi).fold(0.0, f64::max) * 1.1;
        let (lo, hi) = rows
            .iter()
            .map(|r| r.parts[q])
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), e| {
                (a.min(e.value - e.error), b.max(e.value + e.error))
            });
        let pad = 0.08 * (hi - lo).max(1e-3);
        let mut chart = ChartBuilder::on(root)
            .caption(format!("{title}, d = {d}, α = {alpha}"), (FONT, CAPTION))
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..x1, (lo - pad)..(hi + pad))
            .drawn()?;
        styled_mesh!(chart, "packing fraction φ", y_desc);
        for model in MODELS.map(|(m, _)| m) {
            for larger in [false, true] {
                let mut pts: Vec<(f64, Est)> = rows
                    .iter()
                    .filter(|r| r.model == model && larger_box(self.rows, r) == larger)
                    .map(|r| (r.phi, r.parts[q]))
                    .collect();
                if pts.is_empty() {
                    continue;
                }
                pts.sort_by(|a, b| a.0.total_cmp(&b.0));
                let color = model_color(model);
                let style = color.stroke_width(2);
                chart
                    .draw_series(pts.iter().map(|&(x, e)| {
                        ErrorBar::new_vertical(
                            x,
                            e.value - e.error,
                            e.value,
                            e.value + e.error,
                            style,
                            6,
                        )
                    }))
                    .drawn()?;
                let line = if larger {
                    color.mix(0.5).stroke_width(2)
                } else {
                    style
                };
                chart
                    .draw_series(LineSeries::new(
                        pts.iter().map(|&(x, e)| (x, e.value)),
                        line,
                    ))
                    .drawn()?;
                chart
                    .draw_series(pts.iter().map(|&(x, e)| {
                        Circle::new(
                            (x, e.value),
                            5,
                            if larger {
                                WHITE.filled()
                            } else {
                                color.filled()
                            },
                        )
                    }))
                    .drawn()?;
                if larger {
                    chart
                        .draw_series(
                            pts.iter()
                                .map(|&(x, e)| Circle::new((x, e.value), 5, style)),
                        )
                        .drawn()?;
                }
            }
        }
        Ok(())
    }

    /// The legend, once for every panel: the models' colours, then what a hollow marker
    /// means.
    fn strip<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        let font = (FONT, LABEL).into_font();
        let mut x = 40;
        let y = 30;
        let mut entry = |fill: ShapeStyle, edge: ShapeStyle, text: &str| -> Result<()> {
            root.draw(&Circle::new((x, y), 6, fill)).drawn()?;
            root.draw(&Circle::new((x, y), 6, edge)).drawn()?;
            root.draw(&Text::new(text.to_string(), (x + 14, y - 9), font.clone()))
                .drawn()?;
            x += 40 + 9 * text.chars().count() as i32;
            Ok(())
        };
        for (model, name) in MODELS {
            if self.rows.iter().any(|r| r.model == model) {
                let color = model_color(model);
                entry(color.filled(), color.stroke_width(2), name)?;
            }
        }
        if self.rows.iter().any(|r| larger_box(self.rows, r)) {
            entry(
                WHITE.filled(),
                BLACK.stroke_width(2),
                "hollow: a larger box at the same φ (more particles), paler line",
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_table_is_read_by_its_column_names_and_bad_cells_are_refused() {
        let head = "scene\tmodel\td\talpha\tphi\tN\tL_over_lambda\ttrajectories\tn_eps2\tn_eps2_err\tself\tself_err\tdistinct\tdistinct_err\textra\n";
        let ok = format!(
            "{head}0\tmd\t2\t0.9\t0.0997\t315\t6.32\t8\t1.46\t0.04\t1.14\t0.001\t0.32\t0.04\t7\n"
        );
        let rows = parse(&ok).unwrap();
        assert_eq!(rows.len(), 1);
        assert_eq!(rows[0].model, "md");
        assert_eq!(rows[0].particles, 315);
        assert_eq!(rows[0].parts[2].value, 0.32);
        let bad = format!(
            "{head}0\tmd\t2\t0.9\t0.0997\t315\t6.32\t8\tNaN\t0.04\t1.14\t0.001\t0.32\t0.04\t7\n"
        );
        let e = format!("{:#}", parse(&bad).unwrap_err());
        assert!(e.contains("not finite"), "{e}");
        let e = format!("{:#}", parse("model\td\n").unwrap_err());
        assert!(e.contains("no column alpha"), "{e}");
    }
}
