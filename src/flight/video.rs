//! Videos through the `ffprobe` and `ffmpeg` programs (Debian package `ffmpeg`): timestamps from
//! the packets of the first video stream, frames as raw RGB over a pipe.
//!
//! Frame k of a stream is the k-th frame in presentation order: the packets' timestamps sorted
//! ascending, which is the order in which `ffmpeg -fps_mode passthrough` hands decoded frames
//! out (passthrough neither drops nor duplicates frames to reach a constant rate, so the frame count
//! equals the packet count).
//!
//! Decoding keeps the coded frame size (`-noautorotate`: a rotation tag is not applied). Videos
//! in a gray format deeper than 8 bits are decoded as 16-bit gray, others as 8-bit RGB.
use super::times::read_times_csv;
use super::{video_frame_name, Frame, FrameLoc, SourceKind, Stream, TimeSource};
use crate::io::read::MAX_SIDE;
use crate::{Error, Result};
use std::collections::HashMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command, Stdio};
use std::thread::JoinHandle;

pub(crate) const FFPROBE: &str = "ffprobe";
/// The FFmpeg program that decodes (and, in the tests, writes) videos, looked up on `PATH`.
pub const FFMPEG: &str = "ffmpeg";

/// The option that keeps every frame with its own timestamp: `-fps_mode passthrough` from
/// FFmpeg 5.1 (where `-vsync` became deprecated), `-vsync passthrough` before. A version string
/// that does not parse is a git build, i.e. recent. Asks the installed `ffmpeg` once per process.
pub fn passthrough_option() -> &'static str {
    static OPT: std::sync::OnceLock<&'static str> = std::sync::OnceLock::new();
    OPT.get_or_init(|| {
        let out = Command::new(FFMPEG)
            .arg("-version")
            .stdin(Stdio::null())
            .output()
            .ok();
        let text = out
            .map(|o| String::from_utf8_lossy(&o.stdout).into_owned())
            .unwrap_or_default();
        match ffmpeg_version(&text) {
            Some(v) if v < (5, 1) => "-vsync",
            _ => "-fps_mode",
        }
    })
}

fn ffmpeg_version(text: &str) -> Option<(u32, u32)> {
    let v = text.split_whitespace().nth(2)?;
    let v = v.strip_prefix('n').unwrap_or(v);
    let mut parts = v.split(|c: char| !c.is_ascii_digit());
    let major = parts.next()?.parse().ok()?;
    let minor = parts.next().and_then(|m| m.parse().ok()).unwrap_or(0);
    Some((major, minor))
}

/// What `ffprobe` says about the first video stream.
#[derive(Clone, Debug, PartialEq)]
pub struct VideoInfo {
    pub width: usize,
    pub height: usize,
    /// The container's average frame rate, when it states one.
    pub fps: Option<f64>,
    /// FFmpeg's name of the decoded pixel format (`yuv420p`, `gray16le`, ...).
    pub pixel_format: Option<String>,
    /// Presentation timestamps in seconds, ascending: `pts[k]` is frame k's time.
    pub pts: Vec<f64>,
}

pub(crate) fn missing_program(program: &str) -> Error {
    Error::InvalidInput(format!(
        "`{program}` was not found: videos are read with FFmpeg's programs; install them \
         (Debian/Ubuntu: `apt-get install ffmpeg`) or give folders of frames instead"
    ))
}

pub(crate) fn spawn_error(program: &str, e: std::io::Error) -> Error {
    if e.kind() == std::io::ErrorKind::NotFound {
        missing_program(program)
    } else {
        Error::Processing(format!("cannot run `{program}`: {e}"))
    }
}

fn parse_rate(s: &str) -> Option<f64> {
    let (n, d) = s.split_once('/').unwrap_or((s, "1"));
    let (n, d): (f64, f64) = (n.trim().parse().ok()?, d.trim().parse().ok()?);
    (n > 0.0 && d > 0.0).then_some(n / d)
}

