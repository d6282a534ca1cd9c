//! `usf plot`: the study's figures from one or more results folders, as PNG and SVG.
//!
//! - [`data`]: what a results folder holds for the figures (summary.json, the CSVs, and the
//!   partial's per-trajectory records for the speed chart).
//! - [`frame`]: what the figures share: the α chart's frame, theory lines, error bars,
//!   legends, ticks.
//! - One file per figure, each drawn once for any plotters backend: [`n_eps2`] (Fig. 1 of
//!   the paper), [`correlation`] (Fig. 2), [`decay_rate`] (Fig. 3), [`distribution`] (the
//!   energy distribution), [`speed_accuracy`] (speed against accuracy), [`theory_ratio`]
//!   (N⟨ε²⟩ against the fluctuating-moment line), [`structure`] (the Fourier-mode detector),
//!   [`instability`] (the cooling state's modes against the box and over time),
//!   [`transverse`] (the transverse velocity mode's correlation and decay rate), [`density`]
//!   (the sheared gas against the packing fraction, by model), [`snapshot`]
//!   (a picture of the flow, one per snapshot file), [`clusters`] (the cooling state's
//!   structure factor over time) and [`profiles`] (the sheared gas' profiles along the
//!   gradient), the last two from a series of snapshots; [`parts`] (N⟨ε²⟩'s self and
//!   distinct parts against φ) from the tables of `usf parts`.
//!
//! Text is set in DejaVu Sans compiled into the binary (the `dejavu` crate), registered with
//! plotters' ab_glyph renderer: a machine without system fonts draws the same figures.

pub mod clusters;
pub mod correlation;
pub mod data;
pub mod decay_rate;
pub mod density;
pub mod distribution;
mod frame;
pub mod instability;
pub mod model_map;
pub mod n_eps2;
pub mod parts;
pub mod profiles;
pub mod snapshot;
pub mod speed_accuracy;
pub mod structure;
pub mod study;
pub mod theory_ratio;
pub mod transverse;

use anyhow::{Result, anyhow};
use data::{ResultsSet, ScenePlot, SceneSummary};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// The font family every text style names.
pub const FONT: &str = "sans-serif";

pub(crate) fn register_fonts() -> Result<()> {
    static ONCE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *ONCE.get_or_init(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular()).is_ok()
            && plotters::style::register_font(FONT, FontStyle::Bold, dejavu::sans::bold()).is_ok()
            && plotters::style::register_font(FONT, FontStyle::Italic, dejavu::sans::oblique())
                .is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(anyhow!("the embedded DejaVu font could not be loaded"))
    }
}

/// plotters' errors carry the backend's error type; the figures only report them.
pub trait Drawn<T> {
    fn drawn(self) -> Result<T>;
}

impl<T, E: std::fmt::Display> Drawn<T> for std::result::Result<T, E> {
    fn drawn(self) -> Result<T> {
        self.map_err(|e| anyhow!("drawing failed: {e}"))
    }
}

/// A figure that can be drawn on any backend.
pub trait Figure {
    /// File name without extension.
    fn stem(&self) -> String;
    fn size(&self) -> (u32, u32) {
        (1000, 700)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>;
}

/// Draws `fig` as OUT/STEM.png only: the pictures of thousands of particles, whose SVG
/// would be megabytes.
///
/// Every figure is written as the run's files are ([`crate::atomic`]): plotters writes its
/// file in place, so it draws into a temporary path that the atomic writer then syncs and
/// renames; a figure is never seen half drawn, and a failed drawing leaves the one before.
pub fn render_png<F: Figure>(fig: &F, out: &Path) -> Result<PathBuf> {
    let png = out.join(format!("{}.png", fig.stem()));
    crate::atomic::write_via(&png, |tmp| {
        let root = BitMapBackend::new(tmp, fig.size()).into_drawing_area();
        root.fill(&WHITE).drawn()?;
        fig.draw(&root)?;
        root.present().drawn()
    })?;
    Ok(png)
}

/// Draws `fig` as OUT/STEM.png and OUT/STEM.svg.
pub fn render<F: Figure>(fig: &F, out: &Path) -> Result<[PathBuf; 2]> {
    let png = render_png(fig, out)?;
    let svg = out.join(format!("{}.svg", fig.stem()));
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, fig.size()).into_drawing_area();
        root.fill(&WHITE).drawn()?;
        fig.draw(&root)?;
        root.present().drawn()?;
    }
    crate::atomic::write(&svg, text.as_bytes())?;
    Ok([png, svg])
}

