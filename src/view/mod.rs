//! The full-screen view of `usf monitor`: what it draws from the boards' snapshots, and the
//! keys that move it. Drawing is a pure function of [`App`] into a ratatui frame, so that a
//! test renders it into a buffer and reads it back ([`picture`] turns such a buffer into the
//! README's picture); [`terminal`] owns the real terminal and its restoration.
//!
//! What it shows of a run: per scene N⟨ε²⟩ with its 1σ band as the run goes (against
//! collisions, CPU seconds, wall seconds or trajectories) beside the theory lines, C*(s)
//! pooled so far with its error band and the fitted exponential over the fit's window, γ, the
//! error bar against `target_error`, the detectors against their thresholds, and the workers.
//! Estimates count finished trajectories only; progress counts those in flight.

pub mod picture;
pub mod terminal;

use crate::runner::board::SceneProgress;
use crate::runner::board::Snapshot;
use ratatui::Frame;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::{Axis, Block, Borders, Chart, Dataset, GraphType, Paragraph, Wrap};

/// The smallest terminal the view is laid out for.
pub const MIN_WIDTH: u16 = 80;
pub const MIN_HEIGHT: u16 = 24;

/// How a run the monitor knows of stands.
#[derive(Clone, Debug, PartialEq)]
pub enum RunState {
    /// Registered, no snapshot yet.
    Starting,
    Live,
    /// Ended: how ("finished", "failed: …", "killed …"); its last snapshot is kept.
    Ended(String),
    /// Its board is of another usf: the line that says which.
    Incompatible(String),
}

#[derive(Clone, Debug)]
pub struct RunView {
    pub id: String,
    pub name: String,
    pub state: RunState,
    pub snapshot: Option<Snapshot>,
}

/// What the history chart is drawn against.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum XAxis {
    Collisions,
    CpuSeconds,
    WallSeconds,
    Trajectories,
}

impl XAxis {
    fn next(self) -> XAxis {
        match self {
            XAxis::Collisions => XAxis::CpuSeconds,
            XAxis::CpuSeconds => XAxis::WallSeconds,
            XAxis::WallSeconds => XAxis::Trajectories,
            XAxis::Trajectories => XAxis::Collisions,
        }
    }

    fn name(self) -> &'static str {
        match self {
            XAxis::Collisions => "collisions",
            XAxis::CpuSeconds => "CPU s",
            XAxis::WallSeconds => "wall s",
            XAxis::Trajectories => "trajectories",
        }
    }

    fn of(self, p: &crate::results::HistoryPoint) -> f64 {
        match self {
            XAxis::Collisions => p.collisions as f64,
            XAxis::CpuSeconds => p.cpu_seconds,
            XAxis::WallSeconds => p.wall_seconds,
            XAxis::Trajectories => p.trajectories as f64,
        }
    }
}

/// The keys the view answers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Key {
    NextRun,
    PreviousRun,
    NextScene,
    PreviousScene,
    SwitchAxis,
    Quit,
}

/// The view's state: the runs, which one and which scene are shown, the x axis.
pub struct App {
    pub runs: Vec<RunView>,
    pub run: usize,
    pub scene: usize,
    pub axis: XAxis,
    pub color: bool,
    /// What the view watches, for its title ("runs of this user", "shards in DIR").
    pub watching: String,
}

impl App {
    pub fn new(watching: String) -> App {
        App {
            runs: Vec::new(),
            run: 0,
            scene: 0,
            axis: XAxis::Collisions,
            color: std::env::var_os("NO_COLOR").is_none_or(|v| v.is_empty()),
            watching,
        }
    }

    /// Replaces the runs, keeping the selected one selected if it is still listed.
    pub fn update(&mut self, runs: Vec<RunView>) {
        let selected = self.runs.get(self.run).map(|r| r.id.clone());
        self.runs = runs;
        self.run = selected
            .and_then(|id| self.runs.iter().position(|r| r.id == id))
            .unwrap_or(0);
        self.clamp_scene();
    }

    fn clamp_scene(&mut self) {
        let n = self
            .selected()
            .and_then(|r| r.snapshot.as_ref())
            .map_or(0, |s| s.scenes.len());
        self.scene = self.scene.min(n.saturating_sub(1));
    }

