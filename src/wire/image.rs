//! Camera frames: decoding the images a robot sends (`sensor_msgs/msg/Image`
//! in any common 8-bit encoding and size, `sensor_msgs/msg/CompressedImage`
//! as JPEG or PNG) into the fixed-size RGB frame kata's autoencoder takes,
//! and the other way for simulators that publish frames. Pure data, no I/O.

use image::imageops::FilterType;
use image::{ImageBuffer, Rgb, RgbImage};

use super::msg::{self, CompressedImage, Header, Image};
use crate::profile::{CameraSpec, ImageFormat};

/// An 8-bit RGB frame, rows top to bottom, three bytes a pixel.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frame {
    /// Columns [px].
    pub width: u32,
    /// Rows [px].
    pub height: u32,
    /// `width * height * 3` bytes, R G B.
    pub rgb: Vec<u8>,
}

/// Why an image message could not be turned into a [`Frame`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ImageError {
    /// `sensor_msgs/msg/Image.encoding` is not one kata reads.
    #[error("image encoding `{0}` is not supported (rgb8, bgr8, rgba8, bgra8, mono8)")]
    Encoding(String),
    /// The sizes in the message do not fit its data.
    #[error("image of {width}x{height} px, step {step} B, encoding {encoding}: {problem}")]
    Layout {
        /// Columns the message claims.
        width: u32,
        /// Rows the message claims.
        height: u32,
        /// Row length it claims [bytes].
        step: u32,
        /// Its encoding.
        encoding: String,
        /// What does not fit.
        problem: String,
    },
    /// A compressed image that did not decode.
    #[error("compressed image (format `{format}`) did not decode: {message}")]
    Decode {
        /// The message's `format` field.
        format: String,
        /// The decoder's message.
        message: String,
    },
    /// The message itself did not decode (CDR).
    #[error("camera message: {0}")]
    Message(String),
}

/// Decode one camera message of `camera` (CDR bytes of an `Image` or a
/// `CompressedImage`, as the profile says) into a frame at the camera's
/// size, with its stamp [s].
pub fn decode_camera(bytes: &[u8], camera: &CameraSpec) -> Result<(f64, Frame), ImageError> {
    let (w, h) = (camera.width_px, camera.height_px);
    match camera.format {
        ImageFormat::Raw => {
            let m = msg::decode::<Image>(bytes).map_err(|e| ImageError::Message(e.to_string()))?;
            Ok((m.header.stamp.as_secs_f64(), frame_from_image(&m, w, h)?))
        }
        ImageFormat::Compressed => {
            let m = msg::decode::<CompressedImage>(bytes)
                .map_err(|e| ImageError::Message(e.to_string()))?;
            Ok((
                m.header.stamp.as_secs_f64(),
                frame_from_compressed(&m, w, h)?,
            ))
        }
    }
}

impl Frame {
    /// A frame of `width` x `height` from `rgb` (`width * height * 3`
    /// bytes), or an error naming the sizes.
    pub fn new(width: u32, height: u32, rgb: Vec<u8>) -> Result<Frame, ImageError> {
        let want = width as usize * height as usize * 3;
        if rgb.len() != want || width == 0 || height == 0 {
            return Err(ImageError::Layout {
                width,
                height,
                step: width * 3,
                encoding: "rgb8".into(),
                problem: format!("{} bytes of pixels, expected {want}", rgb.len()),
            });
        }
        Ok(Frame { width, height, rgb })
    }

    /// This frame scaled to `width` x `height` (the whole view, squashed
    /// where the aspect differs: a Catmull-Rom filter, the same bytes on
    /// every machine). A frame already that size is returned as it is.
    pub fn resized(self, width: u32, height: u32) -> Frame {
        if self.width == width && self.height == height {
            return self;
        }
        let Some(src): Option<RgbImage> = ImageBuffer::from_raw(self.width, self.height, self.rgb)
        else {
            // `Frame::new` checked the length; unreachable, but no panic.
            return Frame {
                width,
                height,
                rgb: vec![0; width as usize * height as usize * 3],
            };
        };
        let out = image::imageops::resize(&src, width, height, FilterType::CatmullRom);
        Frame {
            width,
            height,
            rgb: out.into_raw(),
        }
    }

