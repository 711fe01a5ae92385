//! The flight rig model of `irfuse batch` (docs/BATCH.md, "Rig model"): a synthetic 20-frame
//! flight cut from one registered pair with a fixed rig, over a low-light street and a day road
//! scene, registers every frame within 3 thermal px through the rig consensus and marks no
//! wrong frame done; over a low-light facade where too few confident pairs agree, the flight's
//! pooled evidence picks the model instead ("Flight evidence"), as over a dark square where
//! single frames register 1 of 20 within 3 px; a flight whose thermal and RGB
//! frames show two different places gets no model; without a model, the frames done only with
//! a carried-forward homography are withdrawn, and so are the pairs the flight's other confident
//! pairs contradict (the held-out rig over TNO 03's trench: no frame left done); the 2 px window
//! keeps every pair near the
//! model; `--rig FILE` round-trips and a bad rig file is an exit-2 error.
use crate::common;

use common::rig_flight::{write_rig_flight, RigFlight, RigFlightSpec};
use irfuse::geometry::Homography;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn tno(n: &str) -> (PathBuf, PathBuf, [f64; 9]) {
    let row = irfuse::eval::crossmodal::TNO_TRUTH
        .iter()
        .find(|r| r.0 == n)
        .expect("a TNO pair");
    assert!(row.2, "pair {n}'s correction is verified");
    (
        common::shared_data(&format!("ivf/tno/ir/{n}.png")),
        common::shared_data(&format!("ivf/tno/vi/{n}.png")),
        row.1,
    )
}

/// A 20-frame flight over TNO pair `n`; `low_light` darkens the visible frames and adds noise.
fn flight(dir: &Path, n: &str, low_light: bool) -> RigFlight {
    flight_of(dir, n, low_light, 20)
}

fn flight_of(dir: &Path, n: &str, low_light: bool, frames: usize) -> RigFlight {
    let (ir, vi, correction) = tno(n);
    flight_over(dir, ir, vi, correction, low_light, frames)
}

/// The flight of infrared image `ir` and visible image `vi` (of one pair, or of two places).
fn flight_over(
    dir: &Path,
    ir: PathBuf,
    vi: PathBuf,
    correction: [f64; 9],
    low_light: bool,
    frames: usize,
) -> RigFlight {
    write_rig_flight(
        dir,
        &RigFlightSpec::standard(ir, vi, frames, low_light, correction),
    )
}

