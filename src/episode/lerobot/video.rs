//! Camera frames as MP4 video, for a LeRobot dataset's `videos/` folder.
//!
//! Each frame is converted to full-range BT.601 YCbCr 4:2:0 and encoded as
//! one H.264 intra picture by `less-avc` (pure Rust, lossless PCM
//! macroblocks: what is lost is only the chroma subsampling), then muxed
//! into an MP4 track by the `mp4` crate. Every frame is a key frame, so a
//! reader can seek to any episode's `from_timestamp` directly. Episodes are
//! appended to one file, each starting where the previous one ended, and a
//! new file is started once one passes its size limit, as LeRobot does.
//! Files only: no terminal or network I/O.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use less_avc::ycbcr_image::{DataPlane, Planes, YCbCrImage};
use less_avc::{BitDepth, LessEncoder};
use mp4::{AvcConfig, MediaConfig, Mp4Config, Mp4Sample, Mp4Writer, TrackConfig, TrackType};

use super::rolling::{EpisodeFile, RollingFiles};
use super::LeRobotError;
use crate::wire::image::Frame;

/// The codec name LeRobot's `get_video_info` reads back (`video.codec`).
pub const VIDEO_CODEC: &str = "h264";
/// The pixel format a decoder reports for these streams (full range 4:2:0).
pub const VIDEO_PIX_FMT: &str = "yuvj420p";
/// Ticks of the track's clock per frame: the track's timescale is
/// `fps * TICKS_PER_FRAME`, so every frame time is exact.
const TICKS_PER_FRAME: u32 = 1000;

/// One frame as the three planes `less-avc` takes, padded to whole
/// macroblocks (16 luma and 8 chroma rows and columns) by repeating the
/// last row and column.
struct Planes420 {
    y: Vec<u8>,
    cb: Vec<u8>,
    cr: Vec<u8>,
    y_stride: usize,
    c_stride: usize,
}

fn round_up(n: usize, to: usize) -> usize {
    n.div_ceil(to) * to
}

/// Full-range BT.601 (JPEG) luma and chroma of one RGB pixel.
fn ycbcr(r: f32, g: f32, b: f32) -> (f32, f32, f32) {
    let y = 0.299 * r + 0.587 * g + 0.114 * b;
    let cb = 128.0 - 0.168_736 * r - 0.331_264 * g + 0.5 * b;
    let cr = 128.0 + 0.5 * r - 0.418_688 * g - 0.081_312 * b;
    (y, cb, cr)
}

fn to_byte(v: f32) -> u8 {
    v.round().clamp(0.0, 255.0) as u8
}

impl Planes420 {
    /// `frame` (even width and height) as padded 4:2:0 planes; chroma is
    /// the mean over each 2x2 block.
    fn of(frame: &Frame) -> Self {
        let (w, h) = (frame.width as usize, frame.height as usize);
        let (cw, ch) = (w / 2, h / 2);
        let y_stride = round_up(w, 16);
        let c_stride = round_up(cw, 8);
        let mut y = vec![0u8; y_stride * round_up(h, 16)];
        let mut cb = vec![0u8; c_stride * round_up(ch, 8)];
        let mut cr = vec![0u8; c_stride * round_up(ch, 8)];
        let px = |col: usize, row: usize| {
            let i = (row * w + col) * 3;
            ycbcr(
                frame.rgb[i] as f32,
                frame.rgb[i + 1] as f32,
                frame.rgb[i + 2] as f32,
            )
        };
        for row in 0..y.len() / y_stride {
            for col in 0..y_stride {
                y[row * y_stride + col] = to_byte(px(col.min(w - 1), row.min(h - 1)).0);
            }
        }
        for row in 0..cb.len() / c_stride {
            for col in 0..c_stride {
                let (c0, r0) = (2 * col.min(cw - 1), 2 * row.min(ch - 1));
                let (mut sb, mut sr) = (0.0, 0.0);
                for (dc, dr) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                    let (_, b, r) = px(c0 + dc, r0 + dr);
                    sb += b;
                    sr += r;
                }
                cb[row * c_stride + col] = to_byte(sb / 4.0);
                cr[row * c_stride + col] = to_byte(sr / 4.0);
            }
        }
        Planes420 {
            y,
            cb,
            cr,
            y_stride,
            c_stride,
        }
    }

    fn image(&self, width: u32, height: u32) -> YCbCrImage<'_> {
        fn plane(data: &[u8], stride: usize) -> DataPlane<'_> {
            DataPlane {
                data,
                stride,
                bit_depth: BitDepth::Depth8,
            }
        }
        YCbCrImage {
            planes: Planes::YCbCr((
                plane(&self.y, self.y_stride),
                plane(&self.cb, self.c_stride),
                plane(&self.cr, self.c_stride),
            )),
            width,
            height,
        }
    }
}

