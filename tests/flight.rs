//! Flights: frame times from CSV, EXIF, file names and video timestamps; pairing by time with a
//! given or estimated clock offset; dropped and duplicated frames; video decoding.
use crate::common;

use common::synth::{
    write_flight, write_jpeg_with_exif, ExifStamp, FlightSpec, FlightTruth, SynthTimes,
};
use irfuse::flight::times::calendar_seconds;
use irfuse::flight::{
    open_stream, synchronise, Frame, FrameLoc, FrameReader, Offset, SourceKind, Stream, Sync,
    SyncOptions, TimeSource,
};
use irfuse::Error;
use std::path::{Path, PathBuf};
use std::process::Command;

fn open_truth(t: &FlightTruth) -> (Stream, Stream) {
    (
        open_stream(&t.thermal, t.thermal_times.as_deref()).unwrap(),
        open_stream(&t.rgb, t.rgb_times.as_deref()).unwrap(),
    )
}

fn names(frames: &[Frame]) -> Vec<String> {
    frames.iter().map(|f| f.name.clone()).collect()
}

fn pair_names(s: &Sync) -> Vec<(String, String)> {
    s.pairs
        .iter()
        .map(|p| (p.thermal.name.clone(), p.rgb.name.clone()))
        .collect()
}

/// The pairing is the truth, frame for frame, and every frame is accounted for once.
fn assert_truth(s: &Sync, t: &FlightTruth, thermal: &Stream, rgb: &Stream) {
    assert_eq!(pair_names(s), t.pairs);
    assert_eq!(names(&s.unpaired_thermal), t.unpaired_thermal);
    assert_eq!(names(&s.unpaired_rgb), t.unpaired_rgb);
    assert_eq!(
        s.pairs.len() + s.unpaired_thermal.len(),
        thermal.frames.len()
    );
    assert_eq!(s.pairs.len() + s.unpaired_rgb.len(), rgb.frames.len());
    let (lo, hi) = t.tolerance_range_s;
    assert!(
        s.tolerance_s >= lo && s.tolerance_s < hi,
        "tolerance {} outside {lo}..{hi}",
        s.tolerance_s
    );
    for p in &s.pairs {
        assert!(p.dt.abs() <= s.tolerance_s);
        assert!((p.t - (p.thermal.t + s.offset_s)).abs() < 1e-9);
        assert!((p.dt - (p.rgb.t - p.t)).abs() < 1e-9);
    }
}

/// Frames at a quarter of the default area: for tests about times, not pixels.
fn small() -> FlightSpec {
    FlightSpec {
        thermal_size: (80, 64),
        rgb_size: (160, 120),
        ..FlightSpec::default()
    }
}

fn given(offset: f64) -> SyncOptions {
    SyncOptions {
        offset: Offset::Given(offset),
        ..SyncOptions::default()
    }
}

#[test]
fn csv_flight_pairs_exactly_at_the_given_offset() {
    let d = tempfile::tempdir().unwrap();
    let t = write_flight(d.path(), &FlightSpec::default()).unwrap();
    let (th, rg) = open_truth(&t);
    assert_eq!(th.kind, SourceKind::Folder);
    assert_eq!(th.time_source, TimeSource::Csv);
    assert_eq!(th.time_source.to_string(), "csv");
    let times = |s: &Stream| -> Vec<(String, f64)> {
        s.frames.iter().map(|f| (f.name.clone(), f.t)).collect()
    };
    assert_eq!(times(&th), t.thermal_frames);
    assert_eq!(times(&rg), t.rgb_frames);
    for (k, f) in th.frames.iter().enumerate() {
        assert_eq!(f.index, k);
        assert!(matches!(&f.loc, FrameLoc::File(p) if p.ends_with(&f.name)));
    }
    let s = synchronise(&th, &rg, &given(t.offset_s)).unwrap();
    assert!(!s.offset_estimated && s.search.is_none());
    assert_eq!(s.offset_s, t.offset_s);
    assert_truth(&s, &t, &th, &rg);
    // Default tolerance: half the finer median frame interval (about 0.1 s here).
    assert!((s.tolerance_s - 0.05).abs() < 0.01, "{}", s.tolerance_s);
    // IDs are the thermal stems.
    for p in &s.pairs {
        assert_eq!(format!("{}.png", p.id), p.thermal.name);
    }
}

