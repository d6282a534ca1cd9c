//! `usf monitor`'s full-screen view rendered into ratatui's TestBackend from a real run's
//! board (docs/monitor/board.json: `usf monitor --once --json` during
//! `usf run configs/paper-target.toml`), the buffer read back: labels, the board's numbers,
//! the band and the lines drawn in their colours, NO_COLOR, a terminal too small; and the
//! README's picture made from the same board, byte for byte.

use ratatui::buffer::Buffer;
use ratatui::style::Color;
use std::path::Path;
use usf::runner::board::Snapshot;
use usf::view::{self, App, Key, RunState, RunView};

fn board() -> Snapshot {
    let text = std::fs::read_to_string("docs/monitor/board.json").unwrap();
    serde_json::from_str(text.lines().next().unwrap()).unwrap()
}

fn text(b: &Buffer) -> String {
    let mut out = String::new();
    for y in 0..b.area.height {
        for x in 0..b.area.width {
            out += b[(x, y)].symbol();
        }
        out += "\n";
    }
    out
}

/// Cells drawn with a Braille dot pattern in colour `c`.
fn braille_in(b: &Buffer, c: Color) -> usize {
    let mut n = 0;
    for y in 0..b.area.height {
        for x in 0..b.area.width {
            let cell = &b[(x, y)];
            let ch = cell.symbol().chars().next().unwrap_or(' ');
            if ('\u{2801}'..='\u{28ff}').contains(&ch) && cell.fg == c {
                n += 1;
            }
        }
    }
    n
}

#[test]
fn the_view_shows_the_boards_numbers_labels_and_curves() {
    let snap = board();
    let b = view::render(&snap, 0, 100, 34, true);
    let screen = text(&b);
    println!("{screen}");
    let sc = &snap.scenes[0];
    let e = &sc.estimates;
    let n = e.n_eps2.unwrap();
    for want in [
        "usf monitor".to_string(),
        format!("{} ({})", snap.name, snap.run),
        format!("{:.1}% of samples", 100.0 * snap.progress),
        "N⟨ε²⟩".into(),
        "C*(s)".into(),
        "workers".into(),
        format!("{}/{} done", sc.done, sc.trajectories),
        // the board's numbers, as the summary would print them
        format!("{:.4} ± {:.4}", n.value, n.error),
        format!("Eq. (4.6) {:.4}", e.theory.n_eps2.unwrap()),
        format!("moments {:.4}", e.theory.n_eps2_moments.unwrap()),
        format!("ζ̄₀ {:.4}", e.theory.rate.unwrap()),
        format!("target {:.2}%", 100.0 * e.target.unwrap().wanted),
        "by 1/√T".into(),
        format!("modes {:.2} / 3", e.detectors[0].value),
        format!("{}", snap.worker_states[0].pid),
    ] {
        assert!(screen.contains(&want), "{want:?} not on the screen");
    }
    // The curves: N⟨ε²⟩ and C* in green, their 1σ bands in grey, the theory lines in yellow
    // and magenta, the fitted exponential in red.
    for (c, what) in [
        (Color::Green, "estimates"),
        (Color::DarkGray, "1σ bands"),
        (Color::Yellow, "Eq. (4.6) line"),
        (Color::Magenta, "moments line"),
        (Color::Red, "fitted exponential"),
    ] {
        let cells = braille_in(&b, c);
        assert!(cells >= 10, "the {what} take {cells} cells");
    }
}

#[test]
fn keys_move_between_scenes_and_axes_and_quit() {
    let mut snap = board();
    let mut second = snap.scenes[0].clone();
    second.label = "#1 a second scene".into();
    snap.scenes.push(second);
    let mut app = App::new("a test".into());
    app.update(vec![RunView {
        id: snap.run.clone(),
        name: snap.name.clone(),
        state: RunState::Live,
        snapshot: Some(snap),
    }]);
    assert!(text(&view::render_app(&app, 100, 34)).contains("scene 1/2"));
    assert!(app.key(Key::NextScene));
    let s = text(&view::render_app(&app, 100, 34));
    assert!(s.contains("scene 2/2 #1 a second scene"), "{s}");
    assert!(s.contains("axis (collisions)"));
    app.key(Key::SwitchAxis);
    assert!(text(&view::render_app(&app, 100, 34)).contains("axis (CPU s)"));
    app.key(Key::NextScene);
    assert!(text(&view::render_app(&app, 100, 34)).contains("scene 1/2"));
    assert!(!app.key(Key::Quit));
}

