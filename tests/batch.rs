//! Flights through `irfuse batch`: pairing, resume, kill, bad frames, shards, video, the HTML
//! report in a real browser, and memory that does not grow with the flight.
use crate::common;

use common::synth::{write_flight, FlightSpec, FlightTruth, SynthTimes};
use irfuse::geometry::Homography;
use rusqlite::Connection;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn flight(dir: &Path, spec: &FlightSpec) -> FlightTruth {
    write_flight(&dir.join("flight"), spec).expect("generated flight")
}

fn batch_cmd(t: &FlightTruth, out: &Path, extra: &[&str]) -> Command {
    let mut c = Command::new(common::bin());
    c.arg("batch")
        .arg("--thermal")
        .arg(&t.thermal)
        .arg("--rgb")
        .arg(&t.rgb)
        .arg("--out")
        .arg(out)
        .args(["--backend", "cpu"]);
    if let (Some(a), Some(b)) = (&t.thermal_times, &t.rgb_times) {
        c.arg("--thermal-times").arg(a).arg("--rgb-times").arg(b);
    }
    c.args(extra);
    c
}

fn run(mut c: Command) -> Output {
    let o = c.output().expect("run irfuse");
    eprintln!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

/// The columns every correct run of a flight agrees on, keyed by pair id.
fn pair_rows(db: &Path) -> BTreeMap<String, Vec<String>> {
    let conn = Connection::open(db).unwrap();
    let cols = irfuse::rundb::schema::DETERMINISTIC_PAIR_COLUMNS.join(", ");
    let mut st = conn
        .prepare(&format!("SELECT {cols} FROM pairs ORDER BY seq"))
        .unwrap();
    let n = irfuse::rundb::schema::DETERMINISTIC_PAIR_COLUMNS.len();
    let rows = st
        .query_map([], |r| {
            let v: Vec<String> = (0..n)
                .map(|i| format!("{:?}", r.get_ref(i).unwrap()))
                .collect();
            Ok((v[0].clone(), v))
        })
        .unwrap();
    rows.map(|r| r.unwrap()).collect()
}

fn files_under(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut m = BTreeMap::new();
    for sub in ["composites", "thumbs"] {
        let Ok(rd) = std::fs::read_dir(dir.join(sub)) else {
            continue;
        };
        for e in rd.flatten() {
            let name = format!("{sub}/{}", e.file_name().to_string_lossy());
            m.insert(name, std::fs::read(e.path()).unwrap());
        }
    }
    m
}

fn count(db: &Path, sql: &str) -> i64 {
    Connection::open(db)
        .unwrap()
        .query_row(sql, [], |r| r.get(0))
        .unwrap()
}

fn corner_error(h: &[[f64; 3]; 3], truth: &[[f64; 3]; 3], size: (usize, usize)) -> f64 {
    Homography::from_rows(h).corner_error(
        &Homography::from_rows(truth),
        size,
        irfuse::eval::ErrorUnit::Dst,
    )
}

#[test]
fn a_flight_is_paired_fused_and_recorded_then_resumed() {
    let dir = tempfile::tempdir().unwrap();
    let spec = FlightSpec::default();
    let t = flight(dir.path(), &spec);
    let out = dir.path().join("out");
    let o = run(batch_cmd(&t, &out, &["--jobs", "2"]));
    assert_eq!(o.status.code(), Some(0));
    let db = out.join("run.sqlite");
    let conn = Connection::open(&db).unwrap();

    // Pairing: exactly the truth's pairs, in time order, at the true offset.
    let mut st = conn
        .prepare("SELECT thermal, rgb, status, h FROM pairs ORDER BY seq")
        .unwrap();
    let rows: Vec<(String, String, String, Option<String>)> = st
        .query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?)))
        .unwrap()
        .map(|r| r.unwrap())
        .collect();
    let got: Vec<(String, String)> = rows.iter().map(|r| (r.0.clone(), r.1.clone())).collect();
    assert_eq!(got, t.pairs);
    let offset: f64 = conn
        .query_row("SELECT value FROM meta WHERE key = 'offset_s'", [], |r| {
            r.get::<_, String>(0)
        })
        .unwrap()
        .parse()
        .unwrap();
    assert!(
        (offset - t.offset_s).abs() < 0.01,
        "{offset} vs {}",
        t.offset_s
    );
    // Unpaired frames are listed, not dropped.
    let unpaired = |stream: &str| -> Vec<String> {
        let mut st = conn
            .prepare("SELECT name FROM frames WHERE stream = ?1 AND pair_id IS NULL ORDER BY t")
            .unwrap();
        let v = st
            .query_map([stream], |r| r.get(0))
            .unwrap()
            .map(|r| r.unwrap())
            .collect();
        v
    };
    let mut ut = unpaired("thermal");
    let mut ur = unpaired("rgb");
    let (mut et, mut er) = (t.unpaired_thermal.clone(), t.unpaired_rgb.clone());
    for v in [&mut ut, &mut ur, &mut et, &mut er] {
        v.sort();
    }
    assert_eq!((ut, ur), (et, er));
    // Every pair registered, near the rig's true homography.
    for (th, _, status, h) in &rows {
        assert_eq!(status, "done", "{th}");
        let h: [[f64; 3]; 3] = serde_json::from_str(h.as_deref().unwrap()).unwrap();
        let e = corner_error(&h, &t.homography, spec.thermal_size);
        assert!(e < 3.0, "{th}: corner error {e:.2} px");
    }
    let files = files_under(&out);
    assert_eq!(
        files
            .keys()
            .filter(|k| k.starts_with("composites/"))
            .count(),
        rows.len()
    );
    assert!(out.join("report.html").is_file());

    // The database is queryable with the sqlite3 tool and summarised by `db summary`.
    let q = Command::new("sqlite3")
        .arg(&db)
        .arg("SELECT COUNT(*) FROM pairs WHERE status = 'done'")
        .output()
        .expect("sqlite3 (Debian package sqlite3)");
    assert_eq!(
        String::from_utf8_lossy(&q.stdout).trim(),
        rows.len().to_string()
    );
    let s = run({
        let mut c = Command::new(common::bin());
        c.args(["db", "summary"]).arg(&db);
        c
    });
    assert!(s.status.success());
    let text = String::from_utf8_lossy(&s.stdout);
    assert!(
        text.contains(&format!(
            "pairs: {} ({} done, 0 failed",
            rows.len(),
            rows.len()
        )),
        "{text}"
    );
    drop(st);
    drop(conn);

    // A second run skips everything; a deleted composite is redone, identically.
    let before = pair_rows(&db);
    let o = run(batch_cmd(&t, &out, &["--jobs", "2"]));
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stdout).contains("0 processed now"));
    let victim = files.keys().find(|k| k.starts_with("composites/")).unwrap();
    std::fs::remove_file(out.join(victim)).unwrap();
    let o = run(batch_cmd(&t, &out, &["--jobs", "1"]));
    assert!(String::from_utf8_lossy(&o.stdout).contains("1 processed now"));
    assert_eq!(files_under(&out), files);
    assert_eq!(pair_rows(&db), before);
}

