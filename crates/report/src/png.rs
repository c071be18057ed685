//! PNG files from plotters' bitmap backend, encoded with the `png` crate.
//!
//! plotters' own file output goes through the whole `image` crate (JPEG,
//! BMP and more), which cost a clean release build about 20 s of CPU for a
//! format npd-rt never writes. Here the backend draws into an RGB buffer and
//! `png` encodes it.

use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use anyhow::{Context, Result};
use plotters::coord::Shift;
use plotters::prelude::*;

/// A drawing area over an in-memory RGB buffer.
pub(crate) type Canvas<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

/// Draws with `draw` on a `size` canvas and writes it to `path` as an 8-bit
/// RGB PNG.
pub(crate) fn save_png(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(Canvas<'_>) -> Result<()>,
) -> Result<()> {
    let mut rgb = vec![0u8; size.0 as usize * size.1 as usize * 3];
    draw(BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area())
        .with_context(|| format!("drawing {}", path.display()))?;
    encode(path, size, &rgb).with_context(|| format!("writing {}", path.display()))
}

fn encode(path: &Path, (width, height): (u32, u32), rgb: &[u8]) -> Result<()> {
    let file = BufWriter::new(File::create(path)?);
    let mut encoder = png::Encoder::new(file, width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    // Balanced deflate with adaptive filtering: a fifth of the size that
    // plotters' `image` output had, for the same pixels.
    encoder.set_compression(png::Compression::Balanced);
    encoder.set_filter(png::Filter::Adaptive);
    let mut writer = encoder.write_header()?;
    writer.write_image_data(rgb)?;
    writer.finish()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The file decodes to the canvas's size, and holds what was drawn: a
    /// red square on white, pixel for pixel (plotters fills a rectangle's
    /// corners inclusive of the first, exclusive of the second).
    #[test]
    fn a_drawn_canvas_is_written_as_the_png_it_shows() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("square.png");
        save_png(&path, (40, 30), |root| {
            root.fill(&WHITE)?;
            root.draw(&Rectangle::new([(10, 5), (20, 15)], RED.filled()))?;
            root.present()?;
            Ok(())
        })
        .unwrap();
        let decoder = png::Decoder::new(std::io::BufReader::new(File::open(&path).unwrap()));
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().expect("a small image")];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (40, 30));
        assert_eq!(info.color_type, png::ColorType::Rgb);
        let pixel = |x: usize, y: usize| &buf[(y * 40 + x) * 3..(y * 40 + x) * 3 + 3];
        let red = (0..40)
            .flat_map(|x| (0..30).map(move |y| (x, y)))
            .filter(|&(x, y)| pixel(x, y) == [255, 0, 0])
            .count();
        assert_eq!(red, 100, "a 10x10 red square");
        assert_eq!(pixel(0, 0), [255, 255, 255]);
        assert_eq!(pixel(10, 5), [255, 0, 0]);
        assert_eq!(pixel(19, 14), [255, 0, 0]);
        assert_eq!(pixel(20, 15), [255, 255, 255]);
    }
}
