//! Bird's-eye view of a scan with oriented boxes.

use super::font::text_width;
use super::image::{colors, Image, Rgb};
use super::PlotError;
use sdftrack_core::geometry::BoundingBox;
use std::path::Path;

/// Default BEV image side in pixels.
pub const BEV_SIZE: u32 = 800;

/// The four BEV corners of `b`, counter-clockwise from front-left.
fn corners(b: &BoundingBox) -> [[f64; 2]; 4] {
    let yaw = f64::from(b.pose.yaw);
    let (s, c) = (yaw.sin(), yaw.cos());
    let (hl, hw) = (0.5 * f64::from(b.l), 0.5 * f64::from(b.w));
    let (x, y) = (f64::from(b.pose.x), f64::from(b.pose.y));
    [(hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw)]
        .map(|(u, v)| [x + c * u - s * v, y + s * u + c * v])
}

/// Draws the scan from above (world +x right, +y up) framed on the boxes: their BEV extent
/// plus a margin of half that extent (at least 4 m) on each side, square pixels. Points are
/// shaded by height; each box is outlined in its colour with a heading tick to its front.
/// With no box, it frames on the finite points. A 1-2-5 scale bar sits at the bottom left.
///
/// Errors when there is nothing finite to frame on.
pub fn bev_image(
    points: &[[f32; 3]],
    boxes: &[(BoundingBox, Rgb)],
    size: u32,
) -> Result<Image, PlotError> {
    let mut img = Image::new(size, size, colors::WHITE)?;
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    let mut grow = |p: [f64; 2]| {
        if p[0].is_finite() && p[1].is_finite() {
            x0 = x0.min(p[0]);
            x1 = x1.max(p[0]);
            y0 = y0.min(p[1]);
            y1 = y1.max(p[1]);
        }
    };
    for (b, _) in boxes {
        corners(b).into_iter().for_each(&mut grow);
    }
    if boxes.is_empty() {
        for p in points {
            grow([f64::from(p[0]), f64::from(p[1])]);
        }
    }
    if x0 > x1 {
        return Err(PlotError::Empty(
            "no finite box or point to frame the view on",
        ));
    }
    let extent = (x1 - x0).max(y1 - y0);
    let half = 0.5 * extent + (0.5 * extent).max(4.0);
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    let px_per_m = f64::from(size) / (2.0 * half);
    let to_px = |x: f64, y: f64| ((x - (cx - half)) * px_per_m, ((cy + half) - y) * px_per_m);

    // Points, darker when higher, drawn low to high so the upper surface stays visible.
    let finite: Vec<&[f32; 3]> = points
        .iter()
        .filter(|p| p.iter().all(|c| c.is_finite()))
        .collect();
    let (zlo, zhi) = finite.iter().fold((f32::MAX, f32::MIN), |(lo, hi), p| {
        (lo.min(p[2]), hi.max(p[2]))
    });
    let mut order: Vec<usize> = (0..finite.len()).collect();
    order.sort_by(|a, b| finite[*a][2].total_cmp(&finite[*b][2]));
    for i in order {
        let p = finite[i];
        let t = if zhi > zlo {
            (p[2] - zlo) / (zhi - zlo)
        } else {
            0.5
        };
        let g = (170.0 - 150.0 * t) as u8;
        let (x, y) = to_px(f64::from(p[0]), f64::from(p[1]));
        let (x, y) = (x.floor() as i64, y.floor() as i64);
        img.fill_rect(x, y, x + 1, y + 1, [g, g, g]);
    }

    for (b, c) in boxes {
        let k = corners(b).map(|p| to_px(p[0], p[1]));
        for i in 0..4 {
            let (a, e) = (k[i], k[(i + 1) % 4]);
            img.line_width(a.0, a.1, e.0, e.1, 2, *c);
        }
        let centre = to_px(f64::from(b.pose.x), f64::from(b.pose.y));
        let front = ((k[0].0 + k[3].0) / 2.0, (k[0].1 + k[3].1) / 2.0);
        img.line_width(centre.0, centre.1, front.0, front.1, 2, *c);
    }

    // Scale bar: about a fifth of the view.
    let mut bar = 1.0;
    for m in [1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0] {
        if m * px_per_m <= f64::from(size) / 5.0 {
            bar = m;
        }
    }
    let len = (bar * px_per_m).round() as i64;
    let y = i64::from(size) - 16;
    img.fill_rect(12, y, 12 + len, y + 2, colors::BLACK);
    let label = format!("{bar} M");
    let tw = i64::from(text_width(&label, 1));
    img.text(12 + (len - tw) / 2, y - 11, &label, 1, colors::BLACK);
    Ok(img)
}

/// Draws [`bev_image`] at [`BEV_SIZE`] and writes it as a PNG.
pub fn bev_scan(
    points: &[[f32; 3]],
    boxes: &[(BoundingBox, Rgb)],
    path: impl AsRef<Path>,
) -> Result<(), PlotError> {
    bev_image(points, boxes, BEV_SIZE)?.write_png(path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use sdftrack_core::geometry::Pose;

    #[test]
    fn frames_on_the_boxes() {
        let gt = BoundingBox::new(Pose::new(20.0, -5.0, 0.0, 0.5), 4.0, 2.0, 1.5);
        let mut pred = gt;
        pred.pose.x += 0.5;
        // A point in the box's rear half (clear of the heading ticks), one far away (outside
        // the view), one invalid.
        let rear = [20.0 - 0.5f32.cos(), -5.0 - 0.5f32.sin(), 0.5];
        let pts = [rear, [200.0, 100.0, 0.0], [f32::NAN, 0.0, 0.0]];
        let img = bev_image(&pts, &[(gt, colors::GREEN), (pred, colors::RED)], 400).unwrap();
        let green = img.pixels().iter().filter(|p| **p == colors::GREEN).count();
        let red = img.pixels().iter().filter(|p| **p == colors::RED).count();
        assert!(green > 200 && red > 200, "{green} {red}");
        // The point inside the view is drawn as a 2x2 square, darkest (it is the highest).
        let grey = img.pixels().iter().filter(|p| **p == [20, 20, 20]).count();
        assert_eq!(grey, 4);
        // Nothing is drawn in the corners but the scale bar.
        assert_eq!(img.get(399, 0), Some(colors::WHITE));
        assert_eq!(img.get(0, 0), Some(colors::WHITE));
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bev.png");
        bev_scan(&pts, &[(gt, colors::GREEN)], &path).unwrap();
        let back = Image::read_png(&path).unwrap();
        assert_eq!((back.width(), back.height()), (BEV_SIZE, BEV_SIZE));
        assert!(back.count_not(colors::WHITE) > 100);
        assert!(bev_image(&[], &[], 100).is_err());
        // Points alone frame the view.
        assert!(
            bev_image(&pts[..1], &[], 100)
                .unwrap()
                .count_not(colors::WHITE)
                > 0
        );
    }
}