#[test]
fn a_killed_run_resumes_to_what_a_clean_run_gives() {
    let dir = tempfile::tempdir().unwrap();
    let spec = FlightSpec {
        captures: 90,
        ..FlightSpec::default()
    };
    let t = flight(dir.path(), &spec);
    let clean = dir.path().join("clean");
    assert!(run(batch_cmd(&t, &clean, &["--jobs", "2"]))
        .status
        .success());

    let out = dir.path().join("killed");
    let db = out.join("run.sqlite");
    let mut child = batch_cmd(&t, &out, &["--jobs", "2"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Kill once a few pairs are recorded, well before the end.
    let start = Instant::now();
    loop {
        std::thread::sleep(Duration::from_millis(20));
        let done = Connection::open(&db)
            .ok()
            .and_then(|c| {
                c.query_row(
                    "SELECT COUNT(*) FROM pairs WHERE status = 'done'",
                    [],
                    |r| r.get::<_, i64>(0),
                )
                .ok()
            })
            .unwrap_or(0);
        if done >= 5 || start.elapsed() > Duration::from_secs(60) {
            break;
        }
    }
    child.kill().unwrap();
    let status = child.wait().unwrap();
    assert!(
        !status.success(),
        "the run finished before it could be killed"
    );
    let pending = count(&db, "SELECT COUNT(*) FROM pairs WHERE status <> 'done'");
    assert!(pending > 0, "nothing was left to resume");
    // Whatever is under a final name is complete: it decodes.
    for (name, bytes) in files_under(&out) {
        if !name.starts_with('.') && !name.contains("/.") {
            image::load_from_memory(&bytes)
                .unwrap_or_else(|e| panic!("{name} is not a complete image: {e}"));
        }
    }
    assert!(run(batch_cmd(&t, &out, &["--jobs", "2"])).status.success());
    assert_eq!(pair_rows(&db), pair_rows(&clean.join("run.sqlite")));
    let (a, b) = (files_under(&out), files_under(&clean));
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    assert!(a == b, "outputs differ from the clean run's");
    for sub in ["composites", "thumbs"] {
        for e in std::fs::read_dir(out.join(sub)).unwrap().flatten() {
            let n = e.file_name().to_string_lossy().to_string();
            assert!(!n.contains(".tmp-"), "temporary file left: {n}");
        }
    }
}

#[test]
fn a_truncated_frame_fails_alone() {
    let dir = tempfile::tempdir().unwrap();
    let spec = FlightSpec {
        captures: 16,
        times: SynthTimes::Exif,
        dropped_thermal: vec![],
        dropped_rgb: vec![],
        duplicated_thermal: vec![],
        duplicated_rgb: vec![],
        ..FlightSpec::default()
    };
    let t = flight(dir.path(), &spec);
    let (bad_name, _) = t.pairs[t.pairs.len() / 2].clone();
    let bad = t.thermal.join(&bad_name);
    let bytes = std::fs::read(&bad).unwrap();
    assert!(bytes.starts_with(&[0xFF, 0xD8]), "EXIF flights are JPEG");
    std::fs::write(&bad, &bytes[..bytes.len() / 2]).unwrap();
    let out = dir.path().join("out");
    let o = run(batch_cmd(&t, &out, &[]));
    assert_eq!(
        o.status.code(),
        Some(1),
        "a failed pair makes the exit code 1"
    );
    let db = out.join("run.sqlite");
    let conn = Connection::open(&db).unwrap();
    let (thermal, stage): (String, String) = conn
        .query_row(
            "SELECT thermal, stage FROM pairs WHERE status = 'failed'",
            [],
            |r| Ok((r.get(0)?, r.get(1)?)),
        )
        .unwrap();
    assert_eq!(
        (thermal.as_str(), stage.as_str()),
        (bad_name.as_str(), "decode")
    );
    assert_eq!(
        count(&db, "SELECT COUNT(*) FROM pairs WHERE status = 'done'") as usize,
        t.pairs.len() - 1
    );
    // The input was not touched.
    assert_eq!(std::fs::read(&bad).unwrap().len(), bytes.len() / 2);
}

#[test]
fn shards_merge_into_the_unsharded_run() {
    let dir = tempfile::tempdir().unwrap();
    let spec = FlightSpec {
        captures: 24,
        ..FlightSpec::default()
    };
    let t = flight(dir.path(), &spec);
    let whole = dir.path().join("whole");
    assert!(run(batch_cmd(&t, &whole, &["--no-html"])).status.success());
    let out = dir.path().join("sharded");
    let mut dbs = Vec::new();
    for k in 0..3 {
        let db = out.join(format!("shard-{k}.sqlite"));
        let mut c = batch_cmd(&t, &out, &["--no-html", "--shard", "auto/3", "--db"]);
        c.arg(&db).env("JOB_COMPLETION_INDEX", k.to_string());
        assert!(run(c).status.success());
        dbs.push(db);
    }
    let merged = out.join("run.sqlite");
    let mut c = Command::new(common::bin());
    c.args(["db", "merge"]).arg(&merged).args(&dbs);
    assert!(run(c).status.success());
    let (a, b) = (pair_rows(&merged), pair_rows(&whole.join("run.sqlite")));
    assert_eq!(a.len(), b.len());
    let jump_col = irfuse::rundb::schema::DETERMINISTIC_PAIR_COLUMNS
        .iter()
        .position(|c| *c == "jump_px")
        .unwrap();
    let mut boundary = 0;
    for (id, ra) in &a {
        let rb = &b[id];
        for (i, (x, y)) in ra.iter().zip(rb).enumerate() {
            if i == jump_col && x != y {
                // Only a shard's first pair lacks its predecessor.
                assert!(x.contains("Null"), "{id}: {x} vs {y}");
                boundary += 1;
            } else {
                assert_eq!(x, y, "{id}: column {i}");
            }
        }
    }
    assert_eq!(boundary, 2);
    assert_eq!(files_under(&out), files_under(&whole));
    let mut c = Command::new(common::bin());
    c.args(["db", "report"]).arg(&merged);
    assert!(run(c).status.success());
    assert!(out.join("report.html").is_file());
}

#[test]
fn video_streams_in_and_a_composite_video_out() {
    let dir = tempfile::tempdir().unwrap();
    let spec = FlightSpec {
        captures: 20,
        thermal_video: true,
        rgb_video: true,
        ..FlightSpec::default()
    };
    let t = flight(dir.path(), &spec);
    let out = dir.path().join("out");
    let video = dir.path().join("flight.mp4");
    let mut c = batch_cmd(&t, &out, &["--video"]);
    c.arg(&video);
    assert!(run(c).status.success());
    let db = out.join("run.sqlite");
    let conn = Connection::open(&db).unwrap();
    let mut st = conn
        .prepare("SELECT thermal, rgb FROM pairs ORDER BY seq")
        .unwrap();
    let got: Vec<(String, String)> = st
        .query_map([], |r| Ok((r.get(0)?, r.get(1)?)))
        .unwrap()
        .map(|r| r.unwrap())
        .collect();
    assert_eq!(got, t.pairs);
    let probe = Command::new("ffprobe")
        .args([
            "-v",
            "error",
            "-count_frames",
            "-select_streams",
            "v:0",
            "-show_entries",
            "stream=nb_read_frames",
            "-of",
            "csv=p=0",
        ])
        .arg(&video)
        .output()
        .expect("ffprobe (Debian package ffmpeg)");
    let frames: usize = String::from_utf8_lossy(&probe.stdout)
        .trim()
        .parse()
        .unwrap();
    assert!(
        frames >= got.len(),
        "{frames} video frames for {} pairs",
        got.len()
    );
}

fn chromium() -> PathBuf {
    for c in ["chromium", "chromium-browser", "google-chrome"] {
        if Command::new(c).arg("--version").output().is_ok() {
            return PathBuf::from(c);
        }
    }
    panic!(
        "no Chromium found: install it (Debian: apt-get install chromium); scripts/test.sh does"
    );
}

#[test]
fn the_html_report_renders_in_a_browser_with_every_thumbnail() {
    let dir = tempfile::tempdir().unwrap();
    let spec = FlightSpec {
        captures: 12,
        ..FlightSpec::default()
    };
    let t = flight(dir.path(), &spec);
    let out = dir.path().join("out");
    // One pair fails (a corrupt RGB frame) so the report shows a failure first.
    let (_, rgb_name) = t.pairs[3].clone();
    std::fs::write(t.rgb.join(&rgb_name), b"not an image").unwrap();
    assert_eq!(run(batch_cmd(&t, &out, &[])).status.code(), Some(1));
    let html = out.join("report.html");
    let text = std::fs::read_to_string(&html).unwrap();
    // Every link and image in the report resolves to a file.
    let mut links = 0;
    for attr in ["src=\"", "href=\""] {
        for part in text.split(attr).skip(1) {
            let target = &part[..part.find('"').unwrap()];
            assert!(out.join(target).is_file(), "{target} does not resolve");
            links += 1;
        }
    }
    let done = t.pairs.len() - 1;
    assert_eq!(links, 2 * done);
    assert!(text.find("class=\"card failed\"").unwrap() < text.find("class=\"card\"").unwrap());

    let url = format!("file://{}", html.canonicalize().unwrap().display());
    let browser = chromium();
    let common = [
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--allow-file-access-from-files",
        "--virtual-time-budget=5000",
    ];
    let dom = Command::new(&browser)
        .args(common)
        .arg("--dump-dom")
        .arg(&url)
        .output()
        .unwrap();
    let dom = String::from_utf8_lossy(&dom.stdout);
    assert!(
        dom.contains("data-broken=\"0\""),
        "images failed to load: {dom:.400}"
    );
    assert!(
        dom.contains(&format!("data-images=\"{done}\"")),
        "{dom:.400}"
    );
    let artefacts = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/target/test-artifacts"
    ));
    std::fs::create_dir_all(&artefacts).unwrap();
    let shot = artefacts.join("batch-report.png");
    let _ = std::fs::remove_file(&shot);
    let o = Command::new(&browser)
        .args(common)
        .arg(format!("--screenshot={}", shot.display()))
        .arg("--window-size=1280,900")
        .arg(&url)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let img = image::open(&shot).expect("screenshot");
    assert_eq!((img.width(), img.height()), (1280, 900));
}

