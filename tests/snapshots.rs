//! Snapshots of the flow: they leave the trajectory as it is, hold a valid configuration,
//! read back as written, and travel through `usf run` and `usf plot`.

mod common;

use common::{decode_png, scratch, usf};
use usf::config::RunConfig;
use usf::snapshot::Snapshot;
use usf::trajectory::{SnapshotsInMemory, run, run_with_snapshots};

const CONFIG: &str = r#"
name = "shots"
seed = 5
[[scene]]
model = "md"
particles = 300
density = 0.02
alpha = 0.8
shear_rate = 0.0
trajectories = 2
warmup = 10.0
measure = 200.0
max_lag = 5.0
snapshots = [0.0, 50.0, 210.0]
"#;

#[test]
fn snapshots_leave_the_trajectory_as_it_is_and_hold_the_gas() {
    let cfg = RunConfig::from_toml(CONFIG).unwrap();
    let scene = &cfg.scenes().unwrap()[0];
    let request = &cfg.snapshots().unwrap()[0];
    assert_eq!(request.trajectories, vec![0]);
    let mut plain: Vec<f64> = Vec::new();
    let end_plain = run(scene, cfg.seed, 0, &mut plain).unwrap();
    let mut shot: Vec<f64> = Vec::new();
    let mut shots = SnapshotsInMemory {
        times: request.cpp.clone(),
        taken: Vec::new(),
    };
    let end_shot = run_with_snapshots(scene, cfg.seed, 0, &mut shot, &mut shots).unwrap();
    // Bit for bit: an extra stop of the model changes nothing of the trajectory.
    assert_eq!(plain, shot);
    assert_eq!(end_plain.collisions, end_shot.collisions);
    assert_eq!(
        end_plain.pressure_over_density,
        end_shot.pressure_over_density
    );
    assert_eq!(shots.taken.len(), 3);
    for s in &shots.taken {
        let c = &s.config;
        assert_eq!((c.dim, c.particles.len()), (2, 300));
        let l = c.side;
        assert!(
            c.particles
                .iter()
                .all(|(r, _)| (0.0..l).contains(&r[0]) && (0.0..l).contains(&r[1]) && r[2] == 0.0)
        );
        let mut closest = f64::INFINITY;
        for (i, (a, _)) in c.particles.iter().enumerate() {
            for (b, _) in &c.particles[i + 1..] {
                let d = |k: usize| {
                    let x = (a[k] - b[k]).abs();
                    x.min(l - x)
                };
                closest = closest.min(d(0).hypot(d(1)));
            }
        }
        let momentum: [f64; 2] =
            std::array::from_fn(|k| c.particles.iter().map(|(_, v)| v[k]).sum::<f64>() / 300.0);
        let temperature = c
            .particles
            .iter()
            .map(|(_, v)| v[0] * v[0] + v[1] * v[1])
            .sum::<f64>()
            / 600.0;
        println!(
            "cpp {}: closest pair {closest:.6}σ, momentum {momentum:?}, T = {temperature:.4}",
            s.cpp
        );
        assert!(closest > 1.0 - 1e-9, "overlap: {closest}");
        assert!(momentum.iter().all(|m| m.abs() < 1e-9));
        // Held near T_ref = 1 by the anti-drag (300 particles: a few percent).
        assert!((temperature - 1.0).abs() < 0.15, "{temperature}");
        let back = Snapshot::from_xyz(&s.to_xyz()).unwrap();
        assert_eq!(back.config.particles.len(), 300);
        let worst = back
            .config
            .particles
            .iter()
            .zip(&c.particles)
            .flat_map(|((r, v), (r0, v0))| {
                (0..3).map(move |k| ((r[k] - r0[k]).abs(), (v[k] - v0[k]).abs()))
            })
            .fold((0.0f64, 0.0f64), |w, (dr, dv)| (w.0.max(dr), w.1.max(dv)));
        assert!(worst.0 < 1e-5 && worst.1 < 1e-5, "{worst:?}");
    }
}