#[test]
fn the_offset_is_estimated_from_the_times() {
    let d = tempfile::tempdir().unwrap();
    for (k, offset) in [2.5, -7.25, 0.0].into_iter().enumerate() {
        let spec = FlightSpec {
            captures: 80,
            offset_s: offset,
            seed: 10 + k as u64,
            ..small()
        };
        let t = write_flight(&d.path().join(k.to_string()), &spec).unwrap();
        let (th, rg) = open_truth(&t);
        let s = synchronise(&th, &rg, &SyncOptions::default()).unwrap();
        assert!(s.offset_estimated);
        // Stamp noise 0.5 ms per camera, averaged over ~75 pairs.
        assert!(
            (s.offset_s - t.offset_s).abs() < 5e-4,
            "offset {} vs {}",
            s.offset_s,
            t.offset_s
        );
        assert_truth(&s, &t, &th, &rg);
        let search = s.search.as_ref().unwrap();
        assert!(!search.ambiguous, "{search:?}");
        assert_eq!(search.best.pairs, s.pairs.len());
        // The refined offset is the mean dt of its pairs: their mean dt is now zero (to the
        // 0.2 µs that f64 keeps of times around 1.7e9 s).
        let mean: f64 = s.pairs.iter().map(|p| p.dt).sum::<f64>() / s.pairs.len() as f64;
        assert!(mean.abs() < 1e-6, "{mean}");
    }
}

#[test]
fn dropped_and_duplicated_frames_are_listed_not_lost() {
    let d = tempfile::tempdir().unwrap();
    let spec = FlightSpec {
        dropped_thermal: vec![0, 7],
        dropped_rgb: vec![13, 14, 39],
        duplicated_thermal: vec![20, 30],
        duplicated_rgb: vec![25, 30],
        ..small()
    };
    let t = write_flight(d.path(), &spec).unwrap();
    let (th, rg) = open_truth(&t);
    let s = synchronise(&th, &rg, &SyncOptions::default()).unwrap();
    assert_truth(&s, &t, &th, &rg);
    // Thermal: 40 − 2 dropped + 2 copies; its frames of triggers 13, 14, 39 and the copy of 20
    // have no partner; the copies of 30 pair with each other.
    assert_eq!(th.frames.len(), 40);
    assert_eq!(s.unpaired_thermal.len(), 4);
    // RGB: 40 − 3 + 2 copies + 5 extra; unpaired: triggers 0 and 7, the copy of 25, the extras.
    assert_eq!(rg.frames.len(), 44);
    assert_eq!(s.unpaired_rgb.len(), 8);
    assert_eq!(s.pairs.len(), 36);
    // At an offset far off nothing pairs, and every frame is reported.
    let s = synchronise(&th, &rg, &given(t.offset_s + 100.0)).unwrap();
    assert!(s.pairs.is_empty());
    assert_eq!(names(&s.unpaired_thermal), names(&th.frames));
    assert_eq!(names(&s.unpaired_rgb), names(&rg.frames));
    // Half a frame interval off, frames pair with their neighbours' partners, still all counted.
    let s = synchronise(&th, &rg, &given(t.offset_s + 0.05)).unwrap();
    assert_ne!(pair_names(&s), t.pairs);
    assert_eq!(s.pairs.len() + s.unpaired_thermal.len(), 40);
    assert_eq!(s.pairs.len() + s.unpaired_rgb.len(), 44);
}

