//! Every refusal of a bad config, through the binary: one line on stderr naming the file,
//! the key, the value and what is allowed; exit status 1; no process started and no
//! results folder made. The README's table of refusals is this list.

mod common;

use common::scratch;
use std::process::Command;

/// (what is wrong, the [[scene]] lines or whole file, a phrase the message must hold).
const CASES: &[(&str, &str, &str)] = &[
    (
        "α above 1",
        "alpha = 1.5",
        "alpha: coefficient of restitution must be a number in (0, 1], got 1.5",
    ),
    ("α of 0", "alpha = 0.0", "must be a number in (0, 1], got 0"),
    (
        "α not a number",
        "alpha = \"high\"",
        "alpha must be a number or a list of numbers",
    ),
    ("an empty sweep", "alpha = []", "alpha is an empty list"),
    (
        "d not 2 or 3",
        "dim = 4",
        "dim: dimension must be 2 (disks) or 3 (spheres), got 4",
    ),
    (
        "N < 2",
        "particles = 1",
        "particles must be at least 2, got 1",
    ),
    (
        "density ≤ 0",
        "density = 0.0",
        "density must be a finite number > 0, got 0",
    ),
    (
        "density too high to place the particles (MD)",
        "density = 2.0",
        "beyond the 0.547 that random insertion of disks can reach",
    ),
    (
        "a box below 3σ (MD)",
        "particles = 4\ndensity = 1.0",
        "box of side 2.00σ, below the 3σ MD needs",
    ),
    (
        "a negative warm-up",
        "warmup = -5.0",
        "warmup must be a finite number ≥ 0 collisions per particle, got -5",
    ),
    (
        "a zero measurement",
        "measure = 0.0",
        "measure must be a finite number > 0, got 0",
    ),
    (
        "a zero sample interval",
        "sample_every = 0.0",
        "sample_every must be a finite number > 0, got 0",
    ),
    (
        "a negative max lag",
        "max_lag = -1.0",
        "max_lag must be a finite number > 0, got -1",
    ),
    (
        "a max lag longer than half the measurement",
        "measure = 100.0\nmax_lag = 100.0",
        "is shorter than twice max_lag",
    ),
    (
        "fewer than 10 samples",
        "model = \"langevin\"\nmeasure = 1000.0\nsample_every = 1000.0\nmax_lag = 1.0",
        "at least 10 are needed",
    ),
    (
        "max lag / sample interval out of proportion",
        "model = \"langevin\"\nsample_every = 1e-5\nmax_lag = 10.0\nmeasure = 1e7",
        "lags: raise sample_every or lower max_lag",
    ),
    (
        "a box too large for the machine's memory",
        "particles = 1000000000\nmeasure = 300.0",
        "bytes per particle × 1000000000 particles",
    ),
    (
        "zero trajectories",
        "trajectories = 0",
        "trajectories must be at least 2",
    ),
    (
        "an unknown model",
        "model = \"dsnc\"",
        "unknown variant `dsnc`, expected one of `md`, `dsmc`, `langevin`, `enskog`, `spatial`, `auto`: did you mean `dsmc`?",
    ),
    (
        "an Enskog gas past freezing",
        "model = \"enskog\"\ndensity = 0.9",
        "past the fluid's freezing at φ ≈ 0.69",
    ),
    (
        "a typo in a key",
        "partcles = 500",
        "line 4: unknown key `partcles`: did you mean `particles`?",
    ),
    (
        "an unknown key",
        "colour = \"red\"",
        "unknown key `colour`; the keys are: name, seed",
    ),
    (
        "a key the model ignores",
        "model = \"langevin\"\nshear_rate = 0.01",
        "shear_rate has no effect on model = \"langevin\"",
    ),
    (
        "a snapshot outside the run",
        "warmup = 10.0\nmeasure = 100.0\nmax_lag = 10.0\nsnapshots = [50.0, 200.0]",
        "snapshots: 200 collisions per particle is outside the run (0 to 110.0, warm-up included)",
    ),
    (
        "snapshots of a model without positions",
        "model = \"dsmc\"\nsnapshots = [10.0]",
        "snapshots need particle positions: model = \"dsmc\" has none (MD only)",
    ),
    (
        "both ways of giving the shear",
        "shear_rate = 0.01\nsteady_temperature = 1.0",
        "give shear_rate or steady_temperature, not both",
    ),
    (
        "the TC guard outside MD",
        "model = \"dsmc\"\ntc_guard = 1e-3",
        "applies to model = \"md\" only",
    ),
    (
        "a target that is not a relative error",
        "target_error = 2.0",
        "target_error is a relative error bar, between 0 and 1",
    ),
];

#[test]
fn every_bad_config_is_refused_in_one_line_before_anything_starts() {
    let dir = scratch("bad-configs");
    let mut cases: Vec<(&str, String, &str)> = CASES
        .iter()
        .map(|(what, lines, needle)| {
            (
                *what,
                format!("name = \"bad\"\nseed = 1\n[[scene]]\n{lines}\n"),
                *needle,
            )
        })
        .collect();
    cases.push((
        "a name that cannot be a folder",
        "name = \"a/b\"\nseed = 1\n".into(),
        "name \"a/b\" must be non-empty letters, digits",
    ));
    cases.push(("no seed", "name = \"bad\"\n".into(), "missing field `seed`"));
    for (k, (what, text, needle)) in cases.iter().enumerate() {
        let file = dir.join(format!("bad-{k}.toml"));
        std::fs::write(&file, text).unwrap();
        let out_dir = dir.join(format!("out-{k}"));
        let out = Command::new(env!("CARGO_BIN_EXE_usf"))
            .args([
                "run",
                file.to_str().unwrap(),
                "--out",
                out_dir.to_str().unwrap(),
            ])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        println!("{what}: {}", err.trim());
        assert_eq!(out.status.code(), Some(1), "{what}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{what}: not one line: {err}");
        assert!(err.contains(needle), "{what}: no '{needle}' in {err}");
        assert!(
            err.contains(&file.display().to_string()),
            "{what}: the file is not named: {err}"
        );
        assert!(!err.contains("panicked"), "{what}: {err}");
        assert!(!out_dir.exists(), "{what}: a results folder was made");
    }
}