#[test]
fn usf_run_writes_lists_and_pictures_the_snapshots() {
    let dir = scratch("snapshots-run");
    let config = dir.join("shots.toml");
    std::fs::write(&config, CONFIG).unwrap();
    let out = dir.join("out");
    let (code, _, err) = usf(&[
        "run",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--workers",
        "2",
    ]);
    assert_eq!(code, 0, "{err}");
    let results = out.join("shots");
    let names: Vec<String> = usf::snapshot::list(&results)
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names,
        [
            "scene-00-traj-000-cpp-0000000.xyz",
            "scene-00-traj-000-cpp-0000050.xyz",
            "scene-00-traj-000-cpp-0000210.xyz"
        ]
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(results.join("summary.json")).unwrap())
            .unwrap();
    let listed = summary["scenes"][0]["snapshots"].as_array().unwrap();
    assert_eq!(listed.len(), 3);
    assert!(
        listed
            .iter()
            .all(|p| results.join(p.as_str().unwrap()).exists())
    );
    let flags = summary["scenes"][0]["flags"].to_string();
    assert!(!flags.contains("critical_side"), "{flags}");
    let (code, _, err) = usf(&["plot", results.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    for n in &names {
        let png = results
            .join("figures")
            .join(format!("snapshot-{}.png", n.trim_end_matches(".xyz")));
        assert!(png.exists(), "{}", png.display());
    }
    // Three snapshots of a cooling state: its structure factor over time, from digests
    // that `usf plot` keeps beside the XYZ files and that stand in for them once deleted.
    let fig12 = results.join("figures/fig12-clusters.svg");
    assert!(fig12.exists());
    // A new run over the folder removes the digests of the snapshots it writes anew.
    let stale = usf::snapshot::Digest::path(&results.join("snapshots").join(&names[0]));
    assert!(stale.exists());
    let (code, _, err) = usf(&[
        "run",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--workers",
        "2",
        "--quiet",
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(
        !stale.exists(),
        "a digest outlived the run that rewrote its snapshot"
    );
    let (code, _, err) = usf(&["plot", results.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    for n in &names {
        let xyz = results.join("snapshots").join(n);
        let digest = usf::snapshot::Digest::path(&xyz);
        let d: usf::snapshot::Digest =
            serde_json::from_str(&std::fs::read_to_string(&digest).unwrap()).unwrap();
        let shells = d.shells.expect("an unsheared snapshot keeps S(k)");
        assert_eq!(shells.s.len(), 32);
        assert!(d.profile.is_none());
        std::fs::remove_file(&xyz).unwrap();
    }
    let again = dir.join("again");
    let (code, _, err) = usf(&[
        "plot",
        results.to_str().unwrap(),
        "--out",
        again.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(
        std::fs::read(&fig12).unwrap(),
        std::fs::read(again.join("fig12-clusters.svg")).unwrap(),
        "fig12 from the digests alone differs"
    );
    assert!(
        !again
            .join("snapshot-scene-00-traj-000-cpp-0000050.png")
            .exists(),
        "a picture without its XYZ"
    );
    // The summary re-derived from the partial still lists the snapshots whose digests are
    // left.
    let merged = dir.join("merged");
    std::fs::create_dir_all(merged.join("snapshots")).unwrap();
    for e in std::fs::read_dir(results.join("snapshots"))
        .unwrap()
        .flatten()
    {
        std::fs::copy(e.path(), merged.join("snapshots").join(e.file_name())).unwrap();
    }
    let partial = results.join("partial.postcard");
    let (code, _, err) = usf(&[
        "merge",
        partial.to_str().unwrap(),
        "-o",
        merged.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(
        std::fs::read(merged.join("summary.json")).unwrap(),
        std::fs::read(results.join("summary.json")).unwrap()
    );
}

/// A series of snapshots of the sheared gas: fig13, its profiles along the gradient, whose
/// density and temperature average to their means by construction.
#[test]
fn a_sheared_series_gives_the_profiles_along_the_gradient() {
    let dir = scratch("snapshots-profiles");
    let config = dir.join("band.toml");
    let times: Vec<String> = (0..12).map(|k| format!("{}.0", 60 + 10 * k)).collect();
    std::fs::write(
        &config,
        format!(
            "name = \"band\"\nseed = 9\n[[scene]]\nmodel = \"md\"\nparticles = 2000\nalpha = 0.7\n\
             trajectories = 2\nmeasure = 200.0\nsnapshots = [{}]\n",
            times.join(", ")
        ),
    )
    .unwrap();
    let out = dir.join("out");
    let (code, _, err) = usf(&[
        "run",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(code, 0, "{err}");
    let results = out.join("band");
    let (code, _, err) = usf(&["plot", results.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(results.join("figures/fig13-profiles.png").exists());
    assert!(!results.join("figures/fig12-clusters.png").exists());
    let samples: Vec<usf::fields::ProfileSample> = usf::snapshot::list(&results)
        .iter()
        .map(|p| usf::snapshot::Digest::of_file(p).unwrap().profile.unwrap())
        .collect();
    assert_eq!(samples.len(), 12);
    let p = usf::fields::average(&samples).unwrap();
    let bins = p.y.len() as f64;
    let mean_density: f64 = p.fields[0].iter().map(|v| v.0).sum::<f64>() / bins;
    let mean_temperature: f64 = p.fields[0]
        .iter()
        .zip(&p.fields[1])
        .map(|(n, t)| n.0 * t.0)
        .sum::<f64>()
        / bins;
    println!(
        "mean density {mean_density}, mean temperature {mean_temperature}, modes {:?}",
        p.modes
    );
    assert!((mean_density - 1.0).abs() < 1e-12);
    // Each snapshot's temperature profile is weighted by its own slab counts: the mean of
    // products of means differs by the covariance of density and temperature, small here.
    assert!((mean_temperature - 1.0).abs() < 0.02, "{mean_temperature}");
}

/// The committed pictures of the paper's flow keep their axes whole: a disk at the box's edge
/// drawn over the axis line cut it, a gap that read as a white line across the box (at
/// y ≈ 165σ in the α = 0.7 picture, x ≈ 125σ in the α = 0.9 one).
#[test]
fn snapshot_pictures_keep_their_axis_lines_whole() {
    let out = scratch("snapshot-axes");
    let folder = concat!(env!("CARGO_MANIFEST_DIR"), "/results/flow-pictures");
    let (code, _, err) = usf(&["plot", folder, "--out", out.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let pictures: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with("snapshot-")
        })
        .collect();
    assert_eq!(pictures.len(), 2);
    for png in pictures {
        let (w, h, px) = decode_png(&png);
        let black = |x: u32, y: u32| px[(y * w + x) as usize] == [0, 0, 0];
        // The particle panel is the left half; its axes are its longest black lines.
        let half = w / 2;
        let column = (0..half)
            .max_by_key(|&x| (0..h).filter(|&y| black(x, y)).count())
            .unwrap();
        let row = (0..h)
            .max_by_key(|&y| (0..half).filter(|&x| black(x, y)).count())
            .unwrap();
        let ys: Vec<u32> = (0..h).filter(|&y| black(column, y)).collect();
        let xs: Vec<u32> = (0..half).filter(|&x| black(x, row)).collect();
        let gaps = |v: &[u32]| v.windows(2).filter(|p| p[1] > p[0] + 1).count();
        println!(
            "{}: y axis at x = {column} over {} px, {} gaps; x axis at y = {row} over {} px, {} gaps",
            png.display(),
            ys.len(),
            gaps(&ys),
            xs.len(),
            gaps(&xs)
        );
        assert!(ys.len() > 500 && xs.len() > 500, "axes not found");
        // Ticks stand off the axis, never across it: the line itself has no gap.
        assert_eq!(gaps(&ys), 0, "{}: y axis cut", png.display());
        assert_eq!(gaps(&xs), 0, "{}: x axis cut", png.display());
    }
}