fn batch(f: &RigFlight, out: &Path, extra: &[&str]) -> Output {
    let o = Command::new(common::bin())
        .arg("batch")
        .arg("--thermal")
        .arg(&f.thermal)
        .arg("--rgb")
        .arg(&f.rgb)
        .arg("--thermal-times")
        .arg(&f.thermal_times)
        .arg("--rgb-times")
        .arg(&f.rgb_times)
        .arg("--out")
        .arg(out)
        .args(["--backend", "cpu", "--offset-ms", "0", "--jobs", "2"])
        .args(["--thumb-width", "0", "--scale-hint", &f.scale.to_string()])
        // This rig's thermal frame sits 8.5% of its footprint off the RGB frame's centre (the
        // spec's `offset`), beyond the 7% a scale hint alone is trusted with: its owner says so.
        .args(["--max-hint-move", "0.15"])
        .args(extra)
        .output()
        .expect("run irfuse");
    eprintln!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

/// Per pair: (status, registration, error in thermal px when a homography was recorded).
fn outcomes(db: &Path, f: &RigFlight) -> Vec<(String, String, Option<f64>)> {
    let truth = Homography::from_rows(&f.truth);
    let db = irfuse::rundb::RunDb::open(db).expect("run database");
    db.pairs()
        .unwrap()
        .into_iter()
        .map(|p| {
            let err = p.h.map(|h| {
                Homography::from_rows(&h).corner_error(
                    &truth,
                    f.thermal_size,
                    irfuse::eval::ErrorUnit::Src,
                )
            });
            (
                p.status.name().to_string(),
                p.registration.unwrap_or_default(),
                err,
            )
        })
        .collect()
}

/// (frames within 3 px, wrong frames (> 6 px) marked done, frames done).
fn score(rows: &[(String, String, Option<f64>)]) -> (usize, usize, usize) {
    let done = |r: &&(String, String, Option<f64>)| r.0 == "done";
    let within = rows
        .iter()
        .filter(done)
        .filter(|r| r.2.is_some_and(|e| e <= 3.0))
        .count();
    let wrong = rows
        .iter()
        .filter(done)
        .filter(|r| !r.2.is_some_and(|e| e <= 6.0))
        .count();
    (within, wrong, rows.iter().filter(done).count())
}

/// The pairs' own registrations (before the rig pass): the `rig_pairs` row of a pair the pass
/// saw, else the `pairs` row (without a model it sees only the pairs it withdraws).
fn own_outcomes(db: &Path, f: &RigFlight) -> Vec<(String, String, Option<f64>)> {
    let truth = Homography::from_rows(&f.truth);
    let c = rusqlite::Connection::open(db).unwrap();
    let mut st = c
        .prepare(
            "SELECT COALESCE(r.own_status, p.status), \
                    COALESCE(r.own_registration, p.registration, ''), \
                    CASE WHEN r.pair_id IS NULL THEN p.h ELSE r.own_h END \
             FROM pairs p LEFT JOIN rig_pairs r ON p.id = r.pair_id ORDER BY p.seq",
        )
        .unwrap();
    st.query_map([], |r| {
        let h: Option<String> = r.get(2)?;
        let err = h
            .and_then(|h| serde_json::from_str::<[[f64; 3]; 3]>(&h).ok())
            .map(|h| {
                Homography::from_rows(&h).corner_error(
                    &truth,
                    f.thermal_size,
                    irfuse::eval::ErrorUnit::Src,
                )
            });
        Ok((r.get(0)?, r.get(1)?, err))
    })
    .unwrap()
    .map(|r| r.unwrap())
    .collect()
}

fn print_rows(what: &str, rows: &[(String, String, Option<f64>)]) {
    let (w, wrong, done) = score(rows);
    eprintln!(
        "{what}: {w}/{} within 3 px, {wrong} wrong marked done, {done} done",
        rows.len()
    );
    for r in rows {
        eprintln!(
            "  {} {:<15} {:?}",
            r.0,
            r.1,
            r.2.map(|e| (e * 100.0).round() / 100.0)
        );
    }
}

type Score = (usize, usize, usize);

/// Runs the flight with the rig pass; returns the scores before (each pair's own registration)
/// and after it, and the run summary's `rig` object.
fn rig_flight(n: &str, low_light: bool) -> (Score, Score, serde_json::Value) {
    let tmp = tempfile::tempdir().unwrap();
    let f = flight(tmp.path(), n, low_light);
    run_rig_flight(&tmp, &f, n)
}

fn run_rig_flight(
    tmp: &tempfile::TempDir,
    f: &RigFlight,
    n: &str,
) -> (Score, Score, serde_json::Value) {
    run_rig_flight_with(tmp, f, n, &[])
}

fn run_rig_flight_with(
    tmp: &tempfile::TempDir,
    f: &RigFlight,
    n: &str,
    extra: &[&str],
) -> (Score, Score, serde_json::Value) {
    let out = tmp.path().join("out");
    let json = tmp.path().join("summary.json");
    let mut args = vec!["--rig-consensus", "--json", json.to_str().unwrap()];
    args.extend_from_slice(extra);
    let o = batch(f, &out, &args);
    assert!(o.status.code().is_some_and(|c| c <= 1), "batch ran");
    let db = out.join("run.sqlite");
    let after = outcomes(&db, f);
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    let rig = s["rig"].clone();
    let own = own_outcomes(&db, f);
    assert_eq!((own.len(), after.len()), (20, 20));
    print_rows(&format!("pair {n} own registrations"), &own);
    print_rows(&format!("pair {n} after the rig pass"), &after);
    eprintln!("rig: {rig}");
    (score(&own), score(&after), rig)
}

/// The rig target of the issue: at least 19 of 20 frames within 3 thermal px, no wrong frame
/// (more than 6 px off) marked done.
fn assert_meets_the_target(after: Score) {
    assert!(after.0 >= 19, "{} of 20 within 3 px", after.0);
    assert_eq!(after.1, 0, "wrong frames marked done");
}

/// The measures of a flight-evidence model, once the summary says the model is one: pooled
/// confidence at least `min_confidence`, at least 12 of the frames backing it.
fn flight_evidence_of(rig: &serde_json::Value, min_confidence: f64) -> &serde_json::Value {
    assert_eq!(rig["source"], "flight", "{rig}");
    let ev = &rig["model"]["flight"];
    assert!(ev["confidence"].as_f64().unwrap() >= min_confidence, "{ev}");
    assert!(ev["backing"].as_u64().unwrap() >= 12, "{ev}");
    ev
}

/// A day road scene: single frames register a third of the flight and claim wrong ones; the rig
/// pass brings every frame within 3 thermal px and marks no wrong frame done.
#[test]
fn a_day_road_flight_comes_out_within_3_px_through_the_rig() {
    let (before, after, rig) = rig_flight("17", false);
    eprintln!("before {before:?} after {after:?} (within 3 px, wrong done, done)");
    assert_eq!(rig["source"], "consensus");
    assert!(rig["model"]["spread"]["max_px"].as_f64().unwrap() <= 3.0);
    // The flight backs what the agreeing pairs said (reported, not a gate).
    let check = &rig["model"]["flight_check"];
    assert!(check["confidence"].as_f64().unwrap() >= 5.0, "{check}");
    assert_eq!(check["frames"], 20);
    assert_meets_the_target(after);
    assert!(before.0 < after.0, "the rig pass helped");
}

/// A low-light street (visible ×0.3, noise σ 5): half the frames register on their own; the
/// consensus of their confident pairs brings every frame within 3 thermal px.
#[test]
fn a_low_light_street_flight_comes_out_within_3_px_through_the_rig() {
    let (before, after, rig) = rig_flight("12", true);
    eprintln!("before {before:?} after {after:?} (within 3 px, wrong done, done)");
    assert_eq!(rig["source"], "consensus", "{rig}");
    assert!(rig["model"]["flight_check"]["confidence"].as_f64().unwrap() >= 5.0);
    assert!(before.0 <= 12, "single frames are poor here: {before:?}");
    assert_meets_the_target(after);
}

/// A low-light facade of long straight paths (TNO 21): without the backward check the confident
/// pairs scatter (2 of 5 within 3 px of each other), so there is no consensus; the flight's
/// pooled evidence picks the candidate every frame backs, and every frame comes out within 3
/// thermal px. (With the backward check, the default, 3 pairs agree and the consensus gives the
/// model, every frame within 3 px: `a_backed_low_light_facade_flight_gets_a_consensus_model`.)
#[test]
fn the_flight_evidence_gives_a_model_where_the_consensus_has_too_few_pairs() {
    let tmp = tempfile::tempdir().unwrap();
    let f = flight(tmp.path(), "21", true);
    let (before, after, rig) = run_rig_flight_with(
        &tmp,
        &f,
        "21",
        &["--backward-guard-px", "0", "--backward-backing-px", "0"],
    );
    eprintln!("before {before:?} after {after:?} (within 3 px, wrong done, done)");
    flight_evidence_of(&rig, 5.0);
    assert!(
        rig["model"]["flight_check"].is_null(),
        "the flight model is its own check"
    );
    assert!(before.0 < 20, "{before:?}");
    assert_meets_the_target(after);
}

/// The same flight with the backward check (the default): the pairs it backs give a consensus
/// of agreeing pairs, and every frame comes out within 3 thermal px.
#[test]
fn a_backed_low_light_facade_flight_gets_a_consensus_model() {
    let (before, after, rig) = rig_flight("21", true);
    eprintln!("before {before:?} after {after:?} (within 3 px, wrong done, done)");
    assert_eq!(rig["source"], "consensus", "{rig}");
    assert!(rig["agrees"].as_u64().unwrap() >= 3, "{rig}");
    assert!(rig["model"]["spread"]["max_px"].as_f64().unwrap() <= 3.0);
    assert_meets_the_target(after);
}

/// Thermal frames of one place, RGB frames of another (TNO 17 and TNO 14, both 768×576, low
/// light): nothing registers and the flight backs no candidate, so there is no model.
#[test]
fn a_flight_over_two_different_places_gets_no_rig_model() {
    let tmp = tempfile::tempdir().unwrap();
    let (ir, _, correction) = tno("17");
    let (_, vi, _) = tno("14");
    let f = flight_over(tmp.path(), ir, vi, correction, true, 20);
    let (_, after, rig) = run_rig_flight(&tmp, &f, "17 onto 14");
    assert!(rig["model"].is_null(), "{rig}");
    assert_eq!(rig["source"], "none");
    let reason = rig["reason"].as_str().unwrap();
    assert!(reason.contains("flight evidence"), "{reason}");
    // Every frame is a wrong scene: none may be marked done.
    assert_eq!(after.2, 0, "frames marked done: {after:?}");
}

#[test]
fn a_rig_file_round_trips_and_a_bad_one_is_an_exit_2_error() {
    let tmp = tempfile::tempdir().unwrap();
    // The visible image on both sides: every pair registers (features), quickly.
    let vi = common::shared_data("ivf/tno/vi/17.png");
    let identity = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
    let f = write_rig_flight(
        tmp.path(),
        &RigFlightSpec::standard(vi.clone(), vi, 6, false, identity),
    );
    let rig = tmp.path().join("rig.json");
    let o = batch(&f, &tmp.path().join("a"), &["--rig", rig.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0));
    let text = std::fs::read(&rig).expect("the rig file is written");
    let v: serde_json::Value = serde_json::from_slice(&text).unwrap();
    assert_eq!(v["format"], "irfuse-rig-model");
    assert!(v["model"]["inliers"].as_u64().unwrap() >= 3);
    // No temporary file is left beside it.
    let names: Vec<_> = std::fs::read_dir(tmp.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains("rig"))
        .collect();
    assert_eq!(names, vec!["rig.json".to_string()]);

    // A second run (another output) reads it: no consensus, the same model, the file untouched.
    let json = tmp.path().join("b.json");
    let o = batch(
        &f,
        &tmp.path().join("b"),
        &[
            "--rig",
            rig.to_str().unwrap(),
            "--json",
            json.to_str().unwrap(),
        ],
    );
    assert_eq!(o.status.code(), Some(0));
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(s["rig"]["source"], "file");
    assert_eq!(s["rig"]["model"], v["model"]);
    assert_eq!(std::fs::read(&rig).unwrap(), text);
    let c = rusqlite::Connection::open(tmp.path().join("b/run.sqlite")).unwrap();
    let (source, model): (String, String) = c
        .query_row("SELECT source, model FROM rig_model", [], |r| {
            Ok((r.get(0)?, r.get(1)?))
        })
        .unwrap();
    assert_eq!(source, "file");
    assert_eq!(
        serde_json::from_str::<serde_json::Value>(&model).unwrap(),
        v["model"]
    );
    let html = std::fs::read_to_string(tmp.path().join("b/report.html")).unwrap();
    assert!(html.contains("id=\"rig\"") && html.contains("spread (thermal px)"));

    // Bad rig files: exit 2 before any pair is processed, the file left as it was.
    let mut singular = v.clone();
    singular["model"]["homography"] =
        serde_json::json!([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]);
    let mut other = v.clone();
    other["format"] = "something-else".into();
    for (k, bad) in [
        "{not json".to_string(),
        other.to_string(),
        singular.to_string(),
        "{}".to_string(),
    ]
    .iter()
    .enumerate()
    {
        let path = tmp.path().join(format!("bad{k}.json"));
        std::fs::write(&path, bad).unwrap();
        let out = tmp.path().join(format!("bad{k}"));
        let o = batch(&f, &out, &["--rig", path.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "bad rig file {k}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("--rig"), "{err}");
        assert_eq!(std::fs::read_to_string(&path).unwrap(), *bad);
        assert!(!out.join("composites").exists(), "no pair was processed");
    }
}

/// A low-light flight over a dark square (TNO 16): single frames register 3 of 20 (one within
/// 3 px) and only 2 confidently, too few for a consensus; the flight's pooled evidence still
/// backs one candidate (every frame), and every frame comes out within 3 thermal px.
#[test]
fn a_dark_square_where_single_frames_fail_comes_out_through_the_flight_evidence() {
    let (before, after, rig) = rig_flight("16", true);
    eprintln!("before {before:?} after {after:?} (within 3 px, wrong done, done)");
    flight_evidence_of(&rig, 3.0);
    assert!(before.0 <= 3, "single frames are poor here: {before:?}");
    assert_meets_the_target(after);
}

/// The same flight with the consensus only (`--rig-flight-confidence 0`): no model. The temporal
/// rule gave the failed frames after the pairs' few claims their predecessor's homography, one
/// of them 6.3 px off, and so copied that wrong claim to five more frames. With no model to
/// confirm them, the rig pass withdraws every such carried frame: failed at stage `rig`, no
/// composite left. The two confident pairs lie more than 3 thermal px apart (a fixed rig cannot
/// give both): neither is backed by the other, so both are withdrawn as contradicted, and so is
/// the temporal retry that started from one of them and landed 6.3 px off (backed by no other
/// confident pair): no wrong frame is left done.
#[test]
fn without_a_model_the_carried_and_the_contradicted_frames_are_withdrawn() {
    let tmp = tempfile::tempdir().unwrap();
    let f = flight(tmp.path(), "16", true);
    let (before, after, rig) =
        run_rig_flight_with(&tmp, &f, "16", &["--rig-flight-confidence", "0"]);
    eprintln!("before {before:?} after {after:?} (within 3 px, wrong done, done)");
    assert!(rig["model"].is_null(), "{rig}");
    let withdrawn = rig["withdrawn"].as_u64().unwrap() as usize;
    let contradicted = rig["contradicted"].as_u64().unwrap() as usize;
    assert!(withdrawn >= 1, "{rig}");
    assert!(contradicted >= 2, "{rig}");
    assert_eq!(
        after.2 + withdrawn + contradicted,
        before.2,
        "only the carried and the contradicted frames change"
    );
    assert!(
        before.1 > 0,
        "the pairs' own results had wrong frames: {before:?}"
    );
    assert_eq!(after.1, 0, "wrong frames done: {before:?} -> {after:?}");
    let db = tmp.path().join("out/run.sqlite");
    let pairs = irfuse::rundb::RunDb::open(&db).unwrap().pairs().unwrap();
    assert!(
        pairs
            .iter()
            .all(|p| p.status.name() != "done" || p.registration.as_deref() != Some("prior")),
        "a carried homography is still marked done"
    );
    let c = rusqlite::Connection::open(&db).unwrap();
    let rows: Vec<(String, Option<String>, Option<String>, String)> = c
        .prepare(
            "SELECT p.id, p.stage, p.h, r.own_registration FROM pairs p \
             JOIN rig_pairs r ON p.id = r.pair_id WHERE r.verdict = 'withdrawn'",
        )
        .unwrap()
        .query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?)))
        .unwrap()
        .map(|r| r.unwrap())
        .collect();
    assert_eq!(rows.len(), withdrawn);
    for (id, stage, h, own) in &rows {
        assert_eq!(
            (stage.as_deref(), h.as_deref(), own.as_str()),
            (Some("rig"), None, "prior"),
            "{id}"
        );
    }
    // The contradicted ones: confident registrations of their own, each more than 3 px from
    // the nearest other confident pair (recorded as its gap), now failed without a homography.
    type Row = (String, Option<String>, Option<String>, String, f64, String);
    let rows: Vec<Row> = c
        .prepare(
            "SELECT p.id, p.stage, p.h, r.own_registration, r.own_gap_px, p.reason FROM pairs p \
             JOIN rig_pairs r ON p.id = r.pair_id WHERE r.verdict = 'contradicted'",
        )
        .unwrap()
        .query_map([], |r| {
            Ok((
                r.get(0)?,
                r.get(1)?,
                r.get(2)?,
                r.get(3)?,
                r.get(4)?,
                r.get(5)?,
            ))
        })
        .unwrap()
        .map(|r| r.unwrap())
        .collect();
    assert_eq!(rows.len(), contradicted);
    for (id, stage, h, own, gap, reason) in &rows {
        assert_eq!(
            (stage.as_deref(), h.as_deref()),
            (Some("rig"), None),
            "{id}"
        );
        assert!(
            own.starts_with("dense") || own.starts_with("features"),
            "{id}: {own}"
        );
        assert!(*gap > 3.0, "{id}: nearest other confident pair {gap} px");
        assert!(reason.contains("none of which backs it"), "{id}: {reason}");
    }
    // The composites left are exactly the done pairs'.
    let composites = std::fs::read_dir(tmp.path().join("out/composites"))
        .unwrap()
        .count();
    assert_eq!(composites, after.2);
    let html = std::fs::read_to_string(tmp.path().join("out/report.html")).unwrap();
    assert!(html.contains("pairs: withdrawn"), "the report lists them");
    assert!(
        html.contains("pairs: contradicted"),
        "the report lists them"
    );
}

