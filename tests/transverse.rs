//! The slowest transverse velocity mode that MD keeps without shear: its variance is the
//! equipartition value in the elastic gas, and in the cooling state (real velocities, through
//! the anti-drag's scaled time) the same enhanced value the Fourier-mode detector measures.

use usf::config::RunConfig;
use usf::trajectory::run;

fn scene(alpha: f64) -> (usf::scene::Scene, u64) {
    let toml = format!(
        r#"
name = "transverse"
seed = 11
[[scene]]
model = "md"
particles = 400
density = 0.02
alpha = {alpha}
shear_rate = 0.0
trajectories = 6
measure = 2000.0
"#
    );
    let cfg = RunConfig::from_toml(&toml).unwrap();
    (cfg.scenes().unwrap().remove(0), cfg.seed)
}

/// Mean and standard error over trajectories.
fn mean_error(x: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    let var = x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1.0);
    (m, (var / n).sqrt())
}

#[test]
fn the_elastic_gas_has_equipartition_in_its_transverse_mode() {
    let (scene, seed) = scene(1.0);
    let plan = scene
        .transverse_plan()
        .expect("MD without shear keeps the mode");
    let mut per_trajectory = Vec::new();
    for k in 0..6 {
        let mut samples: Vec<f64> = Vec::new();
        let end = run(&scene, seed, k, &mut samples).unwrap();
        let t = end.transverse.expect("kept");
        assert_eq!((t.stride, t.products.len()), (plan.stride, plan.lags + 1));
        // e = T in d = 2 (conserved exactly); each of the re and im parts holds T/2.
        let temperature = samples[0];
        per_trajectory.push(2.0 * t.products[0] as f64 / temperature);
    }
    let (m, e) = mean_error(&per_trajectory);
    println!(
        "elastic, N = 400: <|w|²>/(N T) = {m:.4} ± {e:.4} (equipartition 1; L λ⁻¹ = {:.2}, {} lags of {} samples)",
        scene.box_side() * scene.density,
        plan.lags,
        plan.stride
    );
    assert!((m - 1.0).abs() < 4.0 * e + 0.01, "{m} ± {e}");
}

#[test]
fn the_cooling_states_mode_is_the_detectors_in_real_velocities() {
    let (scene, seed) = scene(0.8);
    let lc = usf::theory::stability::hcs_critical_side(0.8, scene.dim, scene.density).unwrap();
    let mut diff = Vec::new();
    let mut pairs = Vec::new();
    for k in 0..6 {
        let mut samples: Vec<f64> = Vec::new();
        let end = run(&scene, seed, k, &mut samples).unwrap();
        let t = end.transverse.expect("kept");
        let s = end.structure.expect("MD keeps the modes");
        let temperature = samples.iter().sum::<f64>() / samples.len() as f64;
        let mode = 2.0 * t.products[0] as f64 / temperature;
        let detector = 0.5 * (s.mean.velocity[0] + s.mean.velocity[1]);
        diff.push(mode - detector);
        pairs.push((mode, detector));
    }
    let (m, e) = mean_error(&diff);
    println!(
        "α = 0.8, L/L_c = {:.2}: (mode, detector) per trajectory {pairs:.3?}; difference {m:.4} ± {e:.4}",
        scene.box_side() / lc
    );
    // The anti-drag's velocity factor (1 to 2 between rebases) left out would put the mode
    // at ⟨f²⟩ ≈ 2.2 times the detector.
    assert!(m.abs() < 4.0 * e + 0.02, "{m} ± {e}");
    let mean_mode = pairs.iter().map(|p| p.0).sum::<f64>() / pairs.len() as f64;
    assert!(
        mean_mode > 1.0,
        "the cooling state's shear mode is enhanced"
    );
}