    fn selected(&self) -> Option<&RunView> {
        self.runs.get(self.run)
    }

    /// Answers a key; false once the view should end.
    pub fn key(&mut self, key: Key) -> bool {
        let runs = self.runs.len().max(1);
        let scenes = self
            .selected()
            .and_then(|r| r.snapshot.as_ref())
            .map_or(1, |s| s.scenes.len().max(1));
        match key {
            Key::NextRun => {
                self.run = (self.run + 1) % runs;
                self.scene = 0;
            }
            Key::PreviousRun => {
                self.run = (self.run + runs - 1) % runs;
                self.scene = 0;
            }
            Key::NextScene => self.scene = (self.scene + 1) % scenes,
            Key::PreviousScene => self.scene = (self.scene + scenes - 1) % scenes,
            Key::SwitchAxis => self.axis = self.axis.next(),
            Key::Quit => return false,
        }
        self.clamp_scene();
        true
    }

    fn style(&self, color: Color) -> Style {
        if self.color {
            Style::default().fg(color)
        } else {
            Style::default()
        }
    }

    fn dim(&self) -> Style {
        if self.color {
            Style::default().fg(Color::DarkGray)
        } else {
            Style::default()
        }
    }

    fn alarm(&self) -> Style {
        if self.color {
            Style::default().fg(Color::Red).add_modifier(Modifier::BOLD)
        } else {
            Style::default().add_modifier(Modifier::BOLD)
        }
    }
}

/// The view, drawn into `frame`.
pub fn draw(frame: &mut Frame, app: &App) {
    let area = frame.area();
    if area.width < MIN_WIDTH || area.height < MIN_HEIGHT {
        let line = format!(
            "usf monitor needs a terminal of at least {MIN_WIDTH}×{MIN_HEIGHT}; this one is {}×{}",
            area.width, area.height
        );
        frame.render_widget(Paragraph::new(line).wrap(Wrap { trim: true }), area);
        return;
    }
    let [tabs, header, body, footer] = Layout::vertical([
        Constraint::Length(1),
        Constraint::Length(2),
        Constraint::Min(10),
        Constraint::Length(1),
    ])
    .areas(area);
    frame.render_widget(Paragraph::new(run_tabs(app)), tabs);
    frame.render_widget(
        Paragraph::new(Line::from(vec![
            Span::styled("←/→", app.style(Color::Cyan)),
            Span::raw(" run  "),
            Span::styled("↑/↓", app.style(Color::Cyan)),
            Span::raw(" scene  "),
            Span::styled("x", app.style(Color::Cyan)),
            Span::raw(format!(" axis ({})  ", app.axis.name())),
            Span::styled("q", app.style(Color::Cyan)),
            Span::raw(" quit"),
        ])),
        footer,
    );
    let Some(run) = app.selected() else {
        frame.render_widget(
            Paragraph::new(vec![
                Line::from(format!("No run yet ({}).", app.watching)),
                Line::from("Start one with `usf run CONFIG`: it appears here as it starts."),
            ]),
            header.union(body),
        );
        return;
    };
    let snap = match (&run.state, &run.snapshot) {
        (RunState::Incompatible(why), _) => {
            frame.render_widget(Paragraph::new(why.as_str()), header);
            return;
        }
        (RunState::Ended(how), None) => {
            let line = format!("{} ({}): {how}", run.name, run.id);
            frame.render_widget(Paragraph::new(line).wrap(Wrap { trim: true }), header);
            return;
        }
        (_, None) => {
            frame.render_widget(
                Paragraph::new(format!("{} ({}): starting", run.name, run.id)),
                header,
            );
            return;
        }
        (_, Some(s)) => s,
    };
    frame.render_widget(Paragraph::new(run_header(app, run, snap)), header);
    let Some(scene) = snap.scenes.get(app.scene) else {
        return;
    };
    let workers_rows = if snap.worker_states.is_empty() {
        0
    } else {
        (snap.worker_states.len() as u16 + 2).min(body.height / 4)
    };
    let table_rows = if body.height >= 30 {
        (snap.scenes.len() as u16 + 2).min(body.height / 4)
    } else {
        0
    };
    let [table, charts, text, workers] = Layout::vertical([
        Constraint::Length(table_rows),
        Constraint::Min(8),
        Constraint::Length(5),
        Constraint::Length(workers_rows),
    ])
    .areas(body);
    if table_rows > 0 {
        scene_table(frame, app, snap, table);
    }
    let [left, right] =
        Layout::horizontal([Constraint::Percentage(50), Constraint::Percentage(50)]).areas(charts);
    history_chart(frame, app, scene, left);
    correlation_chart(frame, app, scene, right);
    frame.render_widget(Paragraph::new(scene_text(app, snap, scene)), text);
    if workers_rows > 0 {
        worker_table(frame, app, snap, workers);
    }
}