fn peak_rss(db: &Path) -> i64 {
    count(db, "SELECT peak_rss_kb FROM runs ORDER BY run DESC LIMIT 1")
}

#[test]
fn memory_does_not_grow_with_the_flight() {
    let dir = tempfile::tempdir().unwrap();
    let mut peaks = Vec::new();
    for captures in [200, 2000] {
        let spec = FlightSpec {
            captures,
            thermal_size: (80, 64),
            rgb_size: (160, 120),
            dropped_thermal: vec![],
            dropped_rgb: vec![],
            duplicated_thermal: vec![],
            duplicated_rgb: vec![],
            ..FlightSpec::default()
        };
        let sub = dir.path().join(captures.to_string());
        let t = flight(&sub, &spec);
        let out = sub.join("out");
        let o = run(batch_cmd(
            &t,
            &out,
            &[
                "--jobs",
                "2",
                "--no-html",
                "--thumb-width",
                "0",
                "--keypoints",
                "300",
            ],
        ));
        assert!(o.status.code().is_some_and(|c| c <= 1));
        let db = out.join("run.sqlite");
        assert_eq!(
            count(&db, "SELECT COUNT(*) FROM pairs WHERE status <> 'pending'"),
            count(&db, "SELECT COUNT(*) FROM pairs")
        );
        peaks.push(peak_rss(&db));
    }
    eprintln!(
        "peak RSS: 200 pairs {} kB, 2000 pairs {} kB",
        peaks[0], peaks[1]
    );
    assert!(
        peaks[1] < peaks[0] + peaks[0] / 4 + 16 * 1024,
        "peak memory grew from {} kB to {} kB",
        peaks[0],
        peaks[1]
    );
}

