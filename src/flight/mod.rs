//! Flights, not frames: the two streams of a flight (image folders or videos), the time of each
//! frame, and the pairing of thermal with RGB frames by time (METHOD step 2.1). The formats, time
//! sources, the pairing rule and the pair IDs are specified in `docs/FLIGHTS.md`.

mod folder;
pub mod ids;
pub mod reader;
pub mod sync;
pub mod times;
pub mod video;
pub mod zone;

pub use ids::frame_ids;
pub use reader::FrameReader;
pub use sync::{synchronise, Offset, OffsetCandidate, OffsetSearch, Pair, Sync, SyncOptions};

use crate::{Error, Result};
use serde::Serialize;
use std::path::{Path, PathBuf};

crate::named_enum! {
    /// What a stream is read from.
    pub enum SourceKind {
        Folder = "folder",
        Video = "video",
    }
}

crate::named_enum! {
    /// Where a frame's time came from.
    pub enum TimeSource {
        Csv = "csv",
        Exif = "exif",
        /// DJI's XMP `UTCAtExposure` (UTC, microseconds), when every frame has it.
        XmpUtc = "xmp-utc",
        FileName = "file-name",
        VideoPts = "video-pts",
    }
}

/// Where a frame's pixels are.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum FrameLoc {
    File(PathBuf),
    /// `index` is the frame's position in decode (= presentation) order.
    Video {
        path: PathBuf,
        index: usize,
    },
}

/// One frame of a stream.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Frame {
    /// Folder: position in the stream's time order. Video: position in decode order (equal to
    /// time order unless a CSV reorders the frames).
    pub index: usize,
    /// Seconds on the stream's own clock.
    pub t: f64,
    /// The file name, or `"<video file name>#<index>"`.
    pub name: String,
    pub loc: FrameLoc,
}

/// The frames of one camera, in time order (ties: by name, then index).
#[derive(Clone, Debug, Serialize)]
pub struct Stream {
    pub source: PathBuf,
    pub kind: SourceKind,
    pub time_source: TimeSource,
    pub frames: Vec<Frame>,
    /// Video only: frame size (width, height), the container's average frame rate, and FFmpeg's
    /// name of the pixel format.
    pub size: Option<(usize, usize)>,
    pub fps: Option<f64>,
    pub pixel_format: Option<String>,
    /// Frames of the source left out because the times CSV does not list them.
    pub ignored: Vec<String>,
    /// Caveats worth showing the user (coarse time resolution, frames sharing a time).
    pub notes: Vec<String>,
}

/// The image extensions taken from a folder (case-insensitive).
pub const IMAGE_EXTENSIONS: &[&str] = &["png", "jpg", "jpeg", "tif", "tiff"];

pub(crate) fn has_image_extension(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| IMAGE_EXTENSIONS.iter().any(|x| e.eq_ignore_ascii_case(x)))
}

/// Opens a folder of images or a video file. Frame times come from `times_csv` when given,
/// otherwise (folders) from EXIF when every frame has it, else from the file names when every
/// name matches a documented pattern, or (videos) from the presentation timestamps.
pub fn open_stream(src: &Path, times_csv: Option<&Path>) -> Result<Stream> {
    let meta = std::fs::metadata(src).map_err(|e| Error::io(src, e))?;
    let mut stream = if meta.is_dir() {
        folder::open_folder(src, times_csv)?
    } else if has_image_extension(src) {
        return Err(Error::InvalidInput(format!(
            "{}: is an image, not a folder or a video; give the folder that holds the frames",
            src.display()
        )));
    } else {
        video::open_video(src, times_csv)?
    };
    sort_frames(&mut stream.frames);
    if stream.kind == SourceKind::Folder {
        for (i, f) in stream.frames.iter_mut().enumerate() {
            f.index = i;
        }
    }
    note_shared_times(&mut stream);
    Ok(stream)
}

pub(crate) fn sort_frames(frames: &mut [Frame]) {
    frames.sort_by(|a, b| {
        a.t.total_cmp(&b.t)
            .then_with(|| a.name.cmp(&b.name))
            .then_with(|| a.index.cmp(&b.index))
    });
}

/// Frames of one camera that share a time cannot be told apart by time; the pairing then falls
/// back on its tie rule, which the user should know about.
fn note_shared_times(stream: &mut Stream) {
    let shared = stream
        .frames
        .windows(2)
        .filter(|w| w[0].t == w[1].t)
        .count();
    if shared > 0 {
        let first = stream
            .frames
            .windows(2)
            .find(|w| w[0].t == w[1].t)
            .map(|w| format!("{} and {}", w[0].name, w[1].name))
            .unwrap_or_default();
        stream.notes.push(format!(
            "{shared} frame(s) share their time with the previous frame (first: {first}); \
             among them the pairing goes by name order"
        ));
    }
}

/// A video frame's name: `"<video file name>#<index>"`.
pub fn video_frame_name(video: &Path, index: usize) -> String {
    let file = video
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| video.display().to_string());
    format!("{file}#{index}")
}