    /// Pixel `(x, y)` as `[r, g, b]`, `None` outside the frame.
    pub fn pixel(&self, x: u32, y: u32) -> Option<[u8; 3]> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let i = (y as usize * self.width as usize + x as usize) * 3;
        Some([self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]])
    }

    /// The frame as an `rgb8` `sensor_msgs/msg/Image` with `header`.
    pub fn to_image_msg(&self, header: Header) -> Image {
        Image {
            header,
            height: self.height,
            width: self.width,
            encoding: "rgb8".into(),
            is_bigendian: 0,
            step: self.width * 3,
            data: self.rgb.clone(),
        }
    }
}

/// Bytes a pixel and where R, G, B sit in it, for an `Image` encoding.
fn layout_of(encoding: &str) -> Option<(usize, [usize; 3])> {
    match encoding {
        "rgb8" => Some((3, [0, 1, 2])),
        "bgr8" => Some((3, [2, 1, 0])),
        "rgba8" => Some((4, [0, 1, 2])),
        "bgra8" => Some((4, [2, 1, 0])),
        "mono8" | "8UC1" => Some((1, [0, 0, 0])),
        _ => None,
    }
}

/// Decode a `sensor_msgs/msg/Image` (any size; rgb8, bgr8, rgba8, bgra8 or
/// mono8) into an RGB frame of `width` x `height`.
pub fn frame_from_image(msg: &Image, width: u32, height: u32) -> Result<Frame, ImageError> {
    let (bpp, order) =
        layout_of(&msg.encoding).ok_or_else(|| ImageError::Encoding(msg.encoding.clone()))?;
    let layout_err = |problem: String| ImageError::Layout {
        width: msg.width,
        height: msg.height,
        step: msg.step,
        encoding: msg.encoding.clone(),
        problem,
    };
    let (w, h, step) = (msg.width as usize, msg.height as usize, msg.step as usize);
    if w == 0 || h == 0 {
        return Err(layout_err("no pixels".into()));
    }
    if step < w * bpp {
        return Err(layout_err(format!(
            "a row needs {} bytes, step is {step}",
            w * bpp
        )));
    }
    // The last row need only hold its pixels, not a whole step.
    let need = step * (h - 1) + w * bpp;
    if msg.data.len() < need {
        return Err(layout_err(format!(
            "{} bytes of data, need {need}",
            msg.data.len()
        )));
    }
    let mut rgb = Vec::with_capacity(w * h * 3);
    for row in msg.data.chunks(step).take(h) {
        for px in row[..w * bpp].chunks_exact(bpp) {
            rgb.extend(order.iter().map(|&c| px[c]));
        }
    }
    Ok(Frame {
        width: msg.width,
        height: msg.height,
        rgb,
    }
    .resized(width, height))
}

/// Decode a `sensor_msgs/msg/CompressedImage` (JPEG or PNG, told apart by
/// their bytes, whatever `format` says) into an RGB frame of `width` x
/// `height`.
pub fn frame_from_compressed(
    msg: &CompressedImage,
    width: u32,
    height: u32,
) -> Result<Frame, ImageError> {
    let decoded = image::load_from_memory(&msg.data).map_err(|e| ImageError::Decode {
        format: msg.format.clone(),
        message: e.to_string(),
    })?;
    let rgb = decoded.to_rgb8();
    let (w, h) = rgb.dimensions();
    Ok(Frame {
        width: w,
        height: h,
        rgb: rgb.into_raw(),
    }
    .resized(width, height))
}