#[test]
fn the_previous_pair_carries_a_frame_that_cannot_register() {
    let dir = tempfile::tempdir().unwrap();
    let spec = FlightSpec {
        captures: 10,
        ..FlightSpec::default()
    };
    let t = flight(dir.path(), &spec);
    // A featureless RGB frame (lens cap, fog): features cannot register it.
    let (_, rgb_name) = t.pairs[4].clone();
    let flat = image::RgbImage::from_pixel(
        spec.rgb_size.0 as u32,
        spec.rgb_size.1 as u32,
        image::Rgb([90, 90, 90]),
    );
    flat.save(t.rgb.join(&rgb_name)).unwrap();
    let out = dir.path().join("out");
    assert!(run(batch_cmd(&t, &out, &[])).status.success());
    let conn = Connection::open(out.join("run.sqlite")).unwrap();
    let rows: Vec<(String, String, Option<String>, Option<String>)> = conn
        .prepare("SELECT id, registration, prior_from, flag FROM pairs ORDER BY seq")
        .unwrap()
        .query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?)))
        .unwrap()
        .map(|r| r.unwrap())
        .collect();
    assert_eq!(rows[4].1, "prior");
    assert_eq!(rows[4].2.as_deref(), Some(rows[3].0.as_str()));
    assert!(rows[4]
        .3
        .as_deref()
        .unwrap()
        .contains("registration failed"));
    for (i, r) in rows.iter().enumerate().filter(|(i, _)| *i != 4) {
        assert_eq!(r.1, "features", "pair {i}");
        assert!(r.3.is_none(), "pair {i}: {:?}", r.3);
    }
    // Without the temporal prior the same pair fails, and the exit code says so.
    let out2 = dir.path().join("out2");
    assert_eq!(
        run(batch_cmd(&t, &out2, &["--no-temporal"])).status.code(),
        Some(1)
    );
}