/// The held-out rig over TNO 03's trench in daylight (a 3-D scene: each 160×120 crop aligns a
/// little elsewhere), with the scale bound of 15% it was measured with before 2026-12-25: its
/// confident pairs lie 3–13 px from one another, so no model is made and each is contradicted
/// by the others. None of them, nor any frame carried from them, may be left done; before the
/// contradicted pairs were withdrawn 3 wrong frames were. (At the default 8% the same flight
/// gets a flight-evidence model and 20 of 20 frames within 3 px: docs/BATCH.md.)
#[test]
fn a_flight_whose_confident_pairs_all_disagree_leaves_no_frame_done() {
    let tmp = tempfile::tempdir().unwrap();
    let (ir, vi, correction) = tno("03");
    let f = write_rig_flight(
        tmp.path(),
        &RigFlightSpec::standard(ir, vi, 20, false, correction).on_second_rig(),
    );
    let (before, after, rig) = run_rig_flight_with(&tmp, &f, "03", &["--max-scale-change", "0.15"]);
    eprintln!("before {before:?} after {after:?} (within 3 px, wrong done, done)");
    assert!(rig["model"].is_null(), "{rig}");
    assert!(
        before.1 > 0,
        "the pairs' own results had wrong frames: {before:?}"
    );
    assert!(rig["contradicted"].as_u64().unwrap() >= 2, "{rig}");
    assert_eq!(after.1, 0, "wrong frames done: {before:?} -> {after:?}");
}