#[test]
fn pairing_is_deterministic_and_ids_are_stable() {
    let d = tempfile::tempdir().unwrap();
    let t = write_flight(d.path(), &small()).unwrap();
    let (th, rg) = open_truth(&t);
    let a = synchronise(&th, &rg, &SyncOptions::default()).unwrap();
    let b = synchronise(&th, &rg, &SyncOptions::default()).unwrap();
    assert_eq!(a, b);
    let (th2, rg2) = open_truth(&t);
    assert_eq!(th2.frames, th.frames);
    assert_eq!(synchronise(&th2, &rg2, &SyncOptions::default()).unwrap(), a);
    // A shard of the thermal stream, another offset, a thinner RGB stream: same IDs.
    let id_of = |s: &Sync| -> Vec<(String, String)> {
        s.pairs
            .iter()
            .map(|p| (p.thermal.name.clone(), p.id.clone()))
            .collect()
    };
    let all = id_of(&a);
    let mut shard = th.clone();
    shard.frames.retain(|f| f.index % 3 == 1);
    let mut thin = rg.clone();
    thin.frames
        .retain(|f| f.name.ends_with("0.png") || f.name.ends_with("1.png"));
    let other = synchronise(&shard, &thin, &given(t.offset_s + 0.003)).unwrap();
    assert!(!other.pairs.is_empty());
    for (name, id) in id_of(&other) {
        assert!(all.contains(&(name.clone(), id.clone())), "{name} → {id}");
    }
    let ids: std::collections::HashSet<_> = a.pairs.iter().map(|p| &p.id).collect();
    assert_eq!(ids.len(), a.pairs.len());
}

#[test]
fn csv_errors_name_the_file_and_line() {
    let d = tempfile::tempdir().unwrap();
    let t = write_flight(d.path(), &small()).unwrap();
    let csv = t.thermal_times.clone().unwrap();
    let text = std::fs::read_to_string(&csv).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let bad = d.path().join("bad.csv");
    let open_with = |content: &str| {
        std::fs::write(&bad, content).unwrap();
        open_stream(&t.thermal, Some(&bad))
    };
    let msg = |r: irfuse::Result<Stream>| {
        let e = r.unwrap_err();
        assert!(matches!(e, Error::InvalidInput(_)), "{e:?}");
        e.to_string()
    };
    // A frame listed but not on disk.
    let m = msg(open_with(&format!(
        "{}\n{}\n{}/nope.png,1.0\n",
        lines[0],
        lines[1],
        t.thermal.display()
    )));
    assert!(
        m.contains("bad.csv: line 3") && m.contains("nope.png: no such file"),
        "{m}"
    );
    // The RGB CSV given for the thermal folder.
    let m = msg(open_stream(&t.thermal, t.rgb_times.as_deref()));
    assert!(m.contains("line 2") && m.contains("not an image of"), "{m}");
    let m = msg(open_with("file,time\na.png,1\n"));
    assert!(
        m.contains("line 1: expected the header `path,timestamp`"),
        "{m}"
    );
    let m = msg(open_with(&format!(
        "{}\n{}\n{}\n",
        lines[0], lines[1], lines[1]
    )));
    assert!(
        m.contains("line 3") && m.contains("already listed on line 2"),
        "{m}"
    );
    let row = lines[1].rsplit_once(',').unwrap().0;
    let m = msg(open_with(&format!("{}\n{row},12:00\n", lines[0])));
    assert!(
        m.contains("line 2: `12:00` is not a time in seconds"),
        "{m}"
    );
    // The same frame under two spellings of its path.
    let name = Path::new(row).file_name().unwrap().to_str().unwrap();
    let detour = t.thermal.join("..").join("thermal").join(name);
    let m = msg(open_with(&format!(
        "{}\n{row},1\n{},2\n",
        lines[0],
        detour.display()
    )));
    assert!(m.contains("the same frame as line 2"), "{m}");
    // Frames the CSV leaves out are ignored and listed.
    let s = open_with(&format!("{}\n{}\n{}\n", lines[0], lines[5], lines[3])).unwrap();
    assert_eq!(s.frames.len(), 2);
    assert_eq!(s.ignored.len(), t.thermal_frames.len() - 2);
    assert!(
        s.notes.iter().any(|n| n.contains("left out")),
        "{:?}",
        s.notes
    );
    assert!(s.frames[0].t < s.frames[1].t);
    // Missing CSV.
    let e = open_stream(&t.thermal, Some(&d.path().join("none.csv"))).unwrap_err();
    assert!(
        matches!(e, Error::Io { .. }) && e.to_string().contains("none.csv"),
        "{e}"
    );
}

