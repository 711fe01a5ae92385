//! The optional composite video of a flight: the finished composites in time order, each shown
//! for as long as the flight's clock says, through FFmpeg's concat demuxer.
use crate::rundb::StoredPair;
use crate::{Error, Result};
use std::path::Path;
use std::process::Command;

/// Shown duration of each frame: the time to the next finished pair (the last one repeats the
/// median of the others).
pub fn durations(times: &[f64]) -> Vec<f64> {
    let mut d: Vec<f64> = times.windows(2).map(|w| (w[1] - w[0]).max(1e-3)).collect();
    let mut sorted = d.clone();
    sorted.sort_by(f64::total_cmp);
    let last = sorted.get(sorted.len() / 2).copied().unwrap_or(0.1);
    if !times.is_empty() {
        d.push(last);
    }
    d
}

pub fn write_video(pairs: &[StoredPair], dir: &Path, out: &Path) -> Result<()> {
    let done: Vec<&StoredPair> = pairs
        .iter()
        .filter(|p| p.status == crate::rundb::PairStatus::Done && p.output.is_some())
        .collect();
    if done.is_empty() {
        return Err(Error::Processing(
            "no finished composites to encode into a video".into(),
        ));
    }
    let times: Vec<f64> = done.iter().map(|p| p.t).collect();
    // The concat demuxer's quoting: the path in single quotes, each quote as '\''.
    let mut files = Vec::with_capacity(done.len());
    for p in &done {
        let rel = dir.join(p.output.as_deref().unwrap_or_default());
        let abs = std::fs::canonicalize(&rel).map_err(|e| Error::io(&rel, e))?;
        files.push(abs.display().to_string().replace('\'', "'\\''"));
    }
    let mut list = String::new();
    for (f, d) in files.iter().zip(durations(&times)) {
        list.push_str(&format!("file '{f}'\nduration {d:.6}\n"));
    }
    // The demuxer applies the last duration only when the file is listed once more.
    if let Some(f) = files.last() {
        list.push_str(&format!("file '{f}'\n"));
    }
    let list_path = crate::io::write::temp_path(&dir.join("video-list.txt"));
    std::fs::write(&list_path, list).map_err(|e| Error::io(&list_path, e))?;
    // ffmpeg picks the container from the extension, so the temporary name keeps it.
    let ext = out.extension().and_then(|e| e.to_str()).unwrap_or("mp4");
    let mut tmp = crate::io::write::temp_path(out).into_os_string();
    tmp.push(".");
    tmp.push(ext);
    let tmp = std::path::PathBuf::from(tmp);
    let status = Command::new("ffmpeg")
        .args([
            "-nostdin",
            "-loglevel",
            "error",
            "-y",
            "-f",
            "concat",
            "-safe",
            "0",
            "-i",
        ])
        .arg(&list_path)
        .args([
            "-vf",
            "scale=trunc(iw/2)*2:trunc(ih/2)*2,format=yuv420p",
            "-fps_mode",
            "vfr",
        ])
        .arg(&tmp)
        .status();
    let _ = std::fs::remove_file(&list_path);
    match status {
        Ok(s) if s.success() => std::fs::rename(&tmp, out).map_err(|e| Error::io(out, e)),
        Ok(s) => {
            let _ = std::fs::remove_file(&tmp);
            Err(Error::Processing(format!(
                "ffmpeg could not encode {} ({s})",
                out.display()
            )))
        }
        Err(e) => Err(Error::Processing(format!(
            "encoding the composites into a video needs ffmpeg on the PATH \
             (Debian: apt-get install ffmpeg): {e}"
        ))),
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn durations_follow_the_clock() {
        let d = super::durations(&[0.0, 0.1, 0.3, 0.4]);
        assert_eq!(d.len(), 4);
        assert!((d[0] - 0.1).abs() < 1e-9 && (d[1] - 0.2).abs() < 1e-9);
        assert!((d[3] - 0.1).abs() < 1e-9);
    }
}
