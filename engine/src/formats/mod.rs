//! Readers and writers of the file formats rove exchanges with other tools: Nav2 map_server maps,
//! Moving AI grid benchmarks, CARMEN laser logs and floor-plan images.
//!
//! Every reader refuses a map larger than [`MAX_MAP_CELLS`] cells before it allocates the grid
//! (a corrupted header could otherwise claim 10^9 x 10^9 cells), and names the file (and the line,
//! for text formats) in its errors.

pub mod carmen;
pub mod floor_plan;
pub mod movingai;
pub mod nav2;

/// The most cells a map read from a file may have: 100 million (10,000 x 10,000), a 1 km square
/// at 0.1 m per cell. Larger headers are refused with an error before anything is allocated.
pub const MAX_MAP_CELLS: u64 = 100_000_000;

/// Decodes an image file's bytes, refusing one of more than [`MAX_MAP_CELLS`] pixels from its
/// header before decoding. The error is the decoder's message or the size refused.
pub(crate) fn decode_image(bytes: &[u8]) -> Result<image::DynamicImage, String> {
    let reader = || {
        image::ImageReader::new(std::io::Cursor::new(bytes))
            .with_guessed_format()
            .map_err(|e| e.to_string())
    };
    let (width, height) = reader()?.into_dimensions().map_err(|e| e.to_string())?;
    if width as u64 * height as u64 > MAX_MAP_CELLS {
        return Err(format!(
            "the image is {width} x {height} pixels, more than the limit of {MAX_MAP_CELLS} cells; use a smaller image or a coarser map"
        ));
    }
    let mut reader = reader()?;
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(width);
    limits.max_image_height = Some(height);
    reader.limits(limits);
    reader.decode().map_err(|e| e.to_string())
}

/// The text of a file's bytes, or the 1-based line and the column (byte) of the first byte that
/// is not UTF-8.
pub(crate) fn utf8_text(bytes: &[u8]) -> Result<&str, (usize, usize)> {
    std::str::from_utf8(bytes).map_err(|e| {
        let valid = &bytes[..e.valid_up_to()];
        let line_start = valid.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
        (
            valid.iter().filter(|&&b| b == b'\n').count() + 1,
            valid.len() - line_start + 1,
        )
    })
}
