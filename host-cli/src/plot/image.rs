//! An RGB raster with clipped drawing primitives and PNG input / output.

use super::font::{glyph, ADVANCE, GLYPH_W};
use super::PlotError;
use std::path::Path;

/// An 8-bit RGB colour.
pub type Rgb = [u8; 3];

/// Largest accepted image side in pixels.
pub const MAX_SIDE: u32 = 16_384;

/// Named colours used by the plots.
pub mod colors {
    use super::Rgb;
    /// White.
    pub const WHITE: Rgb = [255, 255, 255];
    /// Black.
    pub const BLACK: Rgb = [0, 0, 0];
    /// Light grey (grid lines).
    pub const LIGHT_GREY: Rgb = [225, 225, 225];
    /// Mid grey.
    pub const GREY: Rgb = [140, 140, 140];
    /// Green (ground truth).
    pub const GREEN: Rgb = [30, 160, 60];
    /// Red (prediction).
    pub const RED: Rgb = [215, 40, 40];
    /// Blue.
    pub const BLUE: Rgb = [40, 90, 210];
    /// A palette of distinguishable series colours.
    pub const PALETTE: [Rgb; 8] = [
        [31, 119, 180],
        [255, 127, 14],
        [44, 160, 44],
        [214, 39, 40],
        [148, 103, 189],
        [140, 86, 75],
        [227, 119, 194],
        [23, 190, 207],
    ];
}

/// A row-major RGB image; drawing outside it is clipped, never an error.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Image {
    width: u32,
    height: u32,
    pixels: Vec<Rgb>,
}

impl Image {
    /// A `width x height` image filled with `background`. Errors when a side is 0 or above
    /// [`MAX_SIDE`].
    pub fn new(width: u32, height: u32, background: Rgb) -> Result<Self, PlotError> {
        if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
            return Err(PlotError::BadSize { width, height });
        }
        Ok(Self {
            width,
            height,
            pixels: vec![background; width as usize * height as usize],
        })
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The pixels, row-major from the top-left.
    pub fn pixels(&self) -> &[Rgb] {
        &self.pixels
    }