/// PNG bytes of `frame` (for reports and tests).
pub fn encode_png(frame: &Frame) -> Result<Vec<u8>, ImageError> {
    let mut out = std::io::Cursor::new(Vec::new());
    let img: Option<ImageBuffer<Rgb<u8>, &[u8]>> =
        ImageBuffer::from_raw(frame.width, frame.height, &frame.rgb[..]);
    let img = img.ok_or(ImageError::Layout {
        width: frame.width,
        height: frame.height,
        step: frame.width * 3,
        encoding: "rgb8".into(),
        problem: format!("{} bytes of pixels", frame.rgb.len()),
    })?;
    img.write_to(&mut out, image::ImageOutputFormat::Png)
        .map_err(|e| ImageError::Decode {
            format: "png".into(),
            message: e.to_string(),
        })?;
    Ok(out.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gradient(w: u32, h: u32) -> Frame {
        let mut rgb = Vec::new();
        for y in 0..h {
            for x in 0..w {
                rgb.extend([(x * 255 / w.max(2)) as u8, (y * 255 / h.max(2)) as u8, 77]);
            }
        }
        Frame::new(w, h, rgb).unwrap()
    }

    #[test]
    fn bgr_and_padded_rows_decode_to_rgb() {
        // 2x2 bgr8 with a 2-byte row padding.
        let data = vec![
            3, 2, 1, 6, 5, 4, 0, 0, // row 0: (1,2,3) (4,5,6)
            9, 8, 7, 12, 11, 10, 0, 0, // row 1
        ];
        let msg = Image {
            width: 2,
            height: 2,
            encoding: "bgr8".into(),
            step: 8,
            data,
            ..Image::default()
        };
        let f = frame_from_image(&msg, 2, 2).unwrap();
        assert_eq!(f.rgb, vec![1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12]);
        let mono = Image {
            width: 1,
            height: 1,
            encoding: "mono8".into(),
            step: 1,
            data: vec![42],
            ..Image::default()
        };
        assert_eq!(frame_from_image(&mono, 1, 1).unwrap().rgb, vec![42; 3]);
    }

    #[test]
    fn any_size_is_resized_and_keeps_its_colours() {
        let big = gradient(640, 480);
        let msg = big.to_image_msg(Header::default());
        let f = frame_from_image(&msg, 96, 96).unwrap();
        assert_eq!((f.width, f.height, f.rgb.len()), (96, 96, 96 * 96 * 3));
        // Left is dark red, right bright; top dark green, bottom bright.
        let tl = f.pixel(0, 0).unwrap();
        let br = f.pixel(95, 95).unwrap();
        assert!(tl[0] < 10 && tl[1] < 10, "{tl:?}");
        assert!(br[0] > 240 && br[1] > 240, "{br:?}");
        assert!(f.rgb.chunks(3).all(|p| p[2].abs_diff(77) <= 1));
    }

    #[test]
    fn broken_messages_are_errors_not_panics() {
        let mut msg = gradient(4, 4).to_image_msg(Header::default());
        msg.data.truncate(20);
        assert!(matches!(
            frame_from_image(&msg, 4, 4),
            Err(ImageError::Layout { .. })
        ));
        msg.encoding = "yuv422".into();
        assert_eq!(
            frame_from_image(&msg, 4, 4),
            Err(ImageError::Encoding("yuv422".into()))
        );
        let mut short_step = gradient(4, 4).to_image_msg(Header::default());
        short_step.step = 5;
        assert!(frame_from_image(&short_step, 4, 4).is_err());
        let junk = CompressedImage {
            format: "jpeg".into(),
            data: vec![0xff, 0xd8, 1, 2, 3],
            ..CompressedImage::default()
        };
        assert!(matches!(
            frame_from_compressed(&junk, 96, 96),
            Err(ImageError::Decode { .. })
        ));
        assert!(Frame::new(2, 2, vec![0; 11]).is_err());
    }

    #[test]
    fn png_and_jpeg_round_trip() {
        let f = gradient(32, 24);
        let png = CompressedImage {
            format: "png".into(),
            data: encode_png(&f).unwrap(),
            ..CompressedImage::default()
        };
        assert_eq!(frame_from_compressed(&png, 32, 24).unwrap(), f);
        let mut jpeg = std::io::Cursor::new(Vec::new());
        let img: RgbImage = ImageBuffer::from_raw(32, 24, f.rgb.clone()).unwrap();
        img.write_to(&mut jpeg, image::ImageOutputFormat::Jpeg(95))
            .unwrap();
        let msg = CompressedImage {
            format: "rgb8; jpeg compressed bgr8".into(),
            data: jpeg.into_inner(),
            ..CompressedImage::default()
        };
        let back = frame_from_compressed(&msg, 32, 24).unwrap();
        let err: f64 = back
            .rgb
            .iter()
            .zip(&f.rgb)
            .map(|(a, b)| a.abs_diff(*b) as f64)
            .sum::<f64>()
            / f.rgb.len() as f64;
        assert!(err < 4.0, "mean abs error {err}");
    }
}