fn run_tabs(app: &App) -> Line<'static> {
    let mut spans = vec![Span::styled("usf monitor ", app.style(Color::Cyan))];
    if app.runs.is_empty() {
        spans.push(Span::raw(format!("· {}", app.watching)));
    }
    for (i, r) in app.runs.iter().enumerate() {
        let status = match &r.state {
            RunState::Starting => "starting".to_string(),
            RunState::Live => r
                .snapshot
                .as_ref()
                .map_or("live".into(), |s| format!("{:.0}%", 100.0 * s.progress)),
            RunState::Ended(how) => how
                .split([':', '('])
                .next()
                .unwrap_or(how)
                .trim()
                .to_string(),
            RunState::Incompatible(_) => "other usf".into(),
        };
        let text = format!(" {} [{status}] ", r.name);
        let style = if i == app.run {
            Style::default().add_modifier(Modifier::REVERSED)
        } else if matches!(r.state, RunState::Ended(_)) {
            app.dim()
        } else {
            Style::default()
        };
        spans.push(Span::styled(text, style));
    }
    Line::from(spans)
}

fn run_header(app: &App, run: &RunView, s: &Snapshot) -> Vec<Line<'static>> {
    let eta = s.eta_seconds.map_or("?".to_string(), duration);
    let state = match &run.state {
        RunState::Ended(how) => format!(" · {how}"),
        _ => String::new(),
    };
    let source = s
        .source
        .as_ref()
        .map_or(String::new(), |w| format!(" · {w}"));
    let restarts = if s.restarts > 0 {
        format!(" · {} restarts", s.restarts)
    } else {
        String::new()
    };
    let sc = s.scenes.get(app.scene);
    vec![
        Line::from(format!(
            "{} ({}) · {} workers · {:.1}% of samples · {} in · ETA {eta}{restarts}{state}{source}",
            s.name,
            s.run,
            s.workers,
            100.0 * s.progress,
            duration(s.elapsed_seconds)
        )),
        Line::from(vec![
            Span::styled(
                format!("scene {}/{} ", app.scene + 1, s.scenes.len()),
                app.style(Color::Cyan),
            ),
            Span::raw(sc.map_or(String::new(), |sc| {
                let failed = if sc.failed > 0 {
                    format!(", {} failed", sc.failed)
                } else {
                    String::new()
                };
                format!(
                    "{} · {}/{} done, {} running{failed} · {:.2e} collisions",
                    sc.label, sc.done, sc.trajectories, sc.running, sc.collisions as f64
                )
            })),
        ]),
    ]
}

/// "95 s", "12 min", "3.4 h".
fn duration(s: f64) -> String {
    if !s.is_finite() {
        "?".into()
    } else if s < 120.0 {
        format!("{s:.0} s")
    } else if s < 7200.0 {
        format!("{:.0} min", s / 60.0)
    } else {
        format!("{:.1} h", s / 3600.0)
    }
}

/// Axis bounds with a margin, never empty.
fn bounds(values: impl Iterator<Item = f64>) -> [f64; 2] {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
            (l.min(v), h.max(v))
        });
    if !lo.is_finite() {
        return [0.0, 1.0];
    }
    let pad = if hi > lo {
        0.05 * (hi - lo)
    } else {
        0.05 * lo.abs().max(1e-3)
    };
    // Counts, times and lags start at zero: no negative margin below them.
    let low = if lo >= 0.0 {
        (lo - pad).max(0.0)
    } else {
        lo - pad
    };
    [low, hi + pad]
}

