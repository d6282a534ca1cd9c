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

fn source<'a>(scene: &'a Value, model: &str) -> &'a str {
    candidate(scene, model)["source"].as_str().unwrap()
}

fn bias_of(scene: &Value, model: &str) -> f64 {
    let s = candidate(scene, model)["systematic"].as_str().unwrap();
    s.split('%').next().unwrap().trim().parse::<f64>().unwrap() / 100.0
}

#[test]
fn the_paper_gas_at_two_and_five_percent() {
    let v = plan(
        "paper",
        "name = \"p\"\nseed = 1\n[defaults]\nmodel = \"auto\"\ntarget_error = 0.02\n[[scene]]\nalpha = [0.99, 0.9, 0.7]\n[[scene]]\nalpha = 0.9\ntarget_error = 0.05\n",
    );
    // α = 0.9: the map puts DSMC within 1% of MD (paper-fig1, models, density, auto-sweep,
    // md-coverage beside the DSMC runs), but the map's own error there is its misfit over
    // the whole map (2.1%, the big boxes of map-2d), above the 2% target: MD runs, and the
    // plan says why; at 5% DSMC runs. The Langevin equation, cheaper, is 24% off.
    assert_eq!(v[1]["choice"], "md");
    let reason = v[1]["reason"].as_str().unwrap();
    assert!(
        reason.starts_with(
            "md: no model cheaper than MD is certified at 2.0% here: the map's error is"
        ),
        "{reason}"
    );
    assert!(bias_of(&v[1], "dsmc").abs() < 0.01, "{}", v[1]);
    assert_eq!(v[3]["choice"], "dsmc");
    assert!(bias_of(&v[1], "langevin") < -0.2);
    assert!(source(&v[1], "dsmc").contains("map fit of dsmc's N⟨ε²⟩ (d = 2, sheared"));
    assert!(source(&v[1], "dsmc").contains("results/paper-fig1"));
    // α = 0.7: the dilute gas is 4–6% below MD (MD's excess over the dilute gas, unexplained): MD.
    assert_eq!(v[2]["choice"], "md");
    assert!(bias_of(&v[2], "dsmc") < -0.03, "{}", v[2]);
    // α = 0.99: Eq. (4.5) is 4% from the moment line, computed.
    assert!(
        source(&v[0], "langevin").contains("Eq. (4.5)'s N⟨ε²⟩ is -4.0%"),
        "{}",
        source(&v[0], "langevin")
    );
    // Every candidate has a cost, MD's the largest; DSMC's at 5% is to its statistical share.
    let cpu = |s: &Value, m: &str| candidate(s, m)["cpu_seconds"].as_f64().unwrap();
    let traj = |s: &Value, m: &str| candidate(s, m)["trajectories"].as_u64().unwrap();
    assert!(cpu(&v[3], "md") > 2.0 * cpu(&v[3], "dsmc"));
    assert!(traj(&v[3], "dsmc") >= traj(&v[3], "md"));
}

#[test]
fn a_dilute_gas_in_a_small_box_and_a_scene_outside_the_map() {
    // n = 0.002 in a box of 2 mean free paths: more dilute than any study, in a smaller box:
    // the map reaches it through its dilute limit, and says so. At 3% DSMC's bound
    // |bias| + error (+3.4% ± 2.1% by the committed map) leaves nothing; the Enskog DSMC's
    // (+0.1% ± 2.8%) leaves 1%, dearer per trajectory but still below MD: it runs.
    let v = plan(
        "dilute",
        "name = \"p\"\nseed = 1\n[defaults]\nmodel = \"auto\"\ntarget_error = 0.03\n\
         [[scene]]\nalpha = 0.9\ndensity = 0.002\n\
         [[scene]]\nalpha = 0.5\n",
    );
    assert!(source(&v[0], "dsmc").contains("toward the dilute gas"));
    assert!(bias_of(&v[0], "dsmc").abs() < 0.05, "{}", v[0]);
    // The first model of the ladder whose bound is below the target and whose share costs
    // less than MD runs: DSMC's bound is past 3%, so it is not DSMC.
    let bound = |m: &str| {
        let s = candidate(&v[0], m)["systematic"].as_str().unwrap();
        let e: f64 = s
            .split('±')
            .nth(1)
            .unwrap()
            .trim()
            .trim_end_matches('%')
            .parse()
            .unwrap();
        bias_of(&v[0], m).abs() + e / 100.0
    };
    assert!(bound("dsmc") >= 0.03, "{}", v[0]);
    assert_ne!(v[0]["choice"], "dsmc");
    if v[0]["choice"] == "enskog" {
        assert!(bound("enskog") < 0.03, "{}", v[0]);
    }
    // α = 0.5 lies below every α measured: unknown, naming the axis and its range.
    assert_eq!(v[1]["choice"], "md");
    let why = source(&v[1], "dsmc");
    assert!(
        why.contains("α = 0.50 is outside the map") && why.contains("measured for α in 0."),
        "{why}"
    );
}

