//! Numbered PNG frames, encoded in memory with the `png` crate and written
//! through a temporary file each (plotters' own encoder picks the format
//! from the file name's extension, which the crate's temporary files do not
//! have).

use std::path::Path;

use super::{check_frames, io_error, Image, RenderError};

/// Writes `frames` as `000000.png`, `000001.png`, … (six digits, more past 999 999) into `dir`,
/// which is created if missing; each PNG goes through a temporary file that is renamed over
/// its name. Other files in `dir` are left alone, including higher-numbered frames of an
/// earlier, longer run.
///
/// Errors: [`RenderError::InvalidInput`] (naming `dir`) for no frames or frames of different
/// sizes or byte counts; [`RenderError::Encode`] and [`RenderError::Io`] naming the frame that
/// failed.
pub fn write_frames(dir: &Path, frames: &[Image]) -> Result<(), RenderError> {
    check_frames(dir, frames)?;
    std::fs::create_dir_all(dir).map_err(io_error(dir, "creating the frame directory"))?;
    for (i, frame) in frames.iter().enumerate() {
        let path = dir.join(format!("{i:06}.png"));
        let bytes = encode(frame).map_err(|e| RenderError::Encode {
            path: path.clone(),
            message: e.to_string(),
        })?;
        gestadapt_formats::atomic::write(&path, &bytes)
            .map_err(io_error(&path, "writing the PNG"))?;
    }
    Ok(())
}

/// The PNG file of an RGB image (8 bits per channel). `image` must be consistent
/// (`rgb.len() == width * height * 3`), as `check_frames` ensures.
pub(super) fn encode(image: &Image) -> Result<Vec<u8>, png::EncodingError> {
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, image.width, image.height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header()?;
    writer.write_image_data(&image.rgb)?;
    writer.finish()?;
    Ok(out)
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;

    pub(crate) fn decode_png(bytes: &[u8]) -> Image {
        let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!(info.color_type, png::ColorType::Rgb);
        assert_eq!(info.bit_depth, png::BitDepth::Eight);
        buf.truncate(info.buffer_size());
        Image {
            width: info.width,
            height: info.height,
            rgb: buf,
        }
    }

    #[test]
    fn encoded_images_decode_to_the_same_pixels() {
        // Flat runs, gradients, noise, and odd sizes.
        let mut seed = 0x9E37_79B9u32;
        let mut noise = move || {
            seed ^= seed << 13;
            seed ^= seed >> 17;
            seed ^= seed << 5;
            seed
        };
        for (w, h) in [(1, 1), (7, 3), (300, 5), (97, 41)] {
            let mut rgb = Vec::new();
            for y in 0..h {
                for x in 0..w {
                    let px = match (x + y) % 5 {
                        0 | 1 => [255, 255, 255],
                        2 => [(x % 256) as u8, (y % 256) as u8, 7],
                        3 => [0, 0, 0],
                        _ => {
                            let n = noise();
                            [n as u8, (n >> 8) as u8, (n >> 16) as u8]
                        }
                    };
                    rgb.extend_from_slice(&px);
                }
            }
            let image = Image {
                width: w,
                height: h,
                rgb,
            };
            assert_eq!(decode_png(&encode(&image).unwrap()), image, "{w}×{h}");
        }
        let flat = Image {
            width: 1000,
            height: 3,
            rgb: vec![255; 9000],
        };
        assert_eq!(decode_png(&encode(&flat).unwrap()), flat);
    }
}