#[test]
fn readable_in_80_by_24_and_one_line_when_smaller() {
    let snap = board();
    let s = text(&view::render(&snap, 0, 80, 24, true));
    assert!(
        s.contains("N⟨ε²⟩") && s.contains("C*(s)") && s.contains("q quit"),
        "{s}"
    );
    let small = text(&view::render(&snap, 0, 79, 24, true));
    assert!(
        small.contains("needs a terminal of at least 80×24; this one is 79×24"),
        "{small}"
    );
    assert!(text(&view::render(&snap, 0, 120, 20, true)).contains("this one is 120×20"));
}

#[test]
fn no_color_draws_no_colour() {
    let snap = board();
    let mut app = App::new("a test".into());
    app.color = false;
    app.update(vec![RunView {
        id: snap.run.clone(),
        name: snap.name.clone(),
        state: RunState::Live,
        snapshot: Some(snap),
    }]);
    let b = view::render_app(&app, 100, 34);
    for y in 0..b.area.height {
        for x in 0..b.area.width {
            assert_eq!(b[(x, y)].fg, Color::Reset, "cell ({x}, {y})");
        }
    }
    assert!(text(&b).contains("N⟨ε²⟩"));
}

#[test]
fn a_monitor_with_no_run_and_an_incompatible_board_say_so() {
    let app = App::new("every run of this user".into());
    let s = text(&view::render_app(&app, 80, 24));
    assert!(s.contains("No run yet (every run of this user)"), "{s}");
    // A run that ended before this monitor read its board says how it ended.
    let mut app = App::new("a test".into());
    app.update(vec![RunView {
        id: "abc".into(),
        name: "short".into(),
        state: RunState::Ended("finished".into()),
        snapshot: None,
    }]);
    let s = text(&view::render_app(&app, 80, 24));
    assert!(
        s.contains("short (abc): finished") && s.contains("[finished]"),
        "{s}"
    );
    let old = br#"{"run":"x","name":"old","elapsed_seconds":1.0,"workers":1,"progress":0.5,"eta_seconds":null,"scenes":[]}"#;
    let why = usf::runner::board::incompatible(old).expect("an old board");
    assert!(
        why.contains("format 0") && why.contains("reads format 2"),
        "{why}"
    );
    assert!(usf::runner::board::incompatible(b"not json").is_some());
    let current = serde_json::to_vec(&board()).unwrap();
    assert_eq!(usf::runner::board::incompatible(&current), None);
}

/// The README's picture is this board drawn by `usf monitor --board … --picture …`.
#[test]
fn the_readme_picture_is_current() {
    let out = std::env::temp_dir().join(format!("usf-view-{}.png", std::process::id()));
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_usf"))
        .args(["monitor", "--board", "docs/monitor/board.json", "--picture"])
        .arg(&out)
        .status()
        .unwrap();
    assert!(status.success());
    let made = std::fs::read(&out).unwrap();
    let _ = std::fs::remove_file(&out);
    let committed = std::fs::read(Path::new("docs/monitor/view.png")).unwrap();
    assert!(
        made == committed,
        "docs/monitor/view.png is not the board's picture: redraw it with `usf monitor --board docs/monitor/board.json --picture docs/monitor/view.png`"
    );
}

/// The board of the paper's 9-α study (results/paper-fig1, 24–40 trajectories a scene) with
/// every scene's history full: bounded whatever the run, and within what the board is sized
/// for.
#[test]
fn the_board_of_a_long_study_is_bounded() {
    use usf::runner::board::{InFlight, scene_progress};
    let p = usf::results::Partial::read(Path::new("results/paper-fig1/partial.postcard")).unwrap();
    let mut scenes = Vec::new();
    for (scene, rec) in p.scenes.iter().zip(&p.records) {
        let mut live = usf::results::LiveEstimates::default();
        live.update(scene, rec, 1.0);
        let first = live.history.points[0];
        for k in 1..1000 {
            live.history.push(usf::results::HistoryPoint {
                trajectories: first.trajectories + k,
                collisions: first.collisions * (k + 1),
                ..first
            });
        }
        scenes.push(scene_progress(scene, rec, &live, InFlight::default()));
    }
    let mut snap = board();
    snap.scenes = scenes;
    let bytes = serde_json::to_vec(&snap).unwrap().len();
    let capacity = usf::runner::board::capacity(snap.scenes.len(), snap.worker_states.len());
    println!(
        "board of results/paper-fig1 (9 scenes, full histories): {bytes} bytes, sized for {capacity}"
    );
    assert!(bytes < capacity / 2, "{bytes} bytes");
    for s in &snap.scenes {
        assert!(s.history.points.len() <= usf::results::live::HISTORY_POINTS);
        assert!(s.estimates.correlation.len() <= usf::results::live::CURVE_POINTS);
    }
}
