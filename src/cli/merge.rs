//! `usf merge PARTIALS… -o DIR`: the shards of one run (or its sittings) combined into the
//! results a single run would have written, byte for byte.

use crate::results::{self, Partial};
use anyhow::{Context, Result, bail};
use clap::Args;
use std::io::Write;
use std::path::PathBuf;

#[derive(Debug, Args)]
#[command(
    after_help = "Examples:\n  usf merge results/quick/shard-*-of-2.postcard -o results/quick-merged\n  usf merge results/quick/partial.postcard -o /tmp/rederived"
)]
pub struct MergeArgs {
    /// Partial files: shard-I-of-K.postcard, partial.postcard or checkpoint files.
    #[arg(required = true)]
    pub partials: Vec<PathBuf>,
    /// The results folder to write (summary.json, CSVs, partial.postcard, timing.json).
    #[arg(long, short)]
    pub out: PathBuf,
}

pub fn run(args: &MergeArgs, out: &mut impl Write) -> Result<()> {
    let mut merged: Option<Partial> = None;
    for file in &args.partials {
        let p = Partial::read(file)?;
        merged = Some(match merged {
            None => p,
            Some(m) => {
                if p.config_hash != m.config_hash || p.seed != m.seed {
                    bail!(
                        "{} belongs to another run (config hash {:016x}, seed {}) than {} (hash {:016x}, seed {})",
                        file.display(),
                        p.config_hash,
                        p.seed,
                        args.partials[0].display(),
                        m.config_hash,
                        m.seed
                    );
                }
                m.merge(p)
                    .with_context(|| format!("cannot merge {}", file.display()))?
            }
        });
    }
    let merged = merged.expect("clap requires one partial");
    let missing = merged.missing();
    if !missing.is_empty() {
        bail!(
            "the partials do not cover the run: missing {} (run or rerun the shards that hold them, then merge again)",
            missing.join("; ")
        );
    }
    let scene_results = results::write(&args.out, &merged)?;
    let timing = serde_json::json!({
        "code": crate::CODE,
        "host": crate::host::describe(),
        "merged_from": args.partials.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
        "scenes": merged.scenes.iter().zip(&merged.records).map(|(s, r)| {
            let cpu: f64 = r.done.values().map(|t| t.end.cpu_seconds).sum();
            let coll: u64 = r.done.values().map(|t| t.end.collisions).sum();
            serde_json::json!({"index": s.index, "cpu_seconds": cpu, "collisions": coll,
                               "collisions_per_cpu_second": coll as f64 / cpu.max(1e-12)})
        }).collect::<Vec<_>>(),
    });
    crate::atomic::write(
        &args.out.join("timing.json"),
        (serde_json::to_string_pretty(&timing)? + "\n").as_bytes(),
    )?;
    crate::runner::coordinator::print_table(&args.out, &scene_results);
    writeln!(out, "merged {} partials", args.partials.len())?;
    Ok(())
}