/// One NAL unit as an MP4 sample wants it: a 4-byte big-endian length,
/// then the unit.
fn length_prefixed(nal: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(nal.len() + 4);
    out.extend_from_slice(&(nal.len() as u32).to_be_bytes());
    out.extend_from_slice(nal);
    out
}

/// An MP4 file being written: one H.264 video track, all intra frames.
pub struct Mp4Video {
    path: PathBuf,
    mp4: Mp4Writer<BufWriter<File>>,
    encoder: Option<LessEncoder>,
    size: (u32, u32),
    fps: u32,
    frames: u64,
    bytes_written: u64,
}

impl Mp4Video {
    /// Start the file at `path` (its folder is created) for frames of
    /// `width` x `height` pixels at `fps` frames per second.
    pub fn create(path: &Path, width: u32, height: u32, fps: u32) -> Result<Self, LeRobotError> {
        if width == 0 || height == 0 || !width.is_multiple_of(2) || !height.is_multiple_of(2) {
            return Err(LeRobotError::field(
                path,
                "camera",
                format!("MP4 video needs an even width and height, found {width}x{height}"),
            ));
        }
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).map_err(LeRobotError::io(parent))?;
        }
        let file = File::create(path).map_err(LeRobotError::io(path))?;
        let brand = |s: &[u8; 4]| mp4::FourCC::from(*s);
        let config = Mp4Config {
            major_brand: brand(b"isom"),
            minor_version: 512,
            compatible_brands: vec![
                brand(b"isom"),
                brand(b"iso2"),
                brand(b"avc1"),
                brand(b"mp41"),
            ],
            timescale: 1000,
        };
        let mp4 = Mp4Writer::write_start(BufWriter::new(file), &config).map_err(mp4_error(path))?;
        Ok(Mp4Video {
            path: path.to_path_buf(),
            mp4,
            encoder: None,
            size: (width, height),
            fps,
            frames: 0,
            bytes_written: 0,
        })
    }

    /// Frames written so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Where the next frame starts [s].
    pub fn duration_s(&self) -> f64 {
        self.frames as f64 / self.fps as f64
    }

    /// Append one frame (the size the file was created for).
    pub fn push(&mut self, frame: &Frame) -> Result<(), LeRobotError> {
        if (frame.width, frame.height) != self.size
            || frame.rgb.len() != (frame.width * frame.height * 3) as usize
        {
            return Err(LeRobotError::field(
                &self.path,
                "camera",
                format!(
                    "every frame {}x{}, found one of {}x{}",
                    self.size.0, self.size.1, frame.width, frame.height
                ),
            ));
        }
        let planes = Planes420::of(frame);
        let image = planes.image(frame.width, frame.height);
        let encoded = match &mut self.encoder {
            Some(encoder) => encoder.encode(&image),
            None => match LessEncoder::new(&image) {
                Ok((initial, encoder)) => {
                    let track = TrackConfig {
                        track_type: TrackType::Video,
                        timescale: self.fps * TICKS_PER_FRAME,
                        language: "und".into(),
                        media_conf: MediaConfig::AvcConfig(AvcConfig {
                            width: self.size.0 as u16,
                            height: self.size.1 as u16,
                            seq_param_set: initial.sps.to_nal_unit(),
                            pic_param_set: initial.pps.to_nal_unit(),
                        }),
                    };
                    self.mp4.add_track(&track).map_err(mp4_error(&self.path))?;
                    self.encoder = Some(encoder);
                    Ok(initial.frame)
                }
                Err(e) => Err(e),
            },
        }
        .map_err(|e| LeRobotError::field(&self.path, "camera", format!("H.264 encoding: {e}")))?;
        let bytes = length_prefixed(&encoded.to_nal_unit());
        self.bytes_written += bytes.len() as u64;
        let sample = Mp4Sample {
            start_time: self.frames * TICKS_PER_FRAME as u64,
            duration: TICKS_PER_FRAME,
            rendering_offset: 0,
            is_sync: true,
            bytes: bytes.into(),
        };
        self.mp4
            .write_sample(1, &sample)
            .map_err(mp4_error(&self.path))?;
        self.frames += 1;
        Ok(())
    }

    /// Write the index and close the file.
    pub fn finish(mut self) -> Result<(), LeRobotError> {
        self.mp4.write_end().map_err(mp4_error(&self.path))?;
        let mut file = self.mp4.into_writer();
        file.flush().map_err(LeRobotError::io(&self.path))?;
        Ok(())
    }
}