/// The marker a model's points are drawn with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Marker {
    Circle,
    Triangle,
    Square,
    Diamond,
}

/// A model's colour wherever models are told apart by colour (the density and parts
/// figures): MD, the Enskog DSMC, the Enskog DSMC with positions, the rest (the Boltzmann
/// DSMC).
pub fn model_color(model: &str) -> RGBColor {
    match model {
        "md" => PALETTE[0],
        "enskog" => PALETTE[1],
        "spatial" => PALETTE[3],
        _ => PALETTE[2],
    }
}

impl Marker {
    pub fn of_model(model: &str) -> Marker {
        match model {
            "md" => Marker::Circle,
            "dsmc" => Marker::Triangle,
            "enskog" => Marker::Diamond,
            _ => Marker::Square,
        }
    }

    /// The marker's outline, in pixels about its centre: one polygon type for every
    /// marker, so a series of any marker is one element type.
    pub fn outline(self, size: i32) -> Vec<(i32, i32)> {
        let r = f64::from(size);
        let ring = |n: usize, phase: f64, r: f64| -> Vec<(i32, i32)> {
            (0..n)
                .map(|k| {
                    let t = phase + std::f64::consts::TAU * k as f64 / n as f64;
                    ((r * t.cos()).round() as i32, (r * t.sin()).round() as i32)
                })
                .collect()
        };
        match self {
            Marker::Circle => ring(16, 0.0, r),
            Marker::Triangle => ring(3, -std::f64::consts::FRAC_PI_2, r * 1.3),
            Marker::Square => ring(4, std::f64::consts::FRAC_PI_4, r * 1.2),
            Marker::Diamond => ring(4, 0.0, r * 1.35),
        }
    }

    /// The outline about a pixel position (for legends).
    pub fn outline_at(self, (x, y): (i32, i32), size: i32) -> Vec<(i32, i32)> {
        self.outline(size)
            .into_iter()
            .map(|(dx, dy)| (x + dx, y + dy))
            .collect()
    }
}

/// Colour-blind-safe colours (Okabe–Ito), one per series.
pub const PALETTE: [RGBColor; 7] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(120, 120, 120),
];

/// The scenes of one model (and dimension) in one results folder, by increasing α.
pub struct Series<'a> {
    pub set: &'a ResultsSet,
    pub model: String,
    pub dim: u32,
    /// Unsheared: the homogeneous cooling state (DSMC in scaled variables).
    pub hcs: bool,
    pub label: String,
    pub color: RGBColor,
    pub marker: Marker,
    pub scenes: Vec<&'a ScenePlot>,
}

/// Groups every folder's scenes into series: by model, dimension, shear and TC guard, and
/// by N or by n where one folder holds the same α at several N (a box-size study) or
/// densities (a density study), so that no series against α merges two gases unnamed.
pub fn series(sets: &[ResultsSet]) -> Vec<Series<'_>> {
    let dims: std::collections::BTreeSet<u32> = sets
        .iter()
        .flat_map(|s| s.scenes.iter().map(|p| p.summary.dim))
        .collect();
    let mut out: Vec<Series> = Vec::new();
    for set in sets {
        // Whether one (model, d, α) stands in the folder at two values of a field.
        let varies = |differ: fn(&SceneSummary, &SceneSummary) -> bool| {
            set.scenes.iter().any(|p| {
                set.scenes.iter().any(|q| {
                    let (p, q) = (&p.summary, &q.summary);
                    differ(p, q) && q.alpha == p.alpha && q.model == p.model && q.dim == p.dim
                })
            })
        };
        let by_n = varies(|p, q| p.particles != q.particles);
        let by_density = varies(|p, q| p.density != q.density);
        let key = |p: &ScenePlot| SeriesKey {
            model: p.summary.model.clone(),
            dim: p.summary.dim,
            hcs: p.is_hcs(),
            guarded: p.summary.guarded(),
            particles: by_n.then_some(p.summary.particles),
            density: by_density.then_some(p.summary.density.to_bits()),
        };
        let mut keys: Vec<SeriesKey> = Vec::new();
        for p in &set.scenes {
            if !keys.contains(&key(p)) {
                keys.push(key(p));
            }
        }
        for k in keys {
            let mut scenes: Vec<&ScenePlot> = set.scenes.iter().filter(|p| key(p) == k).collect();
            scenes.sort_by(|a, b| a.summary.alpha.total_cmp(&b.summary.alpha));
            let mut label = k.model.clone();
            if sets.len() > 1 {
                label = format!("{label} ({})", set.name);
            }
            if dims.len() > 1 {
                label = format!("{label}, d = {}", k.dim);
            }
            if let Some(n) = k.density {
                label = format!("{label}, n = {}", f64::from_bits(n));
            }
            if let Some(n) = k.particles {
                label = format!("{label}, N = {n}");
            }
            if k.guarded {
                label = format!("{label}, TC guard");
            }
            if k.hcs {
                label = format!("{label}, HCS");
            }
            let color = PALETTE[out.len() % PALETTE.len()];
            out.push(Series {
                set,
                marker: Marker::of_model(&k.model),
                model: k.model,
                dim: k.dim,
                hcs: k.hcs,
                label,
                color,
                scenes,
            });
        }
    }
    out
}

