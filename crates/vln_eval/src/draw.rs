//! Drawing shared by every PNG the project writes (`vln eval`, `vln instruct`, `vln map`): text in
//! an embedded font, a legend, a 1 m scale bar, and the side panel that holds them. The panel is
//! added to the right of the picture, so the picture's own pixels (one per map cell, or a fixed
//! number per metre) keep their coordinates and nothing on the map is hidden.
//!
//! The font is DejaVu Sans from the `dejavu` crate, compiled into the binary: no font file has to
//! be found at run time, and the glyphs are rasterised by `ab_glyph`, which imageproc uses anyway.

use std::collections::HashSet;

use ab_glyph::{FontRef, PxScale};
use image::{imageops, Rgb, RgbImage};
use imageproc::drawing::{
    draw_filled_circle_mut, draw_filled_rect_mut, draw_hollow_rect_mut, draw_line_segment_mut, draw_text_mut,
    text_size,
};
use imageproc::rect::Rect;
use vln_mapper::{label_colour, UNOBSERVED_COLOUR};

use crate::EvalError;

/// Height of legend text, pixels.
const TEXT_PX: f32 = 13.0;
/// Height of a legend row, pixels.
const ROW_PX: u32 = 18;
/// Margin inside the panel, pixels.
const PAD: u32 = 8;
/// Edge of a legend swatch, pixels.
const SWATCH_PX: u32 = 12;
/// The panel's background.
const PANEL_BG: [u8; 3] = [250, 250, 250];
/// Text and the scale bar.
const INK: [u8; 3] = [20, 20, 20];

/// How a legend entry shows what it names.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Swatch {
    /// A filled square (a map colour, a shaded region).
    Fill([u8; 3]),
    /// The outline of a square (an outlined region).
    Outline([u8; 3]),
    /// A dot (a position).
    Dot([u8; 3]),
    /// A short line (a path).
    Line([u8; 3]),
    /// No swatch: a heading.
    Heading,
}

/// One row of a legend.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LegendEntry {
    /// What it looks like on the picture.
    pub swatch: Swatch,
    /// What it is.
    pub text: String,
}

impl LegendEntry {
    /// An entry.
    pub fn new(swatch: Swatch, text: impl Into<String>) -> Self {
        Self { swatch, text: text.into() }
    }
}

/// The embedded font.
pub fn font() -> Result<FontRef<'static>, EvalError> {
    FontRef::try_from_slice(dejavu::sans::regular()).map_err(|e| EvalError::Font(e.to_string()))
}

/// Width of `text` in the legend's size, pixels.
pub fn text_width(font: &FontRef<'_>, text: &str) -> u32 {
    text_size(PxScale::from(TEXT_PX), font, text).0
}

/// Draws `text` in the legend's size with its top-left corner at (`x`, `y`).
pub fn draw_text(img: &mut RgbImage, font: &FontRef<'_>, x: i32, y: i32, colour: [u8; 3], text: &str) {
    draw_text_mut(img, Rgb(colour), x, y, PxScale::from(TEXT_PX), font, text);
}

/// Draws a 1 m scale bar with its label, top-left at (`x`, `y`); `px_per_m` pixels per metre.
/// Returns the height used.
pub fn draw_scale_bar(img: &mut RgbImage, font: &FontRef<'_>, x: i32, y: i32, px_per_m: f64) -> u32 {
    let length = px_per_m.round().max(1.0) as i32;
    draw_text(img, font, x, y, INK, "1 m");
    let bar_y = y + ROW_PX as i32;
    draw_filled_rect_mut(img, Rect::at(x, bar_y).of_size(length as u32, 4), Rgb(INK));
    // End ticks, so a bar of a few pixels still reads as a length.
    for tick_x in [x, x + length - 1] {
        draw_line_segment_mut(
            img,
            (tick_x as f32, (bar_y - 3) as f32),
            (tick_x as f32, (bar_y + 6) as f32),
            Rgb(INK),
        );
    }
    ROW_PX + 12
}

/// Draws one swatch in a square of `SWATCH_PX` with its top-left at (`x`, `y`).
fn draw_swatch(img: &mut RgbImage, x: i32, y: i32, swatch: Swatch) {
    let square = Rect::at(x, y).of_size(SWATCH_PX, SWATCH_PX);
    let half = (SWATCH_PX / 2) as i32;
    match swatch {
        Swatch::Fill(c) => {
            draw_filled_rect_mut(img, square, Rgb(c));
            // A grey edge, so white and near-white colours stand out from the panel.
            draw_hollow_rect_mut(img, square, Rgb([150, 150, 150]));
        }
        Swatch::Outline(c) => {
            draw_hollow_rect_mut(img, square, Rgb(c));
            draw_hollow_rect_mut(img, Rect::at(x + 1, y + 1).of_size(SWATCH_PX - 2, SWATCH_PX - 2), Rgb(c));
        }
        Swatch::Dot(c) => draw_filled_circle_mut(img, (x + half, y + half), half - 1, Rgb(c)),
        Swatch::Line(c) => {
            for dy in [-1, 0, 1] {
                let yy = (y + half + dy) as f32;
                draw_line_segment_mut(img, (x as f32, yy), ((x + SWATCH_PX as i32) as f32, yy), Rgb(c));
            }
        }
        Swatch::Heading => {}
    }
}

