//! `usf theory` end to end: the binary's output formats and its refusals of bad input.

mod common;
use common::usf;

#[test]
fn json_for_spheres() {
    let (code, stdout, _) = usf(&["theory", "--dim", "3", "--alpha", "0.9", "--format", "json"]);
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let row = &v[0];
    assert_eq!(row["d"], 3);
    // theory.tsv: d = 3, α = 0.9, N_eps2_NS = 0.764191415348.
    let n_eps2 = row["N_eps2_NS"].as_f64().unwrap();
    println!(
        "d=3 α=0.9: N<eps^2> = {n_eps2}, moment rate = {}",
        row["moment_rate"]
    );
    assert!((n_eps2 - 0.764191415348).abs() < 1e-9);
}

#[test]
fn tsv_header_contains_reference_columns() {
    let (code, stdout, _) = usf(&[
        "theory",
        "--dim",
        "2",
        "--alpha",
        "0.70:0.99:0.01",
        "--format",
        "tsv",
    ]);
    assert_eq!(code, 0);
    let mut lines = stdout.lines();
    let header: Vec<&str> = lines.next().unwrap().split('\t').collect();
    let reference = include_str!("data/theory.tsv").lines().next().unwrap();
    assert!(header.starts_with(&reference.split('\t').collect::<Vec<_>>()));
    for column in [
        "N_eps2_moments",
        "moments_slow_rate",
        "moments_slow_amplitude",
        "moments_fast_rate",
    ] {
        assert!(header.contains(&column), "no {column} in {header:?}");
    }
    assert_eq!(lines.count(), 30);
}

#[test]
fn steady_temperature_of_a_scene() {
    let (code, stdout, _) = usf(&[
        "theory",
        "--alpha",
        "0.9",
        "--temperature-for-shear",
        "6.32e-3",
        "--density",
        "0.02",
        "--format",
        "json",
    ]);
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let t = v[0]["T_Grad"].as_f64().unwrap();
    let a_s = v[0]["a_s_Grad"].as_f64().unwrap();
    assert!((6.32e-3 * 50.0 / (2.0 * t).sqrt() - a_s).abs() < 1e-12);
}

#[test]
fn bad_input_is_one_clear_line() {
    let cases: &[(&[&str], &str)] = &[
        (&["theory", "--alpha", "1.5"], "(0, 1]"),
        (&["theory", "--alpha", "0"], "(0, 1]"),
        (&["theory", "--alpha", "nan"], "not a number"),
        (&["theory", "--dim", "4"], "2 (disks) or 3 (spheres)"),
        (&["theory", "--alpha", "0.7:0.9"], "start:stop:step"),
        (
            &["theory", "--alpha", "0.9:0.7:0.1"],
            "step must be positive",
        ),
        (
            &[
                "theory",
                "--temperature-for-shear",
                "nan",
                "--density",
                "0.02",
            ],
            "positive finite",
        ),
    ];
    for (args, expected) in cases {
        let (code, stdout, stderr) = usf(args);
        assert_ne!(code, 0, "{args:?} succeeded");
        assert!(stdout.is_empty(), "{args:?} printed {stdout}");
        assert_eq!(stderr.lines().count(), 1, "{args:?}: {stderr}");
        assert!(stderr.contains(expected), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    }
}

#[test]
fn unknown_flag_is_a_usage_error() {
    let (code, _, stderr) = usf(&["theory", "--alfa", "0.9"]);
    assert_eq!(code, 2);
    assert!(stderr.contains("--alfa"));
}

#[test]
fn version_names_the_commit() {
    let (code, out, _) = usf(&["--version"]);
    assert_eq!(code, 0);
    println!("{}", out.trim());
    let commit = out
        .trim()
        .strip_prefix(concat!("usf ", env!("CARGO_PKG_VERSION"), " (commit "))
        .and_then(|r| r.strip_suffix(')'))
        .expect("usf VERSION (commit HASH)");
    let hash = commit.strip_suffix("-dirty").unwrap_or(commit);
    assert!(
        hash == "unknown" || (hash.len() == 12 && hash.chars().all(|c| c.is_ascii_hexdigit())),
        "{commit}"
    );
}
