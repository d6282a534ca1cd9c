//! `usf run`'s own progress, from the same snapshots the board carries. On a terminal:
//! indicatif bars, one for the run and one per scene (at most [`BARS`]), each with its ETA —
//! a maintained crate that redraws in place, copes with resizes and narrow terminals, and
//! hides itself when stderr is not a terminal; the full-screen view stays `usf monitor`'s,
//! beside a run rather than in its way. Not on a terminal (a log file, a batch job): one
//! line a minute, which a log keeps readable.

use super::board::Snapshot;
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::{IsTerminal, Write};
use std::time::{Duration, Instant};

/// Scene bars at most; further scenes are counted in the run's bar.
const BARS: usize = 12;
/// A log line this often when not on a terminal.
const LOG_EVERY: Duration = Duration::from_secs(60);

pub struct Progress {
    mode: Mode,
}

enum Mode {
    Off,
    Bars {
        multi: MultiProgress,
        run: ProgressBar,
        scenes: Vec<ProgressBar>,
    },
    Log {
        next: Instant,
    },
}

impl Progress {
    pub fn new(enabled: bool) -> Progress {
        let mode = if !enabled {
            Mode::Off
        } else if std::io::stderr().is_terminal() {
            Mode::Bars {
                multi: MultiProgress::with_draw_target(ProgressDrawTarget::stderr_with_hz(4)),
                run: ProgressBar::hidden(),
                scenes: Vec::new(),
            }
        } else {
            Mode::Log {
                next: Instant::now() + LOG_EVERY,
            }
        };
        Progress { mode }
    }

    pub fn show(&mut self, s: &Snapshot) {
        match &mut self.mode {
            Mode::Off => {}
            Mode::Log { next } => {
                if Instant::now() >= *next {
                    *next += LOG_EVERY;
                    let _ = writeln!(std::io::stderr(), "usf: {}", log_line(s));
                }
            }
            Mode::Bars { multi, run, scenes } => {
                if scenes.is_empty() {
                    // The bar takes what the text leaves: lines fit 80 columns.
                    let style = ProgressStyle::with_template("{prefix} [{wide_bar}] {msg}")
                        .expect("a valid template")
                        .progress_chars("=> ");
                    *run = multi.add(ProgressBar::new(1000).with_style(style.clone()));
                    run.set_prefix(format!("{:<28}", s.name));
                    for sc in s.scenes.iter().take(BARS) {
                        let bar = multi.add(ProgressBar::new(sc.samples_total.max(1)));
                        bar.set_style(style.clone());
                        bar.set_prefix(format!("  {:<26}", sc.label));
                        scenes.push(bar);
                    }
                }
                run.set_position((1000.0 * s.progress).round() as u64);
                let more = s.scenes.len().saturating_sub(BARS);
                let eta = s
                    .eta_seconds
                    .map_or("?".to_string(), |e| format!("{e:.0} s"));
                run.set_message(format!(
                    "{:.0}%, {:.0} s, ETA {eta}{}",
                    100.0 * s.progress,
                    s.elapsed_seconds,
                    if more > 0 {
                        format!(", {more} more scenes")
                    } else {
                        String::new()
                    }
                ));
                for (bar, sc) in scenes.iter().zip(&s.scenes) {
                    bar.set_length(sc.samples_total.max(1));
                    bar.set_position(sc.samples.min(sc.samples_total));
                    let est = sc.n_eps2.map_or("—".to_string(), |e| {
                        format!("{:.4} ± {:.4}", e.value, e.error)
                    });
                    // A scene's own ETA only while it moves (indicatif's, from its rate).
                    let moving = sc.samples > 0 && sc.samples < sc.samples_total;
                    let eta = if moving {
                        format!(" ETA {} s", bar.eta().as_secs())
                    } else {
                        String::new()
                    };
                    bar.set_message(format!(
                        "{}/{}{} N⟨ε²⟩ {est}{eta}",
                        sc.done,
                        sc.trajectories,
                        if sc.failed > 0 {
                            format!(" ({} failed)", sc.failed)
                        } else {
                            String::new()
                        }
                    ));
                }
            }
        }
    }

    /// Ends the bars, leaving them on the screen as they last were.
    pub fn finish(&mut self) {
        if let Mode::Bars { run, scenes, .. } = &self.mode {
            run.abandon();
            for b in scenes {
                b.abandon();
            }
        }
    }
}

/// "quick: 35.7% of samples, 21 s elapsed, ETA 38 s; 3 of 9 scenes done, 0 failed trajectories".
fn log_line(s: &Snapshot) -> String {
    let eta = s
        .eta_seconds
        .map_or("?".to_string(), |e| format!("{e:.0} s"));
    let done = s
        .scenes
        .iter()
        .filter(|sc| sc.done + sc.failed >= sc.trajectories)
        .count();
    let failed: u64 = s.scenes.iter().map(|sc| sc.failed).sum();
    format!(
        "{}: {:.1}% of samples, {:.0} s elapsed, ETA {eta}; {done} of {} scenes done, {failed} failed trajectories",
        s.name,
        100.0 * s.progress,
        s.elapsed_seconds,
        s.scenes.len()
    )
}