#[test]
fn stream_sources_are_checked() {
    let d = tempfile::tempdir().unwrap();
    let e = open_stream(&d.path().join("missing"), None).unwrap_err();
    assert!(matches!(e, Error::Io { .. }), "{e:?}");
    let m = open_stream(d.path(), None).unwrap_err().to_string();
    assert!(
        m.contains("no image files (png, jpg, jpeg, tif, tiff)"),
        "{m}"
    );
    let img = d.path().join("a.png");
    irfuse::io::write::write_image_atomic(&img, &irfuse::image::Rgb8::new(4, 4)).unwrap();
    let m = open_stream(&img, None).unwrap_err().to_string();
    assert!(m.contains("is an image, not a folder or a video"), "{m}");
    // Not a time in sight: the message names the first frame and the way out.
    let m = open_stream(d.path(), None).unwrap_err().to_string();
    assert!(
        m.contains("no time for a.png: no EXIF data") && m.contains("times CSV"),
        "{m}"
    );
    // A text file named like a video.
    let v = d.path().join("clip.mp4");
    std::fs::write(&v, b"not a video").unwrap();
    let e = open_stream(&v, None).unwrap_err();
    assert!(
        matches!(e, Error::InvalidInput(_)) && e.to_string().contains("clip.mp4"),
        "{e}"
    );
}

#[test]
fn exif_times_are_read_and_paired() {
    let d = tempfile::tempdir().unwrap();
    let spec = FlightSpec {
        times: SynthTimes::Exif,
        ..small()
    };
    let t = write_flight(d.path(), &spec).unwrap();
    let (th, rg) = open_truth(&t);
    assert_eq!(
        (th.time_source, rg.time_source),
        (TimeSource::Exif, TimeSource::Exif)
    );
    for (f, (name, time)) in th.frames.iter().zip(&t.thermal_frames) {
        assert_eq!(&f.name, name);
        assert!((f.t - time).abs() < 1e-6, "{} {} {}", f.name, f.t, time);
    }
    let s = synchronise(&th, &rg, &SyncOptions::default()).unwrap();
    assert!((s.offset_s - t.offset_s).abs() < 1e-3);
    assert_truth(&s, &t, &th, &rg);

    // Time-zone offset and sub-seconds; a frame without sub-seconds gets a note.
    let e = d.path().join("exif");
    let img = irfuse::image::Rgb8::new(16, 16);
    let stamp = |dt: &str, sub: Option<&str>, off: Option<&str>| ExifStamp {
        date_time: dt.into(),
        subsec: sub.map(Into::into),
        offset: off.map(Into::into),
    };
    write_jpeg_with_exif(
        &e.join("a.jpg"),
        &img,
        &stamp("2023:06:12 16:23:01", Some("5"), Some("+02:00")),
    )
    .unwrap();
    write_jpeg_with_exif(
        &e.join("b.jpg"),
        &img,
        &stamp("2023:06:12 14:23:02", Some("25"), None),
    )
    .unwrap();
    write_jpeg_with_exif(
        &e.join("c.jpg"),
        &img,
        &stamp("2023:06:12 14:23:03", None, Some("-00:30")),
    )
    .unwrap();
    let s = open_stream(&e, None).unwrap();
    let base = calendar_seconds(2023, 6, 12, 14, 23, 1).unwrap();
    let got: Vec<(String, f64)> = s
        .frames
        .iter()
        .map(|f| (f.name.clone(), f.t - base))
        .collect();
    assert_eq!(got[0].0, "a.jpg");
    assert!((got[0].1 - 0.5).abs() < 1e-6, "{got:?}");
    assert!((got[1].1 - 1.25).abs() < 1e-6, "{got:?}");
    assert!((got[2].1 - 1802.0).abs() < 1e-6, "{got:?}");
    assert!(
        s.notes.iter().any(|n| n.contains("whole-second")),
        "{:?}",
        s.notes
    );
    // The decoder still reads the frames.
    let mut r = FrameReader::new(&s);
    assert_eq!(r.read(&s.frames[0]).unwrap().width, 16);

    // One frame without EXIF and without a time in its name: named in the error.
    irfuse::io::write::write_image_atomic(&e.join("d.jpg"), &img).unwrap();
    let m = open_stream(&e, None).unwrap_err().to_string();
    assert!(m.contains("no time for d.jpg: no EXIF"), "{m}");
}