fn mp4_error(path: &Path) -> impl FnOnce(mp4::Error) -> LeRobotError + '_ {
    move |e| LeRobotError::field(path, "video", format!("MP4 writing: {e}"))
}

/// Where one episode's frames are in the video files (the
/// `videos/<feature>/...` columns of `meta/episodes`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EpisodeVideo {
    /// The chunk directory's index.
    pub chunk: u64,
    /// The file's index in its chunk.
    pub file: u64,
    /// The episode's first frame in the file [s].
    pub from_s: f64,
    /// The end of its last frame [s].
    pub to_s: f64,
}

impl EpisodeFile for Mp4Video {
    fn bytes(&self) -> u64 {
        self.bytes_written
    }

    fn close(self) -> Result<(), LeRobotError> {
        self.finish()
    }
}

/// The video files of one camera feature, rolled as LeRobot does
/// ([`RollingFiles`]).
pub struct VideoFiles {
    root: PathBuf,
    template: String,
    feature: String,
    size: (u32, u32),
    fps: u32,
    files: RollingFiles<Mp4Video>,
}

impl VideoFiles {
    /// The files of `feature` under `root`, named by the LeRobot path
    /// `template` (`videos/{video_key}/chunk-{chunk_index:03d}/...`); a new
    /// file once one passes `file_limit_bytes`, a new chunk directory every
    /// `chunk_size` files.
    pub fn new(
        root: &Path,
        template: &str,
        feature: &str,
        (width, height): (u32, u32),
        fps: u32,
        (chunk_size, file_limit_bytes): (u64, u64),
    ) -> Self {
        VideoFiles {
            root: root.to_path_buf(),
            template: template.to_string(),
            feature: feature.to_string(),
            size: (width, height),
            fps,
            files: RollingFiles::new(chunk_size, file_limit_bytes),
        }
    }

    /// Append one episode's frames; where they went.
    pub fn write(&mut self, frames: &[Frame]) -> Result<EpisodeVideo, LeRobotError> {
        let (root, template, feature) = (&self.root, &self.template, &self.feature);
        let ((width, height), fps) = (self.size, self.fps);
        let (slot, video) = self.files.current(|slot| {
            let path = root.join(
                super::chunk_file_path(template, slot.chunk, slot.file)
                    .replace("{video_key}", feature),
            );
            Mp4Video::create(&path, width, height, fps)
        })?;
        let from_s = video.duration_s();
        for f in frames {
            video.push(f)?;
        }
        let at = EpisodeVideo {
            chunk: slot.chunk,
            file: slot.file,
            from_s,
            to_s: video.duration_s(),
        };
        self.files.episode_done()?;
        Ok(at)
    }

