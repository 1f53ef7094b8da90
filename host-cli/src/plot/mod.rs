//! Plots as PNG files: a small RGB raster with lines, points, boxes and bitmap text.

pub mod font;
