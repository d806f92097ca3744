//! Grey images for the tag detector: read from PNG files or from sensor_msgs/Image messages,
//! written as PNG (tests and debugging). The detector needs 8-bit grey, so colour is reduced
//! to luma (ITU-R BT.601 weights, what OpenCV's and ROS's conversions use) and 16-bit to its
//! high byte.

use std::path::{Path, PathBuf};

use crate::ros::msgs::Image;

/// What went wrong reading an image.
#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    /// The image file could not be opened.
    #[error("{path}: {source}")]
    Io {
        /// The image file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not a PNG this reader decodes.
    #[error("{path}: not a readable PNG: {detail}")]
    Png {
        /// The image file.
        path: PathBuf,
        /// The decoder's error, or the unsupported colour type.
        detail: String,
    },
    /// An image message whose encoding or size this reader does not handle.
    #[error("{origin}: image encoding {encoding:?}: {detail}")]
    Encoding {
        /// The message's bag topic and stamp.
        origin: String,
        /// sensor_msgs/Image.encoding, e.g. `rgb8`.
        encoding: String,
        /// What is wrong with it (unsupported encoding, or step and size that disagree).
        detail: String,
    },
}

/// An 8-bit grey image, row-major, no padding.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GrayImage {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Grey levels, `width * height` of them, row by row from the top-left.
    pub pixels: Vec<u8>,
}

impl GrayImage {
    /// An image from its pixels (`pixels.len()` must be `width * height`).
    pub fn new(width: u32, height: u32, pixels: Vec<u8>) -> GrayImage {
        assert_eq!(pixels.len(), width as usize * height as usize, "pixel count");
        GrayImage {
            width,
            height,
            pixels,
        }
    }

    /// Reads a PNG (grey, grey+alpha, RGB, RGBA, palette; 8 or 16 bits) as grey.
    pub fn read_png(path: &Path) -> Result<GrayImage, ImageError> {
        let file = std::fs::File::open(path).map_err(|source| ImageError::Io {
            path: path.into(),
            source,
        })?;
        let png_err = |e: png::DecodingError| ImageError::Png {
            path: path.into(),
            detail: e.to_string(),
        };
        let mut decoder = png::Decoder::new(std::io::BufReader::new(file));
        decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
        let mut reader = decoder.read_info().map_err(png_err)?;
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).map_err(png_err)?;
        let channels = match info.color_type {
            png::ColorType::Grayscale => 1,
            png::ColorType::GrayscaleAlpha => 2,
            png::ColorType::Rgb => 3,
            png::ColorType::Rgba => 4,
            png::ColorType::Indexed => {
                return Err(ImageError::Png {
                    path: path.into(),
                    detail: "palette not expanded".into(),
                })
            }
        };
        let (w, h) = (info.width as usize, info.height as usize);
        let mut pixels = Vec::with_capacity(w * h);
        for row in 0..h {
            let line = &buf[row * info.line_size..row * info.line_size + w * channels];
            for px in line.chunks_exact(channels) {
                pixels.push(match channels {
                    1 | 2 => px[0],
                    _ => luma(px[0], px[1], px[2]),
                });
            }
        }
        Ok(GrayImage::new(info.width, info.height, pixels))
    }

    /// Writes the image as an 8-bit grey PNG.
    pub fn write_png(&self, path: &Path) -> Result<(), ImageError> {
        let io = |source| ImageError::Io {
            path: path.into(),
            source,
        };
        let file = std::fs::File::create(path).map_err(io)?;
        let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), self.width, self.height);
        encoder.set_color(png::ColorType::Grayscale);
        encoder.set_depth(png::BitDepth::Eight);
        let png_err = |e: png::EncodingError| ImageError::Png {
            path: path.into(),
            detail: e.to_string(),
        };
        let mut writer = encoder.write_header().map_err(png_err)?;
        writer.write_image_data(&self.pixels).map_err(png_err)?;
        writer.finish().map_err(png_err)
    }

    /// The grey image of a sensor_msgs/Image (`origin` names it in errors: bag and topic).
    pub fn from_msg(msg: &Image, origin: &str) -> Result<GrayImage, ImageError> {
        let bad = |detail: String| ImageError::Encoding {
            origin: origin.into(),
            encoding: msg.encoding.clone(),
            detail,
        };
        let (channels, bytes, order): (usize, usize, [usize; 3]) = match msg.encoding.as_str() {
            "mono8" | "8UC1" => (1, 1, [0, 0, 0]),
            "mono16" | "16UC1" => (1, 2, [0, 0, 0]),
            "rgb8" => (3, 1, [0, 1, 2]),
            "bgr8" => (3, 1, [2, 1, 0]),
            "rgba8" => (4, 1, [0, 1, 2]),
            "bgra8" => (4, 1, [2, 1, 0]),
            _ => return Err(bad("expected mono8, mono16, rgb8, bgr8, rgba8 or bgra8".into())),
        };
        let (w, h) = (msg.width as usize, msg.height as usize);
        let row_bytes = w * channels * bytes;
        if (msg.step as usize) < row_bytes
            || msg.data.len() < msg.step as usize * h.saturating_sub(1) + row_bytes
        {
            return Err(bad(format!(
                "{w} x {h} with step {} needs {} data bytes, has {}",
                msg.step,
                msg.step as usize * h,
                msg.data.len()
            )));
        }
        let mut pixels = Vec::with_capacity(w * h);
        for row in 0..h {
            let line = &msg.data[row * msg.step as usize..][..row_bytes];
            for px in line.chunks_exact(channels * bytes) {
                pixels.push(if bytes == 2 {
                    // The high byte of a 16-bit sample, in the message's byte order.
                    if msg.is_bigendian != 0 {
                        px[0]
                    } else {
                        px[1]
                    }
                } else if channels == 1 {
                    px[0]
                } else {
                    luma(px[order[0]], px[order[1]], px[order[2]])
                });
            }
        }
        Ok(GrayImage::new(msg.width, msg.height, pixels))
    }
}

/// BT.601 luma of an RGB pixel.
fn luma(r: u8, g: u8, b: u8) -> u8 {
    (0.299 * r as f64 + 0.587 * g as f64 + 0.114 * b as f64)
        .round()
        .clamp(0.0, 255.0) as u8
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn png_round_trip_and_colour_messages_give_the_same_grey() {
        let dir = tempfile::tempdir().unwrap();
        let img = GrayImage::new(3, 2, vec![0, 10, 20, 30, 40, 250]);
        let path = dir.path().join("a.png");
        img.write_png(&path).unwrap();
        assert_eq!(GrayImage::read_png(&path).unwrap(), img);

        let rgb: Vec<u8> = img.pixels.iter().flat_map(|&v| [v, v, v]).collect();
        let msg = Image {
            height: 2,
            width: 3,
            encoding: "rgb8".into(),
            step: 9,
            data: rgb,
            ..Image::default()
        };
        assert_eq!(GrayImage::from_msg(&msg, "bag /t").unwrap(), img);
        let short = Image {
            data: vec![0; 5],
            ..msg.clone()
        };
        let err = GrayImage::from_msg(&short, "bag /t").unwrap_err();
        assert!(err.to_string().contains("bag /t"), "{err}");
        let odd = Image {
            encoding: "yuv422".into(),
            ..msg
        };
        assert!(GrayImage::from_msg(&odd, "bag /t").is_err());
    }
}