fn probe_json(program: &str, path: &Path, entries: &str) -> Result<serde_json::Value> {
    let out = Command::new(program)
        .args([
            "-v",
            "error",
            "-select_streams",
            "v:0",
            "-show_entries",
            entries,
        ])
        .args(["-of", "json"])
        .arg(path)
        .stdin(Stdio::null())
        .output()
        .map_err(|e| spawn_error(program, e))?;
    if !out.status.success() {
        let msg = String::from_utf8_lossy(&out.stderr);
        return Err(Error::InvalidInput(format!(
            "{}: not a readable video ({program}: {})",
            path.display(),
            msg.trim()
        )));
    }
    serde_json::from_slice(&out.stdout).map_err(|e| {
        Error::Processing(format!(
            "{}: cannot parse {program} output: {e}",
            path.display()
        ))
    })
}

/// Frame size, rate and presentation timestamps of the first video stream of `path`.
pub fn probe(path: &Path) -> Result<VideoInfo> {
    probe_with(FFPROBE, path)
}

pub(crate) fn probe_with(program: &str, path: &Path) -> Result<VideoInfo> {
    let v = probe_json(
        program,
        path,
        "stream=width,height,avg_frame_rate,pix_fmt:packet=pts_time",
    )?;
    let stream = v["streams"]
        .get(0)
        .ok_or_else(|| Error::InvalidInput(format!("{}: has no video stream", path.display())))?;
    let dim = |k: &str| {
        stream[k]
            .as_u64()
            .filter(|&d| d > 0 && d <= MAX_SIDE as u64)
    };
    let (Some(w), Some(h)) = (dim("width"), dim("height")) else {
        return Err(Error::InvalidInput(format!(
            "{}: video frame size {}×{} is missing or out of range (1..={MAX_SIDE})",
            path.display(),
            stream["width"],
            stream["height"]
        )));
    };
    let fps = stream["avg_frame_rate"].as_str().and_then(parse_rate);
    let pixel_format = stream["pix_fmt"].as_str().map(str::to_string);
    let packet_pts: Option<Vec<f64>> = v["packets"]
        .as_array()
        .map(|ps| {
            ps.iter()
                .map(|p| p["pts_time"].as_str().and_then(|s| s.parse().ok()))
                .collect::<Option<Vec<f64>>>()
        })
        .unwrap_or(Some(Vec::new()));
    let mut pts = match packet_pts {
        Some(p) => p,
        // Some containers leave packet timestamps unset; the decoder's best-effort timestamps
        // cost a decode pass but are always there.
        None => frame_pts(program, path)?,
    };
    if pts.is_empty() {
        return Err(Error::InvalidInput(format!(
            "{}: the video stream has no frames",
            path.display()
        )));
    }
    if let Some(k) = pts.iter().position(|t| !t.is_finite()) {
        return Err(Error::InvalidInput(format!(
            "{}: frame {k} has no usable timestamp",
            path.display()
        )));
    }
    pts.sort_by(f64::total_cmp);
    Ok(VideoInfo {
        width: w as usize,
        height: h as usize,
        fps,
        pixel_format,
        pts,
    })
}

/// A gray format deeper than 8 bits (`gray10le`, `gray16be`, `grayf32le`, `ya16le`, ...): such a
/// video is decoded as 16-bit gray so that thermal counts keep their depth.
pub fn is_deep_gray(pixel_format: &str) -> bool {
    (pixel_format.starts_with("gray") && pixel_format != "gray") || pixel_format.starts_with("ya16")
}

fn frame_pts(program: &str, path: &Path) -> Result<Vec<f64>> {
    let v = probe_json(program, path, "frame=best_effort_timestamp_time")?;
    let frames = v["frames"].as_array().cloned().unwrap_or_default();
    frames
        .iter()
        .enumerate()
        .map(|(k, f)| {
            f["best_effort_timestamp_time"]
                .as_str()
                .and_then(|s| s.parse().ok())
                .ok_or_else(|| {
                    Error::InvalidInput(format!("{}: frame {k} has no timestamp", path.display()))
                })
        })
        .collect()
}

