//! Line plots with axes, ticks, grid and a legend (Success / Precision curves, adaptation
//! curves, error-by-distance bins).

use super::font::{text_width, GLYPH_H};
use super::image::{colors, Image, Rgb};
use super::PlotError;
use std::path::Path;

/// Default plot size in pixels.
pub const PLOT_SIZE: (u32, u32) = (800, 560);

const LEFT: i64 = 80;
const RIGHT: i64 = 24;
const TOP: i64 = 48;
const BOTTOM: i64 = 64;

/// A 1-2-5 tick step giving about `target` intervals over `range`.
fn nice_step(range: f64, target: f64) -> f64 {
    let raw = range / target;
    let mag = 10f64.powf(raw.log10().floor());
    let f = raw / mag;
    let m = if f <= 1.0 {
        1.0
    } else if f <= 2.0 {
        2.0
    } else if f <= 5.0 {
        5.0
    } else {
        10.0
    };
    m * mag
}

/// Axis range widened to whole ticks: `(lo, hi, step)`.
fn axis(min: f64, max: f64) -> (f64, f64, f64) {
    let (min, max) = if max > min {
        (min, max)
    } else {
        // A flat series: one unit around it.
        (min - 0.5, max + 0.5)
    };
    let step = nice_step(max - min, 5.0);
    // The slack keeps a value already on a tick (up to rounding) from adding an interval.
    let lo = (min / step + 1e-9).floor() * step;
    let hi = (max / step - 1e-9).ceil() * step;
    (lo, hi, step)
}

/// Tick label with just enough decimals for `step`.
fn tick_label(v: f64, step: f64) -> String {
    let decimals = (-step.log10().floor()).max(0.0) as usize;
    let s = format!("{v:.decimals$}");
    // Avoid "-0".
    if s.trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        s.trim_start_matches('-').to_string()
    } else {
        s
    }
}

/// Draws the line plot into a new image of `size` pixels.
///
/// Each series is `(label, points)`; non-finite points are skipped (they break the line).
/// Axes span the finite data, widened to whole 1-2-5 ticks. Errors when there is no finite
/// point at all.
pub fn line_plot_image(
    series: &[(&str, &[(f64, f64)])],
    title: &str,
    x_label: &str,
    y_label: &str,
    size: (u32, u32),
) -> Result<Image, PlotError> {
    let mut img = Image::new(size.0, size.1, colors::WHITE)?;
    let finite = |p: &&(f64, f64)| p.0.is_finite() && p.1.is_finite();
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for (_, pts) in series {
        for p in pts.iter().filter(finite) {
            x0 = x0.min(p.0);
            x1 = x1.max(p.0);
            y0 = y0.min(p.1);
            y1 = y1.max(p.1);
        }
    }
    if x0 > x1 {
        return Err(PlotError::Empty("no finite data point in any series"));
    }
    let (xl, xh, xs) = axis(x0, x1);
    let (yl, yh, ys) = axis(y0, y1);
    let (w, h) = (i64::from(size.0), i64::from(size.1));
    let (px0, px1, py0, py1) = (LEFT, w - RIGHT, TOP, h - BOTTOM);
    if px1 - px0 < 20 || py1 - py0 < 20 {
        return Err(PlotError::BadSize {
            width: size.0,
            height: size.1,
        });
    }
    let sx = |x: f64| px0 as f64 + (x - xl) / (xh - xl) * (px1 - px0) as f64;
    let sy = |y: f64| py1 as f64 - (y - yl) / (yh - yl) * (py1 - py0) as f64;
    let gh = i64::from(GLYPH_H);

    // Grid and ticks.
    let nx = ((xh - xl) / xs).round() as i64;
    for i in 0..=nx {
        let v = xl + i as f64 * xs;
        let x = sx(v).round() as i64;
        img.fill_rect(x, py0, x, py1, colors::LIGHT_GREY);
        img.fill_rect(x, py1, x, py1 + 5, colors::BLACK);
        let s = tick_label(v, xs);
        let tw = i64::from(text_width(&s, 1));
        img.text(x - tw / 2, py1 + 9, &s, 1, colors::BLACK);
    }
    let ny = ((yh - yl) / ys).round() as i64;
    for i in 0..=ny {
        let v = yl + i as f64 * ys;
        let y = sy(v).round() as i64;
        img.fill_rect(px0, y, px1, y, colors::LIGHT_GREY);
        img.fill_rect(px0 - 5, y, px0, y, colors::BLACK);
        let s = tick_label(v, ys);
        let tw = i64::from(text_width(&s, 1));
        img.text(px0 - 9 - tw, y - gh / 2, &s, 1, colors::BLACK);
    }
    // Axes.
    img.rect(px0, py0, px1, py1, colors::BLACK);

    // Series.
    for (k, (_, pts)) in series.iter().enumerate() {
        let c = colors::PALETTE[k % colors::PALETTE.len()];
        let mut prev: Option<(f64, f64)> = None;
        for p in pts.iter() {
            if !(p.0.is_finite() && p.1.is_finite()) {
                prev = None;
                continue;
            }
            let q = (sx(p.0), sy(p.1));
            if let Some(a) = prev {
                img.line_width(a.0, a.1, q.0, q.1, 2, c);
            }
            img.fill_circle(q.0, q.1, 2.5, c);
            prev = Some(q);
        }
    }

    // Labels.
    let tw = i64::from(text_width(title, 2));
    img.text((w - tw) / 2, 14, title, 2, colors::BLACK);
    let tw = i64::from(text_width(x_label, 1));
    img.text((px0 + px1 - tw) / 2, h - 24, x_label, 1, colors::BLACK);
    let tw = i64::from(text_width(y_label, 1));
    img.text_vertical(14, (py0 + py1 + tw) / 2, y_label, 1, colors::BLACK);

    // Legend, top right inside the axes.
    let labelled: Vec<(usize, &str)> = series
        .iter()
        .enumerate()
        .filter(|(_, (l, _))| !l.is_empty())
        .map(|(i, (l, _))| (i, *l))
        .collect();
    if !labelled.is_empty() {
        let lw = labelled
            .iter()
            .map(|(_, l)| i64::from(text_width(l, 1)))
            .max()
            .unwrap_or(0);
        let row = gh + 6;
        let bw = lw + 40;
        let bh = row * labelled.len() as i64 + 8;
        let (bx, by) = (px1 - bw - 8, py0 + 8);
        img.fill_rect(bx, by, bx + bw, by + bh, colors::WHITE);
        img.rect(bx, by, bx + bw, by + bh, colors::GREY);
        for (n, (k, label)) in labelled.iter().enumerate() {
            let c: Rgb = colors::PALETTE[k % colors::PALETTE.len()];
            let y = by + 6 + n as i64 * row;
            let mid = (y + gh / 2) as f64;
            img.line_width((bx + 6) as f64, mid, (bx + 28) as f64, mid, 2, c);
            img.text(bx + 34, y, label, 1, colors::BLACK);
        }
    }
    Ok(img)
}

