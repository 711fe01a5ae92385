//! `irfuse db merge`: joins the databases of the shards of one flight into one.
use super::{db_err, schema, RunDb};
use crate::{Error, Result};
use rusqlite::params;
use std::path::{Path, PathBuf};

/// How many pairs came from each input.
#[derive(Clone, Debug, PartialEq)]
pub struct MergeStats {
    pub inputs: Vec<(PathBuf, usize)>,
    pub pairs: usize,
    pub done: usize,
}

/// Writes `out` (a new file, put in place only when complete) from `inputs`, which must be
/// shards of the same flight with the same options. Where two inputs hold the same pair, the
/// better state wins (done over failed over pending); equal states keep the earlier input's.
/// A pair's `frame_metadata` rows (derived from its report) come with the copy that wins; an
/// input made before that table existed contributes none.
pub fn merge(out: &Path, inputs: &[PathBuf]) -> Result<MergeStats> {
    if inputs.is_empty() {
        return Err(Error::InvalidInput("db merge: no input databases".into()));
    }
    for i in inputs {
        if crate::io::write::same_file(out, i) {
            return Err(Error::InvalidInput(format!(
                "db merge: the output {} is also an input",
                out.display()
            )));
        }
    }
    let mut fingerprint = None;
    for i in inputs {
        let db = RunDb::open(i)?;
        let fp = db.meta("flight")?;
        match &fingerprint {
            None => fingerprint = Some(fp),
            Some(f) if *f == fp => {}
            Some(_) => {
                return Err(Error::InvalidInput(format!(
                    "db merge: {} holds another flight (or other options) than {}",
                    i.display(),
                    inputs[0].display()
                )))
            }
        }
    }
    let tmp = crate::io::write::temp_path(out);
    let _ = std::fs::remove_file(&tmp);
    let result = (|| -> Result<MergeStats> {
        let mut conn = rusqlite::Connection::open(&tmp).map_err(|e| db_err(&tmp, e))?;
        let e = |e| db_err(&tmp, e);
        conn.execute_batch(schema::CREATE).map_err(e)?;
        conn.execute_batch(schema::CREATE_HOTSPOTS).map_err(e)?;
        conn.execute_batch(super::metadata::CREATE).map_err(e)?;
        let mut stats = MergeStats {
            inputs: Vec::new(),
            pairs: 0,
            done: 0,
        };
        for i in inputs {
            let name = i.to_string_lossy().to_string();
            conn.execute("ATTACH DATABASE ?1 AS src", [&name])
                .map_err(e)?;
            let tx = conn.transaction().map_err(e)?;
            tx.execute_batch(
                "INSERT OR IGNORE INTO meta SELECT key, value FROM src.meta;
                 INSERT OR IGNORE INTO frames SELECT * FROM src.frames;
                 INSERT OR REPLACE INTO hotspots SELECT * FROM src.hotspots;",
            )
            .map_err(e)?;
            let offset: i64 = tx
                .query_row("SELECT COALESCE(MAX(run), 0) FROM runs", [], |r| r.get(0))
                .map_err(e)?;
            tx.execute(
                "INSERT INTO runs SELECT run + ?1, started_at, finished_at, command, backend,
                    adapter, jobs, shard, processed, done, failed, wall_s, peak_rss_kb
                 FROM src.runs",
                params![offset],
            )
            .map_err(e)?;
            // Rank states so a finished pair is never replaced by a worse copy.
            let rank = "CASE status WHEN 'done' THEN 2 WHEN 'failed' THEN 1 ELSE 0 END";
            // The pairs this input's copy will win, by the rule of the upsert below.
            tx.execute_batch(
                "DROP TABLE IF EXISTS temp.won;
                 CREATE TEMP TABLE won AS SELECT s.id FROM src.pairs s
                    LEFT JOIN main.pairs p ON p.id = s.id
                    WHERE p.id IS NULL OR (CASE s.status WHEN 'done' THEN 2
                        WHEN 'failed' THEN 1 ELSE 0 END) > (CASE p.status WHEN 'done' THEN 2
                        WHEN 'failed' THEN 1 ELSE 0 END);",
            )
            .map_err(e)?;
            let n = tx
                .execute(
                    &format!(
                        "INSERT INTO pairs SELECT s.id, s.seq, s.t, s.thermal, s.rgb, s.thermal_idx,
                            s.rgb_idx, s.dt, s.offset_s, s.status, s.stage, s.reason,
                            s.registration, s.h, s.prior_from, s.jump_px, s.flagged, s.flag,
                            s.keypoints_src, s.keypoints_dst, s.matches, s.inliers, s.rms_px,
                            s.median_px, s.alpha, s.beta, s.gamma, s.valid_fraction, s.metrics,
                            s.output, s.thumbnail, s.decode_ms, s.compute_ms, s.encode_ms,
                            s.report, CASE WHEN s.run IS NULL THEN NULL ELSE s.run + ?1 END,
                            s.updated_at
                         FROM src.pairs s WHERE true
                         ON CONFLICT (id) DO UPDATE SET
                            status = excluded.status, stage = excluded.stage,
                            reason = excluded.reason, registration = excluded.registration,
                            h = excluded.h, prior_from = excluded.prior_from,
                            jump_px = excluded.jump_px, flagged = excluded.flagged,
                            flag = excluded.flag, keypoints_src = excluded.keypoints_src,
                            keypoints_dst = excluded.keypoints_dst, matches = excluded.matches,
                            inliers = excluded.inliers, rms_px = excluded.rms_px,
                            median_px = excluded.median_px, alpha = excluded.alpha,
                            beta = excluded.beta, gamma = excluded.gamma,
                            valid_fraction = excluded.valid_fraction, metrics = excluded.metrics,
                            output = excluded.output, thumbnail = excluded.thumbnail,
                            decode_ms = excluded.decode_ms, compute_ms = excluded.compute_ms,
                            encode_ms = excluded.encode_ms, report = excluded.report,
                            run = excluded.run, updated_at = excluded.updated_at
                         WHERE (CASE excluded.status WHEN 'done' THEN 2 WHEN 'failed' THEN 1
                                ELSE 0 END) > ({rank})"
                    ),
                    params![offset],
                )
                .map_err(e)?;
            let has_metadata: bool = tx
                .query_row(
                    "SELECT EXISTS (SELECT 1 FROM src.sqlite_master
                        WHERE type = 'table' AND name = 'frame_metadata')",
                    [],
                    |r| r.get(0),
                )
                .map_err(e)?;
            tx.execute(
                "DELETE FROM frame_metadata WHERE pair_id IN (SELECT id FROM temp.won)",
                [],
            )
            .map_err(e)?;
            if has_metadata {
                tx.execute(
                    "INSERT INTO frame_metadata SELECT * FROM src.frame_metadata
                     WHERE pair_id IN (SELECT id FROM temp.won)",
                    [],
                )
                .map_err(e)?;
            }
            tx.execute_batch("DROP TABLE temp.won;").map_err(e)?;
            // Frames of the other shards' pairs keep their pair id from whichever input had it.
            tx.execute_batch(
                "UPDATE frames SET pair_id = (SELECT f.pair_id FROM src.frames f
                    WHERE f.stream = frames.stream AND f.idx = frames.idx)
                 WHERE pair_id IS NULL;",
            )
            .map_err(e)?;
            tx.commit().map_err(e)?;
            conn.execute("DETACH DATABASE src", []).map_err(e)?;
            stats.inputs.push((i.clone(), n));
        }
        let (pairs, done): (i64, i64) = conn
            .query_row(
                "SELECT COUNT(*), COALESCE(SUM(status = 'done'), 0) FROM pairs",
                [],
                |r| Ok((r.get(0)?, r.get(1)?)),
            )
            .map_err(e)?;
        stats.pairs = pairs as usize;
        stats.done = done as usize;
        conn.execute_batch("PRAGMA journal_mode = DELETE;")
            .map_err(e)?;
        drop(conn);
        Ok(stats)
    })();
    match result {
        Ok(stats) => {
            std::fs::rename(&tmp, out).map_err(|e| Error::io(out, e))?;
            Ok(stats)
        }
        Err(err) => {
            let _ = std::fs::remove_file(&tmp);
            Err(err)
        }
    }
}
