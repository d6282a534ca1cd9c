//! The committed results are what the code makes of their partials: every summary.json and
//! CSV re-derived by `usf merge DIR/partial.postcard`, every figure redrawn by `usf plot`
//! with the command results/README.md gives, and the theory tables by `usf compare`, all
//! byte for byte. A refactor that changes a number or a pixel fails here; a change that
//! means to (a new key, a new style) redraws the committed files in the same commit.

mod common;
use common::{scratch, usf};
use std::path::Path;

/// Every results folder that holds a partial, as committed (a folder left in a checkout by
/// a run of an older binary is not the project's): found, so that a new study is held to
/// its partial without a list to keep.
fn folders() -> Vec<String> {
    let root = env!("CARGO_MANIFEST_DIR");
    let out = std::process::Command::new("git")
        .args(["ls-files", "results"])
        .current_dir(root)
        .output()
        .expect("git lists the committed results");
    assert!(out.status.success(), "git ls-files failed");
    let mut found: Vec<String> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .filter_map(|l| l.strip_suffix("/partial.postcard"))
        .filter_map(|l| l.strip_prefix("results/"))
        .map(String::from)
        .collect();
    found.sort();
    assert!(found.len() >= 9, "the committed partials: {found:?}");
    found
}

/// (figures folder, the folders `usf plot` draws them from), as results/README.md and
/// scripts/stability.sh make them.
const FIGURES: [(&str, &[&str]); 21] = [
    ("paper-fig1/figures", &["paper-fig1"]),
    ("models/figures", &["models", "paper-fig1"]),
    ("hcs/figures", &["hcs"]),
    ("hcs-md/figures", &["hcs-md"]),
    (
        "hcs-instability/figures",
        &["hcs-instability", "hcs-onset", "hcs-md"],
    ),
    ("hcs-transverse/figures", &["hcs-transverse"]),
    ("density/figures", &["density"]),
    ("density-3d/figures", &["density-3d"]),
    ("flow-pictures/figures", &["flow-pictures"]),
    ("shear-band/figures", &["shear-band"]),
    ("hcs-clusters/figures", &["hcs-clusters"]),
    ("hcs-clusters-long/figures", &["hcs-clusters-long"]),
    ("auto-sweep/figures", &["auto-sweep", "paper-fig1"]),
    ("d3/figures", &["d3"]),
    ("dense-parts/figures", &["dense-parts"]),
    ("spatial/figures", &["dense-parts", "spatial"]),
    (
        "density-spatial/figures",
        &["density", "density-3d", "density-spatial"],
    ),
    ("theory-comparison/figures", &["paper-fig1", "models", "d3"]),
    ("stability/alpha/figures", &["stability/alpha"]),
    ("stability/size/figures", &["stability/size"]),
    (
        "stability/shortcuts/figures",
        &["stability/alpha", "stability/shortcuts"],
    ),
];

fn results(rel: &str) -> String {
    format!("{}/results/{rel}", env!("CARGO_MANIFEST_DIR"))
}

/// Every file of `committed` has a byte-identical twin in `made`, and `made` has no other.
fn same_files(committed: &Path, made: &Path, keep: impl Fn(&str) -> bool) -> Vec<String> {
    let names = |dir: &Path| -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .flatten()
            .filter(|e| e.path().is_file())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| keep(n))
            .collect();
        v.sort();
        v
    };
    let (want, got) = (names(committed), names(made));
    let mut diffs = Vec::new();
    for n in &want {
        let a = std::fs::read(committed.join(n)).unwrap();
        match std::fs::read(made.join(n)) {
            Ok(b) if a == b => {}
            Ok(_) => diffs.push(format!("{}: differs", committed.join(n).display())),
            Err(_) => diffs.push(format!("{}: not made", committed.join(n).display())),
        }
    }
    for n in got.iter().filter(|n| !want.contains(n)) {
        diffs.push(format!(
            "{}: made but not committed",
            made.join(n).display()
        ));
    }
    diffs
}