#[test]
fn file_name_times_are_read_and_paired() {
    let d = tempfile::tempdir().unwrap();
    let spec = FlightSpec {
        times: SynthTimes::FileName,
        offset_s: -1.75,
        ..small()
    };
    let t = write_flight(d.path(), &spec).unwrap();
    let (th, rg) = open_truth(&t);
    assert_eq!(th.time_source, TimeSource::FileName);
    assert!(
        th.frames[0].name.starts_with("T_00000_2023"),
        "{}",
        th.frames[0].name
    );
    for (f, (name, time)) in th.frames.iter().zip(&t.thermal_frames) {
        assert_eq!((&f.name, f.t), (name, *time));
    }
    let s = synchronise(&th, &rg, &SyncOptions::default()).unwrap();
    assert!((s.offset_s - t.offset_s).abs() < 1e-3);
    assert_truth(&s, &t, &th, &rg);

    // DJI names carry whole seconds: both frames of a capture share the stamp, and the pairing
    // at offset 0 needs a tolerance of at least half the shot interval.
    let dji = d.path().join("dji");
    let img = irfuse::image::Rgb8::new(8, 8);
    for (k, stamp) in ["20230612142301", "20230612142303", "20230612142305"]
        .iter()
        .enumerate()
    {
        for band in ["T", "W"] {
            let p = dji
                .join(band)
                .join(format!("DJI_{stamp}_{:04}_{band}.png", k + 1));
            irfuse::io::write::write_image_atomic(&p, &img).unwrap();
        }
    }
    let (th, rg) = (
        open_stream(&dji.join("T"), None).unwrap(),
        open_stream(&dji.join("W"), None).unwrap(),
    );
    assert_eq!(th.time_source, TimeSource::FileName);
    assert!(th.notes.iter().any(|n| n.contains("whole-second")));
    assert_eq!(th.frames[1].t - th.frames[0].t, 2.0);
    let s = synchronise(&th, &rg, &given(0.0)).unwrap();
    assert_eq!(s.tolerance_s, 1.0);
    assert_eq!(s.pairs.len(), 3);
    assert_eq!(s.pairs[2].id, "DJI_20230612142305_0003_T");
    assert_eq!(s.pairs[2].rgb.name, "DJI_20230612142305_0003_W.png");
}

fn have_ffmpeg() -> bool {
    Command::new("ffmpeg").arg("-version").output().is_ok()
        && Command::new("ffprobe").arg("-version").output().is_ok()
}