    /// Close the last file; how many files were written.
    pub fn finish(self) -> Result<usize, LeRobotError> {
        self.files.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(k: u8) -> Frame {
        let (w, h) = (20u32, 12u32);
        let rgb = (0..w * h)
            .flat_map(|i| [(i % w) as u8 * 10, k.wrapping_mul(40), (i / w) as u8 * 20])
            .collect();
        Frame {
            width: w,
            height: h,
            rgb,
        }
    }

    #[test]
    fn grey_is_mid_chroma_and_its_own_luma() {
        let (y, cb, cr) = ycbcr(90.0, 90.0, 90.0);
        assert!((y - 90.0).abs() < 1e-3);
        assert!((cb - 128.0).abs() < 1e-3 && (cr - 128.0).abs() < 1e-3);
    }

    #[test]
    fn planes_are_padded_to_whole_macroblocks() {
        let p = Planes420::of(&frame(1));
        assert_eq!((p.y_stride, p.y.len()), (32, 32 * 16));
        assert_eq!((p.c_stride, p.cb.len()), (16, 16 * 8));
        // The padding repeats the last column: luma of column 19, row 0.
        assert_eq!(p.y[25], p.y[19]);
    }

    #[test]
    fn episodes_append_with_their_times_and_the_file_is_an_mp4() {
        let tmp = tempfile::tempdir().unwrap();
        let template = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4";
        let mut files = VideoFiles::new(tmp.path(), template, "cam", (20, 12), 5, (1000, 1 << 30));
        let a = files.write(&[frame(0), frame(1), frame(2)]).unwrap();
        let b = files.write(&[frame(3), frame(4)]).unwrap();
        assert_eq!(files.finish().unwrap(), 1);
        assert_eq!((a.from_s, a.to_s), (0.0, 0.6));
        assert_eq!((b.chunk, b.file, b.from_s, b.to_s), (0, 0, 0.6, 1.0));
        let bytes = std::fs::read(tmp.path().join("videos/cam/chunk-000/file-000.mp4")).unwrap();
        assert_eq!(&bytes[4..8], b"ftyp");
        let text = String::from_utf8_lossy(&bytes);
        for b in ["moov", "avcC", "stss"] {
            assert!(text.contains(b), "no {b} box");
        }
    }

    #[test]
    fn a_small_limit_rolls_files_and_odd_sizes_are_refused() {
        let tmp = tempfile::tempdir().unwrap();
        let template = "v/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4";
        let mut files = VideoFiles::new(tmp.path(), template, "cam", (20, 12), 5, (2, 1));
        let a = files.write(&[frame(0)]).unwrap();
        let b = files.write(&[frame(1)]).unwrap();
        let c = files.write(&[frame(2)]).unwrap();
        assert_eq!(files.finish().unwrap(), 3);
        assert_eq!(
            [(a.chunk, a.file), (b.chunk, b.file), (c.chunk, c.file)],
            [(0, 0), (0, 1), (1, 0)]
        );
        assert_eq!(c.from_s, 0.0);
        let err = Mp4Video::create(&tmp.path().join("x.mp4"), 21, 12, 5)
            .err()
            .unwrap()
            .to_string();
        assert!(
            err.contains("even width and height") && err.contains("21x12"),
            "{err}"
        );
        let mut video = Mp4Video::create(&tmp.path().join("y.mp4"), 20, 12, 5).unwrap();
        let other = Frame {
            width: 10,
            height: 12,
            rgb: vec![0; 360],
        };
        let err = video.push(&other).unwrap_err().to_string();
        assert!(err.contains("y.mp4") && err.contains("10x12"), "{err}");
    }
}
