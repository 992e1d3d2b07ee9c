//! Frames in and out: colour (PNG or JPEG, decoded to RGB8) and depth (16-bit grey PNG, one
//! millimetre per count, 0 = no reading — the Kinect's convention). Every failure says what
//! was wrong with which input; nothing here panics on bad bytes.

use image::{ImageBuffer, ImageEncoder, ImageFormat, Luma, RgbImage};

/// A depth frame: `mm[v·width + u]` is the range along the optical axis in millimetres, 0
/// where the sensor has no reading.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DepthFrame {
    /// Width (px).
    pub width_px: u32,
    /// Height (px).
    pub height_px: u32,
    /// Depth per pixel (mm), row-major.
    pub mm: Vec<u16>,
}

/// What was wrong with a frame.
#[derive(Debug, thiserror::Error)]
pub enum FrameError {
    /// The bytes are not an image this build reads.
    #[error("{what}: cannot decode {len} bytes: {source}")]
    Decode {
        /// Which input.
        what: String,
        /// Its length.
        len: usize,
        /// The decoder's reason.
        #[source]
        source: image::ImageError,
    },
    /// Another size than the pipeline was configured for.
    #[error("{what}: frame is {got_w} × {got_h} px, the camera is configured for {want_w} × {want_h} px")]
    Size {
        /// Which input.
        what: String,
        /// Width found.
        got_w: u32,
        /// Height found.
        got_h: u32,
        /// Width expected.
        want_w: u32,
        /// Height expected.
        want_h: u32,
    },
    /// A depth frame that is not 16-bit grey.
    #[error("{what}: a depth frame must be a 16-bit grey PNG, this one is {kind:?}")]
    NotDepth {
        /// Which input.
        what: String,
        /// Its colour type.
        kind: image::ColorType,
    },
    /// A JPEG cut short (decoders fill the missing part in; the frame would be garbage).
    #[error("{what}: JPEG of {len} bytes is truncated (no end-of-image marker)")]
    Truncated {
        /// Which input.
        what: String,
        /// Its length.
        len: usize,
    },
    /// A depth frame without a single reading.
    #[error("{what}: depth frame of {pixels} px has no reading (all zero)")]
    NoReading {
        /// Which input.
        what: String,
        /// Pixels.
        pixels: usize,
    },
    /// Pixel data of the wrong length.
    #[error("{what}: {got} values for a {w} × {h} frame")]
    Length {
        /// Which input.
        what: String,
        /// Values given.
        got: usize,
        /// Width.
        w: u32,
        /// Height.
        h: u32,
    },
    /// Raw 16-bit readings of the wrong length.
    #[error("raw 16-bit depth frame: {got} bytes for a {w} × {h} frame ({want} bytes, 2 a value)")]
    Bytes {
        /// Bytes given.
        got: usize,
        /// Bytes of the size.
        want: usize,
        /// Width.
        w: u32,
        /// Height.
        h: u32,
    },
    /// A header that promises more pixels than the bytes can hold (a decoder would allocate
    /// for them before it finds out).
    #[error(
        "{what}: a {w} × {h} px frame in {len} bytes is refused before decoding (at most {MAX_SIDE_PX} px a side and {PIXELS_PER_BYTE} px per byte of input)"
    )]
    TooLarge {
        /// Which input.
        what: String,
        /// Width in the header.
        w: u32,
        /// Height in the header.
        h: u32,
        /// Bytes of input.
        len: usize,
    },
    /// Encoding failed (out of memory, an I/O error).
    #[error("encoding {what}: {source}")]
    Encode {
        /// What was encoded.
        what: &'static str,
        /// Cause.
        #[source]
        source: image::ImageError,
    },
}

impl DepthFrame {
    /// The depth image a camera with intrinsics `k` would take of `points` (camera frame:
    /// x right, y down, z forward, m): each point to the pixel it projects into, the nearest
    /// where several do (a z-buffer), 0 where none does. Points behind the camera, outside
    /// the image, or beyond 65.535 m are left out. For point clouds (a ROS `PointCloud2`)
    /// into the depth pipeline, which reads each pixel back along its ray.
    ///
    /// `centre_px` is where a pixel's centre is in the intrinsics' coordinates: 0.5 in veer's
    /// (pixel u spans [u, u + 1), as the pipelines read it back), 0 in ROS's (`CameraInfo`,
    /// depth_image_proc: pixel u is centred on u); a point is moved to veer's convention.
    pub fn from_points(points: impl IntoIterator<Item = [f64; 3]>, k: &crate::Intrinsics, centre_px: f64) -> Self {
        let shift = 0.5 - centre_px;
        let (w, h) = (k.width_px, k.height_px);
        let mut mm = vec![0u16; w as usize * h as usize];
        for [x, y, z] in points {
            if !(z > 1e-3 && z < 65.535 && x.is_finite() && y.is_finite()) {
                continue;
            }
            let u = (k.fx_px * x / z + k.cx_px + shift).floor();
            let v = (k.fy_px * y / z + k.cy_px + shift).floor();
            if !(u >= 0.0 && v >= 0.0 && u < f64::from(w) && v < f64::from(h)) {
                continue;
            }
            let d = ((z * 1e3).round() as u16).max(1);
            let px = &mut mm[v as usize * w as usize + u as usize];
            if *px == 0 || d < *px {
                *px = d;
            }
        }
        Self { width_px: w, height_px: h, mm }
    }

