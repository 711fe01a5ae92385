//! The rig model of `batch --rig-consensus` / `--rig FILE` in the run database: one
//! `rig_model` row per run that built or loaded a model, and one `rig_pairs` row per pair
//! (its own, independent registration, how far that lies from the model, and what the rig
//! pass did with it). The tables are created when a rig pass first runs (`IF NOT EXISTS`), so
//! databases of earlier versions open unchanged and readers treat a missing table as "no rig".
//! docs/FLIGHTS.md documents the columns.
use super::{db_err, now_s, Rows3, RunDb};
use crate::Result;
use rusqlite::{params, OptionalExtension};

pub const CREATE_RIG: &str = "
CREATE TABLE IF NOT EXISTS rig_model (
    run              INTEGER PRIMARY KEY,
    source           TEXT NOT NULL,
    file             TEXT,
    homography       TEXT,
    model            TEXT,
    inliers          INTEGER,
    samples          INTEGER,
    spread_median_px REAL,
    spread_rms_px    REAL,
    spread_max_px    REAL,
    window_px        REAL,
    reason           TEXT,
    created_at       REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS rig_pairs (
    pair_id          TEXT PRIMARY KEY,
    own_status       TEXT NOT NULL,
    own_registration TEXT,
    own_h            TEXT,
    distance_m       REAL,
    own_gap_px       REAL,
    verdict          TEXT NOT NULL,
    gap_px           REAL,
    run              INTEGER,
    own_weak_h       TEXT,
    own_weak_confidence REAL
);
";

/// Columns added to `rig_pairs` after its first version, with their types: a table made by an
/// earlier irfuse gets them on the next rig pass (`ALTER TABLE`; NULL in the old rows).
const ADDED_RIG_PAIR_COLUMNS: [(&str, &str); 2] =
    [("own_weak_h", "TEXT"), ("own_weak_confidence", "REAL")];

/// A pair's own registration, as the rig pass keeps it.
#[derive(Clone, Debug, PartialEq)]
pub struct OwnRegistration {
    pub id: String,
    pub status: super::PairStatus,
    pub registration: Option<String>,
    pub h: Option<Rows3>,
    /// Set when the pair was registered with another pair's homography as prior.
    pub prior_from: Option<String>,
    pub distance_m: Option<f64>,
    /// The thermal frame's size (from the pair's report).
    pub thermal_size: Option<(usize, usize)>,
    /// What the last rig pass did with the pair (None: none did).
    pub verdict: Option<String>,
    /// The pair's refused dense optimum and its confidence, when its own registration ran the
    /// dense path from an independent start (no other pair's homography as prior) and the
    /// optimum was not accepted: a candidate for the flight evidence (`register::flight_evidence`),
    /// never a registration.
    pub weak_h: Option<Rows3>,
    pub weak_confidence: Option<f64>,
}

/// One run's rig model row.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct RigModelRow {
    pub run: i64,
    /// "consensus", "file" or "none".
    pub source: String,
    pub file: Option<String>,
    pub homography: Option<Rows3>,
    pub model: Option<serde_json::Value>,
    pub inliers: Option<i64>,
    pub samples: Option<i64>,
    pub spread_median_px: Option<f64>,
    pub spread_rms_px: Option<f64>,
    pub spread_max_px: Option<f64>,
    pub window_px: Option<f64>,
    pub reason: Option<String>,
}

/// One pair's rig row.
#[derive(Clone, Debug, PartialEq)]
pub struct RigPairRow {
    pub own: OwnRegistration,
    pub own_gap_px: Option<f64>,
    pub verdict: String,
    pub gap_px: Option<f64>,
}

/// What the rig pass reads from a pair's report.
#[derive(Default)]
struct FromReport {
    distance_m: Option<f64>,
    thermal_size: Option<(usize, usize)>,
    /// The dense optimum when it was not accepted, and its confidence.
    refused: Option<(Rows3, f64)>,
}

/// The rangefinder distance, the thermal frame size and a refused dense optimum in a pair's
/// report.
fn from_report(report: Option<&str>) -> FromReport {
    let Some(v) = report.and_then(|r| serde_json::from_str::<serde_json::Value>(r).ok()) else {
        return FromReport::default();
    };
    let d = v
        .pointer("/inputs/metadata/thermal/rangefinder/distance_m")
        .and_then(|x| x.as_f64())
        .filter(|d| d.is_finite() && *d > 0.0);
    let size = v
        .pointer("/inputs/src_size")
        .and_then(|s| Some((s.get(0)?.as_u64()? as usize, s.get(1)?.as_u64()? as usize)));
    let refused = v
        .get("dense")
        .filter(|d| d.get("accepted").and_then(|a| a.as_bool()) == Some(false))
        .and_then(|d| {
            let h: Rows3 = serde_json::from_value(d.get("homography")?.clone()).ok()?;
            let c = d.get("confidence")?.as_f64()?;
            (h.iter().flatten().all(|x| x.is_finite()) && c.is_finite()).then_some((h, c))
        });
    FromReport {
        distance_m: d,
        thermal_size: size,
        refused,
    }
}

