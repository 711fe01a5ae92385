use super::*;

fn flight(n: usize, fp: &str) -> FlightRecord {
    FlightRecord {
        fingerprint: fp.into(),
        meta: vec![("offset_s".into(), "0.250000".into())],
        frames: (0..n + 1)
            .map(|i| FrameRow {
                stream: "thermal",
                idx: i,
                name: format!("t{i}.png"),
                location: format!("/f/t{i}.png"),
                t: i as f64,
                pair_id: (i < n).then(|| format!("p{i}")),
            })
            .collect(),
        pairs: (0..n)
            .map(|i| PairRow {
                id: format!("p{i}"),
                seq: i,
                t: i as f64 + 0.25,
                thermal: format!("t{i}.png"),
                rgb: format!("v{i}.png"),
                thermal_idx: i,
                rgb_idx: i,
                dt: 0.01,
                offset_s: 0.25,
            })
            .collect(),
    }
}

fn done(id: &str, inliers: usize) -> PairResult {
    PairResult {
        id: id.into(),
        status: PairStatus::Done,
        registration: Some("features".into()),
        h: Some([[1.0, 0.0, 2.0], [0.0, 1.0, 3.0], [0.0, 0.0, 1.0]]),
        inliers: Some(inliers),
        rms_px: Some(0.5),
        output: Some(format!("composites/{id}.png")),
        ..Default::default()
    }
}

#[test]
fn records_survive_reopening_and_another_flight_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.sqlite");
    let mut db = RunDb::create_or_open(&path, &flight(3, "abc")).unwrap();
    let run = db.begin_run("batch", "cpu", "cpu", 1, None).unwrap();
    db.record(&done("p1", 40), run).unwrap();
    let mut failed = PairResult {
        id: "p2".into(),
        status: PairStatus::Failed,
        stage: Some("decode".into()),
        reason: Some("truncated".into()),
        ..Default::default()
    };
    db.record(&failed, run).unwrap();
    db.finish_run(run, 2, 1, 1, 0.5, Some(1000)).unwrap();
    drop(db);

    let db = RunDb::create_or_open(&path, &flight(3, "abc")).unwrap();
    let st = db.statuses().unwrap();
    assert_eq!(st["p0"].0, PairStatus::Pending);
    assert_eq!(
        st["p1"],
        (PairStatus::Done, Some("composites/p1.png".into()))
    );
    assert_eq!(st["p2"].0, PairStatus::Failed);
    let hs = db.done_homographies().unwrap();
    assert_eq!(hs.len(), 1);
    assert_eq!(hs[&1].1[0][2], 2.0);
    let s = summary(&db).unwrap();
    assert_eq!((s.pairs, s.done, s.failed, s.pending), (3, 1, 1, 1));
    assert_eq!(s.unpaired_thermal, 1);
    assert_eq!(s.failures, vec![("decode: truncated".to_string(), 1)]);
    assert!(s.text.contains("1 done, 1 failed, 1 pending"));
    drop(db);

    let err = RunDb::create_or_open(&path, &flight(3, "other"))
        .err()
        .unwrap();
    assert!(err.to_string().contains("another flight"), "{err}");
    failed.id = "nope".into();
    let mut db = RunDb::open(&path).unwrap();
    assert!(db.record(&failed, 1).is_err());
}

#[test]
fn a_file_that_is_not_a_run_database_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("x.sqlite");
    std::fs::write(&p, b"not sqlite at all, just text").unwrap();
    assert!(RunDb::open(&p).is_err());
    assert!(RunDb::open(&dir.path().join("missing.sqlite")).is_err());
}