pub(crate) fn open_video(path: &Path, times_csv: Option<&Path>) -> Result<Stream> {
    let info = probe(path)?;
    let mut stream = Stream {
        source: path.to_path_buf(),
        kind: SourceKind::Video,
        time_source: TimeSource::VideoPts,
        frames: Vec::new(),
        size: Some((info.width, info.height)),
        fps: info.fps,
        pixel_format: info.pixel_format.clone(),
        ignored: Vec::new(),
        notes: Vec::new(),
    };
    let frame = |index: usize, t: f64| Frame {
        index,
        t,
        name: video_frame_name(path, index),
        loc: FrameLoc::Video {
            path: path.to_path_buf(),
            index,
        },
    };
    let Some(csv) = times_csv else {
        stream.frames = info
            .pts
            .iter()
            .enumerate()
            .map(|(k, &t)| frame(k, t))
            .collect();
        return Ok(stream);
    };
    stream.time_source = TimeSource::Csv;
    let canon = std::fs::canonicalize(path).map_err(|e| Error::io(path, e))?;
    let mut listed: HashMap<usize, usize> = HashMap::new();
    for row in read_times_csv(csv)? {
        let here = |m: String| {
            Error::InvalidInput(format!(
                "{}: line {}: {}: {m}",
                csv.display(),
                row.line,
                row.path
            ))
        };
        let (file, idx) = row
            .path
            .rsplit_once('#')
            .ok_or_else(|| here("a video frame is named `VIDEO#INDEX`".into()))?;
        let same = std::fs::canonicalize(file).is_ok_and(|c| c == canon);
        if !same {
            return Err(here(format!(
                "not a frame of {} (paths are relative to the working directory)",
                path.display()
            )));
        }
        let index: usize = idx
            .parse()
            .ok()
            .filter(|&i| i < info.pts.len())
            .ok_or_else(|| {
                here(format!(
                    "`{idx}` is not a frame index of this video (0..{})",
                    info.pts.len()
                ))
            })?;
        if let Some(first) = listed.insert(index, row.line) {
            return Err(here(format!("the same frame as line {first}")));
        }
        stream.frames.push(frame(index, row.t));
    }
    stream.ignored = (0..info.pts.len())
        .filter(|k| !listed.contains_key(k))
        .map(|k| video_frame_name(path, k))
        .collect();
    if !stream.ignored.is_empty() {
        stream.notes.push(format!(
            "{} frame(s) of {} are not in {} and were left out",
            stream.ignored.len(),
            path.display(),
            csv.display()
        ));
    }
    Ok(stream)
}

/// What the decoder pipe carries per pixel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum PipeFormat {
    Rgb24,
    /// 16-bit gray, native byte order.
    Gray16,
}

impl PipeFormat {
    fn name(self) -> &'static str {
        match self {
            PipeFormat::Rgb24 => "rgb24",
            PipeFormat::Gray16 if cfg!(target_endian = "little") => "gray16le",
            PipeFormat::Gray16 => "gray16be",
        }
    }
    fn bytes_per_pixel(self) -> usize {
        match self {
            PipeFormat::Rgb24 => 3,
            PipeFormat::Gray16 => 2,
        }
    }
}

/// One running `ffmpeg` that writes the frames of a video, in order, as packed pixels.
pub(crate) struct Decoder {
    path: PathBuf,
    child: Child,
    stdout: ChildStdout,
    stderr: Option<JoinHandle<Vec<u8>>>,
    /// Index of the next frame the pipe will deliver.
    next: usize,
    frame_bytes: usize,
    expected: usize,
}

