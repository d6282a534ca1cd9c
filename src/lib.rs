//! `usf`: internal energy fluctuations of a dilute granular gas in steady uniform shear flow.
//!
//! Data flows one way, and the modules follow it, low to high; nothing depends upward:
//!
//! - [`theory`]: the paper's predictions (Brey, García de Soria, Maynar), pure functions of (α, d).
//! - [`config`] → [`scene`]: a TOML run configuration expanded into resolved scenes.
//! - [`model`]: the trait of [`md`], [`dsmc`] (Boltzmann's and Enskog's homogeneous gas),
//!   [`spatial`] (the Enskog DSMC with positions) and [`langevin`], seeded by [`rng`].
//! - [`trajectory`]: one trajectory from seed to energy samples.
//! - [`stats`]: mergeable per-trajectory statistics, jackknife errors, decay fits; [`parts`]:
//!   N⟨ε²⟩ split into one particle's part and the correlations between particles;
//!   [`impacts`]: the collision rate and ⟨(g·σ̂)²⟩ at contact against molecular chaos;
//!   [`count_windows`]: the collision count's fluctuations over windows.
//! - [`results`]: partials, summary.json and CSVs.
//! - [`ipc`]: the iceoryx2 transport (knows nothing of physics); [`runner`]: coordinator,
//!   workers and aggregator on top of it (knows nothing of any one model).
//! - [`plot`]: the figures of results folders (reads what [`results`] wrote), with [`fields`]:
//!   the structure factor and the profiles along the gradient of [`snapshot`]s.
//! - [`view`]: `usf monitor`'s full-screen view, drawn from the boards [`runner`] publishes.
//! - [`cli`]: the `usf` command line: clap arguments, validated plans, output formatting.
//!
//! [`atomic`] writes every output file (a failure leaves the previous file or none).
//!
//! The binary `bin/usf.rs` only maps [`cli::run`] to an exit code.

pub mod atomic;
pub mod cli;
pub mod config;
pub mod count_windows;
pub mod dsmc;
pub mod fields;
pub mod host;
pub mod impacts;
pub mod ipc;
pub mod langevin;
pub mod md;
pub mod model;
pub mod parts;
pub mod planner;
pub mod plot;
pub mod results;
pub mod rng;
pub mod runner;
pub mod scene;
pub mod snapshot;
pub mod spatial;
pub mod state;
pub mod stats;
pub mod theory;
pub mod trajectory;
pub mod view;

/// The code that built this binary: "0.1.0 (commit 0123456789ab)", with "-dirty" after the
/// commit when the tree had uncommitted changes. Results carry it in timing.json and in
/// partial files; summary.json leaves it out, so that the same physics from two builds
/// (a refactor) can be compared byte for byte.
pub const CODE: &str = concat!(
    env!("CARGO_PKG_VERSION"),
    " (commit ",
    env!("USF_COMMIT"),
    ")"
);
