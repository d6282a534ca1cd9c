//! `usf`: internal energy fluctuations of a dilute granular gas in steady uniform shear flow.
//!
//! Data flows one way, and the modules follow it, low to high; nothing depends upward:
//!
//! - [`theory`]: the paper's predictions (Brey, García de Soria, Maynar), pure functions of (α, d).
//! - [`cli`]: the `usf` command line: clap arguments, validated plans, output formatting.
//!
//! The binary `bin/usf.rs` only maps [`cli::run`] to an exit code.

pub mod cli;
pub mod dsmc;
pub mod langevin;
pub mod md;
pub mod model;
pub mod rng;
pub mod stats;
pub mod theory;