#[test]
fn a_jump_is_re_registered_with_the_previous_pair_and_flagged() {
    let dir = tempfile::tempdir().unwrap();
    let spec = FlightSpec {
        captures: 6,
        ..FlightSpec::default()
    };
    let t = flight(dir.path(), &spec);
    let out = dir.path().join("out");
    // A threshold every pair exceeds: each is re-registered with its predecessor as prior.
    assert!(run(batch_cmd(&t, &out, &["--max-jump", "0.000001"]))
        .status
        .success());
    let conn = Connection::open(out.join("run.sqlite")).unwrap();
    type Row = (String, Option<String>, Option<f64>, Option<String>);
    let rows: Vec<Row> = conn
        .prepare("SELECT registration, prior_from, jump_px, flag FROM pairs ORDER BY seq")
        .unwrap()
        .query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?)))
        .unwrap()
        .map(|r| r.unwrap())
        .collect();
    assert_eq!(rows[0].0, "features");
    assert!(rows[0].2.is_none() && rows[0].3.is_none());
    for r in &rows[1..] {
        assert_eq!(r.0, "features+prior");
        assert!(r.1.is_some());
        assert!(r.2.unwrap() < 8.0, "the rig's H barely moves: {:?}", r.2);
        assert!(
            r.3.as_deref().unwrap().contains("re-registered"),
            "{:?}",
            r.3
        );
    }
}