    /// Mutable pixel rows (for filling an image in parallel).
    pub fn rows_mut(&mut self) -> std::slice::ChunksMut<'_, Rgb> {
        self.pixels.chunks_mut(self.width as usize)
    }

    /// The pixel at (x, y), `None` outside.
    pub fn get(&self, x: i64, y: i64) -> Option<Rgb> {
        self.offset(x, y).map(|i| self.pixels[i])
    }

    fn offset(&self, x: i64, y: i64) -> Option<usize> {
        if x >= 0 && y >= 0 && x < i64::from(self.width) && y < i64::from(self.height) {
            Some(y as usize * self.width as usize + x as usize)
        } else {
            None
        }
    }

    /// Sets one pixel (ignored outside the image).
    pub fn put(&mut self, x: i64, y: i64, c: Rgb) {
        if let Some(i) = self.offset(x, y) {
            self.pixels[i] = c;
        }
    }

    /// Fills the rectangle with corners (x0, y0) and (x1, y1), inclusive.
    pub fn fill_rect(&mut self, x0: i64, y0: i64, x1: i64, y1: i64, c: Rgb) {
        let (xa, xb) = (x0.min(x1).max(0), x0.max(x1).min(i64::from(self.width) - 1));
        let (ya, yb) = (
            y0.min(y1).max(0),
            y0.max(y1).min(i64::from(self.height) - 1),
        );
        for y in ya..=yb {
            for x in xa..=xb {
                self.put(x, y, c);
            }
        }
    }

    /// Outlines the rectangle with corners (x0, y0) and (x1, y1).
    pub fn rect(&mut self, x0: i64, y0: i64, x1: i64, y1: i64, c: Rgb) {
        self.fill_rect(x0, y0, x1, y0, c);
        self.fill_rect(x0, y1, x1, y1, c);
        self.fill_rect(x0, y0, x0, y1, c);
        self.fill_rect(x1, y0, x1, y1, c);
    }

    /// A one-pixel line (Bresenham) between two points in pixel coordinates. Non-finite or
    /// absurdly far endpoints draw nothing.
    pub fn line(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, c: Rgb) {
        self.line_width(x0, y0, x1, y1, 1, c);
    }

    /// A line `width` pixels thick (a square brush along the Bresenham path).
    pub fn line_width(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, width: u32, c: Rgb) {
        let limit = 4.0 * f64::from(MAX_SIDE);
        if ![x0, y0, x1, y1]
            .iter()
            .all(|v| v.is_finite() && v.abs() < limit)
        {
            return;
        }
        let (mut x, mut y) = (x0.round() as i64, y0.round() as i64);
        let (xe, ye) = (x1.round() as i64, y1.round() as i64);
        let (dx, dy) = ((xe - x).abs(), -(ye - y).abs());
        let (sx, sy) = (if x < xe { 1 } else { -1 }, if y < ye { 1 } else { -1 });
        let mut err = dx + dy;
        let w = i64::from(width.max(1));
        let (lo, hi) = (-(w - 1) / 2, w / 2);
        loop {
            if w == 1 {
                self.put(x, y, c);
            } else {
                self.fill_rect(x + lo, y + lo, x + hi, y + hi, c);
            }
            if x == xe && y == ye {
                break;
            }
            let e2 = 2 * err;
            if e2 >= dy {
                err += dy;
                x += sx;
            }
            if e2 <= dx {
                err += dx;
                y += sy;
            }
        }
    }

    /// A filled disc of radius `r` pixels centred at (cx, cy).
    pub fn fill_circle(&mut self, cx: f64, cy: f64, r: f64, c: Rgb) {
        if !(cx.is_finite() && cy.is_finite() && r.is_finite() && r >= 0.0) {
            return;
        }
        let r = r.min(f64::from(MAX_SIDE));
        let (x0, x1) = ((cx - r).floor() as i64, (cx + r).ceil() as i64);
        let (y0, y1) = ((cy - r).floor() as i64, (cy + r).ceil() as i64);
        for y in y0.max(0)..=y1.min(i64::from(self.height) - 1) {
            for x in x0.max(0)..=x1.min(i64::from(self.width) - 1) {
                let (dx, dy) = (x as f64 - cx, y as f64 - cy);
                if dx * dx + dy * dy <= r * r + 0.25 {
                    self.put(x, y, c);
                }
            }
        }
    }

    /// Draws `s` with its top-left corner at (x, y), each font pixel a `scale x scale` block.
    pub fn text(&mut self, x: i64, y: i64, s: &str, scale: u32, c: Rgb) {
        let k = i64::from(scale.max(1));
        for (n, ch) in s.chars().enumerate() {
            let gx = x + n as i64 * i64::from(ADVANCE) * k;
            for (row, bits) in glyph(ch).iter().enumerate() {
                for col in 0..GLYPH_W {
                    if bits & (1 << (GLYPH_W - 1 - col)) != 0 {
                        let px = gx + i64::from(col) * k;
                        let py = y + row as i64 * k;
                        self.fill_rect(px, py, px + k - 1, py + k - 1, c);
                    }
                }
            }
        }
    }

    /// Draws `s` rotated a quarter turn counter-clockwise (reading bottom to top), its
    /// baseline's start at the bottom-left corner (x, y).
    pub fn text_vertical(&mut self, x: i64, y: i64, s: &str, scale: u32, c: Rgb) {
        let k = i64::from(scale.max(1));
        for (n, ch) in s.chars().enumerate() {
            let gy = y - n as i64 * i64::from(ADVANCE) * k;
            for (row, bits) in glyph(ch).iter().enumerate() {
                for col in 0..GLYPH_W {
                    if bits & (1 << (GLYPH_W - 1 - col)) != 0 {
                        // Font (col, row) -> image (row, -col).
                        let px = x + row as i64 * k;
                        let py = gy - i64::from(col) * k;
                        self.fill_rect(px, py - k + 1, px + k - 1, py, c);
                    }
                }
            }
        }
    }

    /// Copies `src` with its top-left corner at (x, y), clipped.
    pub fn blit(&mut self, src: &Image, x: i64, y: i64) {
        for sy in 0..i64::from(src.height) {
            for sx in 0..i64::from(src.width) {
                if let Some(c) = src.get(sx, sy) {
                    self.put(x + sx, y + sy, c);
                }
            }
        }
    }

    /// Number of pixels that differ from `c`.
    pub fn count_not(&self, c: Rgb) -> usize {
        self.pixels.iter().filter(|p| **p != c).count()
    }

    /// The image as PNG bytes (8-bit RGB).
    pub fn encode_png(&self) -> Result<Vec<u8>, PlotError> {
        let mut out = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut out, self.width, self.height);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            let mut w = enc.write_header()?;
            let data: Vec<u8> = self.pixels.iter().flatten().copied().collect();
            w.write_image_data(&data)?;
        }
        Ok(out)
    }

    /// Writes the image as a PNG file.
    pub fn write_png(&self, path: impl AsRef<Path>) -> Result<(), PlotError> {
        std::fs::write(path, self.encode_png()?)?;
        Ok(())
    }

    /// Reads an 8-bit PNG file (RGB, RGBA with alpha dropped, grey or grey-alpha).
    pub fn read_png(path: impl AsRef<Path>) -> Result<Self, PlotError> {
        let file = std::fs::File::open(path)?;
        let dec = png::Decoder::new(std::io::BufReader::new(file));
        let mut reader = dec
            .read_info()
            .map_err(|e| PlotError::Decode(e.to_string()))?;
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader
            .next_frame(&mut buf)
            .map_err(|e| PlotError::Decode(e.to_string()))?;
        if info.bit_depth != png::BitDepth::Eight {
            return Err(PlotError::Decode(format!(
                "bit depth {:?}, expected 8",
                info.bit_depth
            )));
        }
        let mut img = Self::new(info.width, info.height, colors::BLACK)?;
        let data = &buf[..info.buffer_size()];
        let stride = match info.color_type {
            png::ColorType::Rgb => 3,
            png::ColorType::Rgba => 4,
            png::ColorType::Grayscale => 1,
            png::ColorType::GrayscaleAlpha => 2,
            png::ColorType::Indexed => {
                return Err(PlotError::Decode("indexed colour is not supported".into()))
            }
        };
        for (p, px) in img.pixels.iter_mut().zip(data.chunks_exact(stride)) {
            *p = if stride >= 3 {
                [px[0], px[1], px[2]]
            } else {
                [px[0]; 3]
            };
        }
        Ok(img)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn primitives_draw_and_clip() {
        let mut img = Image::new(40, 30, colors::WHITE).unwrap();
        img.line(-10.0, 5.0, 100.0, 5.0, colors::BLACK);
        assert_eq!(img.count_not(colors::WHITE), 40);
        assert_eq!(img.get(0, 5), Some(colors::BLACK));
        img.fill_circle(20.0, 20.0, 3.0, colors::RED);
        assert_eq!(img.get(20, 20), Some(colors::RED));
        assert_eq!(img.get(20, 23), Some(colors::RED));
        assert_eq!(img.get(24, 24), Some(colors::WHITE));
        img.rect(1, 10, 8, 15, colors::BLUE);
        assert_eq!(img.get(1, 12), Some(colors::BLUE));
        assert_eq!(img.get(4, 12), Some(colors::WHITE));
        img.line(f64::NAN, 0.0, 1.0, 1.0, colors::GREEN);
        assert_eq!(img.get(-1, 0), None);
        assert!(Image::new(0, 5, colors::WHITE).is_err());
        assert!(Image::new(5, MAX_SIDE + 1, colors::WHITE).is_err());
    }

    #[test]
    fn text_uses_the_font() {
        let mut img = Image::new(20, 10, colors::WHITE).unwrap();
        img.text(0, 0, "1", 1, colors::BLACK);
        // "1": rows 04 0C 04 04 04 04 0E -> 7 + 1 + 2 = 10 set pixels.
        assert_eq!(img.count_not(colors::WHITE), 10);
        assert_eq!(img.get(2, 0), Some(colors::BLACK));
        assert_eq!(img.get(1, 1), Some(colors::BLACK));
        let mut v = Image::new(10, 20, colors::WHITE).unwrap();
        v.text_vertical(0, 19, "1", 1, colors::BLACK);
        assert_eq!(v.count_not(colors::WHITE), 10);
        let mut big = Image::new(20, 20, colors::WHITE).unwrap();
        big.text(0, 0, "1", 2, colors::BLACK);
        assert_eq!(big.count_not(colors::WHITE), 40);
    }

    #[test]
    fn png_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.png");
        let mut img = Image::new(33, 17, [10, 20, 30]).unwrap();
        img.put(3, 4, [200, 100, 50]);
        img.write_png(&path).unwrap();
        // Decode with the png crate directly.
        let dec = png::Decoder::new(std::fs::File::open(&path).unwrap());
        let mut r = dec.read_info().unwrap();
        let mut buf = vec![0; r.output_buffer_size()];
        let info = r.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (33, 17));
        assert_eq!(info.color_type, png::ColorType::Rgb);
        let i = (4 * 33 + 3) * 3;
        assert_eq!(&buf[i..i + 3], &[200, 100, 50]);
        assert_eq!(Image::read_png(&path).unwrap(), img);
        std::fs::write(&path, b"not a png").unwrap();
        assert!(matches!(Image::read_png(&path), Err(PlotError::Decode(_))));
    }
}
