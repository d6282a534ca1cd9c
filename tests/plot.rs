//! `usf plot` end to end: a small run of the three models, then the six figures, checked
//! as images (decoded PNG, parsed SVG) with the content they must show; and `usf compare`
//! on the same results.

mod common;

use common::{decode_png, scratch, usf};
use std::path::Path;

const FIGURES: [&str; 6] = [
    "fig1-n-eps2",
    "fig2-correlation",
    "fig3-decay-rate",
    "fig4-distribution",
    "fig5-speed-accuracy",
    "fig6-theory-ratio",
];

fn is_dark(p: [u8; 3]) -> bool {
    p.iter().all(|&c| c < 100)
}

#[test]
fn plot_draws_six_figures_and_compare_tabulates_the_theories() {
    let dir = scratch("plot");
    let config = dir.join("c.toml");
    std::fs::write(
        &config,
        "name = \"plotted\"\nseed = 5\n\
         [defaults]\nparticles = 500\nalpha = [0.8, 0.9]\ntrajectories = 16\nmeasure = 1500\n\
         [[scene]]\nmodel = \"dsmc\"\n\
         [[scene]]\nmodel = \"langevin\"\n\
         [[scene]]\nmodel = \"md\"\nalpha = 0.9\ntrajectories = 8\nmeasure = 400\n",
    )
    .unwrap();
    let out = dir.to_str().unwrap();
    let (code, _, err) = usf(&["run", config.to_str().unwrap(), "--out", out, "--quiet"]);
    assert_eq!(code, 0, "{err}");
    let results = dir.join("plotted");
    let (code, stdout, err) = usf(&["plot", results.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    println!("{stdout}");
    let figures = results.join("figures");
    for stem in FIGURES {
        let png = figures.join(format!("{stem}.png"));
        let svg = figures.join(format!("{stem}.svg"));
        assert!(
            stdout.contains(&png.display().to_string()),
            "{stem}.png not listed"
        );

        let (w, h, pixels) = decode_png(&png);
        assert!(w >= 800 && h >= 600, "{stem}: {w}×{h}");
        let inked = pixels.iter().filter(|p| **p != [255, 255, 255]).count() as f64;
        let share = inked / pixels.len() as f64;
        // The series' colours (the palette's first three: md, dsmc and langevin here).
        let coloured = [[0u8, 114, 178], [213, 94, 0], [0, 158, 115]]
            .iter()
            .filter(|c| pixels.contains(c))
            .count();
        // The caption band: text drawn with the embedded font.
        let caption_ink = pixels[..(w * 40) as usize]
            .iter()
            .filter(|p| is_dark(**p))
            .count();
        println!(
            "{stem}.png: {w}×{h}, {:.1}% inked, {coloured} series colours, {caption_ink} dark caption pixels",
            100.0 * share
        );
        assert!(
            (0.02..0.6).contains(&share),
            "{stem}: {:.1}% of pixels inked",
            100.0 * share
        );
        assert!(coloured >= 1, "{stem}: no series colour drawn");
        assert!(caption_ink > 200, "{stem}: no caption text");

        let text = std::fs::read_to_string(&svg).unwrap();
        let doc = roxmltree::Document::parse(&text).unwrap();
        assert_eq!(doc.root_element().tag_name().name(), "svg");
        let count = |tag: &str| {
            doc.descendants()
                .filter(|n| n.tag_name().name() == tag)
                .count()
        };
        let words: String = doc
            .descendants()
            .filter(|n| n.tag_name().name() == "text")
            .filter_map(|n| n.text())
            .collect::<Vec<_>>()
            .join(" | ");
        println!(
            "{stem}.svg: {} text, {} polygon, {} circle, {} polyline elements",
            count("text"),
            count("polygon"),
            count("circle"),
            count("polyline")
        );
        assert!(count("text") >= 10, "{stem}: {words}");
        let expected = match stem {
            "fig1-n-eps2" => vec![
                "restitution coefficient α",
                "Navier–Stokes",
                "fluctuating moment equations",
                "dsmc",
                "md",
            ],
            "fig2-correlation" => vec![
                "s = v₀ t / λ",
                "α = 0.8",
                "α = 0.9",
                "fluctuating moment equations (no fit)",
            ],
            "fig6-theory-ratio" => vec![
                "fluctuating moment equations",
                "Eq. (4.6), Grad's η",
                "±5%",
                "dsmc",
            ],
            "fig3-decay-rate" => vec!["ζ̄₀", "moment equations", "langevin"],
            "fig4-distribution" => vec!["skewness", "excess kurtosis", "Gaussian"],
            _ => vec!["CPU seconds", "rel. error of γ", "1/√t"],
        };
        for word in expected {
            assert!(words.contains(word), "{stem}: no '{word}' in {words}");
        }
        // Markers: every scene's N⟨ε²⟩ point is a polygon (figure 1: 5 scenes).
        if stem == "fig1-n-eps2" {
            assert!(count("polygon") >= 5);
        }
    }
    compare_tabulates_every_line(&results);
}

/// `usf compare --tsv` on the plotted results: one row per DSMC and MD scene (Langevin is
/// Eq. (4.5) itself and is left out), each deviation recomputed from summary.json, and the
/// physics the committed comparison shows at this small size too: the fluctuating-moment
/// line within 4σ of DSMC, Eq. (4.6) more than 4σ below it.
fn compare_tabulates_every_line(results: &Path) {
    let (code, stdout, err) = usf(&["compare", results.to_str().unwrap(), "--tsv"]);
    assert_eq!(code, 0, "{err}");
    println!("{stdout}");
    let mut lines = stdout.lines();
    let head: Vec<&str> = lines.next().unwrap().split('\t').collect();
    let col = |name: &str| head.iter().position(|h| *h == name).unwrap();
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(results.join("summary.json")).unwrap())
            .unwrap();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split('\t').collect()).collect();
    let models: Vec<&str> = rows.iter().map(|r| r[col("model")]).collect();
    assert_eq!(models, ["dsmc", "dsmc", "md"], "one row per gas scene");
    for r in &rows {
        let num = |name: &str| r[col(name)].parse::<f64>().unwrap();
        let alpha = num("alpha");
        let scene = summary["scenes"]
            .as_array()
            .unwrap()
            .iter()
            .find(|s| s["model"] == r[col("model")] && s["alpha"] == alpha)
            .unwrap();
        let (value, error) = (
            scene["N_eps2"]["value"].as_f64().unwrap(),
            scene["N_eps2"]["error"].as_f64().unwrap(),
        );
        assert_eq!(num("N_eps2"), value);
        for stem in ["NS", "etaG", "moments"] {
            let t = num(&format!("N_eps2_{stem}"));
            let pct = 100.0 * (t / value - 1.0);
            let sigma = (t - value) / error;
            assert!((num(&format!("{stem}_pct")) - pct).abs() < 1e-3);
            assert!((num(&format!("{stem}_sigma")) - sigma).abs() < 1e-3);
        }
        // The decay rate's bar is the correlation time's interval, and the theory's distance
        // is counted in the half of it on the theory's side.
        let fit = &scene["decay_rate"];
        let interval = fit["interval"].as_array().unwrap();
        let (lo, hi) = (interval[0].as_f64().unwrap(), interval[1].as_f64().unwrap());
        let g = fit["value"].as_f64().unwrap();
        assert_eq!((num("decay_rate_low"), num("decay_rate_high")), (lo, hi));
        assert!(
            lo < g && g < hi && hi - g > g - lo,
            "[{lo}, {hi}] around {g}"
        );
        let t = num("moments_slow_rate");
        let half = if t > g { hi - g } else { g - lo };
        assert!((num("moments_slow_rate_sigma") - (t - g) / half).abs() < 1e-3);
        if r[col("model")] == "dsmc" {
            let (m, ns) = (num("moments_sigma"), num("NS_sigma"));
            println!("dsmc α = {alpha}: fluctuating moments {m:+.2}σ, Eq. (4.6) {ns:+.2}σ");
            assert!(
                m.abs() < 4.0,
                "the fluctuating-moment line is {m}σ from DSMC"
            );
            assert!(ns < -4.0, "Eq. (4.6) only {ns}σ below DSMC");
        }
    }
}