/// A `frame_metadata` row for `pair`, told apart by `model` (the columns `db merge` must carry).
fn put_metadata(db: &Path, pair: &str, model: &str) {
    let conn = Connection::open(db).unwrap();
    conn.execute_batch(irfuse::rundb::metadata::CREATE).unwrap();
    conn.execute(
        "INSERT OR REPLACE INTO frame_metadata (pair_id, stream, latitude, rangefinder_m, model,
            json) VALUES (?1, 'thermal', 53.5, 21.375, ?2, '{}')",
        rusqlite::params![pair, model],
    )
    .unwrap();
}

fn metadata_models(db: &Path) -> BTreeMap<String, String> {
    let conn = Connection::open(db).unwrap();
    let mut st = conn
        .prepare("SELECT pair_id, model FROM frame_metadata ORDER BY pair_id")
        .unwrap();
    let rows = st.query_map([], |r| Ok((r.get(0)?, r.get(1)?))).unwrap();
    rows.map(|r| r.unwrap()).collect()
}

#[test]
fn db_merge_copies_frame_metadata_with_the_pairs_it_takes() {
    let dir = tempfile::tempdir().unwrap();
    let t = flight(
        dir.path(),
        &FlightSpec {
            captures: 4,
            ..FlightSpec::default()
        },
    );
    let out = dir.path().join("out");
    assert!(run(batch_cmd(&t, &out, &["--no-html"])).status.success());
    let (a, b, old) = (
        dir.path().join("a.sqlite"),
        dir.path().join("b.sqlite"),
        dir.path().join("old.sqlite"),
    );
    for p in [&a, &b, &old] {
        std::fs::copy(out.join("run.sqlite"), p).unwrap();
    }
    let ids: Vec<String> = {
        let conn = Connection::open(&a).unwrap();
        let mut st = conn.prepare("SELECT id FROM pairs ORDER BY seq").unwrap();
        let rows = st.query_map([], |r| r.get(0)).unwrap();
        rows.map(|r| r.unwrap()).collect()
    };
    assert!(ids.len() >= 4, "{ids:?}");
    let set_status = |db: &Path, id: &str, status: &str| {
        Connection::open(db)
            .unwrap()
            .execute(
                "UPDATE pairs SET status = ?2 WHERE id = ?1",
                rusqlite::params![id, status],
            )
            .unwrap();
    };
    // Pair 0: failed in a, done in b: b's copy and its metadata win.
    set_status(&a, &ids[0], "failed");
    put_metadata(&a, &ids[0], "from-a");
    put_metadata(&b, &ids[0], "from-b");
    // Pair 1: done in both: the earlier input's (a) wins.
    put_metadata(&a, &ids[1], "from-a");
    put_metadata(&b, &ids[1], "from-b");
    // Pair 2: pending in a with metadata, failed in b without: b's copy wins, with no rows.
    set_status(&a, &ids[2], "pending");
    put_metadata(&a, &ids[2], "from-a");
    set_status(&b, &ids[2], "failed");
    // Pair 3: only b has metadata; equal states keep a's copy (none).
    put_metadata(&b, &ids[3], "from-b");
    // An input made before the table existed.
    Connection::open(&old)
        .unwrap()
        .execute_batch("DROP TABLE IF EXISTS frame_metadata")
        .unwrap();
    let merged = dir.path().join("m.sqlite");
    let mut c = Command::new(common::bin());
    c.args(["db", "merge"]).arg(&merged).args([&a, &b, &old]);
    assert!(run(c).status.success());
    let m = metadata_models(&merged);
    let want: BTreeMap<String, String> = [
        (ids[0].clone(), "from-b".to_string()),
        (ids[1].clone(), "from-a".to_string()),
    ]
    .into_iter()
    .collect();
    assert_eq!(m, want);
    let state = |db: &Path, id: &str| -> String {
        Connection::open(db)
            .unwrap()
            .query_row("SELECT status FROM pairs WHERE id = ?1", [id], |r| r.get(0))
            .unwrap()
    };
    assert_eq!(state(&merged, &ids[0]), "done");
    // Pair 2's done copy came from the input without the table: the rows of the copy it
    // replaced went with it.
    assert_eq!(state(&merged, &ids[2]), "done");
    // a and b alone: b's failed copy of pair 2 wins over a's pending one, without a's rows.
    let ab = dir.path().join("ab.sqlite");
    let mut c = Command::new(common::bin());
    c.args(["db", "merge"]).arg(&ab).args([&a, &b]);
    assert!(run(c).status.success());
    assert_eq!(state(&ab, &ids[2]), "failed");
    assert_eq!(metadata_models(&ab), want);
    // The other columns come along.
    let (lat, lrf): (f64, f64) = Connection::open(&merged)
        .unwrap()
        .query_row(
            "SELECT latitude, rangefinder_m FROM frame_metadata WHERE pair_id = ?1",
            [&ids[0]],
            |r| Ok((r.get(0)?, r.get(1)?)),
        )
        .unwrap();
    assert_eq!((lat, lrf), (53.5, 21.375));
    // The order of the inputs decides only between equal states: b first takes pairs 1 and
    // 3 (done in both), pair 0 is b's either way, pair 2 b's failed copy (no rows).
    let merged2 = dir.path().join("m2.sqlite");
    let mut c = Command::new(common::bin());
    c.args(["db", "merge"]).arg(&merged2).args([&b, &a]);
    assert!(run(c).status.success());
    let want2: BTreeMap<String, String> = [0, 1, 3]
        .iter()
        .map(|&k| (ids[k].clone(), "from-b".to_string()))
        .collect();
    assert_eq!(metadata_models(&merged2), want2);
}