#[test]
fn a_dense_gas_a_cooling_box_past_lc_and_a_target_below_the_maps_error() {
    let v = plan(
        "hard",
        "name = \"p\"\nseed = 1\n[defaults]\nmodel = \"auto\"\n\
         [[scene]]\nalpha = 0.9\ndensity = 0.127\nparticles = 315\nsteady_temperature = 1.0\ntarget_error = 0.02\n\
         [[scene]]\nalpha = 0.7\nshear_rate = 0.0\nparticles = 4000\ntarget_error = 0.05\n\
         [[scene]]\nalpha = 0.9\ntarget_error = 0.005\n",
    );
    // φ = 0.1: the Enskog DSMC is about 8% below MD by the committed map (results/density): MD.
    assert_eq!(v[0]["choice"], "md");
    assert!(bias_of(&v[0], "enskog") < -0.05, "{}", v[0]);
    // The cooling box of 4000 disks at α = 0.7 is 1.7 L_c: only MD has its instability.
    assert_eq!(v[1]["choice"], "md");
    assert!(source(&v[1], "dsmc").contains("L_c"));
    assert!(candidate(&v[1], "langevin")["cpu_seconds"].is_null());
    // 0.5% is below the map's own error at the paper's gas: said in one line.
    assert_eq!(v[2]["choice"], "md");
    let reason = v[2]["reason"].as_str().unwrap();
    assert!(
        reason.starts_with(
            "md: no model cheaper than MD is certified at 0.5% here: the map's error is"
        ),
        "{reason}"
    );
}

#[test]
fn a_missing_damaged_or_older_map_is_refused_in_one_line() {
    let dir = scratch("bad-map");
    let cfg = dir.join("c.toml");
    std::fs::write(
        &cfg,
        "name = \"p\"\nseed = 1\n[[scene]]\nmodel = \"auto\"\ntarget_error = 0.02\n",
    )
    .unwrap();
    let good = std::fs::read_to_string(usf::planner::map::DEFAULT_PATH).unwrap();
    let now = usf::planner::map::FORMAT;
    let older = good.replacen(&format!("\"format\": {now}"), "\"format\": 0", 1);
    let older_says = format!("is of format 0; this binary reads format {now}");
    let truncated = &good[..good.len() / 2];
    for (name, text, says) in [
        ("missing.json", None, "is missing: `usf map fit` writes it"),
        ("damaged.json", Some(truncated), "is damaged"),
        ("older.json", Some(older.as_str()), older_says.as_str()),
    ] {
        let path = dir.join(name);
        if let Some(t) = text {
            std::fs::write(&path, t).unwrap();
        }
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_usf"))
            .args(["plan", cfg.to_str().unwrap(), "--nominal"])
            .env("USF_MODEL_MAP", &path)
            .output()
            .unwrap();
        let err = String::from_utf8(out.stderr).unwrap();
        println!("{err}");
        assert!(!out.status.success());
        assert!(err.contains(name) && err.contains(says), "{err}");
        assert_eq!(err.trim().lines().count(), 1, "{err}");
    }
}