/// The picture with a panel on its right: a 1 m scale bar (when `px_per_m`, the picture's pixels
/// per metre, is known and positive) and the legend, one entry per row.
pub fn with_panel(
    picture: &RgbImage,
    px_per_m: Option<f64>,
    entries: &[LegendEntry],
) -> Result<RgbImage, EvalError> {
    let font = font()?;
    let px_per_m = px_per_m.filter(|p| p.is_finite() && *p > 0.0);
    let bar = px_per_m.map_or(0, |p| p.round().max(1.0) as u32);
    let widest = entries
        .iter()
        .map(|e| match e.swatch {
            Swatch::Heading => text_width(&font, &e.text),
            _ => SWATCH_PX + 6 + text_width(&font, &e.text),
        })
        .chain([bar, text_width(&font, "1 m")])
        .max()
        .unwrap_or(0);
    let panel_w = (widest + 2 * PAD).max(110);
    let needed = PAD + if bar > 0 { ROW_PX + 12 + PAD } else { 0 } + entries.len() as u32 * ROW_PX + PAD;
    let (w, h) = (picture.width() + 1 + panel_w, picture.height().max(needed));
    let mut out = RgbImage::from_pixel(w, h, Rgb(PANEL_BG));
    imageops::replace(&mut out, picture, 0, 0);
    let sep = picture.width() as f32;
    draw_line_segment_mut(&mut out, (sep, 0.0), (sep, (h - 1) as f32), Rgb([170, 170, 170]));
    let x = (picture.width() + 1 + PAD) as i32;
    let mut y = PAD as i32;
    if let Some(p) = px_per_m {
        y += (draw_scale_bar(&mut out, &font, x, y, p) + PAD) as i32;
    }
    for entry in entries {
        let text_x = match entry.swatch {
            Swatch::Heading => x,
            swatch => {
                draw_swatch(&mut out, x, y + 2, swatch);
                x + (SWATCH_PX + 6) as i32
            }
        };
        draw_text(&mut out, &font, text_x, y, INK, &entry.text);
        y += ROW_PX as i32;
    }
    Ok(out)
}

/// The legend of a semantic picture coloured by [`vln_mapper::label_colour`] (label `i` of
/// `names` has colour `label_colour(i)`): the labels whose colour occurs on the picture, in list
/// order, then "unobserved" when unobserved cells do.
pub fn semantic_legend(colours: impl IntoIterator<Item = [u8; 3]>, names: &[String]) -> Vec<LegendEntry> {
    let present: HashSet<[u8; 3]> = colours.into_iter().collect();
    let mut entries: Vec<LegendEntry> = names
        .iter()
        .enumerate()
        .filter_map(|(i, name)| {
            let colour = label_colour(u16::try_from(i).ok()?);
            present.contains(&colour).then(|| LegendEntry::new(Swatch::Fill(colour), name.clone()))
        })
        .collect();
    if present.contains(&UNOBSERVED_COLOUR) {
        entries.push(LegendEntry::new(Swatch::Fill(UNOBSERVED_COLOUR), "unobserved"));
    }
    entries
}

/// The legend of an occupancy picture drawn free white, obstacle black, unknown grey.
pub fn occupancy_legend() -> Vec<LegendEntry> {
    vec![
        LegendEntry::new(Swatch::Fill([255, 255, 255]), "free"),
        LegendEntry::new(Swatch::Fill([0, 0, 0]), "obstacle"),
        LegendEntry::new(Swatch::Fill([128, 128, 128]), "unknown"),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_panel_keeps_the_picture_and_lists_only_labels_present() {
        let names: Vec<String> = ["wall", "floor", "chair"].map(String::from).to_vec();
        let mut picture = RgbImage::from_pixel(40, 30, Rgb(UNOBSERVED_COLOUR));
        picture.put_pixel(3, 4, Rgb(label_colour(2)));
        let legend = semantic_legend(picture.pixels().map(|p| p.0), &names);
        let texts: Vec<&str> = legend.iter().map(|e| e.text.as_str()).collect();
        assert_eq!(texts, ["chair", "unobserved"]);
        let out = with_panel(&picture, Some(20.0), &legend).unwrap();
        assert!(out.width() > 40 + 100 && out.height() >= 30);
        assert_eq!(out.get_pixel(3, 4).0, label_colour(2), "the picture's pixels stay where they were");
        // the panel has ink on it: text and the bar
        let ink = (41..out.width()).flat_map(|x| (0..out.height()).map(move |y| (x, y)));
        assert!(ink.filter(|&(x, y)| out.get_pixel(x, y).0 == INK).count() > 20);
    }
}
