//! Plotting support shared by every figure: the bundled font (DejaVu Sans, so no
//! system font is needed) and a PNG written through the atomic writer.

use crate::io::{IoError, Result, atomic};
use crate::raster::Gray;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

static FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");

/// Registers the bundled font for plotters' `sans-serif` family (once).
pub fn init_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        for style in [FontStyle::Normal, FontStyle::Bold, FontStyle::Italic, FontStyle::Oblique] {
            let _ = plotters::style::register_font("sans-serif", style, FONT);
        }
    });
}

/// Draws a `width × height` PNG with `draw` and writes it atomically to `path`.
pub fn write_png(
    path: &Path,
    (width, height): (u32, u32),
    draw: impl FnOnce(&DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>) -> std::result::Result<(), String>,
) -> Result<()> {
    init_font();
    let mut buf = vec![0u8; width as usize * height as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| IoError::content(path, format!("plot: {e}")))?;
        draw(&root).map_err(|e| IoError::content(path, format!("plot: {e}")))?;
        root.present().map_err(|e| IoError::content(path, format!("plot: {e}")))?;
    }
    let img = image::RgbImage::from_raw(width, height, buf).expect("buffer size matches");
    atomic::write_atomic(path, |tmp| {
        img.save_with_format(tmp, image::ImageFormat::Png).map_err(|e| IoError::content(path, format!("PNG: {e}")))
    })
}

/// Converts a plotters error to text.
pub fn err<E: std::fmt::Debug>(e: E) -> String {
    format!("{e:?}")
}

/// A chart with metric axes, as every map-like figure here draws.
pub type MetricChart<'a, 'b> = ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The series legend in the upper left, on a light box.
pub fn legend_upper_left<'a, 'b: 'a>(chart: &mut MetricChart<'a, 'b>) -> std::result::Result<(), String> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperLeft)
        .draw()
        .map_err(err)
}

/// A map chart over `x` × `y` (easting, northing in metres) with a caption.
pub fn map_chart<'a, 'b>(
    root: &'a DrawingArea<BitMapBackend<'b>, plotters::coord::Shift>,
    caption: &str,
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
) -> std::result::Result<MetricChart<'a, 'b>, String> {
    metric_chart(root, caption, (x, "easting (m)"), (y, "northing (m)"))
}

/// A chart with metric axes `(range, description)` and a caption.
pub fn metric_chart<'a, 'b>(
    root: &'a DrawingArea<BitMapBackend<'b>, plotters::coord::Shift>,
    caption: &str,
    (x, x_desc): (std::ops::Range<f64>, &str),
    (y, y_desc): (std::ops::Range<f64>, &str),
) -> std::result::Result<MetricChart<'a, 'b>, String> {
    let mut chart = ChartBuilder::on(root)
        .caption(caption, ("sans-serif", 22))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(80)
        .build_cartesian_2d(x, y)
        .map_err(err)?;
    chart.configure_mesh().x_desc(x_desc).y_desc(y_desc).disable_mesh().draw().map_err(err)?;
    Ok(chart)
}

/// The orthophoto's luminance under a map chart spanning `[x0, x1, y0, y1]`, at
/// about 600 blocks across.
pub fn draw_dom(
    chart: &mut MetricChart<'_, '_>,
    dom: &Gray,
    [x0, x1, y0, y1]: [f64; 4],
) -> std::result::Result<(), String> {
    let g = dom.geotransform;
    let step = ((x1 - x0) / 600.0 / g[1]).ceil().max(1.0) as usize;
    let mut cells = Vec::new();
    for r in (0..dom.height).step_by(step) {
        for c in (0..dom.width).step_by(step) {
            let [x, y] = dom.world_of(c, r);
            if x < x0 || x > x1 || y < y0 || y > y1 {
                continue;
            }
            let v = dom.data[r * dom.width + c].clamp(0.0, 255.0) as u8;
            let h = step as f64 * g[1] / 2.0;
            cells.push(Rectangle::new([(x - h, y + h), (x + h, y - h)], RGBColor(v, v, v).filled()));
        }
    }
    chart.draw_series(cells).map_err(err)?;
    Ok(())
}

/// A diverging colour for `v / limit` in [−1, 1], as GCD draws a DoD: red for
/// lowering (erosion, retreat), white for none, blue for raising (deposition).
pub fn diverging(f: f64) -> [u8; 3] {
    let f = f.clamp(-1.0, 1.0);
    let (lo, hi) = ([178.0, 24.0, 43.0], [33.0, 102.0, 172.0]);
    let end = if f < 0.0 { lo } else { hi };
    let a = f.abs();
    std::array::from_fn(|k| (255.0 + a * (end[k] - 255.0)) as u8)
}
