//! Generated flights for tests: a thermal and an RGB camera triggered together over a moving
//! textured scene, on clocks a known offset apart, with dropped and duplicated frames, written
//! as folders of frames (times in CSVs, file names or EXIF) or as videos (times as presentation
//! timestamps), together with the pairing a correct synchronisation must produce. Test data,
//! not library code: the tests include it as `common::synth`, `examples/synth_flight.rs` by path.
#![allow(dead_code)]
use irfuse::flight::times::civil_from_days;
use irfuse::flight::video::{passthrough_option, FFMPEG};
use irfuse::image::{Gray8, Rgb8};
use irfuse::io::write::{write_bytes_atomic, write_gray_atomic, write_image_atomic};
use irfuse::rng::SplitMix64;
use irfuse::{Error, Result};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// How a folder stream carries its frame times.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SynthTimes {
    /// PNG frames and a `path,timestamp` CSV (times to the microsecond).
    Csv,
    /// PNG frames named `T_00012_20230612_142301_123.png` (times to the millisecond).
    FileName,
    /// JPEG frames with EXIF DateTimeOriginal, SubSecTimeOriginal (3 digits) and
    /// OffsetTimeOriginal `+00:00`.
    Exif,
}

#[derive(Clone, Debug, PartialEq)]
pub struct FlightSpec {
    /// Trigger events: at each, both cameras take a frame (unless dropped).
    pub captures: usize,
    /// Mean interval between triggers, seconds.
    pub interval_s: f64,
    /// Intervals are drawn uniformly from `interval_s · [1 − jitter, 1 + jitter]`.
    pub jitter: f64,
    /// RGB clock minus thermal clock: the offset synchronisation must add to the thermal times
    /// (when a stream is a video, its clock starts at its first frame; `FlightTruth::offset_s` is
    /// then what must be added).
    pub offset_s: f64,
    /// Thermal clock time of the first trigger, seconds since 1970 (file names and EXIF show it
    /// as a UTC date).
    pub start_s: f64,
    /// Each frame's time stamp is off by a Gaussian of this σ (seconds), per camera.
    pub time_noise_s: f64,
    /// Triggers at which a camera took no frame.
    pub dropped_thermal: Vec<usize>,
    pub dropped_rgb: Vec<usize>,
    /// Triggers whose frame a camera wrote twice, the copy stamped a tenth of an interval later.
    pub duplicated_thermal: Vec<usize>,
    pub duplicated_rgb: Vec<usize>,
    /// RGB frames before the first and after the last trigger (the RGB camera recorded longer).
    pub rgb_extra: (usize, usize),
    pub thermal_size: (usize, usize),
    pub rgb_size: (usize, usize),
    pub times: SynthTimes,
    /// Write that stream as an FFV1/Matroska video (`thermal.mkv`, `rgb.mkv`) instead of a folder.
    pub thermal_video: bool,
    pub rgb_video: bool,
    pub seed: u64,
}

impl Default for FlightSpec {
    fn default() -> Self {
        FlightSpec {
            captures: 40,
            interval_s: 0.1,
            jitter: 0.3,
            offset_s: 2.5,
            start_s: 1_686_579_781.0,
            time_noise_s: 0.0005,
            dropped_thermal: vec![7],
            dropped_rgb: vec![13, 14],
            duplicated_thermal: vec![20],
            duplicated_rgb: vec![25],
            rgb_extra: (3, 2),
            thermal_size: (160, 128),
            rgb_size: (320, 240),
            times: SynthTimes::Csv,
            thermal_video: false,
            rgb_video: false,
            seed: 1,
        }
    }
}