#[derive(Clone, PartialEq)]
struct SeriesKey {
    model: String,
    dim: u32,
    hcs: bool,
    guarded: bool,
    particles: Option<u64>,
    density: Option<u64>,
}

/// What `usf plot` drew: what the study varies, and the files written.
pub struct Plotted {
    pub study: study::Study,
    /// Folders of runs read (the rest were tables of `usf parts`).
    pub runs: usize,
    pub files: Vec<PathBuf>,
}

/// Draws the figures of `dirs` that read along what their scenes vary ([`study::Study`])
/// into `out`.
pub fn plot(dirs: &[PathBuf], out: &Path) -> Result<Plotted> {
    register_fonts()?;
    // A folder of `usf parts` tables and no run of its own (results/dense-parts) draws the
    // parts' figure only.
    let mut part_rows = Vec::new();
    let mut runs = Vec::new();
    for d in dirs {
        match parts::read(d)? {
            Some(rows) if !d.join("summary.json").exists() => part_rows.extend(rows),
            _ => runs.push(d),
        }
    }
    let sets: Vec<ResultsSet> = runs
        .iter()
        .map(|d| ResultsSet::read(d))
        .collect::<Result<_>>()?;
    crate::atomic::create_dir(out)?;
    let mut files = Vec::new();
    if !part_rows.is_empty() {
        files.extend(render(&parts::Parts { rows: &part_rows }, out)?);
    }
    let all = series(&sets);
    let study = study::Study::of(&all);
    if study.along_alpha() {
        files.extend(render(&n_eps2::NEps2 { series: &all }, out)?);
        files.extend(render(&correlation::Correlation::new(&all), out)?);
        files.extend(render(&decay_rate::DecayRate { series: &all }, out)?);
        files.extend(render(&distribution::Distribution::new(&all), out)?);
        // The fluctuating-moment theory is of the sheared gas: no figure for the cooling
        // state.
        if all.iter().any(|s| !s.hcs) {
            files.extend(render(&theory_ratio::TheoryRatio { series: &all }, out)?);
        }
    }
    if study.compares_models() {
        files.extend(render(&speed_accuracy::SpeedAccuracy::new(&all), out)?);
    }
    // The Fourier modes exist for MD scenes (format 4 on): against α in a study of α,
    // against N in a study of the sheared box (the cooling state's boxes have fig8,
    // against L/L_c).
    let modes = |p: &&ScenePlot| p.summary.structure.is_some();
    let sheared_modes = all.iter().any(|s| !s.hcs && s.scenes.iter().any(modes));
    let any_modes = all.iter().any(|s| s.scenes.iter().any(modes));
    let by_n = study.box_side && !study.density && sheared_modes;
    if (study.along_alpha() && any_modes) || by_n {
        files.extend(render(
            &structure::Structure {
                sets: &sets,
                series: &all,
                by_n,
            },
            out,
        )?);
    }
    if instability::any(&all) {
        files.extend(render(&instability::Instability { series: &all }, out)?);
        files.extend(render(&instability::ModeHistory { series: &all }, out)?);
    }
    if density::any(&all) {
        files.extend(render(&density::Density { series: &all }, out)?);
    }
    if transverse::any(&all) {
        files.extend(render(&transverse::Transverse { series: &all }, out)?);
    }
    for set in &sets {
        files.extend(snapshot_figures(set, out)?);
    }
    Ok(Plotted {
        study,
        runs: sets.len(),
        files,
    })
}