#[test]
fn videos_pair_by_timestamps_and_decode_exactly() {
    assert!(
        have_ffmpeg(),
        "ffmpeg and ffprobe are needed (apt-get install ffmpeg)"
    );
    let d = tempfile::tempdir().unwrap();
    let spec = FlightSpec {
        captures: 30,
        thermal_video: true,
        rgb_video: true,
        duplicated_rgb: vec![],
        ..FlightSpec::default()
    };
    let tv = write_flight(&d.path().join("video"), &spec).unwrap();
    let (th, rg) = open_truth(&tv);
    assert_eq!(
        (th.kind, th.time_source),
        (SourceKind::Video, TimeSource::VideoPts)
    );
    assert_eq!(th.size, Some((160, 128)));
    assert_eq!(rg.size, Some((320, 240)));
    let got: Vec<(String, f64)> = th.frames.iter().map(|f| (f.name.clone(), f.t)).collect();
    assert_eq!(got.len(), tv.thermal_frames.len());
    for ((n, t), (tn, tt)) in got.iter().zip(&tv.thermal_frames) {
        assert_eq!(n, tn);
        assert!((t - tt).abs() < 1e-9, "{n}: {t} vs {tt}");
    }
    assert_eq!(th.frames[3].name, "thermal.mkv#3");
    let s = synchronise(&th, &rg, &SyncOptions::default()).unwrap();
    assert!(
        (s.offset_s - tv.offset_s).abs() < 1e-3,
        "{} vs {}",
        s.offset_s,
        tv.offset_s
    );
    assert_truth(&s, &tv, &th, &rg);
    assert_eq!(
        s.pairs[0].id,
        format!("thermal-f{:06}", s.pairs[0].thermal.index)
    );

    // The same flight as folders: identical pixels, frame for frame in time order.
    let folders = FlightSpec {
        thermal_video: false,
        rgb_video: false,
        ..spec.clone()
    };
    let tf = write_flight(&d.path().join("folders"), &folders).unwrap();
    let (fth, frg) = open_truth(&tf);
    assert_eq!(fth.frames.len(), th.frames.len());
    let mut vr = FrameReader::new(&th);
    let mut fr = FrameReader::new(&fth);
    for k in (0..th.frames.len()).step_by(3) {
        let v = vr.read_thermal(&th.frames[k]).unwrap();
        let f = fr.read_thermal(&fth.frames[k]).unwrap();
        assert_eq!(v.kind, "video");
        assert!(v.gray == f.gray, "thermal frame {k} differs");
    }
    assert_eq!(vr.restarts(), 0);
    let mut vr = FrameReader::new(&rg);
    let mut fr = FrameReader::new(&frg);
    let last = rg.frames.len() - 1;
    for k in [0, 1, 7, last, 2] {
        assert!(
            vr.read(&rg.frames[k]).unwrap() == fr.read(&frg.frames[k]).unwrap(),
            "rgb {k}"
        );
    }
    // Asking for frame 2 after the last restarted the decoder once.
    assert_eq!(vr.restarts(), 1);
    // Beyond the end: a clear error, and the reader still works afterwards.
    let mut ghost = rg.frames[last].clone();
    ghost.loc = FrameLoc::Video {
        path: rg.source.clone(),
        index: last + 5,
    };
    let m = vr.read(&ghost).unwrap_err().to_string();
    assert!(
        m.contains("ffmpeg ended after") && m.contains(&format!("ffprobe counted {}", last + 1)),
        "{m}"
    );
    assert!(vr.read(&rg.frames[0]).is_ok());
    // A frame of another stream is refused.
    assert!(vr.read(&th.frames[0]).is_err());
}

#[test]
fn a_video_pairs_with_calendar_timed_photos() {
    assert!(
        have_ffmpeg(),
        "ffmpeg and ffprobe are needed (apt-get install ffmpeg)"
    );
    // The video's clock starts at 0, the photos' near 1.7e9 s: no offset within ±30 s makes
    // them overlap, so the search centres on the difference of the first frame times.
    let d = tempfile::tempdir().unwrap();
    let spec = FlightSpec {
        captures: 50,
        thermal_video: true,
        ..small()
    };
    let t = write_flight(d.path(), &spec).unwrap();
    assert!(t.offset_s > 1.6e9);
    let (th, rg) = open_truth(&t);
    assert_eq!((th.kind, rg.kind), (SourceKind::Video, SourceKind::Folder));
    let s = synchronise(&th, &rg, &SyncOptions::default()).unwrap();
    let search = s.search.as_ref().unwrap();
    assert_eq!(search.centre_s, rg.frames[0].t - th.frames[0].t);
    assert!(
        (s.offset_s - t.offset_s).abs() < 1e-3,
        "{} vs {}",
        s.offset_s,
        t.offset_s
    );
    assert_truth(&s, &t, &th, &rg);
}