impl RunDb {
    fn has_table(&self, name: &str) -> Result<bool> {
        self.conn
            .query_row(
                "SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = ?1",
                [name],
                |_| Ok(()),
            )
            .optional()
            .map(|o| o.is_some())
            .map_err(|e| db_err(&self.path, e))
    }

    /// Creates the rig tables, or adds the columns a table of an earlier version lacks
    /// (idempotent).
    pub fn ensure_rig_tables(&self) -> Result<()> {
        let e = |e| db_err(&self.path, e);
        self.conn.execute_batch(CREATE_RIG).map_err(e)?;
        let have: Vec<String> = {
            let mut st = self
                .conn
                .prepare("SELECT name FROM pragma_table_info('rig_pairs')")
                .map_err(e)?;
            let rows = st.query_map([], |r| r.get(0)).map_err(e)?;
            rows.collect::<rusqlite::Result<_>>().map_err(e)?
        };
        for (name, ty) in ADDED_RIG_PAIR_COLUMNS {
            if !have.iter().any(|h| h == name) {
                self.conn
                    .execute_batch(&format!("ALTER TABLE rig_pairs ADD COLUMN {name} {ty}"))
                    .map_err(e)?;
            }
        }
        Ok(())
    }

    /// Each pair's own registration: the one kept in `rig_pairs` when a rig pass already
    /// replaced the row in `pairs` and the pair was not redone since (`redone` pairs read the
    /// `pairs` row, which this run's independent registration just wrote).
    pub fn own_registrations(
        &self,
        redone: &std::collections::HashSet<&str>,
    ) -> Result<Vec<OwnRegistration>> {
        let e = |e| db_err(&self.path, e);
        let kept: std::collections::HashMap<String, OwnRegistration> =
            if self.has_table("rig_pairs")? {
                let mut st = self
                    .conn
                    .prepare(
                        "SELECT pair_id, own_status, own_registration, own_h, distance_m,
                                verdict, own_weak_h, own_weak_confidence
                         FROM rig_pairs",
                    )
                    .map_err(e)?;
                let rows = st
                    .query_map([], |r| {
                        let h: Option<String> = r.get(3)?;
                        Ok(OwnRegistration {
                            id: r.get(0)?,
                            status: r.get(1)?,
                            registration: r.get(2)?,
                            h: h.and_then(|s| serde_json::from_str(&s).ok()),
                            prior_from: None,
                            distance_m: r.get(4)?,
                            thermal_size: None,
                            verdict: r.get(5)?,
                            weak_h: r
                                .get::<_, Option<String>>(6)?
                                .and_then(|s| serde_json::from_str(&s).ok()),
                            weak_confidence: r.get(7)?,
                        })
                    })
                    .map_err(e)?;
                rows.map(|r| r.map(|o| (o.id.clone(), o)))
                    .collect::<rusqlite::Result<_>>()
                    .map_err(e)?
            } else {
                Default::default()
            };
        let mut st = self
            .conn
            .prepare(
                "SELECT id, status, registration, h, prior_from, report FROM pairs ORDER BY seq",
            )
            .map_err(e)?;
        let rows = st
            .query_map([], |r| {
                let h: Option<String> = r.get(3)?;
                let report: Option<String> = r.get(5)?;
                let prior_from: Option<String> = r.get(4)?;
                let rep = from_report(report.as_deref());
                // Only an independent start's optimum is evidence of its own.
                let weak = rep.refused.filter(|_| prior_from.is_none());
                Ok(OwnRegistration {
                    id: r.get(0)?,
                    status: r.get(1)?,
                    registration: r.get(2)?,
                    h: h.and_then(|s| serde_json::from_str(&s).ok()),
                    prior_from,
                    distance_m: rep.distance_m,
                    thermal_size: rep.thermal_size,
                    verdict: None,
                    weak_h: weak.map(|w| w.0),
                    weak_confidence: weak.map(|w| w.1),
                })
            })
            .map_err(e)?;
        let mut out = Vec::new();
        for row in rows {
            let row = row.map_err(e)?;
            match kept.get(&row.id) {
                Some(k) if !redone.contains(row.id.as_str()) => out.push(OwnRegistration {
                    thermal_size: row.thermal_size,
                    ..k.clone()
                }),
                _ => out.push(row),
            }
        }
        Ok(out)
    }