#[test]
fn the_committed_map_is_what_usf_map_fit_makes_of_the_committed_studies() {
    // The map is fitted from the committed summaries alone: refitted here, it is the
    // committed file but for the code stamp, its table byte for byte.
    let dir = scratch("refit-map");
    let out = dir.join("map.json");
    let (code, table, err) = usf(&["map", "fit", "--out", out.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    println!("{table}");
    let strip = |t: &str| -> Value {
        let mut v: Value = serde_json::from_str(t).unwrap();
        v["code"] = Value::Null;
        v
    };
    let committed = std::fs::read_to_string(usf::planner::map::DEFAULT_PATH).unwrap();
    assert!(
        strip(&std::fs::read_to_string(&out).unwrap()) == strip(&committed),
        "results/model-map/map.json is not what `usf map fit` makes of the committed studies: refit it"
    );
    let table_md = std::fs::read_to_string(dir.join("table.md")).unwrap();
    let committed_table = std::fs::read_to_string(
        std::path::Path::new(usf::planner::map::DEFAULT_PATH).with_file_name("table.md"),
    )
    .unwrap();
    assert_eq!(table_md, committed_table);
    // Its picture, redrawn pixel for pixel.
    let committed_png = std::fs::read(
        std::path::Path::new(usf::planner::map::DEFAULT_PATH).with_file_name("model-map.png"),
    )
    .unwrap();
    assert!(
        std::fs::read(dir.join("model-map.png")).unwrap() == committed_png,
        "results/model-map/model-map.png is not what `usf map fit` draws: redraw it"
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
    // The scene named "auto" at a total error of 5% runs the model the planner picks (DSMC
    // at α = 0.9) to its statistical share of that total: the same trajectories, numbers
    // and files as the scene named "dsmc" run to that share.
    let dir = scratch("auto-run");
    let body = |model: &str, target: f64| {
        format!(
            "name = \"x\"\nseed = 7\n[[scene]]\nmodel = \"{model}\"\nalpha = 0.9\ntarget_error = {target}\ntrajectories = 4\nmeasure = 400\nmax_trajectories = 64\n"
        )
    };
    let run = |model: &str, target: f64| {
        let cfg = dir.join(format!("{model}.toml"));
        std::fs::write(&cfg, body(model, target)).unwrap();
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
        (stdout, out.join("x"))
    };
    let (stdout, auto) = run("auto", 0.05);
    assert!(stdout.contains("plan: dsmc:"), "{stdout}");
    let s: Value =
        serde_json::from_str(&std::fs::read_to_string(auto.join("summary.json")).unwrap()).unwrap();
    let scene = &s["scenes"][0];
    assert_eq!(scene["model"], "dsmc");
    assert_eq!(scene["plan"]["choice"], "dsmc");
    assert_eq!(scene["plan"]["target"], 0.05);
    assert_eq!(
        scene["plan"]["candidates"].as_array().unwrap().len(),
        usf::planner::LADDER.len()
    );
    println!("{}", scene["plan"]["reason"]);
    // The run's own target is the share the plan left DSMC's statistics.
    let share = candidate_of(&scene["plan"], "dsmc")["statistical_target"]
        .as_f64()
        .unwrap();
    let ran = scene["target"]["N_eps2_relative_error"].as_f64().unwrap();
    assert_eq!(ran, share);
    assert!(share < 0.05, "{share}");
    let (_, dsmc) = run("dsmc", share);
    let mut compared = 0;
    for entry in std::fs::read_dir(&auto).unwrap() {
        let name = entry.unwrap().file_name();
        if name.to_string_lossy().ends_with(".csv") {
            assert_eq!(
                std::fs::read(auto.join(&name)).unwrap(),
                std::fs::read(dsmc.join(&name)).unwrap(),
                "{name:?}"
            );
            compared += 1;
        }
    }
    assert!(compared >= 2, "{compared} CSVs");
    let d: Value =
        serde_json::from_str(&std::fs::read_to_string(dsmc.join("summary.json")).unwrap()).unwrap();
    assert_eq!(scene["N_eps2"], d["scenes"][0]["N_eps2"]);
    assert_eq!(scene["trajectories"], d["scenes"][0]["trajectories"]);
}

fn candidate_of<'a>(plan: &'a Value, model: &str) -> &'a Value {
    plan["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["model"] == model)
        .unwrap()
}