/// Pictures drawn of one trajectory's snapshots at most: the first, the last and evenly
/// between (a series of 60 for the profiles needs no 60 pictures).
const PICTURES: usize = 6;

/// A scene's label for the snapshot figures.
fn scene_label(set: &ResultsSet, scene: u32) -> String {
    set.scenes
        .iter()
        .find(|p| p.summary.index == scene)
        .map_or_else(
            || format!("scene {scene}"),
            |p| {
                let s = &p.summary;
                let flow = if p.is_hcs() {
                    "cooling state".to_string()
                } else {
                    format!("a = {:.3e}", s.shear_rate)
                };
                format!(
                    "{} d={} N={} n={} α={}, {flow}",
                    s.model, s.dim, s.particles, s.density, s.alpha
                )
            },
        )
}

/// The figures of a folder's snapshots, one trajectory at a time (one snapshot in memory
/// at once): pictures ([`PICTURES`] a trajectory at most, of the XYZ files present), and
/// from their digests ([`crate::snapshot::Digest`], made and kept where missing) the
/// cooling state's structure factor over time (fig12, from 3 snapshots of a trajectory on)
/// and the sheared gas' profiles (fig13, from 2 × `fields::BATCHES`).
fn snapshot_figures(set: &ResultsSet, out: &Path) -> Result<Vec<PathBuf>> {
    use crate::snapshot::{Digest, Snapshot};
    let mut files = Vec::new();
    let mut clusterings = Vec::new();
    let mut profiles = Vec::new();
    for ((scene, trajectory), paths) in crate::snapshot::by_trajectory(&set.dir) {
        let label = scene_label(set, scene);
        let present: Vec<&PathBuf> = paths.iter().filter(|p| p.exists()).collect();
        let last = present.len().saturating_sub(1);
        let shown = present.len().min(PICTURES);
        for i in 0..shown {
            let k = if shown > 1 { i * last / (shown - 1) } else { 0 };
            let shot = Snapshot::read(present[k])?;
            let fig = snapshot::SnapshotFigure {
                shot: &shot,
                label: label.clone(),
                run: set.name.clone(),
            };
            files.push(render_png(&fig, out)?);
        }
        let digests: Vec<Digest> = paths
            .iter()
            .map(|p| Digest::of_file(p))
            .collect::<Result<_>>()?;
        let times: Vec<(f64, crate::fields::Shells)> = digests
            .iter()
            .filter_map(|d| Some((d.cpp, d.shells.clone()?)))
            .collect();
        if times.len() >= 3 {
            clusterings.push(clusters::Clustering {
                scene,
                trajectory,
                times,
            });
        }
        let samples: Vec<crate::fields::ProfileSample> =
            digests.iter().filter_map(|d| d.profile.clone()).collect();
        if let Some(p) = crate::fields::average(&samples) {
            profiles.push(profiles::SceneProfiles {
                scene,
                trajectory,
                profiles: p,
            });
        }
    }
    if !clusterings.is_empty() {
        let scenes = clusterings
            .iter()
            .map(|c| {
                let critical = set
                    .scenes
                    .iter()
                    .find(|p| p.summary.index == c.scene)
                    .and_then(|p| {
                        let ratio = p.critical_ratio()?;
                        let side = c.times.first()?.1.side;
                        Some(side / ratio)
                    });
                (scene_label(set, c.scene), critical, c)
            })
            .collect();
        files.extend(render(&clusters::Clusters { scenes }, out)?);
    }
    if !profiles.is_empty() {
        let scenes = profiles
            .iter()
            .map(|p| {
                let summary = set.scenes.iter().find(|q| q.summary.index == p.scene);
                let short = summary.map_or_else(
                    || format!("scene {}", p.scene),
                    |q| format!("α = {}, N = {}", q.summary.alpha, q.summary.particles),
                );
                // What the same alignment makes of pure noise: the crest of an ideal gas'
                // uₓ wave, √(π T_x/(N T)) (|mode|² exponential of mean 1).
                let noise = summary.and_then(|q| {
                    let tx = q.summary.steady.as_ref()?.p_xx?.value;
                    Some((std::f64::consts::PI * tx / q.summary.particles as f64).sqrt())
                });
                (short, p, noise)
            })
            .collect();
        files.extend(render(&profiles::ProfilesFigure { scenes }, out)?);
    }
    Ok(files)
}
