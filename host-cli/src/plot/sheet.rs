//! A labelled grid of pictures (shapes next to their reconstructions).

use super::font::{text_width, GLYPH_H};
use super::image::{colors, Image};
use super::PlotError;
use std::path::Path;

const PAD: u32 = 8;
const LABEL_H: u32 = GLYPH_H * 2 + 8;

/// Tiles `images` row by row, `cols` per row, each under its label (cells sized to the
/// largest image). Errors when there is no image or `cols` is 0.
pub fn contact_sheet_image(images: &[(&str, Image)], cols: usize) -> Result<Image, PlotError> {
    if images.is_empty() {
        return Err(PlotError::Empty("no images for the contact sheet"));
    }
    if cols == 0 {
        return Err(PlotError::BadParameter("contact-sheet columns", 0.0));
    }
    let cols = cols.min(images.len());
    let rows = images.len().div_ceil(cols);
    let cw = images.iter().map(|(_, i)| i.width()).max().unwrap_or(1);
    let ch = images.iter().map(|(_, i)| i.height()).max().unwrap_or(1);
    let (tw, th) = (cw + PAD, ch + LABEL_H + PAD);
    let width = u64::from(tw) * cols as u64 + u64::from(PAD);
    let height = u64::from(th) * rows as u64 + u64::from(PAD);
    let too_big = PlotError::BadSize {
        width: width.min(u64::from(u32::MAX)) as u32,
        height: height.min(u64::from(u32::MAX)) as u32,
    };
    let (Ok(width), Ok(height)) = (u32::try_from(width), u32::try_from(height)) else {
        return Err(too_big);
    };
    let mut sheet = Image::new(width, height, colors::WHITE)?;
    for (n, (label, img)) in images.iter().enumerate() {
        let x = i64::from(PAD) + (n % cols) as i64 * i64::from(tw);
        let y = i64::from(PAD) + (n / cols) as i64 * i64::from(th);
        let lw = i64::from(text_width(label, 2));
        sheet.text(x + (i64::from(cw) - lw) / 2, y + 2, label, 2, colors::BLACK);
        let (ox, oy) = (
            x + i64::from(cw - img.width()) / 2,
            y + i64::from(LABEL_H) + i64::from(ch - img.height()) / 2,
        );
        sheet.blit(img, ox, oy);
        sheet.rect(
            ox - 1,
            oy - 1,
            ox + i64::from(img.width()),
            oy + i64::from(img.height()),
            colors::LIGHT_GREY,
        );
    }
    Ok(sheet)
}

/// Builds [`contact_sheet_image`] and writes it as a PNG.
pub fn contact_sheet(
    images: &[(&str, Image)],
    cols: usize,
    path: impl AsRef<Path>,
) -> Result<(), PlotError> {
    contact_sheet_image(images, cols)?.write_png(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiles_and_labels() {
        let red = Image::new(30, 20, colors::RED).unwrap();
        let blue = Image::new(20, 20, colors::BLUE).unwrap();
        let imgs = [("A", red.clone()), ("B", blue.clone()), ("C", red)];
        let sheet = contact_sheet_image(&imgs, 2).unwrap();
        assert_eq!(sheet.width(), 2 * (30 + PAD) + PAD);
        assert_eq!(sheet.height(), 2 * (20 + LABEL_H + PAD) + PAD);
        let count = |c| sheet.pixels().iter().filter(|p| **p == c).count();
        assert_eq!(count(colors::RED), 2 * 600);
        assert_eq!(count(colors::BLUE), 400);
        assert!(count(colors::BLACK) > 20);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sheet.png");
        contact_sheet(&imgs, 3, &path).unwrap();
        let back = Image::read_png(&path).unwrap();
        assert_eq!(back.width(), 3 * (30 + PAD) + PAD);
        assert!(contact_sheet_image(&[], 2).is_err());
        assert!(contact_sheet_image(&imgs, 0).is_err());
    }
}
