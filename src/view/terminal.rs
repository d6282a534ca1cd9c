//! The real terminal: raw mode and the alternate screen while the view runs, restored
//! whatever ends it — `q`, Ctrl-C (a key in raw mode), SIGINT or SIGTERM from outside (seen
//! within one poll), a panic (ratatui's hook restores before the message) or an error.

use super::{App, Key, RunView, draw};
use anyhow::Result;
use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind, KeyModifiers};
use std::time::{Duration, Instant};

/// How often the runs are looked at again (boards are written every second).
const REFRESH: Duration = Duration::from_secs(1);
/// The longest a key or a signal waits.
const POLL: Duration = Duration::from_millis(100);

/// Restores the terminal when the view ends by any way but a panic (which the hook covers).
struct Restore;

impl Drop for Restore {
    fn drop(&mut self) {
        ratatui::restore();
    }
}

fn key(k: event::KeyEvent) -> Option<Key> {
    if k.modifiers.contains(KeyModifiers::CONTROL) && k.code == KeyCode::Char('c') {
        return Some(Key::Quit);
    }
    Some(match k.code {
        KeyCode::Char('q') | KeyCode::Esc => Key::Quit,
        KeyCode::Right | KeyCode::Tab | KeyCode::Char('l') => Key::NextRun,
        KeyCode::Left | KeyCode::BackTab | KeyCode::Char('h') => Key::PreviousRun,
        KeyCode::Down | KeyCode::Char('j') => Key::NextScene,
        KeyCode::Up | KeyCode::Char('k') => Key::PreviousScene,
        KeyCode::Char('x') => Key::SwitchAxis,
        _ => return None,
    })
}

/// Runs the view until it is quit or signalled; `refresh` gives the runs as they are now.
pub fn run(app: &mut App, mut refresh: impl FnMut() -> Vec<RunView>) -> Result<()> {
    crate::runner::signals::install();
    let mut terminal = ratatui::try_init()?;
    let _restore = Restore;
    let mut last: Option<Instant> = None;
    let mut dirty = true;
    loop {
        if crate::runner::signals::received().is_some() {
            return Ok(());
        }
        if last.is_none_or(|t| t.elapsed() >= REFRESH) {
            app.update(refresh());
            last = Some(Instant::now());
            dirty = true;
        }
        if dirty {
            terminal.draw(|f| draw(f, app))?;
            dirty = false;
        }
        if event::poll(POLL)? {
            match event::read()? {
                Event::Key(k) if k.kind == KeyEventKind::Press => {
                    if let Some(k) = key(k) {
                        if !app.key(k) {
                            return Ok(());
                        }
                        dirty = true;
                    }
                }
                Event::Resize(..) => {
                    terminal.autoresize()?;
                    dirty = true;
                }
                _ => {}
            }
        }
    }
}