/// `usf plot` draws what a folder's scenes vary along: the committed density study gets its
/// density figure and the model comparison, not the figures against α that would stand its
/// four densities side by side at one abscissa; the MD study of α alone gets those, and no
/// speed chart (one model: nothing to compare).
#[test]
fn plot_draws_the_figures_that_read_along_the_study() {
    let root = env!("CARGO_MANIFEST_DIR");
    let cases: [(&str, &str, &[&str], &[&str]); 3] = [
        (
            "density",
            "the density, α, the model",
            &["fig11-density", "fig5-speed-accuracy"],
            &[
                "fig1-n-eps2",
                "fig2-correlation",
                "fig4-distribution",
                "fig7-structure",
            ],
        ),
        (
            "paper-fig1",
            "α",
            &[
                "fig1-n-eps2",
                "fig2-correlation",
                "fig6-theory-ratio",
                "fig7-structure",
            ],
            &["fig5-speed-accuracy", "fig11-density", "fig8-instability"],
        ),
        (
            "stability/size",
            "the box side, α",
            &["fig7-structure"],
            &["fig1-n-eps2", "fig3-decay-rate", "fig5-speed-accuracy"],
        ),
    ];
    for (folder, varies, drawn, not_drawn) in cases {
        let out = scratch(&format!("plot-study-{}", folder.replace('/', "-")));
        let dir = format!("{root}/results/{folder}");
        let (code, stdout, err) = usf(&["plot", &dir, "--out", out.to_str().unwrap()]);
        assert_eq!(code, 0, "{err}");
        println!("{folder}: {}", stdout.lines().next().unwrap_or(""));
        assert!(
            stdout.contains(&format!("the scenes vary {varies}:")),
            "{folder}: {stdout}"
        );
        for stem in drawn {
            assert!(
                out.join(format!("{stem}.png")).is_file(),
                "{folder}: no {stem}"
            );
        }
        for stem in not_drawn {
            assert!(
                !out.join(format!("{stem}.png")).exists(),
                "{folder}: drew {stem}"
            );
        }
    }
}

#[test]
fn plot_refuses_bad_input_with_a_message() {
    let dir = scratch("plot-bad");
    let missing = dir.join("nothing-here");
    let (code, _, err) = usf(&["plot", missing.to_str().unwrap()]);
    assert_ne!(code, 0);
    assert!(err.contains("not a usf results folder"), "{err}");
    assert!(!err.contains("panicked"), "{err}");

    let broken = dir.join("broken");
    std::fs::create_dir_all(&broken).unwrap();
    std::fs::write(broken.join("summary.json"), "{\"name\": 3}").unwrap();
    let (code, _, err) = usf(&["plot", broken.to_str().unwrap()]);
    assert_ne!(code, 0);
    assert!(err.contains("is not a usf summary"), "{err}");

    let (code, _, err) = usf(&["plot", broken.to_str().unwrap(), broken.to_str().unwrap()]);
    assert_ne!(code, 0);
    assert!(err.contains("given twice"), "{err}");
}