impl Decoder {
    pub(crate) fn spawn(
        program: &str,
        path: &Path,
        size: (usize, usize),
        format: PipeFormat,
        expected: usize,
    ) -> Result<Self> {
        // -noautorotate: frames keep the coded size that ffprobe reports, so the byte count per
        // frame is known; a rotation tag would otherwise swap width and height.
        let mut child = Command::new(program)
            .args(["-v", "error", "-nostdin", "-noautorotate", "-i"])
            .arg(path)
            .args(["-map", "0:v:0", "-an", "-sn", "-dn"])
            .args([passthrough_option(), "passthrough"])
            // The probed size, forced: a stream that changes size midway is scaled rather than
            // misread as a shifted byte stream.
            .args(["-s", &format!("{}x{}", size.0, size.1)])
            .args(["-f", "rawvideo", "-pix_fmt", format.name(), "-"])
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| spawn_error(program, e))?;
        let stdout = child.stdout.take().expect("stdout is piped");
        let mut err = child.stderr.take().expect("stderr is piped");
        // Drained on a thread so a chatty ffmpeg cannot block on a full stderr pipe; only the
        // start is kept for the message.
        let stderr = std::thread::spawn(move || {
            let mut keep = Vec::new();
            let mut buf = [0u8; 4096];
            while let Ok(n) = err.read(&mut buf) {
                if n == 0 {
                    break;
                }
                if keep.len() < 16 << 10 {
                    keep.extend_from_slice(&buf[..n]);
                }
            }
            keep
        });
        Ok(Decoder {
            path: path.to_path_buf(),
            child,
            stdout,
            stderr: Some(stderr),
            next: 0,
            frame_bytes: size.0 * size.1 * format.bytes_per_pixel(),
            expected,
        })
    }

    pub(crate) fn next_index(&self) -> usize {
        self.next
    }

    /// Reads frames until frame `index` is in `buf` (`index >= next_index()`).
    pub(crate) fn read_to(&mut self, index: usize, buf: &mut Vec<u8>) -> Result<()> {
        debug_assert!(index >= self.next);
        buf.resize(self.frame_bytes, 0);
        while self.next <= index {
            if let Err(e) = self.stdout.read_exact(buf) {
                return Err(self.ended(index, e));
            }
            self.next += 1;
        }
        Ok(())
    }

    fn ended(&mut self, index: usize, e: std::io::Error) -> Error {
        let _ = self.child.kill();
        let status = self.child.wait().ok();
        let msg = self
            .stderr
            .take()
            .and_then(|h| h.join().ok())
            .map(|b| String::from_utf8_lossy(&b).trim().to_string())
            .unwrap_or_default();
        let how = if e.kind() == std::io::ErrorKind::UnexpectedEof {
            format!("ffmpeg ended after {} frame(s)", self.next)
        } else {
            format!(
                "reading ffmpeg's output failed after {} frame(s): {e}",
                self.next
            )
        };
        Error::Processing(format!(
            "{}: {how} while frame {index} was asked for (ffprobe counted {}){}{}",
            self.path.display(),
            self.expected,
            status
                .filter(|s| !s.success())
                .map(|s| format!("; ffmpeg {s}"))
                .unwrap_or_default(),
            if msg.is_empty() {
                String::new()
            } else {
                format!(": {msg}")
            }
        ))
    }
}

impl Drop for Decoder {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        if let Some(h) = self.stderr.take() {
            let _ = h.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn versions() {
        assert_eq!(
            ffmpeg_version("ffmpeg version 5.1.9-0+deb12u1 Copyright"),
            Some((5, 1))
        );
        assert_eq!(
            ffmpeg_version("ffmpeg version 4.4.2-0ubuntu0.22.04.1"),
            Some((4, 4))
        );
        assert_eq!(
            ffmpeg_version("ffmpeg version n7.0 Copyright"),
            Some((7, 0))
        );
        assert_eq!(
            ffmpeg_version("ffmpeg version N-112345-gabc Copyright"),
            None
        );
    }

    #[test]
    fn deep_gray_formats() {
        for f in ["gray16le", "gray10be", "grayf32le", "ya16le"] {
            assert!(is_deep_gray(f), "{f}");
        }
        for f in ["gray", "yuv420p", "rgb24", "ya8", "bgr0"] {
            assert!(!is_deep_gray(f), "{f}");
        }
    }

    #[test]
    fn rates() {
        assert_eq!(parse_rate("30000/1001"), Some(30000.0 / 1001.0));
        assert_eq!(parse_rate("25"), Some(25.0));
        assert_eq!(parse_rate("0/0"), None);
        assert_eq!(parse_rate("x"), None);
    }

    #[test]
    fn a_missing_program_names_the_debian_package() {
        let d = tempfile::tempdir().unwrap();
        let e = probe_with("irfuse-no-such-ffprobe", &d.path().join("v.mp4")).unwrap_err();
        assert!(matches!(e, Error::InvalidInput(_)), "{e:?}");
        let m = e.to_string();
        assert!(
            m.contains("irfuse-no-such-ffprobe") && m.contains("apt-get install ffmpeg"),
            "{m}"
        );
        let e = Decoder::spawn(
            "irfuse-no-such-ffmpeg",
            Path::new("v.mp4"),
            (2, 2),
            PipeFormat::Rgb24,
            1,
        )
        .err()
        .unwrap();
        assert!(e.to_string().contains("apt-get install ffmpeg"), "{e}");
    }
}