    /// Records a run's rig model.
    pub fn record_rig_model(&self, m: &RigModelRow) -> Result<()> {
        self.ensure_rig_tables()?;
        let json = |v: &Option<Rows3>| v.as_ref().map(|h| serde_json::json!(h).to_string());
        self.conn
            .execute(
                "INSERT OR REPLACE INTO rig_model (run, source, file, homography, model, inliers,
                    samples, spread_median_px, spread_rms_px, spread_max_px, window_px, reason,
                    created_at)
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13)",
                params![
                    m.run,
                    m.source,
                    m.file,
                    json(&m.homography),
                    m.model.as_ref().map(|v| v.to_string()),
                    m.inliers,
                    m.samples,
                    m.spread_median_px,
                    m.spread_rms_px,
                    m.spread_max_px,
                    m.window_px,
                    m.reason,
                    now_s()
                ],
            )
            .map_err(|e| db_err(&self.path, e))?;
        Ok(())
    }

    /// Records one pair's rig row.
    pub fn record_rig_pair(&self, r: &RigPairRow, run: i64) -> Result<()> {
        self.ensure_rig_tables()?;
        self.conn
            .execute(
                "INSERT OR REPLACE INTO rig_pairs (pair_id, own_status, own_registration, own_h,
                    distance_m, own_gap_px, verdict, gap_px, run, own_weak_h,
                    own_weak_confidence)
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11)",
                params![
                    r.own.id,
                    r.own.status,
                    r.own.registration,
                    r.own.h.map(|h| serde_json::json!(h).to_string()),
                    r.own.distance_m,
                    r.own_gap_px,
                    r.verdict,
                    r.gap_px,
                    run,
                    r.own.weak_h.map(|h| serde_json::json!(h).to_string()),
                    r.own.weak_confidence
                ],
            )
            .map_err(|e| db_err(&self.path, e))?;
        Ok(())
    }

    /// Withdraws a done pair the rig pass cannot stand behind: it becomes failed at stage `rig`
    /// with `reason`, its homography and output paths cleared; its report, flag and
    /// `prior_from` stay (they say what it had been). Returns the output and thumbnail paths it
    /// had (relative to the output folder), for the caller to remove once this is recorded.
    pub fn withdraw_pair(
        &mut self,
        id: &str,
        reason: &str,
        run: i64,
    ) -> Result<(Option<String>, Option<String>)> {
        let path = self.path.clone();
        let e = |e| db_err(&path, e);
        let tx = self.conn.transaction().map_err(e)?;
        let had: (Option<String>, Option<String>) = tx
            .query_row(
                "SELECT output, thumbnail FROM pairs WHERE id = ?1 AND status = 'done'",
                params![id],
                |r| Ok((r.get(0)?, r.get(1)?)),
            )
            .optional()
            .map_err(e)?
            .ok_or_else(|| {
                crate::Error::Processing(format!(
                    "{}: no done pair {id} to withdraw",
                    path.display()
                ))
            })?;
        tx.execute(
            "UPDATE pairs SET status = 'failed', stage = 'rig', reason = ?2,
                registration = 'failed', h = NULL, output = NULL, thumbnail = NULL, run = ?3,
                updated_at = ?4
             WHERE id = ?1",
            params![id, reason, run, now_s()],
        )
        .map_err(e)?;
        tx.commit().map_err(e)?;
        Ok(had)
    }

    /// The latest run's rig model, if any run had one.
    pub fn latest_rig_model(&self) -> Result<Option<RigModelRow>> {
        if !self.has_table("rig_model")? {
            return Ok(None);
        }
        self.conn
            .query_row(
                "SELECT run, source, file, homography, model, inliers, samples, spread_median_px,
                        spread_rms_px, spread_max_px, window_px, reason
                 FROM rig_model ORDER BY run DESC LIMIT 1",
                [],
                |r| {
                    let h: Option<String> = r.get(3)?;
                    let m: Option<String> = r.get(4)?;
                    Ok(RigModelRow {
                        run: r.get(0)?,
                        source: r.get(1)?,
                        file: r.get(2)?,
                        homography: h.and_then(|s| serde_json::from_str(&s).ok()),
                        model: m.and_then(|s| serde_json::from_str(&s).ok()),
                        inliers: r.get(5)?,
                        samples: r.get(6)?,
                        spread_median_px: r.get(7)?,
                        spread_rms_px: r.get(8)?,
                        spread_max_px: r.get(9)?,
                        window_px: r.get(10)?,
                        reason: r.get(11)?,
                    })
                },
            )
            .optional()
            .map_err(|e| db_err(&self.path, e))
    }

    /// Pairs by rig verdict (for the report).
    pub fn rig_verdicts(&self) -> Result<Vec<(String, i64)>> {
        if !self.has_table("rig_pairs")? {
            return Ok(Vec::new());
        }
        let e = |e| db_err(&self.path, e);
        let mut st = self
            .conn
            .prepare("SELECT verdict, COUNT(*) FROM rig_pairs GROUP BY verdict ORDER BY verdict")
            .map_err(e)?;
        let rows = st
            .query_map([], |r| Ok((r.get(0)?, r.get(1)?)))
            .map_err(e)?;
        rows.collect::<rusqlite::Result<_>>().map_err(e)
    }
}
