//! The planner on scenes whose answer is known (docs/planner.md), `usf plan`, and
//! `model = "auto"` run end to end.

mod common;
use common::{scratch, usf};
use serde_json::Value;

/// `usf plan --nominal --format json` of a config text.
fn plan(name: &str, text: &str) -> Vec<Value> {
    let dir = scratch(name);
    let cfg = dir.join("c.toml");
    std::fs::write(&cfg, text).unwrap();
    let (code, out, err) = usf(&[
        "plan",
        cfg.to_str().unwrap(),
        "--nominal",
        "--format",
        "json",
    ]);
    assert_eq!(code, 0, "{err}");
    let v: Value = serde_json::from_str(&out).unwrap();
    for s in v.as_array().unwrap() {
        println!("α = {}: {}", s["alpha"], s["reason"].as_str().unwrap());
    }
    v.as_array().unwrap().clone()
}

fn candidate<'a>(scene: &'a Value, model: &str) -> &'a Value {
    scene["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["model"] == model)
        .unwrap()
}

#[test]
fn the_paper_gas_at_two_percent() {
    let v = plan(
        "paper",
        "name = \"p\"\nseed = 1\n[defaults]\nmodel = \"auto\"\ntarget_error = 0.02\n[[scene]]\nalpha = [0.99, 0.9, 0.7]\n",
    );
    // α = 0.9: DSMC is +0.4% ± 0.8% from MD in the committed studies; the Langevin equation,
    // cheaper, is 24% off.
    assert_eq!(v[1]["choice"], "dsmc");
    assert!(
        candidate(&v[1], "langevin")["systematic"]
            .as_str()
            .unwrap()
            .starts_with("-2")
    );
    // α = 0.7: the dilute gas is 4% below MD (the disks band): MD.
    assert_eq!(v[2]["choice"], "md");
    // α = 0.99: Eq. (4.5) is 4% from the moment line, and DSMC −2.1% ± 1.4% from MD
    // (results/planner-evidence against paper-fig1): neither is within 2% for certain.
    let l = candidate(&v[0], "langevin");
    assert!(
        l["source"].as_str().unwrap().contains("Eq. (4.5) is -4.0%"),
        "{l}"
    );
    assert!(
        candidate(&v[0], "dsmc")["source"]
            .as_str()
            .unwrap()
            .contains("planner-evidence")
    );
    assert_eq!(v[0]["choice"], "md");
    // Every candidate has a cost, MD's the largest.
    let cpu = |s: &Value, m: &str| candidate(s, m)["cpu_seconds"].as_f64().unwrap();
    assert!(cpu(&v[1], "md") > 5.0 * cpu(&v[1], "dsmc"));
}

#[test]
fn a_dilute_gas_far_from_every_instability() {
    // n = 0.002 in a box of 2 mean free paths: more dilute than any study, in a smaller box,
    // so the paper's density bounds DSMC's bias.
    let v = plan(
        "dilute",
        "name = \"p\"\nseed = 1\n[defaults]\nmodel = \"auto\"\ntarget_error = 0.03\ndensity = 0.002\n[[scene]]\nalpha = 0.9\n",
    );
    assert_eq!(v[0]["choice"], "dsmc");
    assert!(
        candidate(&v[0], "dsmc")["source"]
            .as_str()
            .unwrap()
            .contains("a bound")
    );
}

