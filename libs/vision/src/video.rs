//! `source = "video"` and `source = "rtsp"`: frames of a video file or an RTSP stream, decoded
//! by OpenCV's videoio (its FFmpeg backend) and stamped by the stream's own timestamps.
//! ([`Stream`]), and written ([`Writer`]): the camera node's `video` and `rtsp` sources and
//! `plumb video`. Here because plumb-vision is the one crate that links OpenCV.

use opencv::core::{Mat, Vector};
use opencv::prelude::*;
use opencv::{imgproc, videoio};

/// What went wrong with a video: the file or stream, and what.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct VideoError(String);

impl From<opencv::Error> for VideoError {
    fn from(e: opencv::Error) -> Self {
        Self(format!("OpenCV videoio: {e}"))
    }
}

type Result<T> = std::result::Result<T, VideoError>;

macro_rules! bail {
    ($($arg:tt)*) => { return Err(VideoError(format!($($arg)*))) };
}

/// How long opening a stream (FFmpeg analyses an RTSP stream for ~3 s), and then waiting for one
/// frame, may take before it counts as gone.
const OPEN_TIMEOUT_MS: i32 = 10_000;
const READ_TIMEOUT_MS: i32 = 1000;

/// Whether an open capture's decoder codes colour at a lower resolution than luma, from its
/// pixel format (FFmpeg's tag for it: `I420`, `Y42B`, `NV12`, …; FFV1 from RGB and 4:4:4 streams
/// give none of these). When the backend does not say, a stream is taken as subsampled: H.264,
/// H.265 and Motion JPEG streams almost always are.
fn decoder_subsamples_chroma(cap: &videoio::VideoCapture) -> bool {
    let tag = cap.get(videoio::CAP_PROP_CODEC_PIXEL_FORMAT).unwrap_or(0.0);
    if !(tag.is_finite() && tag > 0.0) {
        return true;
    }
    let code = (tag as u32).to_le_bytes();
    const SUBSAMPLED: [&[u8; 4]; 10] =
        [b"I420", b"IYUV", b"YV12", b"NV12", b"NV21", b"J420", b"Y42B", b"J422", b"YUY2", b"UYVY"];
    SUBSAMPLED.iter().any(|t| **t == code)
}

/// An open video file or stream, with the frame last read.
pub struct Stream {
    cap: videoio::VideoCapture,
    frame: Mat,
    /// The frame read at open (to check its size), handed out by the first [`Stream::next_frame`].
    pending: Option<i64>,
    size: (u32, u32),
    /// The last frame's presentation time, and the stream's nominal frame period.
    last_pts_ns: Option<i64>,
    period_ns: i64,
    /// Whether the decoder reports chroma at a lower resolution than luma (read once, at open).
    chroma_subsampled: bool,
}

impl Stream {
    /// Opens `target` (a file path or an `rtsp://` URL) and reads its first frame, which must be
    /// `size` (the rig's width × height). A `live` stream's first frame is not handed out:
    /// FFmpeg gives it no presentation time (it reads as the second's).
    pub fn open(target: &str, size: (u32, u32), live: bool) -> Result<Self> {
        let params = Vector::<i32>::from_slice(&[
            videoio::CAP_PROP_OPEN_TIMEOUT_MSEC,
            OPEN_TIMEOUT_MS,
            videoio::CAP_PROP_READ_TIMEOUT_MSEC,
            READ_TIMEOUT_MS,
        ]);
        let cap = videoio::VideoCapture::from_file_with_params(target, videoio::CAP_FFMPEG, &params)
            .map_err(|e| VideoError(format!("{target}: OpenCV videoio: {e}")))?;
        if !cap.is_opened()? {
            bail!("{target}: cannot be opened (no such file, no stream at that address, or a format FFmpeg does not read)");
        }
        let fps = cap.get(videoio::CAP_PROP_FPS).unwrap_or(0.0);
        let period_ns = if fps.is_finite() && fps > 0.0 { (1e9 / fps).round() as i64 } else { 1 };
        let chroma_subsampled = decoder_subsamples_chroma(&cap);
        let mut s =
            Self { cap, frame: Mat::default(), pending: None, size, last_pts_ns: None, period_ns, chroma_subsampled };
        match s.read()? {
            // The second frame's time is the first's: the stream's times start from there.
            Some(_) if live => s.last_pts_ns = None,
            Some(pts_ns) => s.pending = Some(pts_ns),
            None => bail!("{target}: no frame in it"),
        }
        let (w, h) = (s.frame.cols(), s.frame.rows());
        if (w as u32, h as u32) != size {
            bail!("{target}: frames are {w}×{h}, the rig says {}×{}", size.0, size.1);
        }
        Ok(s)
    }

