//! Writing outputs atomically, and never over an input.
//!
//! A composite, report or match image is either absent or complete: the bytes go to a temporary
//! file in the destination directory (`.<name>.tmp-<pid>-<seq>`, so it is on the same file system
//! and hidden from a casual `ls`), which is flushed, fsynced and then renamed over the final name.
//! An interrupted run therefore never leaves a half-written PNG that a later pipeline stage would
//! trust. On any error the temporary file is removed.

use crate::error::{Error, Result};
use crate::image::{Gray8, Rgb8};
use image::codecs::jpeg::JpegEncoder;
use image::codecs::png::PngEncoder;
use image::codecs::tiff::TiffEncoder;
use image::{ExtendedColorType, ImageEncoder};
use std::fs::{self, File};
use std::io::{Cursor, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// JPEG quality of written composites: high enough that blade-edge detail survives.
pub const JPEG_QUALITY: u8 = 92;

/// The extensions [`write_image_atomic`] understands (case-insensitive).
pub const SUPPORTED_EXTENSIONS: &[&str] = &["png", "jpg", "jpeg", "tif", "tiff"];

#[derive(Clone, Copy)]
enum Format {
    Png,
    Jpeg,
    Tiff,
}

fn format_of(path: &Path) -> Result<Format> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    match ext.as_deref() {
        Some("png") => Ok(Format::Png),
        Some("jpg" | "jpeg") => Ok(Format::Jpeg),
        Some("tif" | "tiff") => Ok(Format::Tiff),
        _ => Err(Error::InvalidInput(format!(
            "{}: unsupported output format; use one of the extensions {}",
            path.display(),
            SUPPORTED_EXTENSIONS.join(", ")
        ))),
    }
}

fn encode(
    path: &Path,
    data: &[u8],
    w: usize,
    h: usize,
    color: ExtendedColorType,
) -> Result<Vec<u8>> {
    let fmt = format_of(path)?;
    if w == 0 || h == 0 {
        return Err(Error::InvalidInput(format!(
            "{}: refusing to write an empty ({w}×{h}) image",
            path.display()
        )));
    }
    let too_big = || {
        Error::InvalidInput(format!(
            "{}: image {w}×{h} is too large to encode",
            path.display()
        ))
    };
    let w32 = u32::try_from(w).map_err(|_| too_big())?;
    let h32 = u32::try_from(h).map_err(|_| too_big())?;
    let mut buf = Vec::new();
    let r = match fmt {
        // Fast deflate: about 30× faster than the default level on a 1080p composite for a few
        // percent more bytes, which is the right trade for flights of thousands of frames.
        Format::Png => PngEncoder::new_with_quality(
            &mut buf,
            image::codecs::png::CompressionType::Fast,
            image::codecs::png::FilterType::Adaptive,
        )
        .write_image(data, w32, h32, color),
        Format::Jpeg => match fast_jpeg(data, w, h, color) {
            Some(bytes) => {
                buf = bytes;
                Ok(())
            }
            None => JpegEncoder::new_with_quality(&mut buf, JPEG_QUALITY)
                .write_image(data, w32, h32, color),
        },
        Format::Tiff => TiffEncoder::new(Cursor::new(&mut buf)).write_image(data, w32, h32, color),
    };
    r.map_err(|e| Error::Processing(format!("{}: cannot encode image: {e}", path.display())))?;
    Ok(buf)
}

/// JPEG through the project's encoder ([`crate::io::jpeg`]: 4:4:4, the same bytes on every
/// CPU). None when it cannot take the image (sides beyond 65535, other colour types), which then
/// goes to the `image` encoder (and its error).
fn fast_jpeg(data: &[u8], w: usize, h: usize, color: ExtendedColorType) -> Option<Vec<u8>> {
    let channels = match color {
        ExtendedColorType::Rgb8 => 3,
        ExtendedColorType::L8 => 1,
        _ => return None,
    };
    crate::io::jpeg::encode(data, w, h, channels, JPEG_QUALITY)
}

/// Encodes `img` in the format named by the extension of `path` (png; jpg/jpeg at quality
/// [`JPEG_QUALITY`]; tif/tiff) and writes it atomically, creating missing parent directories.
pub fn write_image_atomic(path: &Path, img: &Rgb8) -> Result<()> {
    write_bytes_atomic(path, &encode_image(path, img)?)
}

/// The bytes [`write_image_atomic`] would write.
pub fn encode_image(path: &Path, img: &Rgb8) -> Result<Vec<u8>> {
    encode(
        path,
        &img.data,
        img.width,
        img.height,
        ExtendedColorType::Rgb8,
    )
}

