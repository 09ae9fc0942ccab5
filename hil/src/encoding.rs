//! Camera pixel encodings, as ROS's `sensor_msgs/image_encodings` names them, and compressed
//! frames (`sensor_msgs/CompressedImage`, JPEG or PNG), each turned once into the tracker's
//! grey (0–1) by the renderer's luma rule: Rec. 601 weights on the encoded values,
//! `(0.299 R + 0.587 G + 0.114 B) / 255`. A YUV camera's `Y` already is that luma; it is read
//! full-range (0–255, as JPEG's), which is what drivers that pass a sensor's `Y` through send.
//!
//! The other direction, grey to each encoding, is what `ctwin serve` publishes; each
//! round-trips to the same grey within one 8-bit step.

use std::fmt;
use thiserror::Error;

/// A raw encoding the tracker reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Encoding {
    /// `mono8`.
    Mono8,
    /// `mono16` (little- or big-endian as the message says).
    Mono16,
    /// `rgb8`.
    Rgb8,
    /// `bgr8`.
    Bgr8,
    /// `rgba8`.
    Rgba8,
    /// `bgra8`.
    Bgra8,
    /// `yuv422`: UYVY, two pixels in `U Y0 V Y1`.
    Uyvy,
    /// `yuv422_yuy2`: YUYV, two pixels in `Y0 U Y1 V`.
    Yuyv,
}

/// Every raw encoding, in the order the docs list them.
pub const ENCODINGS: [Encoding; 8] = [
    Encoding::Mono8,
    Encoding::Mono16,
    Encoding::Rgb8,
    Encoding::Bgr8,
    Encoding::Rgba8,
    Encoding::Bgra8,
    Encoding::Uyvy,
    Encoding::Yuyv,
];

/// Why an image could not be read.
#[derive(Clone, Debug, PartialEq, Eq, Error)]
pub enum EncodingError {
    /// An encoding name ctwin does not read.
    #[error(
        "unknown image encoding \"{0}\" (ctwin reads mono8, mono16, rgb8, bgr8, rgba8, bgra8, yuv422, yuv422_yuy2, and CompressedImage jpeg or png)"
    )]
    Unknown(String),
    /// The sizes do not agree with the encoding.
    #[error("{encoding} image of {width}×{height}: {why}")]
    Size {
        /// The encoding.
        encoding: &'static str,
        /// Columns.
        width: u32,
        /// Rows.
        height: u32,
        /// What is wrong.
        why: String,
    },
    /// A compressed frame that does not decode.
    #[error("compressed image (format \"{format}\"): {why}")]
    Compressed {
        /// The message's `format`.
        format: String,
        /// What the decoder said.
        why: String,
    },
}

impl Encoding {
    /// From ROS's name.
    pub fn parse(name: &str) -> Result<Self, EncodingError> {
        Ok(match name {
            "mono8" => Self::Mono8,
            "mono16" => Self::Mono16,
            "rgb8" => Self::Rgb8,
            "bgr8" => Self::Bgr8,
            "rgba8" => Self::Rgba8,
            "bgra8" => Self::Bgra8,
            "yuv422" | "uyvy" => Self::Uyvy,
            "yuv422_yuy2" | "yuyv" => Self::Yuyv,
            other => return Err(EncodingError::Unknown(other.to_string())),
        })
    }

    /// ROS's name.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Mono8 => "mono8",
            Self::Mono16 => "mono16",
            Self::Rgb8 => "rgb8",
            Self::Bgr8 => "bgr8",
            Self::Rgba8 => "rgba8",
            Self::Bgra8 => "bgra8",
            Self::Uyvy => "yuv422",
            Self::Yuyv => "yuv422_yuy2",
        }
    }

    /// Bytes per pixel (the YUV formats: 4 bytes per 2 pixels).
    pub fn bytes_per_pixel(self) -> usize {
        match self {
            Self::Mono8 => 1,
            Self::Mono16 | Self::Uyvy | Self::Yuyv => 2,
            Self::Rgb8 | Self::Bgr8 => 3,
            Self::Rgba8 | Self::Bgra8 => 4,
        }
    }
}