    /// Reads one frame; its presentation time, ns from the stream's start, or `None` at the end
    /// (a file) or when nothing came within the read timeout (a stream).
    fn read(&mut self) -> Result<Option<i64>> {
        if !self.cap.read(&mut self.frame)? || self.frame.empty() {
            return Ok(None);
        }
        let pts_ms = self.cap.get(videoio::CAP_PROP_POS_MSEC)?;
        let pts_ns = if pts_ms.is_finite() && pts_ms >= 0.0 { (pts_ms * 1e6).round() as i64 } else { 0 };
        // A presentation time that does not advance is one FFmpeg did not give: the frames
        // drained from the decoder at the end of a file read as 0. Such a frame follows the last
        // by one period of the stream's nominal rate.
        let pts_ns = match self.last_pts_ns {
            Some(last) if pts_ns <= last => last + self.period_ns,
            _ => pts_ns,
        };
        self.last_pts_ns = Some(pts_ns);
        Ok(Some(pts_ns))
    }

    /// The next frame's presentation time (its pixels are then [`Stream::copy_into`]'s).
    pub fn next_frame(&mut self) -> Result<Option<i64>> {
        match self.pending.take() {
            Some(pts_ns) => Ok(Some(pts_ns)),
            None => self.read(),
        }
    }

    /// Whether the stream codes its colour at a lower resolution than its luma (see
    /// [`decoder_subsamples_chroma`]).
    pub fn chroma_subsampled(&self) -> bool {
        self.chroma_subsampled
    }

    /// Whether the last frame's colours are all grey (a grey video decodes as equal B, G, R).
    pub fn is_grey(&self) -> bool {
        match (self.frame.channels(), self.frame.data_bytes()) {
            (1, _) => true,
            (3, Ok(px)) => px.chunks_exact(3).all(|c| c[0] == c[1] && c[1] == c[2]),
            _ => false,
        }
    }

    /// Writes the last frame into `out` as `bytes_per_pixel` 1 (luma; exactly the level of a
    /// grey frame, or of a raw mosaic stored as grey) or 3 (RGB). `false` when the frame is not
    /// what was opened (its size or layout changed mid-stream).
    pub fn copy_into(&self, bytes_per_pixel: usize, out: &mut [u8]) -> bool {
        let (w, h) = (self.size.0 as usize, self.size.1 as usize);
        if (self.frame.cols() as usize, self.frame.rows() as usize) != (w, h) || out.len() != w * h * bytes_per_pixel {
            return false;
        }
        let (rows, cols) = (self.frame.rows(), self.frame.cols());
        match (self.frame.channels(), bytes_per_pixel) {
            (1, 1) => match self.frame.data_bytes() {
                Ok(px) if px.len() == out.len() => out.copy_from_slice(px),
                _ => return false,
            },
            // OpenCV's conversions, straight into `out` (SIMD; BGR → grey in fixed point whose
            // weights sum to one, so a grey frame keeps its levels exactly).
            (3, 1) => {
                let Ok(mut dst) = Mat::new_rows_cols_with_data_mut::<u8>(rows, cols, out) else { return false };
                if imgproc::cvt_color(&self.frame, &mut dst, imgproc::COLOR_BGR2GRAY, 0).is_err() {
                    return false;
                }
            }
            (3, 3) => {
                let Ok(mut dst) = Mat::new_rows_cols_with_bytes_mut::<opencv::core::Vec3b>(rows, cols, out) else {
                    return false;
                };
                if imgproc::cvt_color(&self.frame, &mut dst, imgproc::COLOR_BGR2RGB, 0).is_err() {
                    return false;
                }
            }
            _ => return false,
        }
        true
    }
}

/// A codec that [`Writer`] encodes with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Codec {
    /// FFV1, lossless, in Matroska: a recording that measures as its frames did.
    Ffv1,
    /// Motion JPEG at a quality (0–100), as many IP cameras send.
    Mjpeg(u8),
    /// H.264 (libx264 through FFmpeg, its default rate control).
    H264,
}

impl Codec {
    /// `ffv1`, `mjpeg` (quality 90), `mjpeg:Q`, or `h264`.
    pub fn parse(s: &str) -> std::result::Result<Self, String> {
        match s.split_once(':') {
            None if s == "ffv1" => Ok(Self::Ffv1),
            None if s == "h264" => Ok(Self::H264),
            None if s == "mjpeg" => Ok(Self::Mjpeg(90)),
            Some(("mjpeg", q)) => match q.parse::<u8>() {
                Ok(q) if q <= 100 => Ok(Self::Mjpeg(q)),
                _ => Err(format!("codec {s:?}: the quality must be 0–100")),
            },
            _ => Err(format!("codec {s:?} is not one of ffv1, mjpeg, mjpeg:QUALITY, h264")),
        }
    }

