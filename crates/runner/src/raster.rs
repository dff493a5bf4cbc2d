//! An RGB canvas with lines, discs, rectangles and text, for the PNG figures and snapshots.
//!
//! Text is set in DejaVu Sans (embedded: `assets/DejaVuSans.ttf`, Bitstream Vera licence in
//! `assets/DejaVuSans-LICENSE.txt`) and rasterised with `ab_glyph`, so a figure carries its own
//! labels on any machine, with no system font or fontconfig.

use ab_glyph::{Font, FontRef, PxScale, ScaleFont, point};

const FONT_BYTES: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

fn font() -> &'static FontRef<'static> {
    static FONT: std::sync::OnceLock<FontRef<'static>> = std::sync::OnceLock::new();
    FONT.get_or_init(|| FontRef::try_from_slice(FONT_BYTES).expect("the embedded font parses"))
}

/// Where a text's anchor point sits along it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Anchor {
    /// The text starts at the point.
    Start,
    /// The text is centred on the point.
    Middle,
    /// The text ends at the point.
    End,
}

/// An RGB image, row by row from the top, 3 bytes a pixel.
#[derive(Debug, Clone)]
pub struct Canvas {
    /// Width (px).
    pub width: usize,
    /// Height (px).
    pub height: usize,
    /// The pixels.
    pub rgb: Vec<u8>,
}

impl Canvas {
    /// A white canvas.
    pub fn new(width: usize, height: usize) -> Self {
        Self {
            width,
            height,
            rgb: vec![255; width * height * 3],
        }
    }

    /// A canvas holding `rgb` (`width` × `height` pixels).
    pub fn from_rgb(width: usize, height: usize, rgb: Vec<u8>) -> Self {
        assert_eq!(rgb.len(), width * height * 3, "pixels of {width}×{height}");
        Self { width, height, rgb }
    }

    /// Blends `colour` into the pixel (x, y) with weight `alpha` in [0, 1]; outside: nothing.
    pub fn blend(&mut self, x: i64, y: i64, colour: [u8; 3], alpha: f32) {
        if x < 0 || y < 0 || x as usize >= self.width || y as usize >= self.height {
            return;
        }
        let a = alpha.clamp(0.0, 1.0);
        let o = (y as usize * self.width + x as usize) * 3;
        for (k, &c) in colour.iter().enumerate() {
            let old = f32::from(self.rgb[o + k]);
            self.rgb[o + k] = (old + (f32::from(c) - old) * a).round() as u8;
        }
    }

    /// Sets the pixel (x, y).
    pub fn put(&mut self, x: i64, y: i64, colour: [u8; 3]) {
        self.blend(x, y, colour, 1.0);
    }

    /// Fills the rectangle [x0, x1) × [y0, y1) (px).
    pub fn fill_rect(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, colour: [u8; 3]) {
        for y in y0.round() as i64..y1.round() as i64 {
            for x in x0.round() as i64..x1.round() as i64 {
                self.put(x, y, colour);
            }
        }
    }