fn number(v: f64) -> String {
    let a = v.abs();
    if a != 0.0 && !(1e-2..1e5).contains(&a) {
        format!("{v:.1e}")
    } else if a >= 100.0 {
        format!("{v:.0}")
    } else {
        format!("{v:.3}")
    }
}

fn labels(b: [f64; 2]) -> Vec<Line<'static>> {
    vec![
        Line::from(number(b[0])),
        Line::from(number(0.5 * (b[0] + b[1]))),
        Line::from(number(b[1])),
    ]
}

/// A line of Braille dots through `data`.
fn curve(data: &[(f64, f64)], style: Style) -> Dataset<'_> {
    Dataset::default()
        .marker(Marker::Braille)
        .graph_type(GraphType::Line)
        .style(style)
        .data(data)
}

fn history_chart(frame: &mut Frame, app: &App, sc: &SceneProgress, area: Rect) {
    let pts = &sc.history.points;
    let x: Vec<f64> = pts.iter().map(|p| app.axis.of(p)).collect();
    let value: Vec<(f64, f64)> = x
        .iter()
        .zip(pts)
        .map(|(&x, p)| (x, p.n_eps2.value))
        .collect();
    let upper: Vec<(f64, f64)> = x
        .iter()
        .zip(pts)
        .map(|(&x, p)| (x, p.n_eps2.value + p.n_eps2.error))
        .collect();
    let lower: Vec<(f64, f64)> = x
        .iter()
        .zip(pts)
        .map(|(&x, p)| (x, p.n_eps2.value - p.n_eps2.error))
        .collect();
    let xb = bounds(x.iter().copied());
    let th = &sc.estimates.theory;
    let line = |v: Option<f64>| v.map(|v| vec![(xb[0], v), (xb[1], v)]).unwrap_or_default();
    let eq = line(th.n_eps2);
    let moments = line(th.n_eps2_moments);
    let yb = bounds(
        upper
            .iter()
            .chain(&lower)
            .map(|p| p.1)
            .chain(th.n_eps2)
            .chain(th.n_eps2_moments),
    );
    let datasets = vec![
        curve(&eq, app.style(Color::Yellow)),
        curve(&moments, app.style(Color::Magenta)),
        curve(&upper, app.dim()),
        curve(&lower, app.dim()),
        curve(&value, app.style(Color::Green)),
    ];
    let title = Line::from(vec![
        Span::styled(" N⟨ε²⟩", app.style(Color::Green)),
        Span::styled(" ±1σ", app.dim()),
        Span::styled(format!(" {}", th.name()), app.style(Color::Yellow)),
        Span::styled(" moments ", app.style(Color::Magenta)),
    ]);
    let chart = Chart::new(datasets)
        .block(Block::default().borders(Borders::ALL).title(title))
        .x_axis(
            Axis::default()
                .title(app.axis.name())
                .bounds(xb)
                .labels(labels(xb)),
        )
        .y_axis(Axis::default().bounds(yb).labels(labels(yb)));
    frame.render_widget(chart, area);
}