    /// The file name extension of its container.
    pub fn extension(self) -> &'static str {
        match self {
            Self::Ffv1 | Self::H264 => "mkv",
            Self::Mjpeg(_) => "avi",
        }
    }

    fn fourcc(self) -> opencv::Result<i32> {
        match self {
            Self::Ffv1 => videoio::VideoWriter::fourcc('F', 'F', 'V', '1'),
            Self::Mjpeg(_) => videoio::VideoWriter::fourcc('M', 'J', 'P', 'G'),
            Self::H264 => videoio::VideoWriter::fourcc('H', '2', '6', '4'),
        }
    }
}

/// A video file being written, one frame at a time, at a constant rate.
pub struct Writer {
    writer: videoio::VideoWriter,
    mat: Mat,
    size: (u32, u32),
}

impl Writer {
    /// Creates `path` for `size` frames at `fps`; `colour` frames are RGB, else grey.
    pub fn create(path: &std::path::Path, codec: Codec, fps: f64, size: (u32, u32), colour: bool) -> Result<Self> {
        let name = path.display().to_string();
        let (Ok(w), Ok(h)) = (i32::try_from(size.0), i32::try_from(size.1)) else {
            bail!("{name}: {}×{} is too large", size.0, size.1)
        };
        // Motion JPEG through OpenCV's own writer: FFmpeg's, through OpenCV, ignores the quality.
        // That writer fails on grey frames (OpenCV 4.6), so it is given grey as equal B, G, R.
        let mjpeg = matches!(codec, Codec::Mjpeg(_));
        let backend = if mjpeg { videoio::CAP_OPENCV_MJPEG } else { videoio::CAP_FFMPEG };
        let colour = colour || mjpeg;
        let mut writer = videoio::VideoWriter::new_with_backend(
            &name,
            backend,
            codec.fourcc()?,
            fps,
            opencv::core::Size::new(w, h),
            colour,
        )
        .map_err(|e| VideoError(format!("{name}: OpenCV videoio: {e}")))?;
        if !writer.is_opened()? {
            bail!("{name}: FFmpeg cannot write {codec:?} at {w}×{h}");
        }
        if let Codec::Mjpeg(q) = codec {
            if !writer.set(videoio::VIDEOWRITER_PROP_QUALITY, f64::from(q))? {
                bail!("{name}: the Motion JPEG writer did not take quality {q}");
            }
        }
        let typ = if colour { opencv::core::CV_8UC3 } else { opencv::core::CV_8UC1 };
        let mat = Mat::new_rows_cols_with_default(h, w, typ, opencv::core::Scalar::all(0.0))?;
        Ok(Self { writer, mat, size })
    }

    /// Appends a frame: `w × h` grey levels, or RGB triples for a colour file.
    pub fn write(&mut self, pixels: &[u8]) -> Result<()> {
        let n = (self.size.0 * self.size.1) as usize;
        let dst = self.mat.data_bytes_mut()?;
        match (pixels.len(), dst.len()) {
            (p, d) if p == n && d == n => dst.copy_from_slice(pixels),
            (p, d) if p == n && d == 3 * n => {
                for (d, &g) in dst.chunks_exact_mut(3).zip(pixels) {
                    d.fill(g);
                }
            }
            // OpenCV's frames are BGR.
            (p, d) if p == 3 * n && d == 3 * n => {
                for (d, s) in dst.chunks_exact_mut(3).zip(pixels.chunks_exact(3)) {
                    d.copy_from_slice(&[s[2], s[1], s[0]]);
                }
            }
            (p, d) => bail!("a frame of {p} bytes for a video of {d}-byte frames"),
        }
        self.writer.write(&self.mat)?;
        Ok(())
    }

    /// Finishes the file (its index and trailer).
    pub fn finish(mut self) -> Result<()> {
        self.writer.release()?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test
    use super::*;

    /// A colour video of a few frames in `codec`, opened again: whether its chroma is subsampled.
    fn written_and_read(codec: Codec) -> bool {
        let (w, h) = (64u32, 48u32);
        let path =
            std::env::temp_dir().join(format!("plumb-chroma-{}-{codec:?}.{}", std::process::id(), codec.extension()));
        let mut writer = Writer::create(&path, codec, 10.0, (w, h), true).unwrap();
        let frame: Vec<u8> = (0..w * h).flat_map(|i| [(i % 251) as u8, 90, (i % 7 * 30) as u8]).collect();
        for _ in 0..4 {
            writer.write(&frame).unwrap();
        }
        writer.finish().unwrap();
        let stream = Stream::open(&path.display().to_string(), (w, h), false).unwrap();
        let subsampled = stream.chroma_subsampled();
        let _ = std::fs::remove_file(&path);
        subsampled
    }

    #[test]
    fn a_streams_chroma_sampling_comes_from_its_decoder() {
        // H.264 and Motion JPEG through FFmpeg carry 4:2:0; FFV1 from RGB keeps every pixel's colour.
        assert!(written_and_read(Codec::H264));
        assert!(written_and_read(Codec::Mjpeg(90)));
        assert!(!written_and_read(Codec::Ffv1));
    }
}