#[test]
fn merge_joins_shards_and_keeps_the_better_state() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a.sqlite"), dir.path().join("b.sqlite"));
    let mut fa = flight(4, "fp");
    fa.pairs.truncate(2);
    let mut fb = flight(4, "fp");
    fb.pairs.drain(..1);
    let mut da = RunDb::create_or_open(&a, &fa).unwrap();
    da.record(&done("p0", 10), 1).unwrap();
    da.record(&done("p1", 11), 1).unwrap();
    let mut db = RunDb::create_or_open(&b, &fb).unwrap();
    // p1 failed in b: a's finished copy must win whatever the order.
    db.record(
        &PairResult {
            id: "p1".into(),
            status: PairStatus::Failed,
            stage: Some("registration".into()),
            ..Default::default()
        },
        1,
    )
    .unwrap();
    db.record(&done("p3", 13), 1).unwrap();
    drop((da, db));
    for (name, order) in [("m1.sqlite", [&b, &a]), ("m2.sqlite", [&a, &b])] {
        let out = dir.path().join(name);
        let inputs: Vec<PathBuf> = order.iter().map(|p| p.to_path_buf()).collect();
        let s = merge(&out, &inputs).unwrap();
        assert_eq!((s.pairs, s.done), (4, 3));
        let m = RunDb::open(&out).unwrap();
        let st = m.statuses().unwrap();
        assert_eq!(st["p1"].0, PairStatus::Done);
        assert_eq!(st["p2"].0, PairStatus::Pending);
    }
    let mut other = flight(2, "zzz");
    other.pairs.truncate(1);
    let c = dir.path().join("c.sqlite");
    drop(RunDb::create_or_open(&c, &other).unwrap());
    let err = merge(&dir.path().join("m3.sqlite"), &[a.clone(), c]).unwrap_err();
    assert!(err.to_string().contains("another flight"), "{err}");
    assert!(!dir.path().join("m3.sqlite").exists());
    assert!(merge(&a, std::slice::from_ref(&a)).is_err());
}

#[test]
fn fingerprints_are_stable() {
    assert_eq!(fingerprint("abc"), fingerprint("abc"));
    assert_ne!(fingerprint("abc"), fingerprint("abd"));
    assert_eq!(fingerprint(""), "cbf29ce484222325");
}

#[test]
fn a_version_1_database_is_migrated_on_open_and_keeps_its_pairs() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.sqlite");
    {
        let mut db = RunDb::create_or_open(&path, &flight(2, "v1")).unwrap();
        let run = db.begin_run("batch", "cpu", "cpu", 1, None).unwrap();
        db.record(&done("p0", 33), run).unwrap();
        // What a version-1 irfuse wrote: no hotspots table.
        db.conn
            .execute_batch(
                "DROP TABLE hotspots; UPDATE meta SET value = '1' WHERE key = 'schema_version';",
            )
            .unwrap();
    }
    let mut db = RunDb::open(&path).unwrap();
    assert_eq!(db.meta("schema_version").unwrap().as_deref(), Some("2"));
    let p = db.pairs().unwrap();
    assert_eq!((p[0].status, p[0].inliers), (PairStatus::Done, Some(33)));
    db.replace_hotspots("p0", &[]).unwrap();
    assert!(db.hotspots().unwrap().is_empty());
    // A later version is still refused.
    db.conn
        .execute(
            "UPDATE meta SET value = '3' WHERE key = 'schema_version'",
            [],
        )
        .unwrap();
    drop(db);
    let e = RunDb::open(&path).err().unwrap().to_string();
    assert!(e.contains("schema version 3"), "{e}");
}

#[test]
fn pair_statuses_are_the_schemas_and_read_back() {
    let check = "CHECK (status IN ('pending', 'done', 'failed'))";
    assert!(schema::CREATE.contains(check));
    let listed: Vec<String> = PairStatus::ALL
        .iter()
        .map(|s| format!("'{}'", s.name()))
        .collect();
    assert_eq!(format!("CHECK (status IN ({}))", listed.join(", ")), check);
    let conn = rusqlite::Connection::open_in_memory().unwrap();
    for &s in PairStatus::ALL {
        let back: PairStatus = conn.query_row("SELECT ?1", [s], |r| r.get(0)).unwrap();
        assert_eq!(back, s);
    }
    let bad: rusqlite::Result<PairStatus> = conn.query_row("SELECT 'doen'", [], |r| r.get(0));
    assert!(bad.is_err());
}

