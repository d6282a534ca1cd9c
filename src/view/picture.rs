//! A terminal buffer as a PNG: each cell's background, its character in DejaVu Sans Mono
//! (compiled in), and Braille cells — the charts' dots — as dots, so that the picture does
//! not depend on a font having the Braille block. The README's picture of the view is made
//! this way from a real run's board (`usf monitor --board FILE --picture OUT.png`).

use anyhow::{Result, anyhow};
use plotters::prelude::*;
use plotters::style::Color as _;
use ratatui::buffer::Buffer;
use ratatui::style::{Color, Modifier};
use std::path::Path;

const CELL_W: u32 = 9;
const CELL_H: u32 = 18;
const FONT: &str = "usf-mono";
const BACKGROUND: RGBColor = RGBColor(24, 26, 30);
const FOREGROUND: RGBColor = RGBColor(214, 216, 220);

fn rgb(c: Color, default: RGBColor) -> RGBColor {
    match c {
        Color::Reset => default,
        Color::Black => RGBColor(0, 0, 0),
        Color::Red => RGBColor(230, 90, 80),
        Color::Green => RGBColor(120, 200, 110),
        Color::Yellow => RGBColor(225, 190, 80),
        Color::Blue => RGBColor(100, 150, 230),
        Color::Magenta => RGBColor(200, 120, 210),
        Color::Cyan => RGBColor(90, 190, 210),
        Color::Gray => RGBColor(170, 170, 170),
        Color::DarkGray => RGBColor(110, 114, 120),
        Color::White => RGBColor(240, 240, 240),
        Color::Rgb(r, g, b) => RGBColor(r, g, b),
        _ => default,
    }
}

/// The dots of a Braille pattern cell, as (column, row) of its 2 × 4 grid.
fn braille_dots(c: char) -> Option<Vec<(u32, u32)>> {
    let bits = (c as u32).checked_sub(0x2800).filter(|b| *b < 0x100)?;
    const AT: [(u32, u32); 8] = [
        (0, 0),
        (0, 1),
        (0, 2),
        (1, 0),
        (1, 1),
        (1, 2),
        (0, 3),
        (1, 3),
    ];
    Some(
        (0..8)
            .filter(|k| bits & (1 << k) != 0)
            .map(|k| AT[k])
            .collect(),
    )
}

/// The light box-drawing characters' strokes from the cell's centre: up, right, down, left
/// (drawn as lines: a font's glyphs leave gaps between cells).
fn box_strokes(c: char) -> Option<[bool; 4]> {
    Some(match c {
        '─' => [false, true, false, true],
        '│' => [true, false, true, false],
        '┌' => [false, true, true, false],
        '┐' => [false, false, true, true],
        '└' => [true, true, false, false],
        '┘' => [true, false, false, true],
        '├' => [true, true, true, false],
        '┤' => [true, false, true, true],
        '┬' => [false, true, true, true],
        '┴' => [true, true, false, true],
        '┼' => [true, true, true, true],
        _ => return None,
    })
}

pub fn write_png(buffer: &Buffer, path: &Path) -> Result<()> {
    static ONCE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *ONCE.get_or_init(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans_mono::regular())
            .is_ok()
            && plotters::style::register_font(FONT, FontStyle::Bold, dejavu::sans_mono::bold())
                .is_ok()
    });
    if !ok {
        return Err(anyhow!(
            "the embedded DejaVu Sans Mono font could not be loaded"
        ));
    }
    let area = buffer.area;
    let size = (
        u32::from(area.width) * CELL_W,
        u32::from(area.height) * CELL_H,
    );
    let tmp = path.with_extension("tmp.png");
    {
        let root = BitMapBackend::new(&tmp, size).into_drawing_area();
        let fail = |e: &dyn std::fmt::Display| anyhow!("drawing {} failed: {e}", path.display());
        root.fill(&BACKGROUND).map_err(|e| fail(&e))?;
        for y in 0..area.height {
            for x in 0..area.width {
                let cell = &buffer[(area.x + x, area.y + y)];
                let (mut fg, mut bg) = (rgb(cell.fg, FOREGROUND), rgb(cell.bg, BACKGROUND));
                if cell.modifier.contains(Modifier::REVERSED) {
                    std::mem::swap(&mut fg, &mut bg);
                }
                let (px, py) = (i32::from(x) * CELL_W as i32, i32::from(y) * CELL_H as i32);
                if bg != BACKGROUND {
                    root.draw(&Rectangle::new(
                        [(px, py), (px + CELL_W as i32, py + CELL_H as i32)],
                        bg.filled(),
                    ))
                    .map_err(|e| fail(&e))?;
                }
                let symbol = cell.symbol();
                let Some(c) = symbol.chars().next() else {
                    continue;
                };
                if c == ' ' {
                    continue;
                }
                if let Some(strokes) = box_strokes(c) {
                    let (mx, my) = (px + CELL_W as i32 / 2, py + CELL_H as i32 / 2);
                    let (right, bottom) = (px + CELL_W as i32, py + CELL_H as i32);
                    for (on, a, b) in [
                        (strokes[0], (mx, py), (mx, my)),
                        (strokes[1], (mx, my), (right, my)),
                        (strokes[2], (mx, my), (mx, bottom)),
                        (strokes[3], (px, my), (mx, my)),
                    ] {
                        if on {
                            root.draw(&PathElement::new(vec![a, b], fg.stroke_width(1)))
                                .map_err(|e| fail(&e))?;
                        }
                    }
                    continue;
                }
                if let Some(dots) = braille_dots(c) {
                    for (dx, dy) in dots {
                        let cx = px + 2 + (dx * 4) as i32;
                        let cy = py + 2 + (dy * 4 + dy / 2) as i32;
                        root.draw(&Circle::new((cx, cy), 1, fg.filled()))
                            .map_err(|e| fail(&e))?;
                    }
                    continue;
                }
                let style = if cell.modifier.contains(Modifier::BOLD) {
                    FontStyle::Bold
                } else {
                    FontStyle::Normal
                };
                let font = (FONT, 15.0, style).into_font().color(&fg);
                root.draw_text(symbol, &font, (px, py + 1))
                    .map_err(|e| fail(&e))?;
            }
        }
        root.present().map_err(|e| fail(&e))?;
    }
    std::fs::rename(&tmp, path).map_err(|e| anyhow!("cannot write {}: {e}", path.display()))
}