/// A database made before this version's options existed (its recorded options lack them, so
/// its fingerprint differs) is refused with a message that says so, and left as it was.
#[test]
fn a_database_from_an_earlier_version_is_refused_with_a_clear_message() {
    let dir = tempfile::tempdir().unwrap();
    let t = flight(
        dir.path(),
        &FlightSpec {
            captures: 4,
            ..FlightSpec::default()
        },
    );
    let out = dir.path().join("out");
    assert!(run(batch_cmd(&t, &out, &["--no-html"])).status.success());
    let db = out.join("run.sqlite");
    // Make it what the version before the DJI options wrote: options without `fuse.thermal`,
    // `distance` and `prior`, and the fingerprint of those.
    {
        let conn = Connection::open(&db).unwrap();
        let opts: String = conn
            .query_row("SELECT value FROM meta WHERE key = 'options'", [], |r| {
                r.get(0)
            })
            .unwrap();
        let mut v: serde_json::Value = serde_json::from_str(&opts).unwrap();
        v["fuse"].as_object_mut().unwrap().remove("thermal");
        v.as_object_mut().unwrap().remove("distance");
        v.as_object_mut().unwrap().remove("prior");
        conn.execute(
            "UPDATE meta SET value = ?1 WHERE key = 'options'",
            [v.to_string()],
        )
        .unwrap();
        conn.execute(
            "UPDATE meta SET value = ?1 WHERE key = 'flight'",
            [irfuse::rundb::fingerprint(&format!("options {v}"))],
        )
        .unwrap();
    }
    let before = pair_rows(&db);
    let stamp = |db: &Path| {
        count(
            db,
            "SELECT CAST(COALESCE(SUM(updated_at), 0) * 1000 AS INTEGER) FROM pairs",
        )
    };
    let updated = stamp(&db);
    let o = run(batch_cmd(&t, &out, &["--no-html"]));
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("earlier irfuse"), "{err}");
    assert!(err.contains("`fuse.thermal`"), "{err}");
    assert!(
        err.contains("cannot be resumed") && err.contains("--force"),
        "{err}"
    );
    // Nothing was re-run.
    assert_eq!(pair_rows(&db), before);
    assert_eq!(stamp(&db), updated);
    // Other options name what differs.
    let o = run(batch_cmd(&t, &out, &["--no-html", "--thumb-width", "77"]));
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("`thumb_width`"), "{err}");
    // --force starts it over.
    assert!(run(batch_cmd(&t, &out, &["--no-html", "--force"]))
        .status
        .success());
}