fn parent_dir(path: &Path) -> PathBuf {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// A fresh temporary name beside `path`, `.<name>.tmp-<pid>-<seq>`: the name every atomic
/// writer uses, and what [`remove_stale_temporaries`] recognises.
pub fn temp_path(path: &Path) -> PathBuf {
    let mut tmp_name = std::ffi::OsString::from(".");
    tmp_name.push(path.file_name().unwrap_or_else(|| "out".as_ref()));
    tmp_name.push(format!(
        ".tmp-{}-{}",
        std::process::id(),
        SEQ.fetch_add(1, Ordering::Relaxed)
    ));
    parent_dir(path).join(tmp_name)
}

/// Removes the temporary files that a killed writer left in `dir` (never a final name).
pub fn remove_stale_temporaries(dir: &Path) -> usize {
    let Ok(rd) = fs::read_dir(dir) else {
        return 0;
    };
    let mut n = 0;
    for e in rd.flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        if name.starts_with('.') && name.contains(".tmp-") && fs::remove_file(e.path()).is_ok() {
            n += 1;
        }
    }
    n
}

/// As [`write_image_atomic`], for a single-channel image.
pub fn write_gray_atomic(path: &Path, img: &Gray8) -> Result<()> {
    let bytes = encode(
        path,
        &img.data,
        img.width,
        img.height,
        ExtendedColorType::L8,
    )?;
    write_bytes_atomic(path, &bytes)
}

/// Distinguishes concurrent writers inside one process; the pid separates processes.
static SEQ: AtomicU64 = AtomicU64::new(0);

/// Writes `bytes` to `path` atomically (see the module documentation); used for JSON reports and
/// by the image writers.
pub fn write_bytes_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    if path.file_name().is_none() {
        return Err(Error::InvalidInput(format!(
            "{}: output path has no file name",
            path.display()
        )));
    }
    let dir = parent_dir(path);
    fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    let tmp = temp_path(path);

    let result = write_and_sync(&tmp, bytes)
        .and_then(|()| fs::rename(&tmp, path).map_err(|e| Error::io(path, e)));
    match result {
        Ok(()) => {
            sync_dir(&dir);
            Ok(())
        }
        Err(e) => {
            // Best effort: the original error is what the user needs to see.
            let _ = fs::remove_file(&tmp);
            Err(e)
        }
    }
}

fn write_and_sync(tmp: &Path, bytes: &[u8]) -> Result<()> {
    let mut f = fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .open(tmp)
        .map_err(|e| Error::io(tmp, e))?;
    f.write_all(bytes).map_err(|e| Error::io(tmp, e))?;
    f.flush().map_err(|e| Error::io(tmp, e))?;
    f.sync_all().map_err(|e| Error::io(tmp, e))
}

/// Makes the rename itself durable. Not every platform or file system lets a directory be opened
/// or synced, and the file's content is already safe, so failures are ignored.
fn sync_dir(dir: &Path) {
    if cfg!(unix) {
        if let Ok(d) = File::open(dir) {
            let _ = d.sync_all();
        }
    }
}

/// Fails with `InvalidInput` when writing `output` would overwrite one of `inputs`: the same path,
/// or the same file under another name (`..`, relative vs absolute, symlinks; compared after
/// canonicalising when both exist; on Unix also a hard link, by device and inode). The atomic
/// rename would only replace a symlink or hard link itself, but naming an input's alias as the
/// output is a mistake worth stopping before any work is done.
pub fn ensure_distinct(output: &Path, inputs: &[&Path]) -> Result<()> {
    for &input in inputs {
        if same_file(output, input) {
            return Err(Error::InvalidInput(format!(
                "output {} would overwrite the input {}",
                output.display(),
                input.display()
            )));
        }
    }
    Ok(())
}

/// True when `a` and `b` name the same existing file (paths, symlinks or hard links).
pub fn same_file(a: &Path, b: &Path) -> bool {
    if a == b {
        return true;
    }
    match (fs::canonicalize(a), fs::canonicalize(b)) {
        (Ok(ca), Ok(cb)) => ca == cb || same_inode(&ca, &cb),
        // If either does not exist, writing `a` cannot destroy an existing `b`.
        _ => false,
    }
}

#[cfg(unix)]
fn same_inode(a: &Path, b: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (fs::metadata(a), fs::metadata(b)) {
        (Ok(ma), Ok(mb)) => ma.dev() == mb.dev() && ma.ino() == mb.ino(),
        _ => false,
    }
}