    /// A frame from its values; the length must be `width × height`.
    pub fn new(width_px: u32, height_px: u32, mm: Vec<u16>) -> Result<Self, FrameError> {
        if mm.len() != width_px as usize * height_px as usize {
            return Err(FrameError::Length { what: "depth frame".into(), got: mm.len(), w: width_px, h: height_px });
        }
        Ok(Self { width_px, height_px, mm })
    }

    /// A frame from raw 16-bit readings, little endian (a `mono16` image's bytes); the
    /// length must be `2 × width × height` bytes.
    pub fn from_le_bytes(width_px: u32, height_px: u32, bytes: &[u8]) -> Result<Self, FrameError> {
        let want = 2 * width_px as usize * height_px as usize;
        if bytes.len() != want {
            return Err(FrameError::Bytes { got: bytes.len(), want, w: width_px, h: height_px });
        }
        let mm = bytes.chunks_exact(2).map(|b| u16::from_le_bytes([b[0], b[1]])).collect();
        Ok(Self { width_px, height_px, mm })
    }

    /// The readings as raw 16-bit values, little endian (a `mono16` image's bytes).
    pub fn to_le_bytes(&self) -> Vec<u8> {
        self.mm.iter().flat_map(|v| v.to_le_bytes()).collect()
    }

    /// Pixels with a reading.
    pub fn valid(&self) -> usize {
        self.mm.iter().filter(|&&d| d != 0).count()
    }

    /// Refuse another size, or a frame with no reading at all.
    pub fn check(&self, what: &str, width_px: u32, height_px: u32) -> Result<(), FrameError> {
        check_size(what, (self.width_px, self.height_px), (width_px, height_px))?;
        if !self.mm.iter().any(|&d| d != 0) {
            return Err(FrameError::NoReading { what: what.into(), pixels: self.mm.len() });
        }
        Ok(())
    }
}

/// Refuse a frame of another size than configured.
pub fn check_size(what: &str, got: (u32, u32), want: (u32, u32)) -> Result<(), FrameError> {
    if got != want {
        return Err(FrameError::Size { what: what.into(), got_w: got.0, got_h: got.1, want_w: want.0, want_h: want.1 });
    }
    Ok(())
}

/// Decode a PNG or JPEG colour frame (any colour type, converted to RGB8). A JPEG must end
/// with its end-of-image marker (trailing zero padding, as V4L2 MJPEG buffers have, is
/// allowed): a truncated one is refused rather than decoded half grey.
pub fn decode_color(what: &str, bytes: &[u8]) -> Result<RgbImage, FrameError> {
    if bytes.starts_with(&[0xFF, 0xD8]) {
        let end = bytes.iter().rposition(|&b| b != 0).map_or(0, |i| i + 1);
        if end < 4 || bytes[end - 2..end] != [0xFF, 0xD9] {
            return Err(FrameError::Truncated { what: what.into(), len: bytes.len() });
        }
    }
    // `into_rgb8`: no copy when the decoder gave RGB8 already (a JPEG does).
    Ok(load(what, bytes, None)?.into_rgb8())
}

/// The longest side of a frame veer decodes (px).
pub const MAX_SIDE_PX: u32 = 8192;
/// Pixels a frame may have per byte of its encoding: no real frame compresses better (a
/// uniform 640 × 480 PNG is ~300 px per byte), and a header that claims more is refused
/// before the decoder allocates for it, so what decoding takes stays proportional to the
/// input.
pub const PIXELS_PER_BYTE: u64 = 1024;