    /// A one-pixel line from (x0, y0) to (x1, y1).
    pub fn line(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, colour: [u8; 3]) {
        let n = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as usize).max(1);
        for k in 0..=n {
            let t = k as f64 / n as f64;
            self.put(
                (x0 + t * (x1 - x0)).round() as i64,
                (y0 + t * (y1 - y0)).round() as i64,
                colour,
            );
        }
    }

    /// A filled disc of `radius` (px) centred on (x, y).
    pub fn disc(&mut self, x: f64, y: f64, radius: f64, colour: [u8; 3]) {
        let r = radius.ceil() as i64;
        let (cx, cy) = (x.round() as i64, y.round() as i64);
        for dy in -r..=r {
            for dx in -r..=r {
                if ((dx * dx + dy * dy) as f64) <= radius * radius {
                    self.put(cx + dx, cy + dy, colour);
                }
            }
        }
    }

    /// The width (px) `text` takes at `size` px.
    pub fn text_width(text: &str, size: f32) -> f64 {
        let scaled = font().as_scaled(PxScale::from(size));
        let mut width = 0.0;
        let mut last = None;
        for c in text.chars() {
            let id = scaled.glyph_id(c);
            if let Some(prev) = last {
                width += scaled.kern(prev, id);
            }
            width += scaled.h_advance(id);
            last = Some(id);
        }
        f64::from(width)
    }

    /// Writes `text` at `size` px with its baseline at `y` and `anchor` at `x`.
    pub fn text(&mut self, x: f64, y: f64, text: &str, size: f32, colour: [u8; 3], anchor: Anchor) {
        self.glyphs(x, y, text, size, colour, anchor, false);
    }

    /// Writes `text` upwards (turned 90° anticlockwise, as a y-axis title), its baseline at `x`
    /// and `anchor` at `y`.
    pub fn text_up(
        &mut self,
        x: f64,
        y: f64,
        text: &str,
        size: f32,
        colour: [u8; 3],
        anchor: Anchor,
    ) {
        self.glyphs(x, y, text, size, colour, anchor, true);
    }

    #[allow(clippy::too_many_arguments)]
    fn glyphs(
        &mut self,
        x: f64,
        y: f64,
        text: &str,
        size: f32,
        colour: [u8; 3],
        anchor: Anchor,
        up: bool,
    ) {
        let f = font();
        let scale = PxScale::from(size);
        let scaled = f.as_scaled(scale);
        let width = Self::text_width(text, size) as f32;
        let start = match anchor {
            Anchor::Start => 0.0,
            Anchor::Middle => -width / 2.0,
            Anchor::End => -width,
        };
        // Laid out along a horizontal line through the origin, then placed (and turned).
        let mut caret = start;
        let mut last = None;
        for c in text.chars() {
            let id = scaled.glyph_id(c);
            if let Some(prev) = last {
                caret += scaled.kern(prev, id);
            }
            let glyph = id.with_scale_and_position(scale, point(caret, 0.0));
            caret += scaled.h_advance(id);
            last = Some(id);
            let Some(outline) = f.outline_glyph(glyph) else {
                continue;
            };
            let bounds = outline.px_bounds();
            outline.draw(|gx, gy, coverage| {
                let (u, v) = (
                    f64::from(bounds.min.x) + f64::from(gx),
                    f64::from(bounds.min.y) + f64::from(gy),
                );
                let (px, py) = if up { (x + v, y - u) } else { (x + u, y + v) };
                self.blend(px.round() as i64, py.round() as i64, colour, coverage);
            });
        }
    }

    /// The canvas as a PNG file.
    pub fn png(&self) -> Vec<u8> {
        crate::artifacts::png(self.width, self.height, &self.rgb)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Ink (non-white pixels) in the columns [x0, x1) and rows [y0, y1).
    fn ink(c: &Canvas, x0: usize, x1: usize, y0: usize, y1: usize) -> usize {
        (y0..y1)
            .flat_map(|y| (x0..x1).map(move |x| (x, y)))
            .filter(|&(x, y)| c.rgb[(y * c.width + x) * 3] < 128)
            .count()
    }

    #[test]
    fn text_is_drawn_where_its_anchor_says() {
        let mut c = Canvas::new(200, 60);
        let w = Canvas::text_width("Q/(H·L)", 16.0);
        assert!((40.0..80.0).contains(&w), "width {w}");
        c.text(100.0, 30.0, "Q/(H·L)", 16.0, [0, 0, 0], Anchor::Middle);
        let half = (w / 2.0).ceil() as usize;
        assert!(
            ink(&c, 100 - half, 100 + half + 1, 14, 36) > 40,
            "ink on the label"
        );
        assert_eq!(ink(&c, 0, 100 - half - 2, 0, 60), 0, "nothing left of it");
        assert_eq!(
            ink(&c, 100 + half + 2, 200, 0, 60),
            0,
            "nothing right of it"
        );
        assert_eq!(ink(&c, 0, 200, 36, 60), 0, "nothing below the descenders");
    }

    #[test]
    fn upward_text_runs_up_from_its_start() {
        let mut c = Canvas::new(40, 200);
        c.text_up(30.0, 150.0, "tan theta", 14.0, [0, 0, 0], Anchor::Start);
        let w = Canvas::text_width("tan theta", 14.0).ceil() as usize;
        assert!(ink(&c, 10, 32, 150 - w, 151) > 30);
        assert_eq!(ink(&c, 0, 40, 152, 200), 0, "nothing below its start");
        assert_eq!(ink(&c, 0, 40, 0, 150 - w - 2), 0, "nothing above its end");
    }
}
