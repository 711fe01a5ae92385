//! TEMPORARY local stub with the agreed API (replaced by the flight branch).
use crate::image::Rgb8;
use crate::Result;
use std::path::{Path, PathBuf};
#[derive(Clone, Debug)]
pub enum SourceKind {
    Folder,
    Video,
}
#[derive(Clone, Debug)]
pub struct Frame {
    pub index: usize,
    pub t: f64,
    pub name: String,
    pub loc: FrameLoc,
}
#[derive(Clone, Debug)]
pub enum FrameLoc {
    File(PathBuf),
    Video { path: PathBuf, index: usize },
}
#[derive(Clone, Debug)]
pub enum TimeSource {
    Csv,
    Exif,
    FileName,
    VideoPts,
}
impl std::fmt::Display for TimeSource {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "csv")
    }
}
pub struct Stream {
    pub source: PathBuf,
    pub kind: SourceKind,
    pub time_source: TimeSource,
    pub frames: Vec<Frame>,
    pub size: Option<(usize, usize)>,
    pub fps: Option<f64>,
}
pub fn open_stream(_src: &Path, _times_csv: Option<&Path>) -> Result<Stream> {
    todo!()
}
pub enum Offset {
    Given(f64),
    Estimate,
}
pub struct SyncOptions {
    pub offset: Offset,
    pub tolerance_s: Option<f64>,
    pub max_offset_s: f64,
}
#[derive(Clone, Debug)]
pub struct Pair {
    pub id: String,
    pub t: f64,
    pub thermal: Frame,
    pub rgb: Frame,
    pub dt: f64,
}
pub struct Sync {
    pub pairs: Vec<Pair>,
    pub unpaired_thermal: Vec<Frame>,
    pub unpaired_rgb: Vec<Frame>,
    pub offset_s: f64,
    pub offset_estimated: bool,
    pub tolerance_s: f64,
}
pub fn synchronise(_thermal: &Stream, _rgb: &Stream, _opts: &SyncOptions) -> Result<Sync> {
    todo!()
}
pub struct FrameReader;
impl FrameReader {
    pub fn new(_s: &Stream) -> Result<Self> {
        todo!()
    }
    pub fn read(&mut self, _f: &Frame) -> Result<Rgb8> {
        todo!()
    }
}