/// A low-light flight over a small garden (TNO 07, 256×256): most frames register on their own,
/// a few 3–9 px off. A pair stays off the truth by up to the model's error plus the window, so
/// the window (2 thermal px by default) leaves the 3 px target a budget for the model: every
/// pair kept with its own or re-registered homography lies within it, and ≥ 19 of 20 frames
/// come out within 3 px (with the whole target as the window, 3 px, 17 did).
#[test]
fn the_rig_window_keeps_each_pair_within_the_target() {
    let tmp = tempfile::tempdir().unwrap();
    let f = flight(tmp.path(), "07", true);
    let (before, after, rig) = run_rig_flight(&tmp, &f, "07");
    eprintln!("before {before:?} after {after:?} (within 3 px, wrong done, done)");
    assert_eq!(rig["source"], "consensus", "{rig}");
    assert_eq!(rig["window_px"], 2.0);
    let c = rusqlite::Connection::open(tmp.path().join("out/run.sqlite")).unwrap();
    let gaps: Vec<f64> = c
        .prepare("SELECT gap_px FROM rig_pairs WHERE verdict IN ('agrees', 'window')")
        .unwrap()
        .query_map([], |r| r.get(0))
        .unwrap()
        .map(|r| r.unwrap())
        .collect();
    assert!(!gaps.is_empty());
    assert!(gaps.iter().all(|g| *g <= 2.0), "{gaps:?}");
    assert_meets_the_target(after);
}
