//! The drawing backend of every figure: plotters' bitmap backend, with text
//! drawn here. plotters 0.3.7's ab_glyph renderer places each glyph at the
//! pen position without its left-side bearing and puts the baseline half a
//! font size below the anchor, so words come out unevenly spaced
//! ("Tr ajectories") and titles touch the top edge. This backend lays the
//! glyphs out properly: bearings, kerning, a baseline inside the box that
//! plotters' own size estimate reserves (so legends and label areas, which
//! plotters sizes with that estimate, still fit).

use std::sync::OnceLock;

use ab_glyph::{Font, FontRef, PxScale, ScaleFont, point};
use plotters::backend::{BitMapBackend, DrawingBackend};
use plotters_backend::text_anchor::{HPos, VPos};
use plotters_backend::{
    BackendColor, BackendCoord, BackendStyle, BackendTextStyle, DrawingErrorKind,
};

/// DejaVu Sans, embedded so that figures look the same on every machine and
/// no system font lookup (fontconfig, font-kit) is needed. License:
/// `orchestrator/plot/assets/DejaVuSans-LICENSE.txt`.
pub(super) static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

type Error = <BitMapBackend<'static> as DrawingBackend>::ErrorType;

fn font() -> &'static FontRef<'static> {
    static F: OnceLock<FontRef<'static>> = OnceLock::new();
    F.get_or_init(|| FontRef::try_from_slice(FONT).expect("the embedded DejaVu Sans is valid"))
}

/// Width of `text` at `size` px as plotters estimates it (advances plus
/// kerning) and the height it reserves for a line (size / 1.24).
pub(super) fn layout(text: &str, size: f32) -> (f32, f32) {
    let f = font().as_scaled(PxScale::from(size));
    let mut w = 0.0;
    let mut prev = None;
    for c in text.chars() {
        let id = f.glyph_id(c);
        if let Some(p) = prev {
            w += f.kern(p, id);
        }
        w += f.h_advance(id);
        prev = Some(id);
    }
    (w, size / 1.24)
}

pub struct Canvas<'a> {
    inner: BitMapBackend<'a>,
}

impl<'a> Canvas<'a> {
    pub fn new(inner: BitMapBackend<'a>) -> Self {
        Canvas { inner }
    }
}

impl DrawingBackend for Canvas<'_> {
    type ErrorType = Error;

    fn get_size(&self) -> (u32, u32) {
        self.inner.get_size()
    }
    fn ensure_prepared(&mut self) -> Result<(), DrawingErrorKind<Error>> {
        self.inner.ensure_prepared()
    }
    fn present(&mut self) -> Result<(), DrawingErrorKind<Error>> {
        self.inner.present()
    }
    fn draw_pixel(
        &mut self,
        p: BackendCoord,
        c: BackendColor,
    ) -> Result<(), DrawingErrorKind<Error>> {
        self.inner.draw_pixel(p, c)
    }
    fn draw_line<S: BackendStyle>(
        &mut self,
        from: BackendCoord,
        to: BackendCoord,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Error>> {
        self.inner.draw_line(from, to, style)
    }
    fn draw_rect<S: BackendStyle>(
        &mut self,
        a: BackendCoord,
        b: BackendCoord,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<Error>> {
        self.inner.draw_rect(a, b, style, fill)
    }
    fn blit_bitmap(
        &mut self,
        pos: BackendCoord,
        dim: (u32, u32),
        src: &[u8],
    ) -> Result<(), DrawingErrorKind<Error>> {
        self.inner.blit_bitmap(pos, dim, src)
    }

    fn draw_text<S: BackendTextStyle>(
        &mut self,
        text: &str,
        style: &S,
        pos: BackendCoord,
    ) -> Result<(), DrawingErrorKind<Error>> {
        let color = style.color();
        if color.alpha == 0.0 || text.is_empty() {
            return Ok(());
        }
        let size = style.size() as f32;
        let (w, h) = layout(text, size);
        let dx = match style.anchor().h_pos {
            HPos::Left => 0.0,
            HPos::Center => -w / 2.0,
            HPos::Right => -w,
        };
        let dy = match style.anchor().v_pos {
            VPos::Top => 0.0,
            VPos::Center => -h / 2.0,
            VPos::Bottom => -h,
        };
        // DejaVu's capitals and digits then fill the reserved box from its
        // top; descenders hang just below it.
        let baseline = 0.64 * size;
        let f = font().as_scaled(PxScale::from(size));
        let trans = style.transform();
        let (cw, ch) = self.get_size();
        let mut caret = 0.0f32;
        let mut prev = None;
        let mut pixels = Vec::new();
        for c in text.chars() {
            let id = f.glyph_id(c);
            if let Some(p) = prev {
                caret += f.kern(p, id);
            }
            prev = Some(id);
            let glyph =
                id.with_scale_and_position(PxScale::from(size), point(caret + dx, baseline + dy));
            caret += f.h_advance(id);
            let Some(outline) = font().outline_glyph(glyph) else {
                continue; // a space
            };
            let b = outline.px_bounds();
            outline.draw(|x, y, cov| {
                pixels.push((b.min.x as i32 + x as i32, b.min.y as i32 + y as i32, cov));
            });
        }
        for (x, y, cov) in pixels {
            if cov <= 0.0 {
                continue;
            }
            let (x, y) = trans.transform(x, y);
            let (x, y) = (pos.0 + x, pos.1 + y);
            if x >= 0 && y >= 0 && (x as u32) < cw && (y as u32) < ch {
                self.inner
                    .draw_pixel((x, y), color.mix(f64::from(cov.min(1.0))))?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_grows_with_text_and_size() {
        let (a, h) = layout("UAV 0", 18.0);
        let (b, _) = layout("UAV 0 and more", 18.0);
        let (c, _) = layout("UAV 0", 36.0);
        assert!(a > 0.0 && b > a && (c - 2.0 * a).abs() < 1.0);
        assert!((h - 18.0 / 1.24).abs() < 1e-6);
    }
}