/// Decode `bytes` (of `format`, or guessed), after checking the size its header claims.
fn load(what: &str, bytes: &[u8], format: Option<ImageFormat>) -> Result<image::DynamicImage, FrameError> {
    let decode = |source| FrameError::Decode { what: what.into(), len: bytes.len(), source };
    let reader = |()| -> Result<image::ImageReader<std::io::Cursor<&[u8]>>, FrameError> {
        let cursor = std::io::Cursor::new(bytes);
        match format {
            Some(f) => Ok(image::ImageReader::with_format(cursor, f)),
            None => {
                image::ImageReader::new(cursor).with_guessed_format().map_err(|e| decode(image::ImageError::IoError(e)))
            }
        }
    };
    let (w, h) = reader(())?.into_dimensions().map_err(decode)?;
    let pixels = u64::from(w) * u64::from(h);
    if w > MAX_SIDE_PX || h > MAX_SIDE_PX || pixels > PIXELS_PER_BYTE * bytes.len() as u64 + 4096 {
        return Err(FrameError::TooLarge { what: what.into(), w, h, len: bytes.len() });
    }
    let mut r = reader(())?;
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(MAX_SIDE_PX);
    limits.max_image_height = Some(MAX_SIDE_PX);
    // The decoded pixels at 16-bit RGBA, and the decoders' working memory beside them.
    limits.max_alloc = Some(16 * pixels + (1 << 20));
    r.limits(limits);
    r.decode().map_err(decode)
}

/// Decode a 16-bit grey PNG depth frame.
pub fn decode_depth(what: &str, bytes: &[u8]) -> Result<DepthFrame, FrameError> {
    let img = load(what, bytes, Some(ImageFormat::Png))?;
    let kind = img.color();
    let image::DynamicImage::ImageLuma16(buf) = img else {
        return Err(FrameError::NotDepth { what: what.into(), kind });
    };
    let (w, h) = buf.dimensions();
    DepthFrame::new(w, h, buf.into_raw())
}

/// Encode a colour frame as PNG (lossless: what the tests and recorded folders use).
pub fn encode_png(img: &RgbImage) -> Result<Vec<u8>, FrameError> {
    let mut out = Vec::new();
    image::codecs::png::PngEncoder::new(&mut out)
        .write_image(img.as_raw(), img.width(), img.height(), image::ExtendedColorType::Rgb8)
        .map_err(|source| FrameError::Encode { what: "PNG colour frame", source })?;
    Ok(out)
}

/// Encode a colour frame as JPEG of `quality` (1–100).
pub fn encode_jpeg(img: &RgbImage, quality: u8) -> Result<Vec<u8>, FrameError> {
    let mut out = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, quality.clamp(1, 100))
        .write_image(img.as_raw(), img.width(), img.height(), image::ExtendedColorType::Rgb8)
        .map_err(|source| FrameError::Encode { what: "JPEG colour frame", source })?;
    Ok(out)
}