#[test]
fn video_with_b_frames_and_a_times_csv() {
    assert!(
        have_ffmpeg(),
        "ffmpeg and ffprobe are needed (apt-get install ffmpeg)"
    );
    let d = tempfile::tempdir().unwrap();
    let v = d.path().join("clip.mp4");
    let out = Command::new("ffmpeg")
        .args([
            "-v",
            "error",
            "-f",
            "lavfi",
            "-i",
            "testsrc=size=64x48:rate=10",
        ])
        .args([
            "-frames:v",
            "12",
            "-c:v",
            "libx264",
            "-bf",
            "2",
            "-pix_fmt",
            "yuv420p",
        ])
        .arg(&v)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = open_stream(&v, None).unwrap();
    assert_eq!(s.frames.len(), 12);
    assert_eq!(s.size, Some((64, 48)));
    assert!((s.fps.unwrap() - 10.0).abs() < 1e-9);
    let t0 = s.frames[0].t;
    for (k, f) in s.frames.iter().enumerate() {
        assert_eq!(f.index, k);
        assert!(
            (f.t - t0 - k as f64 * 0.1).abs() < 1e-6,
            "frame {k}: {}",
            f.t
        );
    }
    let mut r = FrameReader::new(&s);
    let frames: Vec<_> = s.frames.iter().map(|f| r.read(f).unwrap()).collect();
    // testsrc moves: consecutive frames differ.
    assert!(frames.windows(2).all(|w| w[0] != w[1]));
    assert_eq!(frames[11].data.len(), 64 * 48 * 3);

    // A CSV retimes some frames (relative path from the working directory); the rest is ignored.
    let csv = d.path().join("times.csv");
    let rel = pathdiff(&v);
    std::fs::write(
        &csv,
        format!("path,timestamp\n{rel}#5,100.0\n{rel}#2,100.5\n"),
    )
    .unwrap();
    let s2 = open_stream(&v, Some(&csv)).unwrap();
    assert_eq!(s2.time_source, TimeSource::Csv);
    assert_eq!(names(&s2.frames), ["clip.mp4#5", "clip.mp4#2"]);
    assert_eq!(s2.ignored.len(), 10);
    // Out of index order: the reader restarts and still gives the right pixels.
    let mut r = FrameReader::new(&s2);
    assert!(r.read(&s2.frames[0]).unwrap() == frames[5]);
    assert!(r.read(&s2.frames[1]).unwrap() == frames[2]);
    assert_eq!(r.restarts(), 1);
    std::fs::write(&csv, format!("path,timestamp\n{rel}#12,1\n")).unwrap();
    let m = open_stream(&v, Some(&csv)).unwrap_err().to_string();
    assert!(
        m.contains("`12` is not a frame index of this video (0..12)"),
        "{m}"
    );
    std::fs::write(&csv, "path,timestamp\nother.mp4#1,1\n").unwrap();
    let m = open_stream(&v, Some(&csv)).unwrap_err().to_string();
    assert!(m.contains("not a frame of"), "{m}");
}

#[test]
fn a_sixteen_bit_gray_video_keeps_its_depth() {
    assert!(
        have_ffmpeg(),
        "ffmpeg and ffprobe are needed (apt-get install ffmpeg)"
    );
    let d = tempfile::tempdir().unwrap();
    // Three 16-bit frames with a hot spot: 8 bits would flatten the background's fine steps.
    let (w, h) = (40usize, 30usize);
    let mut pngs = Vec::new();
    for k in 0..3u16 {
        let data: Vec<u16> = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as u16, (i / w) as u16);
                if x == 5 + k && y == 5 {
                    60_000
                } else {
                    20_000 + 7 * x + 11 * y + 3 * k
                }
            })
            .collect();
        let img =
            image::ImageBuffer::<image::Luma<u16>, _>::from_raw(w as u32, h as u32, data).unwrap();
        let p = d.path().join(format!("f{k}.png"));
        img.save(&p).unwrap();
        pngs.push(p);
    }
    let v = d.path().join("t16.mkv");
    let out = Command::new("ffmpeg")
        .args(["-v", "error", "-framerate", "9", "-i"])
        .arg(d.path().join("f%d.png"))
        .args(["-c:v", "ffv1", "-pix_fmt", "gray16le"])
        .arg(&v)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = open_stream(&v, None).unwrap();
    assert_eq!(s.pixel_format.as_deref(), Some("gray16le"));
    assert_eq!(s.frames.len(), 3);
    let mut r = FrameReader::new(&s);
    for (f, png) in s.frames.iter().zip(&pngs) {
        let got = r.read_thermal(f).unwrap();
        assert_eq!(got.kind, "video16");
        let want = irfuse::io::thermal::load_thermal_input(png).unwrap();
        assert_eq!(want.kind, "image16");
        assert!(got.gray == want.gray, "{}", f.name);
    }
}

