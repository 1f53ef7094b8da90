//! Plots as PNG files: a small RGB raster with lines, points, boxes and bitmap text.
//!
//! - [`Image`]: the raster, its primitives, PNG encode / decode.
//! - [`line_plot`]: curves with axes, ticks and a legend.
//! - [`bev_scan`]: a scan from above with oriented boxes.
//! - [`render_sdf`] and [`contact_sheet`]: shaded pictures of shapes, tiled with labels.
//!
//! Each picture has an `_image` form returning the [`Image`] and a form writing the PNG.

mod bev;
mod chart;
mod error;
pub mod font;
mod image;
mod render;
mod sheet;

pub use bev::{bev_image, bev_scan, BEV_SIZE};
pub use chart::{line_plot, line_plot_image, PLOT_SIZE};
pub use error::PlotError;
pub use image::{colors, Image, Rgb, MAX_SIDE};
pub use render::{render_sdf, View};
pub use sheet::{contact_sheet, contact_sheet_image};