/// Draws the line plot (see [`line_plot_image`]) at [`PLOT_SIZE`] and writes it as a PNG.
pub fn line_plot(
    series: &[(&str, &[(f64, f64)])],
    title: &str,
    x_label: &str,
    y_label: &str,
    path: impl AsRef<Path>,
) -> Result<(), PlotError> {
    line_plot_image(series, title, x_label, y_label, PLOT_SIZE)?.write_png(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks() {
        assert_eq!(nice_step(1.0, 5.0), 0.2);
        assert_eq!(nice_step(100.0, 5.0), 20.0);
        assert_eq!(axis(0.0, 1.0), (0.0, 1.0, 0.2));
        let (lo, hi, s) = axis(0.13, 0.87);
        assert!((lo - 0.0).abs() < 1e-12 && (hi - 1.0).abs() < 1e-12 && s == 0.2);
        assert_eq!(axis(3.0, 3.0).2, 0.2);
        assert_eq!(tick_label(0.4, 0.2), "0.4");
        assert_eq!(tick_label(-0.0, 0.2), "0.0");
        assert_eq!(tick_label(40.0, 20.0), "40");
    }

    #[test]
    fn draws_series_and_writes_png() {
        let a: Vec<(f64, f64)> = (0..=20)
            .map(|i| (i as f64 / 20.0, 1.0 - i as f64 / 20.0))
            .collect();
        let b = [(0.0, 0.5), (f64::NAN, 1.0), (1.0, 0.5)];
        let img = line_plot_image(
            &[("success", &a), ("flat", &b)],
            "Success",
            "IoU threshold",
            "fraction",
            PLOT_SIZE,
        )
        .unwrap();
        // The first series' colour appears along the diagonal, the second's at its two points.
        let c0 = colors::PALETTE[0];
        let c1 = colors::PALETTE[1];
        let has = |c: Rgb| img.pixels().iter().filter(|p| **p == c).count();
        assert!(has(c0) > 500, "{}", has(c0));
        assert!(has(c1) > 10);
        // Mid-point of the diagonal: x = 0.5, y = 0.5 maps to the middle of the axes.
        let (mx, my) = ((LEFT + 800 - RIGHT) / 2, (TOP + 560 - BOTTOM) / 2);
        let near = (-3..=3).any(|d| img.get(mx + d, my + d) == Some(c0));
        assert!(near);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.png");
        line_plot(&[("s", &a)], "T", "x", "y", &path).unwrap();
        let back = Image::read_png(&path).unwrap();
        assert_eq!((back.width(), back.height()), PLOT_SIZE);
        assert!(back.count_not(colors::WHITE) > 1000);
        let none: [(f64, f64); 1] = [(f64::NAN, 0.0)];
        assert!(line_plot_image(&[("x", &none)], "", "", "", PLOT_SIZE).is_err());
        assert!(line_plot_image(&[("s", &a)], "", "", "", (50, 50)).is_err());
    }
}