/// `p` relative to the working directory when it can be written so (tests run from the crate
/// root, the temporary directory is elsewhere), else as is.
fn pathdiff(p: &Path) -> String {
    let cwd = std::env::current_dir().unwrap();
    let depth = cwd.components().count() - 1;
    let up: PathBuf = std::iter::repeat("..").take(depth).collect();
    let rel = p
        .strip_prefix("/")
        .map(|r| up.join(r))
        .unwrap_or_else(|_| p.to_path_buf());
    rel.display().to_string()
}

#[test]
fn sync_of_ten_thousand_frames_completes() {
    let mut rng = irfuse::rng::SplitMix64::new(3);
    let frame = |src: &str, k: usize, t: f64| Frame {
        index: k,
        t,
        name: format!("{src}_{k:05}.png"),
        loc: FrameLoc::File(PathBuf::from(format!("/{src}/{src}_{k:05}.png"))),
    };
    let mut trig = vec![0.0];
    for _ in 1..10_000 {
        let last = *trig.last().unwrap();
        trig.push(last + (1.0 / 30.0) * (0.7 + 0.6 * rng.next_f64()));
    }
    let offset = 12.345;
    let th: Vec<Frame> = trig
        .iter()
        .enumerate()
        .filter(|(k, _)| k % 97 != 5)
        .map(|(k, &t)| frame("T", k, 1e9 + t + 2e-4 * rng.gaussian()))
        .collect();
    let rg: Vec<Frame> = trig
        .iter()
        .enumerate()
        .filter(|(k, _)| k % 89 != 7)
        .map(|(k, &t)| frame("V", k, 1e9 + offset + t + 2e-4 * rng.gaussian()))
        .collect();
    let stream = |frames: Vec<Frame>| Stream {
        source: PathBuf::from("/x"),
        kind: SourceKind::Folder,
        time_source: TimeSource::Csv,
        frames,
        size: None,
        fps: None,
        pixel_format: None,
        ignored: vec![],
        notes: vec![],
    };
    let expected = (0..10_000).filter(|k| k % 97 != 5 && k % 89 != 7).count();
    let (th, rg) = (stream(th), stream(rg));
    let start = std::time::Instant::now();
    let s = synchronise(&th, &rg, &SyncOptions::default()).unwrap();
    eprintln!(
        "10 000 + 10 000 frames, offset estimated over ±30 s: {:.0} ms ({} differences binned)",
        start.elapsed().as_secs_f64() * 1e3,
        s.search.as_ref().unwrap().differences
    );
    assert!((s.offset_s - offset).abs() < 1e-4, "{}", s.offset_s);
    assert_eq!(s.pairs.len(), expected);
    assert!(s.pairs.iter().all(|p| p.thermal.index == p.rgb.index));
    let start = std::time::Instant::now();
    let g = synchronise(&th, &rg, &given(offset)).unwrap();
    eprintln!(
        "same, offset given: {:.1} ms",
        start.elapsed().as_secs_f64() * 1e3
    );
    assert_eq!(g.pairs.len(), expected);
}

#[test]
fn a_generated_pair_registers_with_the_known_homography() {
    let d = tempfile::tempdir().unwrap();
    let t = write_flight(
        d.path(),
        &FlightSpec {
            captures: 6,
            ..FlightSpec::default()
        },
    )
    .unwrap();
    let (th, rg) = open_truth(&t);
    let s = synchronise(&th, &rg, &given(t.offset_s)).unwrap();
    let p = &s.pairs[2];
    let thermal = FrameReader::new(&th).read_thermal(&p.thermal).unwrap();
    let rgb = FrameReader::new(&rg).read(&p.rgb).unwrap();
    let pipeline = irfuse::Pipeline::new(irfuse::BackendChoice::Cpu).unwrap();
    let reg = pipeline
        .register(
            &thermal.gray,
            &irfuse::cpu::gray::gray_of(&rgb),
            &irfuse::RegisterOptions::default(),
        )
        .map_err(|f| f.reason)
        .unwrap();
    let truth = irfuse::geometry::Homography::from_rows(&t.homography);
    let e = reg.homography.corner_error(
        &truth,
        (thermal.gray.width, thermal.gray.height),
        irfuse::eval::ErrorUnit::Dst,
    );
    assert!(
        e < 2.0,
        "corner error {e:.2} px, {} inliers",
        reg.inlier_count
    );
}