/// Encode a depth frame as a 16-bit grey PNG.
pub fn encode_depth(frame: &DepthFrame) -> Result<Vec<u8>, FrameError> {
    let buf: ImageBuffer<Luma<u16>, &[u16]> =
        ImageBuffer::from_raw(frame.width_px, frame.height_px, frame.mm.as_slice()).ok_or(FrameError::Length {
            what: "depth frame".into(),
            got: frame.mm.len(),
            w: frame.width_px,
            h: frame.height_px,
        })?;
    let mut out = Vec::new();
    let bytes: Vec<u8> = buf.as_raw().iter().flat_map(|d| d.to_ne_bytes()).collect();
    image::codecs::png::PngEncoder::new(&mut out)
        .write_image(&bytes, frame.width_px, frame.height_px, image::ExtendedColorType::L16)
        .map_err(|source| FrameError::Encode { what: "PNG depth frame", source })?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_project_to_their_pixels_and_the_nearest_wins() {
        let k = crate::Intrinsics { width_px: 4, height_px: 3, fx_px: 2.0, fy_px: 2.0, cx_px: 2.0, cy_px: 1.5 };
        // On the axis at 1 m: pixel (2, 1); another behind it at 2 m; one left, one behind
        // the camera, one outside.
        let f = DepthFrame::from_points(
            [[0.0, 0.0, 1.0], [0.0, 0.0, 2.0], [-0.5, 0.0, 1.0], [0.0, 0.0, -1.0], [9.0, 0.0, 1.0]],
            &k,
            0.5,
        );
        let at = |u: usize, v: usize| f.mm[v * 4 + u];
        assert_eq!(at(2, 1), 1000);
        assert_eq!(at(1, 1), 1000);
        assert_eq!(f.mm.iter().filter(|d| **d > 0).count(), 2);
        // In ROS's convention a point on a pixel's centre (u = 1 exactly, v = 1) is that pixel,
        // also when rounding puts it a hair below.
        let ros = DepthFrame::from_points([[-0.5 - 1e-9, -0.25, 1.0]], &k, 0.0);
        assert_eq!(ros.mm[4 + 1], 1000);
    }

    #[test]
    fn raw_depth_bytes_round_trip_and_a_wrong_length_is_named() {
        let f = DepthFrame::new(3, 2, vec![0, 1, 255, 256, 4000, 65535]).expect("frame");
        let bytes = f.to_le_bytes();
        assert_eq!(bytes[..6], [0, 0, 1, 0, 255, 0]);
        let back = DepthFrame::from_le_bytes(3, 2, &bytes).expect("back");
        assert_eq!(back.mm, f.mm);
        for cut in [11, 13, 10] {
            let e = DepthFrame::from_le_bytes(3, 2, &vec![0; cut]).expect_err("wrong length").to_string();
            assert!(e.contains(&format!("{cut} bytes for a 3 × 2 frame (12 bytes")), "{e}");
        }
    }

    #[test]
    fn depth_round_trips_through_png() {
        let mm: Vec<u16> = (0..12u16).map(|i| i * 1000 + 7).collect();
        let f = DepthFrame::new(4, 3, mm).expect("frame");
        let back = decode_depth("test", &encode_depth(&f).expect("encode")).expect("decode");
        assert_eq!(back, f);
    }

    #[test]
    fn colour_png_is_not_a_depth_frame() {
        let img = RgbImage::from_pixel(3, 2, image::Rgb([1, 2, 3]));
        let e = decode_depth("x.png", &encode_png(&img).expect("png")).expect_err("colour");
        assert!(e.to_string().contains("16-bit grey"), "{e}");
    }

    #[test]
    fn corrupt_and_truncated_jpegs_are_clear_errors() {
        let img = RgbImage::from_pixel(32, 32, image::Rgb([200, 30, 30]));
        let jpeg = encode_jpeg(&img, 90).expect("jpeg");
        let e = decode_color("frame-0007.jpg", &jpeg[..jpeg.len() / 2]).expect_err("truncated");
        assert!(e.to_string().starts_with("frame-0007.jpg: JPEG of"), "{e}");
        let mut garbled = jpeg.clone();
        for b in &mut garbled[2..40] {
            *b = 0x5A;
        }
        let e = decode_color("frame-0008.jpg", &garbled).expect_err("garbled");
        assert!(e.to_string().starts_with("frame-0008.jpg: cannot decode"), "{e}");
        // Zero padding after the end marker (V4L2 buffers) is fine.
        let mut padded = jpeg;
        padded.extend([0u8; 64]);
        assert_eq!(decode_color("ok.jpg", &padded).expect("padded").dimensions(), (32, 32));
    }

    #[test]
    fn a_header_promising_more_pixels_than_its_bytes_hold_is_refused_before_decoding() {
        // A 1 × 1 PNG whose header is made to say 8000 × 8000 px (its CRC made good): a
        // decoder would allocate 192 MB for it before finding the data missing.
        let mut png = encode_png(&RgbImage::from_pixel(1, 1, image::Rgb([9, 9, 9]))).expect("png");
        png[16..20].copy_from_slice(&8000u32.to_be_bytes());
        png[20..24].copy_from_slice(&8000u32.to_be_bytes());
        let crc = crc32fast::hash(&png[12..29]);
        png[29..33].copy_from_slice(&crc.to_be_bytes());
        let e = decode_color("huge.png", &png).expect_err("refused");
        assert!(matches!(e, FrameError::TooLarge { w: 8000, h: 8000, .. }), "{e}");
        assert!(e.to_string().contains(&format!("8000 × 8000 px frame in {} bytes is refused", png.len())), "{e}");
        assert!(matches!(decode_depth("huge.png", &png), Err(FrameError::TooLarge { .. })));
        // A real frame of the same kind is far inside the bound.
        let img = RgbImage::from_pixel(640, 480, image::Rgb([0, 0, 0]));
        assert_eq!(
            decode_color("black.png", &encode_png(&img).expect("png")).expect("decoded").dimensions(),
            (640, 480)
        );
    }

    #[test]
    fn all_zero_depth_and_wrong_size_are_refused() {
        let f = DepthFrame::new(4, 3, vec![0; 12]).expect("frame");
        assert!(matches!(f.check("d", 4, 3), Err(FrameError::NoReading { pixels: 12, .. })));
        assert!(matches!(f.check("d", 640, 480), Err(FrameError::Size { got_w: 4, want_w: 640, .. })));
        assert!(DepthFrame::new(4, 3, vec![1; 11]).is_err());
    }
}