impl fmt::Display for Encoding {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The renderer's luma rule on 8-bit encoded values.
#[inline]
fn luma(r: u8, g: u8, b: u8) -> f32 {
    (0.299 * r as f32 + 0.587 * g as f32 + 0.114 * b as f32) / 255.0
}

/// A raw image's rows, as the message gives them.
#[derive(Clone, Copy, Debug)]
pub struct RawImage<'a> {
    /// The encoding.
    pub encoding: Encoding,
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Bytes per row (at least `width · bytes_per_pixel`).
    pub step: u32,
    /// Multi-byte values big-endian (`mono16`).
    pub big_endian: bool,
    /// `step · height` bytes (more is refused too).
    pub data: &'a [u8],
}

/// Grey samples (0–1), row-major, of a raw image.
pub fn raw_to_grey(image: &RawImage<'_>) -> Result<Vec<f32>, EncodingError> {
    let e = image.encoding;
    let (w, h) = (image.width as usize, image.height as usize);
    let size = |why: String| EncodingError::Size {
        encoding: e.as_str(),
        width: image.width,
        height: image.height,
        why,
    };
    let row_bytes = w * e.bytes_per_pixel();
    if (image.step as usize) < row_bytes {
        return Err(size(format!(
            "step {} is shorter than a row ({row_bytes} bytes)",
            image.step
        )));
    }
    if matches!(e, Encoding::Uyvy | Encoding::Yuyv) && !w.is_multiple_of(2) {
        return Err(size("a YUV 4:2:2 image needs an even width".into()));
    }
    let expected = image.step as usize * h;
    if image.data.len() != expected {
        return Err(size(format!(
            "{} bytes, step · height = {expected} expected",
            image.data.len()
        )));
    }
    let mut out = Vec::with_capacity(w * h);
    for row in image.data.chunks_exact(image.step.max(1) as usize).take(h) {
        let row = &row[..row_bytes];
        match e {
            Encoding::Mono8 => out.extend(row.iter().map(|&v| v as f32 / 255.0)),
            Encoding::Mono16 => out.extend(row.chunks_exact(2).map(|p| {
                let v = if image.big_endian {
                    u16::from_be_bytes([p[0], p[1]])
                } else {
                    u16::from_le_bytes([p[0], p[1]])
                };
                v as f32 / 65535.0
            })),
            Encoding::Rgb8 => out.extend(row.chunks_exact(3).map(|p| luma(p[0], p[1], p[2]))),
            Encoding::Bgr8 => out.extend(row.chunks_exact(3).map(|p| luma(p[2], p[1], p[0]))),
            Encoding::Rgba8 => out.extend(row.chunks_exact(4).map(|p| luma(p[0], p[1], p[2]))),
            Encoding::Bgra8 => out.extend(row.chunks_exact(4).map(|p| luma(p[2], p[1], p[0]))),
            Encoding::Uyvy => out.extend(
                row.chunks_exact(4)
                    .flat_map(|p| [p[1] as f32 / 255.0, p[3] as f32 / 255.0]),
            ),
            Encoding::Yuyv => out.extend(
                row.chunks_exact(4)
                    .flat_map(|p| [p[0] as f32 / 255.0, p[2] as f32 / 255.0]),
            ),
        }
    }
    Ok(out)
}

/// 8-bit grey, as the renderer's grey rounds to it.
#[inline]
fn to_u8(v: f32) -> u8 {
    (v.clamp(0.0, 1.0) * 255.0).round() as u8
}

/// Grey samples (0–1, row-major, `width` per row) as `encoding`, rows packed (`step` =
/// `width · bytes_per_pixel`), little-endian: what a camera of that encoding would send of
/// the same grey (colour channels equal, chroma neutral).
pub fn grey_to_raw(encoding: Encoding, width: u32, grey: &[f32]) -> Result<Vec<u8>, EncodingError> {
    if matches!(encoding, Encoding::Uyvy | Encoding::Yuyv) && !width.is_multiple_of(2) {
        return Err(EncodingError::Size {
            encoding: encoding.as_str(),
            width,
            height: grey.len() as u32 / width.max(1),
            why: "a YUV 4:2:2 image needs an even width".into(),
        });
    }
    let mut out = Vec::with_capacity(grey.len() * encoding.bytes_per_pixel());
    match encoding {
        Encoding::Mono8 => out.extend(grey.iter().map(|&v| to_u8(v))),
        Encoding::Mono16 => {
            for &v in grey {
                // The 8-bit value scaled to 16 bits, so that 8-bit grey survives exactly.
                let v16 = to_u8(v) as u16 * 257;
                out.extend_from_slice(&v16.to_le_bytes());
            }
        }
        Encoding::Rgb8 | Encoding::Bgr8 => {
            for &v in grey {
                let g = to_u8(v);
                out.extend_from_slice(&[g, g, g]);
            }
        }
        Encoding::Rgba8 | Encoding::Bgra8 => {
            for &v in grey {
                let g = to_u8(v);
                out.extend_from_slice(&[g, g, g, 255]);
            }
        }
        Encoding::Uyvy => {
            for p in grey.chunks_exact(2) {
                out.extend_from_slice(&[128, to_u8(p[0]), 128, to_u8(p[1])]);
            }
        }
        Encoding::Yuyv => {
            for p in grey.chunks_exact(2) {
                out.extend_from_slice(&[to_u8(p[0]), 128, to_u8(p[1]), 128]);
            }
        }
    }
    Ok(out)
}

