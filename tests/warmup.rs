//! The warm-up: long enough by construction, and a trajectory that was not yet stationary when
//! sampling began is caught by comparing the two halves of the measurement.

use usf::config::RunConfig;
use usf::results::{run_in_process, scene_result};

fn result(extra: &str) -> serde_json::Value {
    let text = format!(
        "name = \"w\"\nseed = 9\n[[scene]]\nmodel = \"dsmc\"\nparticles = 500\nalpha = 0.98\n\
         trajectories = 32\nmeasure = 1500\n{extra}\n"
    );
    let scene = RunConfig::from_toml(&text)
        .unwrap()
        .scenes()
        .unwrap()
        .remove(0);
    let rec = run_in_process(&scene, 1, 0..scene.trajectories).unwrap();
    let r = serde_json::to_value(scene_result(&scene, &rec).summary).unwrap();
    let d = &r["stationarity"];
    println!(
        "{extra:?}: warm-up {:.0} collisions per particle; second half − first half = {:+.4}% ± {:.4}% ({:+.1}σ); flags {}",
        scene.warmup,
        100.0 * d["half_difference"]["value"].as_f64().unwrap(),
        100.0 * d["half_difference"]["error"].as_f64().unwrap(),
        d["sigmas"].as_f64().unwrap(),
        r["flags"]
    );
    r
}

fn flagged(r: &serde_json::Value) -> bool {
    r["flags"]
        .as_array()
        .unwrap()
        .iter()
        .any(|f| f.as_str().unwrap().starts_with("not_stationary"))
}

#[test]
fn the_default_warmup_is_stationary_and_a_short_one_is_caught() {
    // Started 20% too hot near the elastic limit, where the energy relaxes slowly
    // (1/γ ≈ 50 collisions per particle): the old fixed warm-up of 50 collisions per particle
    // leaves e^-1 of the offset, and the halves disagree.
    let short = result("warmup = 50\ninitial_temperature = 1.2");
    assert!(flagged(&short));
    // The same start with the default warm-up (10 relaxation times) is stationary.
    let default = result("initial_temperature = 1.2");
    assert!(!flagged(&default));
    assert!(default["stationarity"]["sigmas"].as_f64().unwrap().abs() < 4.0);
}