fn correlation_chart(frame: &mut Frame, app: &App, sc: &SceneProgress, area: Rect) {
    let c = &sc.estimates.correlation;
    let value: Vec<(f64, f64)> = c.iter().map(|p| (p[0], p[1])).collect();
    let upper: Vec<(f64, f64)> = c.iter().map(|p| (p[0], p[1] + p[2])).collect();
    let lower: Vec<(f64, f64)> = c.iter().map(|p| (p[0], p[1] - p[2])).collect();
    let fit: Vec<(f64, f64)> = sc
        .estimates
        .fit
        .map(|f| {
            (0..=40)
                .map(|k| {
                    let s = f.window[0] + (f.window[1] - f.window[0]) * k as f64 / 40.0;
                    (s, f.amplitude * (-f.rate.value * s).exp())
                })
                .collect()
        })
        .unwrap_or_default();
    // Lags start at zero; with no curve yet, the unit interval.
    let xb = if value.is_empty() {
        [0.0, 1.0]
    } else {
        bounds(value.iter().map(|p| p.0).chain([0.0]))
    };
    let yb = bounds(upper.iter().chain(&lower).map(|p| p.1).chain([0.0, 1.0]));
    let datasets = vec![
        curve(&upper, app.dim()),
        curve(&lower, app.dim()),
        curve(&value, app.style(Color::Green)),
        curve(&fit, app.style(Color::Red)),
    ];
    let title = Line::from(vec![
        Span::styled(" C*(s)", app.style(Color::Green)),
        Span::styled(" ±1σ", app.dim()),
        Span::styled(" fit e^(−γs) ", app.style(Color::Red)),
    ]);
    let chart = Chart::new(datasets)
        .block(Block::default().borders(Borders::ALL).title(title))
        .x_axis(Axis::default().title("s").bounds(xb).labels(labels(xb)))
        .y_axis(Axis::default().bounds(yb).labels(labels(yb)));
    frame.render_widget(chart, area);
}

fn pm(e: crate::stats::Estimate) -> String {
    let digits = if e.error > 0.0 {
        (2 - e.error.log10().floor() as i32).clamp(1, 6) as usize
    } else {
        4
    };
    format!("{:.*} ± {:.*}", digits, e.value, digits, e.error)
}

fn scene_text(app: &App, snap: &Snapshot, sc: &SceneProgress) -> Vec<Line<'static>> {
    let e = &sc.estimates;
    let th = &e.theory;
    let opt = |v: Option<f64>| v.map_or("—".to_string(), |v| format!("{v:.4}"));
    let mut lines = Vec::new();
    match e.n_eps2 {
        Some(n) => lines.push(Line::from(vec![
            Span::styled("N⟨ε²⟩ ", app.style(Color::Green)),
            Span::raw(pm(n)),
            Span::raw(format!(
                "   {} {}   moments {}   ({} trajectories)",
                th.name(),
                opt(th.n_eps2),
                opt(th.n_eps2_moments),
                e.trajectories
            )),
        ])),
        None => lines.push(Line::from(format!(
            "N⟨ε²⟩ —   {}",
            e.pending.as_deref().unwrap_or("no estimate yet")
        ))),
    }
    let rate_theory = th.rate_name();
    lines.push(Line::from(match e.fit {
        Some(f) => format!(
            "γ {}   {rate_theory} {}   window s ∈ [{:.2}, {:.2}]",
            pm(f.rate),
            opt(th.rate),
            f.window[0],
            f.window[1]
        ),
        None => format!("γ —   {rate_theory} {}", opt(th.rate)),
    }));
    lines.push(Line::from(target_text(snap, sc)));
    let mut det = vec![Span::raw("detectors ")];
    if e.detectors.is_empty() {
        det.push(Span::styled("none yet", app.dim()));
    }
    for d in &e.detectors {
        let text = if d.threshold > 0.0 {
            format!("{} {:.2} / {:.0}  ", d.name, d.value, d.threshold)
        } else {
            format!("{} {:.2e}  ", d.name, d.value)
        };
        det.push(Span::styled(
            text,
            if d.flagged {
                app.alarm()
            } else {
                Style::default()
            },
        ));
    }
    lines.push(Line::from(det));
    if !e.flags.is_empty() {
        lines.push(Line::from(Span::styled(
            format!("flags: {}", e.flags.join(", ")),
            app.alarm(),
        )));
    }
    lines
}