#[test]
fn a_dense_gas_a_cooling_box_past_lc_and_a_target_below_every_systematic() {
    let v = plan(
        "hard",
        "name = \"p\"\nseed = 1\n[defaults]\nmodel = \"auto\"\n\
         [[scene]]\nalpha = 0.9\ndensity = 0.127\nparticles = 315\nsteady_temperature = 1.0\ntarget_error = 0.02\n\
         [[scene]]\nalpha = 0.7\nshear_rate = 0.0\nparticles = 4000\ntarget_error = 0.05\n\
         [[scene]]\nalpha = 0.9\ntarget_error = 0.002\n",
    );
    // φ = 0.1: DSMC +2.6% ± 2.8%, the Enskog DSMC −13.6% (results/density): MD.
    assert_eq!(v[0]["choice"], "md");
    assert!(
        candidate(&v[0], "enskog")["systematic"]
            .as_str()
            .unwrap()
            .starts_with("-13")
    );
    // The cooling box of 4000 disks at α = 0.7 is 1.7 L_c: only MD has its instability.
    assert_eq!(v[1]["choice"], "md");
    assert!(
        candidate(&v[1], "dsmc")["source"]
            .as_str()
            .unwrap()
            .contains("L_c")
    );
    assert!(candidate(&v[1], "langevin")["cpu_seconds"].is_null());
    // 0.2% is below DSMC's +0.4% ± 0.8%.
    assert_eq!(v[2]["choice"], "md");
    assert!(
        v[2]["reason"]
            .as_str()
            .unwrap()
            .starts_with("md: no cheaper model")
    );
}

#[test]
fn auto_refuses_what_it_cannot_choose_for_and_tc_guard_restricts_it() {
    let dir = scratch("refuse");
    for (text, says) in [
        ("model = \"auto\"\n", "give target_error"),
        (
            "model = \"auto\"\ntarget_error = 0.02\nsnapshots = [10.0]\n",
            "only MD has",
        ),
    ] {
        let cfg = dir.join("c.toml");
        std::fs::write(&cfg, format!("name = \"p\"\nseed = 1\n[[scene]]\n{text}")).unwrap();
        let (code, out, err) = usf(&["run", cfg.to_str().unwrap(), "--dry-run"]);
        println!("{err}");
        assert_ne!(code, 0, "{out}");
        assert!(err.contains(says), "{err}");
        assert_eq!(err.trim().lines().count(), 1, "{err}");
    }
    let v = plan(
        "tc",
        "name = \"p\"\nseed = 1\n[[scene]]\nmodel = \"auto\"\ntarget_error = 0.02\ntc_guard = 1e-4\n",
    );
    assert_eq!(v[0]["choice"], "md");
    assert!(
        v[0]["reason"]
            .as_str()
            .unwrap()
            .contains("tc_guard restricts")
    );
}

#[test]
fn auto_runs_its_choice_byte_for_byte() {
    // The same scene named "auto" and named by the model the planner picks (DSMC at α = 0.9,
    // 5%): one scene, one config hash, identical results.
    let dir = scratch("auto-run");
    let body = "seed = 7\n[[scene]]\nalpha = 0.9\ntarget_error = 0.05\ntrajectories = 4\nmeasure = 400\nmax_trajectories = 8\n";
    let mut summaries = Vec::new();
    for model in ["auto", "dsmc"] {
        let cfg = dir.join(format!("{model}.toml"));
        std::fs::write(
            &cfg,
            format!("name = \"x\"\n{body}")
                .replace("[[scene]]\n", &format!("[[scene]]\nmodel = \"{model}\"\n")),
        )
        .unwrap();
        let out = dir.join(model);
        let (code, stdout, err) = usf(&[
            "run",
            cfg.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--workers",
            "2",
            "--quiet",
        ]);
        assert_eq!(code, 0, "{err}");
        assert!(stdout.contains("plan: dsmc:"), "{stdout}");
        summaries.push(std::fs::read_to_string(out.join("x/summary.json")).unwrap());
    }
    assert_eq!(summaries[0], summaries[1]);
    let s: Value = serde_json::from_str(&summaries[0]).unwrap();
    let scene = &s["scenes"][0];
    assert_eq!(scene["model"], "dsmc");
    assert_eq!(scene["plan"]["choice"], "dsmc");
    assert_eq!(scene["plan"]["candidates"].as_array().unwrap().len(), 4);
    println!("{}", scene["plan"]["reason"]);
}