#[cfg(not(unix))]
fn same_inode(_: &Path, _: &Path) -> bool {
    false
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::read::{load, Loaded};

    fn pattern(w: usize, h: usize) -> Rgb8 {
        Rgb8::from_vec(w, h, (0..w * h * 3).map(|i| (i * 31 % 256) as u8).collect())
    }

    fn leftovers(dir: &Path) -> Vec<String> {
        fs::read_dir(dir)
            .unwrap()
            .filter_map(|e| e.ok())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.contains(".tmp-"))
            .collect()
    }

    #[test]
    fn lossless_formats_round_trip_and_leave_no_temp_file() {
        let d = tempfile::tempdir().unwrap();
        let img = pattern(13, 7);
        for name in ["a.png", "b.TIF", "c.tiff"] {
            let p = d.path().join(name);
            write_image_atomic(&p, &img).unwrap();
            assert_eq!(load(&p).unwrap(), Loaded::Rgb8(img.clone()), "{name}");
        }
        let p = d.path().join("d.jpeg");
        write_image_atomic(&p, &img).unwrap();
        assert_eq!(load(&p).unwrap().dimensions(), (13, 7));
        let g = Gray8::from_vec(3, 2, vec![1, 2, 3, 4, 5, 6]);
        let p = d.path().join("g.png");
        write_gray_atomic(&p, &g).unwrap();
        assert_eq!(load(&p).unwrap(), Loaded::Gray8(g));
        assert!(leftovers(d.path()).is_empty());
    }

    #[test]
    fn creates_parents_and_replaces_existing_files() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("x/y/report.json");
        write_bytes_atomic(&p, b"{\"a\":1}").unwrap();
        assert_eq!(fs::read(&p).unwrap(), b"{\"a\":1}");
        let big = vec![7u8; 1 << 20];
        write_bytes_atomic(&p, &big).unwrap();
        assert_eq!(fs::read(&p).unwrap(), big);
        assert!(leftovers(&d.path().join("x/y")).is_empty());
    }

    #[test]
    fn unknown_extension_lists_supported_ones() {
        let d = tempfile::tempdir().unwrap();
        for name in ["out.bmp", "out", "out.png.bak"] {
            let e = write_image_atomic(&d.path().join(name), &pattern(2, 2)).unwrap_err();
            assert!(matches!(e, Error::InvalidInput(_)), "{e:?}");
            let msg = e.to_string();
            assert!(
                SUPPORTED_EXTENSIONS.iter().all(|x| msg.contains(x)),
                "{msg}"
            );
        }
        assert!(write_image_atomic(&d.path().join("e.png"), &Rgb8::new(0, 4)).is_err());
        assert_eq!(fs::read_dir(d.path()).unwrap().count(), 0);
    }

    #[test]
    fn failed_write_removes_the_temp_file() {
        let d = tempfile::tempdir().unwrap();
        // The target is a non-empty directory, so the final rename fails after the temp file was
        // written.
        let target = d.path().join("taken.png");
        fs::create_dir(&target).unwrap();
        fs::write(target.join("keep"), b"x").unwrap();
        let e = write_image_atomic(&target, &pattern(2, 2)).unwrap_err();
        assert!(matches!(e, Error::Io { .. }), "{e:?}");
        assert!(leftovers(d.path()).is_empty());
        assert!(write_bytes_atomic(Path::new("/"), b"x").is_err());
    }

    #[test]
    fn refuses_to_overwrite_an_input() {
        let d = tempfile::tempdir().unwrap();
        let rgb = d.path().join("rgb.png");
        let thermal = d.path().join("thermal.tif");
        fs::write(&rgb, b"x").unwrap();
        fs::write(&thermal, b"y").unwrap();
        let inputs = [rgb.as_path(), thermal.as_path()];
        assert!(ensure_distinct(&d.path().join("out.png"), &inputs).is_ok());
        let e = ensure_distinct(&rgb, &inputs).unwrap_err();
        assert!(matches!(e, Error::InvalidInput(_)));
        assert!(e.to_string().contains("rgb.png"));
        // Same file through a `..` detour.
        let sub = d.path().join("sub");
        fs::create_dir(&sub).unwrap();
        assert!(ensure_distinct(&sub.join("../thermal.tif"), &inputs).is_err());
        // Lexically equal paths are refused even if the file does not exist (yet).
        let ghost = d.path().join("ghost.png");
        assert!(ensure_distinct(&ghost, &[ghost.as_path()]).is_err());
        #[cfg(unix)]
        {
            let link = d.path().join("link.png");
            std::os::unix::fs::symlink(&rgb, &link).unwrap();
            assert!(ensure_distinct(&link, &inputs).is_err());
            let hard = d.path().join("hard.png");
            fs::hard_link(&rgb, &hard).unwrap();
            assert!(ensure_distinct(&hard, &inputs).is_err());
        }
    }
}