/// The error bar against `target_error`, and when the 1/√T law says it will be reached.
fn target_text(snap: &Snapshot, sc: &SceneProgress) -> String {
    let Some(t) = sc.estimates.target else {
        return "target: none (a fixed number of trajectories)".into();
    };
    let Some(now) = t.now else {
        return format!("target {:.2}%: no error bar yet", 100.0 * t.wanted);
    };
    let done = sc.estimates.trajectories as f64;
    let needed = t.trajectories_needed.unwrap_or(done);
    if needed <= done {
        return format!(
            "target {:.2}%: reached ({:.2}% with {done:.0} trajectories)",
            100.0 * t.wanted,
            100.0 * now
        );
    }
    // Wall seconds per finished trajectory of this scene, from its history.
    let pts = &sc.history.points;
    let per = match (pts.first(), pts.last()) {
        (Some(a), Some(b)) if b.trajectories > a.trajectories => {
            Some((b.wall_seconds - a.wall_seconds) / (b.trajectories - a.trajectories) as f64)
        }
        _ => (done > 0.0).then(|| snap.elapsed_seconds / done),
    };
    let when = per.map_or(String::new(), |p| {
        format!(", ≈ {} more", duration(p * (needed - done)))
    });
    format!(
        "target {:.2}%: now {:.2}% → ≈ {needed:.0} trajectories by 1/√T ({done:.0} done){when}",
        100.0 * t.wanted,
        100.0 * now
    )
}

fn scene_table(frame: &mut Frame, app: &App, snap: &Snapshot, area: Rect) {
    let mut lines = vec![Line::from(Span::styled(
        format!(
            "{:<34} {:>10} {:>20} {:>9}",
            "scene", "done", "N⟨ε²⟩", "theory"
        ),
        app.dim(),
    ))];
    for (i, sc) in snap.scenes.iter().enumerate() {
        let est = sc.estimates.n_eps2.map_or("—".to_string(), pm);
        let text = format!(
            "{:<34} {:>10} {:>20} {:>9}",
            sc.label.chars().take(34).collect::<String>(),
            format!("{}/{}", sc.done, sc.trajectories),
            est,
            sc.estimates
                .theory
                .n_eps2
                .map_or("—".into(), |v| format!("{v:.4}"))
        );
        let style = if i == app.scene {
            Style::default().add_modifier(Modifier::REVERSED)
        } else {
            Style::default()
        };
        lines.push(Line::from(Span::styled(text, style)));
    }
    frame.render_widget(Paragraph::new(lines), area);
}

fn worker_table(frame: &mut Frame, app: &App, snap: &Snapshot, area: Rect) {
    let mut lines = vec![Line::from(Span::styled(
        format!(
            "{:<7} {:>8} {:<9} {:<18} {:>8} {:>9} {:>14}",
            "worker", "pid", "state", "job", "attempt", "time", "collisions/s"
        ),
        app.dim(),
    ))];
    for w in &snap.worker_states {
        let job = w
            .job
            .map_or("—".to_string(), |(s, t)| format!("#{s} trajectory {t}"));
        let text = format!(
            "{:<7} {:>8} {:<9} {:<18} {:>8} {:>9} {:>14}",
            w.index,
            w.pid,
            w.state,
            job,
            if w.job.is_some() {
                w.attempt.to_string()
            } else {
                "—".into()
            },
            duration(w.job_seconds),
            w.collisions_per_second
                .map_or("—".into(), |r| format!("{r:.3e}"))
        );
        let style = match w.state {
            s if s.in_trouble() => app.alarm(),
            _ if w.attempt > 1 => app.style(Color::Yellow),
            _ => Style::default(),
        };
        lines.push(Line::from(Span::styled(text, style)));
    }
    frame.render_widget(
        Paragraph::new(lines).block(Block::default().borders(Borders::TOP).title(" workers ")),
        area,
    );
}

/// The view of `app` drawn into a buffer of `width` × `height` cells (tests, pictures).
pub fn render_app(app: &App, width: u16, height: u16) -> ratatui::buffer::Buffer {
    let mut t = ratatui::Terminal::new(ratatui::backend::TestBackend::new(width, height))
        .expect("a terminal in memory");
    t.draw(|f| draw(f, app)).expect("drawing into memory");
    t.backend().buffer().clone()
}

/// The view of one saved board, scene `scene` selected.
pub fn render(
    snap: &Snapshot,
    scene: usize,
    width: u16,
    height: u16,
    color: bool,
) -> ratatui::buffer::Buffer {
    let mut app = App::new("a saved board".into());
    app.color = color;
    app.update(vec![RunView {
        id: snap.run.clone(),
        name: snap.name.clone(),
        state: RunState::Live,
        snapshot: Some(snap.clone()),
    }]);
    app.scene = scene;
    app.clamp_scene();
    render_app(&app, width, height)
}