/// A compression `CompressedImage` carries.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Compression {
    /// JPEG at this quality (1–100).
    Jpeg(u8),
    /// PNG (lossless).
    Png,
}

impl Compression {
    /// The `format` string `image_transport`'s compressed plugin writes for a grey frame.
    pub fn format(self) -> &'static str {
        match self {
            Self::Jpeg(_) => "mono8; jpeg compressed mono8",
            Self::Png => "mono8; png compressed mono8",
        }
    }
}

/// Decode a `CompressedImage`: (width, height, grey samples). The bytes decide the codec (JPEG
/// or PNG, by their magic number); a `format` that names a codec must agree with them.
pub fn compressed_to_grey(
    format: &str,
    data: &[u8],
) -> Result<(u32, u32, Vec<f32>), EncodingError> {
    let fail = |why: String| EncodingError::Compressed {
        format: format.to_string(),
        why,
    };
    let codec = image::guess_format(data).map_err(|e| fail(e.to_string()))?;
    let named = format.to_ascii_lowercase();
    let agrees = match codec {
        image::ImageFormat::Jpeg => !named.contains("png"),
        image::ImageFormat::Png => !named.contains("jpeg") && !named.contains("jpg"),
        other => return Err(fail(format!("{other:?} data; jpeg or png expected"))),
    };
    if !agrees {
        return Err(fail(format!(
            "the data are {codec:?}, not what the format names"
        )));
    }
    let decoded =
        image::load_from_memory_with_format(data, codec).map_err(|e| fail(e.to_string()))?;
    let (w, h) = (decoded.width(), decoded.height());
    let grey = match decoded {
        image::DynamicImage::ImageLuma8(g) => g.pixels().map(|p| p[0] as f32 / 255.0).collect(),
        image::DynamicImage::ImageLuma16(g) => g.pixels().map(|p| p[0] as f32 / 65535.0).collect(),
        other => other
            .to_rgb8()
            .pixels()
            .map(|p| luma(p[0], p[1], p[2]))
            .collect(),
    };
    Ok((w, h, grey))
}

