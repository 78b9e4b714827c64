//! What several examples share (`mod common;` in each; not an example itself).

use std::path::Path;

use syncscan_core::{ImageFrame, PixelFormat};

/// An 8-bit RGB PNG.
pub fn read_rgb(path: &Path) -> Result<ImageFrame, Box<dyn std::error::Error>> {
    let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path)?));
    let mut reader = dec.read_info()?;
    let mut buf = vec![0; reader.output_buffer_size().ok_or("PNG too large")?];
    let info = reader.next_frame(&mut buf)?;
    if info.bit_depth != png::BitDepth::Eight || info.color_type != png::ColorType::Rgb {
        return Err(format!("{}: expected an 8-bit RGB PNG", path.display()).into());
    }
    buf.truncate(info.buffer_size());
    Ok(ImageFrame {
        width: info.width,
        height: info.height,
        stride: info.width * 3,
        format: PixelFormat::Rgb8,
        data: buf,
    })
}