/// Text of the SVG figures in `dir` that spells a sub- or superscript as typed (`a_s`,
/// `e^{…}`) or a subscript zero as a plain one (`v0`, `ζ̄0`): a label should draw what it
/// means, or say it in words.
fn typed_scripts(dir: &Path) -> Vec<String> {
    let mut found = Vec::new();
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let path = e.path();
        if path.extension().is_none_or(|x| x != "svg") {
            continue;
        }
        let svg = std::fs::read_to_string(&path).unwrap();
        for piece in svg.split("<text").skip(1) {
            let Some(text) = piece
                .split_once('>')
                .and_then(|(_, t)| t.split_once("</text>"))
            else {
                continue;
            };
            let text = text.0;
            // Folder names (auto-sweep, stability/alpha) may hold what labels must not.
            let bad = ['_', '^', '{', '}'].iter().any(|c| text.contains(*c))
                || text.contains("v0")
                || text.contains("ζ̄0");
            if bad {
                found.push(format!("{}: label {text:?}", path.display()));
            }
        }
    }
    found
}

#[test]
fn committed_summaries_are_rederived_from_their_partials() {
    let dir = scratch("reproduce-summaries");
    let mut diffs = Vec::new();
    for f in folders() {
        let f = f.as_str();
        let out = dir.join(f.replace('/', "-"));
        let partial = results(&format!("{f}/partial.postcard"));
        // The summary lists the snapshots that lie beside it: the workers wrote them, the
        // partial does not hold them.
        let shots = Path::new(&results(f)).join("snapshots");
        if shots.is_dir() {
            std::fs::create_dir_all(out.join("snapshots")).unwrap();
            for e in std::fs::read_dir(&shots).unwrap().flatten() {
                std::fs::copy(e.path(), out.join("snapshots").join(e.file_name())).unwrap();
            }
        }
        let (code, _, err) = usf(&["merge", &partial, "-o", out.to_str().unwrap()]);
        assert_eq!(code, 0, "usf merge {partial}: {err}");
        let physics = |n: &str| n == "summary.json" || n.ends_with(".csv");
        let d = same_files(Path::new(&results(f)), &out, physics);
        println!(
            "{f}: {}",
            if d.is_empty() { "identical" } else { "DIFFERS" }
        );
        diffs.extend(d);
    }
    assert!(
        diffs.is_empty(),
        "re-derived results differ:\n{}",
        diffs.join("\n")
    );
}

#[test]
fn committed_figures_and_tables_are_redrawn_byte_for_byte() {
    let dir = scratch("reproduce-figures");
    let mut diffs = Vec::new();
    for (figs, from) in FIGURES {
        let out = dir.join(figs.replace('/', "-"));
        let mut args = vec!["plot".to_string()];
        args.extend(from.iter().map(|f| results(f)));
        args.extend(["--out".into(), out.to_str().unwrap().into()]);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let (code, _, err) = usf(&args);
        assert_eq!(code, 0, "usf {}: {err}", args.join(" "));
        // A picture of a snapshot whose XYZ is not committed (too large: only its digest
        // is) cannot be redrawn: it is left out of the comparison.
        let xyz: Vec<String> = from
            .iter()
            .flat_map(|f| usf::snapshot::list(Path::new(&results(f))))
            .filter_map(|p| {
                let stem = p.file_stem()?.to_string_lossy().into_owned();
                Some(format!("snapshot-{stem}.png")).filter(|_| !p.exists())
            })
            .collect();
        let d = same_files(Path::new(&results(figs)), &out, |n| {
            !xyz.iter().any(|x| x == n)
        });
        diffs.extend(typed_scripts(&out));
        println!(
            "{figs}: {}",
            if d.is_empty() { "identical" } else { "DIFFERS" }
        );
        diffs.extend(d);
    }
    // The theory tables: `usf compare`, as text and as TSV.
    let tables: [(&str, &[&str]); 2] = [
        ("theory-comparison/table", &["paper-fig1", "models", "d3"]),
        ("stability/alpha/theory", &["stability/alpha"]),
    ];
    for (stem, from) in tables {
        for (ext, flag) in [("txt", None), ("tsv", Some("--tsv"))] {
            let mut args = vec!["compare".to_string()];
            args.extend(from.iter().map(|f| results(f)));
            args.extend(flag.map(String::from));
            let args: Vec<&str> = args.iter().map(String::as_str).collect();
            let (code, out, err) = usf(&args);
            assert_eq!(code, 0, "usf {}: {err}", args.join(" "));
            let committed = std::fs::read_to_string(results(&format!("{stem}.{ext}"))).unwrap();
            if out != committed {
                diffs.push(format!(
                    "results/{stem}.{ext}: differs from usf {}",
                    args.join(" ")
                ));
            }
        }
    }
    assert!(
        diffs.is_empty(),
        "redrawn files differ:\n{}",
        diffs.join("\n")
    );
}
