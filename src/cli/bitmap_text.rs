//! A plotters bitmap backend that draws text itself, with the 8x8 bitmap font of [`super::figure`]
//! (8 px glyphs below 14 pt, 16 px from 14 pt on), so that `bench --plot FILE.png` needs no font
//! rasteriser or system fonts. Everything but text goes to plotters' own `BitMapBackend`.

use super::figure::text_pixels;
use plotters::prelude::BitMapBackend;
use plotters_backend::text_anchor::{HPos, VPos};
use plotters_backend::{BackendColor, BackendCoord, BackendStyle, BackendTextStyle, DrawingBackend, DrawingErrorKind};

/// [`BitMapBackend`] with text from the bitmap font.
pub struct BitmapText<'a>(pub BitMapBackend<'a>);

type Result<T, E> = std::result::Result<T, DrawingErrorKind<E>>;

fn scale(style: &impl BackendTextStyle) -> i32 {
    if style.size() < 14.0 {
        1
    } else {
        2
    }
}

impl<'a> DrawingBackend for BitmapText<'a> {
    type ErrorType = <BitMapBackend<'a> as DrawingBackend>::ErrorType;

    fn get_size(&self) -> (u32, u32) {
        self.0.get_size()
    }

    fn ensure_prepared(&mut self) -> Result<(), Self::ErrorType> {
        self.0.ensure_prepared()
    }

    fn present(&mut self) -> Result<(), Self::ErrorType> {
        self.0.present()
    }

    fn draw_pixel(&mut self, p: BackendCoord, c: BackendColor) -> Result<(), Self::ErrorType> {
        self.0.draw_pixel(p, c)
    }

    fn draw_line<S: BackendStyle>(&mut self, a: BackendCoord, b: BackendCoord, s: &S) -> Result<(), Self::ErrorType> {
        self.0.draw_line(a, b, s)
    }

    fn draw_rect<S: BackendStyle>(
        &mut self,
        a: BackendCoord,
        b: BackendCoord,
        s: &S,
        fill: bool,
    ) -> Result<(), Self::ErrorType> {
        self.0.draw_rect(a, b, s, fill)
    }

    fn draw_circle<S: BackendStyle>(
        &mut self,
        c: BackendCoord,
        r: u32,
        s: &S,
        fill: bool,
    ) -> Result<(), Self::ErrorType> {
        self.0.draw_circle(c, r, s, fill)
    }

    fn fill_polygon<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        v: I,
        s: &S,
    ) -> Result<(), Self::ErrorType> {
        self.0.fill_polygon(v, s)
    }

    fn estimate_text_size<T: BackendTextStyle>(&self, text: &str, style: &T) -> Result<(u32, u32), Self::ErrorType> {
        let s = scale(style) as u32;
        Ok((8 * s * text.chars().count() as u32, 8 * s))
    }

    fn draw_text<T: BackendTextStyle>(
        &mut self,
        text: &str,
        style: &T,
        pos: BackendCoord,
    ) -> Result<(), Self::ErrorType> {
        let colour = style.color();
        if colour.alpha == 0.0 {
            return Ok(());
        }
        let s = scale(style);
        let (width, height) = (8 * s * text.chars().count() as i32, 8 * s);
        let anchor = style.anchor();
        let dx = match anchor.h_pos {
            HPos::Left => 0,
            HPos::Right => -width,
            HPos::Center => -width / 2,
        };
        let dy = match anchor.v_pos {
            VPos::Top => 0,
            VPos::Center => -height / 2,
            VPos::Bottom => -height,
        };
        let turn = style.transform();
        let (w, h) = self.get_size();
        for (x, y) in text_pixels(text, s as usize) {
            let (x, y) = turn.transform(x as i32 + dx, y as i32 + dy);
            let (x, y) = (pos.0 + x, pos.1 + y);
            if x >= 0 && y >= 0 && x < w as i32 && y < h as i32 {
                self.0.draw_pixel((x, y), colour)?;
            }
        }
        Ok(())
    }
}