/// Compress grey samples (`width` per row) as a grey JPEG or PNG.
pub fn grey_to_compressed(
    compression: Compression,
    width: u32,
    grey: &[f32],
) -> Result<Vec<u8>, EncodingError> {
    let height = grey.len() as u32 / width.max(1);
    let fail = |why: String| EncodingError::Compressed {
        format: compression.format().to_string(),
        why,
    };
    let img = image::GrayImage::from_raw(width, height, grey.iter().map(|&v| to_u8(v)).collect())
        .ok_or_else(|| fail(format!("{} samples are not {width} columns", grey.len())))?;
    let mut out = Vec::new();
    match compression {
        Compression::Jpeg(quality) => {
            let mut enc =
                image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, quality.clamp(1, 100));
            enc.encode_image(&img).map_err(|e| fail(e.to_string()))?;
        }
        Compression::Png => {
            img.write_to(&mut std::io::Cursor::new(&mut out), image::ImageFormat::Png)
                .map_err(|e| fail(e.to_string()))?;
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A grey ramp with every 8-bit value, `width` 16.
    fn ramp() -> (u32, Vec<f32>) {
        (16, (0..256).map(|v| v as f32 / 255.0).collect())
    }

    #[test]
    fn every_encoding_round_trips_to_the_same_grey_within_one_step() {
        let (w, grey) = ramp();
        for e in ENCODINGS {
            let data = grey_to_raw(e, w, &grey).unwrap();
            let back = raw_to_grey(&RawImage {
                encoding: e,
                width: w,
                height: 16,
                step: w * e.bytes_per_pixel() as u32,
                big_endian: false,
                data: &data,
            })
            .unwrap();
            assert_eq!(back.len(), grey.len(), "{e}");
            let worst = grey
                .iter()
                .zip(&back)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0f32, f32::max);
            assert!(worst <= 1.0 / 255.0, "{e}: {worst}");
            assert_eq!(Encoding::parse(e.as_str()).unwrap(), e);
        }
    }

    #[test]
    fn colour_is_read_with_the_renderers_luma_weights() {
        // One pure red, green and blue pixel each, in both channel orders.
        let rgb = [255, 0, 0, 0, 255, 0, 0, 0, 255];
        let bgr = [0, 0, 255, 0, 255, 0, 255, 0, 0];
        for (encoding, data) in [(Encoding::Rgb8, &rgb), (Encoding::Bgr8, &bgr)] {
            let g = raw_to_grey(&RawImage {
                encoding,
                width: 3,
                height: 1,
                step: 9,
                big_endian: false,
                data,
            })
            .unwrap();
            let expected: Vec<f32> = [0.299f32, 0.587, 0.114]
                .iter()
                .map(|w| w * 255.0 / 255.0)
                .collect();
            assert_eq!(g, expected, "{encoding}");
        }
    }

    #[test]
    fn padded_rows_and_big_endian_mono16_are_read() {
        // Two rows of two mono16 pixels, each row padded to 6 bytes.
        let data = [0x12, 0x34, 0xff, 0xff, 0, 0, 0x00, 0x00, 0x80, 0x00, 0, 0];
        let g = raw_to_grey(&RawImage {
            encoding: Encoding::Mono16,
            width: 2,
            height: 2,
            step: 6,
            big_endian: true,
            data: &data,
        })
        .unwrap();
        assert_eq!(
            g,
            vec![0x1234 as f32 / 65535.0, 1.0, 0.0, 0x8000 as f32 / 65535.0]
        );
    }

    #[test]
    fn wrong_sizes_and_unknown_encodings_are_refused_by_name() {
        let e = Encoding::parse("bayer_rggb8").unwrap_err();
        assert!(e.to_string().contains("\"bayer_rggb8\""), "{e}");
        let short = raw_to_grey(&RawImage {
            encoding: Encoding::Rgb8,
            width: 2,
            height: 2,
            step: 6,
            big_endian: false,
            data: &[0; 11],
        });
        assert!(matches!(short, Err(EncodingError::Size { .. })));
        let narrow_step = raw_to_grey(&RawImage {
            encoding: Encoding::Rgb8,
            width: 2,
            height: 1,
            step: 5,
            big_endian: false,
            data: &[0; 5],
        });
        assert!(matches!(narrow_step, Err(EncodingError::Size { .. })));
        let odd_yuv = raw_to_grey(&RawImage {
            encoding: Encoding::Uyvy,
            width: 3,
            height: 1,
            step: 6,
            big_endian: false,
            data: &[0; 6],
        });
        assert!(matches!(odd_yuv, Err(EncodingError::Size { .. })));
    }

    #[test]
    fn png_is_lossless_and_jpeg_within_its_loss() {
        // A smooth image (JPEG's case): a diagonal ramp of 64 × 48.
        let (w, h) = (64u32, 48u32);
        let grey: Vec<f32> = (0..w * h)
            .map(|i| ((i % w) + (i / w)) as f32 / (w + h) as f32)
            .map(|v| (v * 255.0).round() / 255.0)
            .collect();
        let png = grey_to_compressed(Compression::Png, w, &grey).unwrap();
        let (pw, ph, back) = compressed_to_grey(Compression::Png.format(), &png).unwrap();
        assert_eq!((pw, ph), (w, h));
        assert_eq!(back, grey);
        let jpeg = grey_to_compressed(Compression::Jpeg(95), w, &grey).unwrap();
        let (jw, jh, back) = compressed_to_grey("jpeg", &jpeg).unwrap();
        assert_eq!((jw, jh), (w, h));
        let worst = grey
            .iter()
            .zip(&back)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        // Quality 95 on a smooth ramp: a few 8-bit steps at most.
        assert!(worst <= 4.0 / 255.0, "{worst}");
        assert!(
            compressed_to_grey("png", &jpeg).is_err(),
            "a format that names the other codec"
        );
        assert!(compressed_to_grey("jpeg", &[1, 2, 3, 4]).is_err());
    }
}