/// What was written and what synchronisation must find.
#[derive(Clone, Debug, PartialEq)]
pub struct FlightTruth {
    /// The thermal and RGB sources (folders or video files) and their times CSVs, if any.
    pub thermal: PathBuf,
    pub rgb: PathBuf,
    pub thermal_times: Option<PathBuf>,
    pub rgb_times: Option<PathBuf>,
    /// To add to the thermal times as the readers see them.
    pub offset_s: f64,
    /// (thermal frame name, RGB frame name), in thermal time order.
    pub pairs: Vec<(String, String)>,
    pub unpaired_thermal: Vec<String>,
    pub unpaired_rgb: Vec<String>,
    /// (lo, hi): any tolerance τ with lo ≤ τ < hi pairs exactly `pairs` at `offset_s` (hi may
    /// be infinite).
    pub tolerance_range_s: (f64, f64),
    /// Frames (name, time as its reader sees it), in time order.
    pub thermal_frames: Vec<(String, f64)>,
    pub rgb_frames: Vec<(String, f64)>,
    /// Thermal pixel → RGB pixel, the same for every pair (the cameras are rigidly mounted).
    pub homography: [[f64; 3]; 3],
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
enum Shot {
    Real(usize),
    Dup(usize),
    /// An RGB frame outside the triggers (its own scene position).
    Extra(usize),
}

struct Planned {
    shot: Shot,
    /// Seconds on the camera's clock, before quantisation.
    clock: f64,
}

/// Scene scale: canvas pixels per RGB pixel is 1; the thermal camera sees the central
/// `THERMAL_FOV` of the RGB field.
const THERMAL_FOV: f64 = 0.8;
/// Canvas pixels the scene moves between two triggers.
const MOTION_PX: f64 = 4.0;

/// Writes a generated flight under `dir` (`thermal/`, `rgb/` or `thermal.mkv`, `rgb.mkv`, and
/// `thermal.csv`, `rgb.csv` for CSV-timed folders; CSV paths are `dir` joined with the frame, so
/// they resolve from the working directory when `dir` does).
pub fn write_flight(dir: &Path, spec: &FlightSpec) -> Result<FlightTruth> {
    check_spec(spec)?;
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let mut rng = SplitMix64::new(spec.seed);
    let i = spec.interval_s;
    let mut trig = vec![0.0f64; spec.captures];
    for k in 1..spec.captures {
        trig[k] = trig[k - 1] + i * (1.0 + spec.jitter * (2.0 * rng.next_f64() - 1.0));
    }
    let last = trig[spec.captures - 1];
    // Scene times of the extra RGB frames, regular around the triggers.
    let (eb, ea) = spec.rgb_extra;
    let extra: Vec<f64> = (0..eb)
        .map(|e| -((eb - e) as f64) * i)
        .chain((1..=ea).map(|e| last + e as f64 * i))
        .collect();
    let scene_time = |s: Shot| match s {
        Shot::Real(k) => trig[k],
        Shot::Dup(k) => trig[k] + 0.1 * i,
        Shot::Extra(e) => extra[e],
    };
    let plan =
        |dropped: &[usize], dups: &[usize], extras: bool, clock0: f64, rng: &mut SplitMix64| {
            let mut v = Vec::new();
            if extras {
                for e in 0..eb {
                    v.push(Shot::Extra(e));
                }
            }
            for k in 0..spec.captures {
                if !dropped.contains(&k) {
                    v.push(Shot::Real(k));
                }
                if dups.contains(&k) {
                    v.push(Shot::Dup(k));
                }
            }
            if extras {
                for e in eb..eb + ea {
                    v.push(Shot::Extra(e));
                }
            }
            v.into_iter()
                .map(|shot| Planned {
                    shot,
                    clock: clock0 + scene_time(shot) + spec.time_noise_s * rng.gaussian(),
                })
                .collect::<Vec<_>>()
        };
    let thermal_plan = plan(
        &spec.dropped_thermal,
        &spec.duplicated_thermal,
        false,
        spec.start_s,
        &mut rng,
    );
    let rgb_plan = plan(
        &spec.dropped_rgb,
        &spec.duplicated_rgb,
        true,
        spec.start_s + spec.offset_s,
        &mut rng,
    );
    let scene = Scene::new(spec, &extra, last, &mut rng);
    let th = write_stream(
        dir,
        "thermal",
        "T",
        spec.thermal_video,
        spec,
        &thermal_plan,
        &|s| Img::Gray(scene.thermal(scene_time(s))),
    )?;
    let rg = write_stream(dir, "rgb", "V", spec.rgb_video, spec, &rgb_plan, &|s| {
        Img::Rgb(scene.rgb(scene_time(s)))
    })?;
    let offset_s = spec.offset_s + th.origin - rg.origin;

    let mut pairs = Vec::new();
    let mut unpaired_thermal = Vec::new();
    let mut rgb_paired = vec![false; rg.frames.len()];
    let rgb_of: HashMap<Shot, usize> = rg
        .frames
        .iter()
        .enumerate()
        .map(|(j, r)| (r.shot, j))
        .collect();
    for f in &th.frames {
        match rgb_of.get(&f.shot).copied() {
            Some(j) => {
                rgb_paired[j] = true;
                pairs.push((f.name.clone(), rg.frames[j].name.clone()));
            }
            None => unpaired_thermal.push(f.name.clone()),
        }
    }
    let unpaired_rgb = rg
        .frames
        .iter()
        .zip(&rgb_paired)
        .filter(|(_, p)| !**p)
        .map(|(f, _)| f.name.clone())
        .collect();
    let tolerance_range_s = tolerance_range(&th.frames, &rg.frames, offset_s);
    if tolerance_range_s.0 >= tolerance_range_s.1 {
        return Err(Error::InvalidInput(format!(
            "this flight spec has no tolerance that pairs it unambiguously (true pairs up to \
             {} s apart, other frames from {} s): lower the noise or the jitter",
            tolerance_range_s.0, tolerance_range_s.1
        )));
    }
    Ok(FlightTruth {
        thermal: th.source,
        rgb: rg.source,
        thermal_times: th.csv,
        rgb_times: rg.csv,
        offset_s,
        pairs,
        unpaired_thermal,
        unpaired_rgb,
        tolerance_range_s,
        thermal_frames: th.frames.iter().map(|f| (f.name.clone(), f.t)).collect(),
        rgb_frames: rg.frames.iter().map(|f| (f.name.clone(), f.t)).collect(),
        homography: scene.homography(),
    })
}

fn check_spec(spec: &FlightSpec) -> Result<()> {
    let bad = |m: &str| Err(Error::InvalidInput(format!("flight spec: {m}")));
    if spec.captures == 0 {
        return bad("no captures");
    }
    if !(spec.interval_s.is_finite() && spec.interval_s > 0.0) {
        return bad("the interval must be positive");
    }
    if !(0.0..0.9).contains(&spec.jitter) {
        return bad("jitter must be in [0, 0.9)");
    }
    if !(spec.offset_s.is_finite() && spec.start_s.is_finite() && spec.time_noise_s >= 0.0) {
        return bad("offset, start and noise must be finite");
    }
    let (tw, th) = spec.thermal_size;
    let (rw, rh) = spec.rgb_size;
    if tw < 16 || th < 16 || rw < 16 || rh < 16 {
        return bad("frames must be at least 16×16");
    }
    Ok(())
}

struct Written {
    shot: Shot,
    name: String,
    t: f64,
}

struct StreamOut {
    source: PathBuf,
    csv: Option<PathBuf>,
    /// Clock time that reads as 0 (a video's first frame), else 0.
    origin: f64,
    frames: Vec<Written>,
}

enum Img {
    Gray(Gray8),
    Rgb(Rgb8),
}

impl Img {
    fn to_rgb(&self) -> Rgb8 {
        match self {
            Img::Gray(g) => Rgb8::from_gray(g),
            Img::Rgb(c) => c.clone(),
        }
    }
    fn write_png(&self, path: &Path) -> Result<()> {
        match self {
            Img::Gray(g) => write_gray_atomic(path, g),
            Img::Rgb(c) => write_image_atomic(path, c),
        }
    }
}

fn round_ms(t: f64) -> i64 {
    (t * 1000.0).round() as i64
}

/// (`YYYYMMDD`, `HHMMSS`, `mmm`) of a time in milliseconds since 1970.
fn calendar(ms: i64) -> (String, String, String) {
    let secs = ms.div_euclid(1000);
    let (days, sod) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    let (y, m, d) = civil_from_days(days);
    (
        format!("{y:04}{m:02}{d:02}"),
        format!("{:02}{:02}{:02}", sod / 3600, sod / 60 % 60, sod % 60),
        format!("{:03}", ms.rem_euclid(1000)),
    )
}

fn write_stream(
    dir: &Path,
    stem: &str,
    prefix: &str,
    video: bool,
    spec: &FlightSpec,
    plan: &[Planned],
    render: &dyn Fn(Shot) -> Img,
) -> Result<StreamOut> {
    if plan.is_empty() {
        return Err(Error::InvalidInput(format!(
            "flight spec: every {stem} frame is dropped"
        )));
    }
    // Times as the reader will see them, at the precision the carrier keeps.
    let (origin, seen): (f64, Vec<f64>) = if video {
        let first = plan.iter().map(|p| round_ms(p.clock)).min().unwrap_or(0);
        (
            first as f64 / 1000.0,
            plan.iter()
                .map(|p| (round_ms(p.clock) - first) as f64 / 1000.0)
                .collect(),
        )
    } else {
        let seen = match spec.times {
            SynthTimes::Csv => plan
                .iter()
                .map(|p| format!("{:.6}", p.clock).parse().expect("formatted f64"))
                .collect(),
            SynthTimes::FileName | SynthTimes::Exif => plan
                .iter()
                .map(|p| round_ms(p.clock) as f64 / 1000.0)
                .collect(),
        };
        (0.0, seen)
    };
    let mut order: Vec<usize> = (0..plan.len()).collect();
    order.sort_by(|&a, &b| seen[a].total_cmp(&seen[b]).then(a.cmp(&b)));
    if video {
        return write_video(dir, stem, spec, plan, &seen, &order, origin, render);
    }
    let folder = dir.join(stem);
    std::fs::create_dir_all(&folder).map_err(|e| Error::io(&folder, e))?;
    let mut frames = Vec::new();
    let mut csv = String::from("path,timestamp\n");
    for (seq, &k) in order.iter().enumerate() {
        let p = &plan[k];
        let ms = round_ms(p.clock);
        let name = match spec.times {
            SynthTimes::Csv => format!("{prefix}_{seq:05}.png"),
            SynthTimes::FileName => {
                let (d, t, m) = calendar(ms);
                format!("{prefix}_{seq:05}_{d}_{t}_{m}.png")
            }
            SynthTimes::Exif => format!("{prefix}_{seq:05}.jpg"),
        };
        let path = folder.join(&name);
        let img = render(p.shot);
        match spec.times {
            SynthTimes::Exif => {
                let (d, t, m) = calendar(ms);
                let stamp = ExifStamp {
                    date_time: format!(
                        "{}:{}:{} {}:{}:{}",
                        &d[0..4],
                        &d[4..6],
                        &d[6..8],
                        &t[0..2],
                        &t[2..4],
                        &t[4..6]
                    ),
                    subsec: Some(m),
                    offset: Some("+00:00".into()),
                };
                write_jpeg_with_exif(&path, &img.to_rgb(), &stamp)?;
            }
            _ => img.write_png(&path)?,
        }
        csv.push_str(&csv_field(&path.display().to_string()));
        csv.push_str(&format!(",{:.6}\n", p.clock));
        frames.push(Written {
            shot: p.shot,
            name,
            t: seen[k],
        });
    }
    let csv_path = (spec.times == SynthTimes::Csv).then(|| dir.join(format!("{stem}.csv")));
    if let Some(c) = &csv_path {
        write_bytes_atomic(c, csv.as_bytes())?;
    }
    Ok(StreamOut {
        source: folder,
        csv: csv_path,
        origin: 0.0,
        frames,
    })
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) || s.trim() != s {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

#[allow(clippy::too_many_arguments)]
fn write_video(
    dir: &Path,
    stem: &str,
    spec: &FlightSpec,
    plan: &[Planned],
    seen: &[f64],
    order: &[usize],
    origin: f64,
    render: &dyn Fn(Shot) -> Img,
) -> Result<StreamOut> {
    let video = dir.join(format!("{stem}.mkv"));
    let tmp = dir.join(format!(".{stem}-frames"));
    std::fs::create_dir_all(&tmp).map_err(|e| Error::io(&tmp, e))?;
    let ms: Vec<i64> = order
        .iter()
        .map(|&k| (seen[k] * 1000.0).round() as i64)
        .collect();
    if let Some(w) = ms.windows(2).find(|w| w[1] <= w[0]) {
        return Err(Error::InvalidInput(format!(
            "flight spec: two {stem} frames within a millisecond ({} ms), too close for a video",
            w[0]
        )));
    }
    // The concat demuxer gives frame k the sum of the durations before it; `option framerate
    // 1000` gives each still a 1 ms time base, so the timestamps are exact milliseconds.
    let mut list = String::from("ffconcat version 1.0\n");
    let mut frames = Vec::new();
    let gray = matches!(render(plan[order[0]].shot), Img::Gray(_));
    for (n, &k) in order.iter().enumerate() {
        let png = tmp.join(format!("{n:06}.png"));
        render(plan[k].shot).write_png(&png)?;
        let dur = if n + 1 < ms.len() {
            ms[n + 1] - ms[n]
        } else {
            round_ms(spec.interval_s).max(1)
        };
        list.push_str(&format!(
            "file '{}'\noption framerate 1000\nduration {}.{:03}\n",
            png.display().to_string().replace('\'', "'\\''"),
            dur / 1000,
            dur % 1000
        ));
        frames.push(Written {
            shot: plan[k].shot,
            name: irfuse::flight::video_frame_name(&video, n),
            t: ms[n] as f64 / 1000.0,
        });
    }
    let list_path = tmp.join("list.ffconcat");
    std::fs::write(&list_path, list).map_err(|e| Error::io(&list_path, e))?;
    let part = dir.join(format!(".{stem}.mkv.part"));
    let out = Command::new(FFMPEG)
        .args([
            "-v", "error", "-nostdin", "-y", "-f", "concat", "-safe", "0", "-i",
        ])
        .arg(&list_path)
        .args([passthrough_option(), "passthrough"])
        .args(["-c:v", "ffv1", "-pix_fmt"])
        .arg(if gray { "gray" } else { "bgr0" })
        .args(["-f", "matroska"])
        .arg(&part)
        .stdin(Stdio::null())
        .output()
        .map_err(|e| Error::Processing(format!("cannot run `{FFMPEG}`: {e}")))?;
    let _ = std::fs::remove_dir_all(&tmp);
    if !out.status.success() {
        let _ = std::fs::remove_file(&part);
        return Err(Error::Processing(format!(
            "{}: ffmpeg could not write the video: {}",
            video.display(),
            String::from_utf8_lossy(&out.stderr).trim()
        )));
    }
    std::fs::rename(&part, &video).map_err(|e| Error::io(&video, e))?;
    Ok(StreamOut {
        source: video,
        csv: None,
        origin,
        frames,
    })
}

/// The tolerances τ with `lo ≤ τ < hi` for which the pairing at `offset` is the truth. `lo`: the
/// largest |dt| of a true pair. `hi`: the smallest |dt| of a "harmful" other combination, one
/// with no strictly closer true pair at either of its frames. By induction over the pairing's
/// (|dt|, i, j) order, every true pair is then taken (its frames can only be claimed by their
/// own true pair) and every other combination within τ finds a frame already taken.
fn tolerance_range(th: &[Written], rg: &[Written], offset: f64) -> (f64, f64) {
    let mut u: Vec<(f64, Shot)> = rg.iter().map(|r| (r.t, r.shot)).collect();
    u.sort_by(|a, b| a.0.total_cmp(&b.0));
    let s: Vec<f64> = th.iter().map(|f| f.t + offset).collect();
    let mut rgb_true = vec![f64::INFINITY; u.len()];
    let mut th_true = vec![f64::INFINITY; th.len()];
    let mut lo = 0.0f64;
    let rgb_of: HashMap<Shot, usize> = u.iter().enumerate().map(|(j, x)| (x.1, j)).collect();
    for (i, f) in th.iter().enumerate() {
        if let Some(&j) = rgb_of.get(&f.shot) {
            let d = (u[j].0 - s[i]).abs();
            th_true[i] = d;
            rgb_true[j] = d;
            lo = lo.max(d);
        }
    }
    let mut hi = f64::INFINITY;
    for i in 0..th.len() {
        // Outward from the insertion point, nearest first; past th_true[i] nothing is harmful.
        let p = u.partition_point(|x| x.0 < s[i]);
        let (mut l, mut r) = (p, p);
        loop {
            let dl = (l > 0).then(|| s[i] - u[l - 1].0);
            let dr = (r < u.len()).then(|| u[r].0 - s[i]);
            let (j, d) = match (dl, dr) {
                (None, None) => break,
                (Some(a), Some(b)) if a <= b => (l - 1, a),
                (Some(a), None) => (l - 1, a),
                (_, Some(b)) => (r, b),
            };
            if j + 1 == l {
                l -= 1;
            } else {
                r += 1;
            }
            if d > th_true[i] || d >= hi {
                break;
            }
            let partner = u[j].1 == th[i].shot;
            if !partner && d <= rgb_true[j] {
                hi = hi.min(d);
                break;
            }
        }
    }
    (lo, hi)
}

/// A textured strip the cameras fly along: blocks and discs of random colours over a smooth
/// background, so both frames of a pair have corners to register.
struct Scene {
    canvas: Rgb8,
    x0: f64,
    y0: f64,
    interval: f64,
    thermal_size: (usize, usize),
    rgb_size: (usize, usize),
}

impl Scene {
    fn new(spec: &FlightSpec, extra: &[f64], last: f64, rng: &mut SplitMix64) -> Scene {
        let first = extra.iter().copied().fold(0.0f64, f64::min);
        let end = extra
            .iter()
            .copied()
            .fold(last + 0.2 * spec.interval_s, f64::max);
        let travel = (end - first) / spec.interval_s * MOTION_PX;
        let (rw, rh) = spec.rgb_size;
        let margin = 8.0;
        let w = rw + travel.ceil() as usize + 2 * margin as usize + 2;
        let h = rh + 2 * margin as usize;
        let mut c = Rgb8::new(w, h);
        let (ph, pw) = (rng.next_f64() * 6.0, rng.next_f64() * 6.0);
        for y in 0..h {
            for x in 0..w {
                let v =
                    110.0 + 40.0 * ((x as f64 / 37.0 + ph).sin() + (y as f64 / 23.0 + pw).cos());
                let v = v.clamp(0.0, 255.0) as u8;
                c.set(x, y, [v, v.saturating_add(10), v.saturating_sub(10)]);
            }
        }
        let shapes = w * h / 300;
        for _ in 0..shapes {
            let col = [
                rng.below(256) as u8,
                rng.below(256) as u8,
                rng.below(256) as u8,
            ];
            let cx = rng.below(w) as i64;
            let cy = rng.below(h) as i64;
            if rng.below(2) == 0 {
                let (sw, sh) = (3 + rng.below(14) as i64, 3 + rng.below(14) as i64);
                for y in cy..cy + sh {
                    for x in cx..cx + sw {
                        if x >= 0 && y >= 0 && (x as usize) < w && (y as usize) < h {
                            c.set(x as usize, y as usize, col);
                        }
                    }
                }
            } else {
                let r = 2 + rng.below(7) as i64;
                for y in cy - r..=cy + r {
                    for x in cx - r..=cx + r {
                        let inside = (x - cx).pow(2) + (y - cy).pow(2) <= r * r;
                        if inside && x >= 0 && y >= 0 && (x as usize) < w && (y as usize) < h {
                            c.set(x as usize, y as usize, col);
                        }
                    }
                }
            }
        }
        Scene {
            canvas: c,
            x0: margin - first / spec.interval_s * MOTION_PX,
            y0: margin,
            interval: spec.interval_s,
            thermal_size: spec.thermal_size,
            rgb_size: spec.rgb_size,
        }
    }

    fn origin(&self, t: f64) -> (f64, f64) {
        (self.x0 + t / self.interval * MOTION_PX, self.y0)
    }

    fn sample(&self, x: f64, y: f64) -> [f64; 3] {
        let c = &self.canvas;
        let x = x.clamp(0.0, (c.width - 1) as f64);
        let y = y.clamp(0.0, (c.height - 1) as f64);
        let (x0, y0) = (x as usize, y as usize);
        let dx = if x0 + 1 < c.width { 3 } else { 0 };
        let dy = if y0 + 1 < c.height { 3 * c.width } else { 0 };
        let (fx, fy) = (x - x0 as f64, y - y0 as f64);
        let i = 3 * (y0 * c.width + x0);
        let d = &c.data;
        let mut out = [0.0; 3];
        for (ch, o) in out.iter_mut().enumerate() {
            let k = i + ch;
            let top = d[k] as f64 * (1.0 - fx) + d[k + dx] as f64 * fx;
            let bottom = d[k + dy] as f64 * (1.0 - fx) + d[k + dy + dx] as f64 * fx;
            *o = top * (1.0 - fy) + bottom * fy;
        }
        out
    }

    /// Thermal pixel (x, y) sees RGB pixel (s·x + ax, s·y + ay).
    fn thermal_map(&self) -> (f64, f64, f64) {
        let (tw, th) = (self.thermal_size.0 as f64, self.thermal_size.1 as f64);
        let (rw, rh) = (self.rgb_size.0 as f64, self.rgb_size.1 as f64);
        let s = THERMAL_FOV * rw / tw;
        let ax = (rw - 1.0 - s * (tw - 1.0)) / 2.0;
        let ay = (rh - 1.0 - s * (th - 1.0)) / 2.0;
        (s, ax, ay)
    }

    fn homography(&self) -> [[f64; 3]; 3] {
        let (s, ax, ay) = self.thermal_map();
        [[s, 0.0, ax], [0.0, s, ay], [0.0, 0.0, 1.0]]
    }

    fn rgb(&self, t: f64) -> Rgb8 {
        let (ox, oy) = self.origin(t);
        let (w, h) = self.rgb_size;
        let mut img = Rgb8::new(w, h);
        for y in 0..h {
            for x in 0..w {
                let v = self.sample(ox + x as f64, oy + y as f64);
                img.set(x, y, v.map(|c| c.round().clamp(0.0, 255.0) as u8));
            }
        }
        img
    }

    /// The scene's luma, box-filtered over the thermal pixel's footprint (2×2 samples), with a
    /// gamma so the two modalities differ in tone but keep their structure.
    fn thermal(&self, t: f64) -> Gray8 {
        let (ox, oy) = self.origin(t);
        let (s, ax, ay) = self.thermal_map();
        let (w, h) = self.thermal_size;
        let mut img = Gray8::new(w, h);
        for y in 0..h {
            for x in 0..w {
                let mut acc = 0.0;
                for dy in [-0.25, 0.25] {
                    for dx in [-0.25, 0.25] {
                        let c = self
                            .sample(ox + ax + s * (x as f64 + dx), oy + ay + s * (y as f64 + dy));
                        acc += 0.299 * c[0] + 0.587 * c[1] + 0.114 * c[2];
                    }
                }
                let l = acc / 4.0 / 255.0;
                img.set(x, y, (255.0 * l.powf(0.8)).round().clamp(0.0, 255.0) as u8);
            }
        }
        img
    }
}

/// EXIF capture-time fields for [`write_jpeg_with_exif`].
#[derive(Clone, Debug, PartialEq)]
pub struct ExifStamp {
    /// `YYYY:MM:DD HH:MM:SS`.
    pub date_time: String,
    /// SubSecTimeOriginal digits, e.g. `"123"`.
    pub subsec: Option<String>,
    /// OffsetTimeOriginal, e.g. `"+02:00"`.
    pub offset: Option<String>,
}

/// Writes `img` as a JPEG whose EXIF (an APP1 segment right after SOI) holds `stamp`.
pub fn write_jpeg_with_exif(path: &Path, img: &Rgb8, stamp: &ExifStamp) -> Result<()> {
    use exif::{Field, In, Tag, Value};
    use image::ImageEncoder;
    let ascii = |tag, s: &str| Field {
        tag,
        ifd_num: In::PRIMARY,
        value: Value::Ascii(vec![s.as_bytes().to_vec()]),
    };
    let mut fields = vec![ascii(Tag::DateTimeOriginal, &stamp.date_time)];
    if let Some(s) = &stamp.subsec {
        fields.push(ascii(Tag::SubSecTimeOriginal, s));
    }
    if let Some(s) = &stamp.offset {
        fields.push(ascii(Tag::OffsetTimeOriginal, s));
    }
    let mut w = exif::experimental::Writer::new();
    for f in &fields {
        w.push_field(f);
    }
    let mut tiff = std::io::Cursor::new(Vec::new());
    w.write(&mut tiff, false)
        .map_err(|e| Error::Processing(format!("{}: cannot encode EXIF: {e}", path.display())))?;
    let tiff = tiff.into_inner();
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 95)
        .write_image(
            &img.data,
            img.width as u32,
            img.height as u32,
            image::ExtendedColorType::Rgb8,
        )
        .map_err(|e| Error::Processing(format!("{}: cannot encode JPEG: {e}", path.display())))?;
    let len = 2 + 6 + tiff.len();
    if len > u16::MAX as usize {
        return Err(Error::Processing("EXIF block too large".into()));
    }
    let mut out = Vec::with_capacity(jpeg.len() + len + 2);
    out.extend_from_slice(&jpeg[..2]);
    out.extend_from_slice(&[0xFF, 0xE1]);
    out.extend_from_slice(&(len as u16).to_be_bytes());
    out.extend_from_slice(b"Exif\0\0");
    out.extend_from_slice(&tiff);
    out.extend_from_slice(&jpeg[2..]);
    write_bytes_atomic(path, &out)
}