/// A pair's refused dense optimum is a flight-evidence candidate only from an independent start;
/// it round-trips through `rig_pairs`, and a `rig_pairs` table of the first layout gains the
/// columns on the next rig pass with its rows kept.
#[test]
fn refused_optima_are_kept_for_the_flight_evidence_and_old_rig_tables_gain_the_columns() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.sqlite");
    let mut db = RunDb::create_or_open(&path, &flight(3, "abc")).unwrap();
    // The first layout of rig_pairs, with one row, as an earlier irfuse left it.
    db.conn
        .execute_batch(
            "CREATE TABLE rig_pairs (pair_id TEXT PRIMARY KEY, own_status TEXT NOT NULL,
                own_registration TEXT, own_h TEXT, distance_m REAL, own_gap_px REAL,
                verdict TEXT NOT NULL, gap_px REAL, run INTEGER);
             INSERT INTO rig_pairs VALUES ('p9', 'done', 'dense', NULL, NULL, NULL, 'agrees',
                NULL, 1);",
        )
        .unwrap();
    db.ensure_rig_tables().unwrap();
    db.ensure_rig_tables().unwrap();
    let n: i64 = db
        .conn
        .query_row(
            "SELECT COUNT(*) FROM rig_pairs WHERE own_weak_h IS NULL AND verdict = 'agrees'",
            [],
            |r| r.get(0),
        )
        .unwrap();
    assert_eq!(n, 1);

    let run = db.begin_run("batch", "cpu", "cpu", 1, None).unwrap();
    let refused = [[1.8, 0.0, 20.0], [0.0, 1.8, 10.0], [0.0, 0.0, 1.0]];
    let report = serde_json::json!({
        "inputs": {"src_size": [160, 120]},
        "dense": {"accepted": false, "homography": refused, "confidence": 4.2}
    });
    let failed = |id: &str, prior_from: Option<&str>| PairResult {
        id: id.into(),
        status: PairStatus::Done,
        registration: Some("prior".into()),
        h: Some(refused),
        prior_from: prior_from.map(Into::into),
        report: Some(report.clone()),
        ..Default::default()
    };
    db.record(&failed("p0", None), run).unwrap();
    db.record(&failed("p1", Some("p0")), run).unwrap();
    let owns = db.own_registrations(&Default::default()).unwrap();
    let by = |id: &str| owns.iter().find(|o| o.id == id).unwrap().clone();
    assert_eq!(by("p0").weak_h, Some(refused));
    assert_eq!(by("p0").weak_confidence, Some(4.2));
    assert_eq!(by("p0").thermal_size, Some((160, 120)));
    // Started from p0's homography: not evidence of its own.
    assert_eq!(by("p1").weak_h, None);

    // Kept in rig_pairs, it is what a later pass reads (the pairs row is then the rig's).
    db.record_rig_pair(
        &rig::RigPairRow {
            own: by("p0"),
            own_gap_px: None,
            verdict: "rig".into(),
            gap_px: Some(0.0),
        },
        run,
    )
    .unwrap();
    db.record(&done("p0", 0), run).unwrap();
    let again = db.own_registrations(&Default::default()).unwrap();
    let p0 = again.iter().find(|o| o.id == "p0").unwrap();
    assert_eq!(p0.weak_h, Some(refused));
    assert_eq!(p0.weak_confidence, Some(4.2));
}

/// Withdrawing a done pair makes it failed at stage `rig` with the reason, clears its
/// homography and output paths (returned for the caller to remove), keeps its report and
/// `prior_from`; a pair that is not done cannot be withdrawn.
#[test]
fn a_withdrawn_pair_is_failed_without_its_outputs_and_keeps_its_report() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.sqlite");
    let mut db = RunDb::create_or_open(&path, &flight(3, "abc")).unwrap();
    let run = db.begin_run("batch", "cpu", "cpu", 1, None).unwrap();
    let carried = PairResult {
        registration: Some("prior".into()),
        prior_from: Some("p0".into()),
        thumbnail: Some("thumbs/p1.jpg".into()),
        report: Some(serde_json::json!({"note": "kept"})),
        ..done("p1", 0)
    };
    db.record(&carried, run).unwrap();
    let had = db.withdraw_pair("p1", "no model", run).unwrap();
    assert_eq!(
        had,
        (
            Some("composites/p1.png".into()),
            Some("thumbs/p1.jpg".into())
        )
    );
    let row: Vec<Option<String>> = db
        .conn
        .query_row(
            "SELECT status, stage, reason, h, output, thumbnail, prior_from, report
             FROM pairs WHERE id = 'p1'",
            [],
            |r| (0..8).map(|i| r.get(i)).collect(),
        )
        .unwrap();
    let [status, stage, reason, h, output, thumb, prior_from, report]: [Option<String>; 8] =
        row.try_into().unwrap();
    assert_eq!(status.as_deref(), Some("failed"));
    assert_eq!(stage.as_deref(), Some("rig"));
    assert_eq!(reason.as_deref(), Some("no model"));
    assert_eq!((h, output, thumb), (None, None, None));
    assert_eq!(prior_from.as_deref(), Some("p0"));
    assert!(report.unwrap().contains("kept"));
    // Failed now, and p2 was never done: neither can be withdrawn.
    assert!(db.withdraw_pair("p1", "again", run).is_err());
    assert!(db.withdraw_pair("p2", "never done", run).is_err());
}
