//! The run database: one SQLite file per run holding the synchronised frames and pairs of a
//! flight (METHOD 2.1's N_t) and, per pair, what the engine made of it. Every update is one
//! transaction, so a killed run leaves the file as it was after the last finished pair.
mod hotspots;
mod merge;
pub mod metadata;
mod mismatch;
pub mod rig;
pub mod schema;
mod summary;

pub use hotspots::{DonePair, HotspotRow, PairEntry};
pub use merge::merge;
pub use summary::{summary, Summary};

use crate::{Error, Result};
use rusqlite::{params, Connection, OptionalExtension};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

/// One frame of either stream, as stored.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameRow {
    pub stream: &'static str,
    pub idx: usize,
    pub name: String,
    pub location: String,
    pub t: f64,
    pub pair_id: Option<String>,
}

/// One synchronised pair S_t = (ID, t, B_IR, B_RGB), as stored before it is processed.
#[derive(Clone, Debug, PartialEq)]
pub struct PairRow {
    pub id: String,
    pub seq: usize,
    pub t: f64,
    pub thermal: String,
    pub rgb: String,
    pub thermal_idx: usize,
    pub rgb_idx: usize,
    pub dt: f64,
    pub offset_s: f64,
}

/// Everything about a flight that a run database is created from.
#[derive(Clone, Debug)]
pub struct FlightRecord {
    /// Identifies the flight and the options that shape its outputs; a resumed run must match.
    pub fingerprint: String,
    pub meta: Vec<(String, String)>,
    pub frames: Vec<FrameRow>,
    pub pairs: Vec<PairRow>,
}

crate::named_enum! {
    /// Where a pair stands (the `pairs.status` column; its CHECK lists the same names).
    #[derive(Default)]
    pub enum PairStatus {
        /// Not processed yet.
        #[default]
        Pending = "pending",
        Done = "done",
        Failed = "failed",
    }
}

impl rusqlite::types::ToSql for PairStatus {
    fn to_sql(&self) -> rusqlite::Result<rusqlite::types::ToSqlOutput<'_>> {
        Ok(self.name().into())
    }
}

impl rusqlite::types::FromSql for PairStatus {
    fn column_result(v: rusqlite::types::ValueRef<'_>) -> rusqlite::types::FromSqlResult<Self> {
        let s = v.as_str()?;
        PairStatus::from_name(s).ok_or_else(|| {
            rusqlite::types::FromSqlError::Other(format!("unknown pair status {s:?}").into())
        })
    }
}

/// What processing one pair gave.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PairResult {
    pub id: String,
    /// Done or failed.
    pub status: PairStatus,
    /// Where a failure happened: "decode", "registration", "compose", "encode".
    pub stage: Option<String>,
    pub reason: Option<String>,
    pub registration: Option<String>,
    pub h: Option<[[f64; 3]; 3]>,
    /// The pair whose homography served as the temporal prior.
    pub prior_from: Option<String>,
    pub jump_px: Option<f64>,
    pub flag: Option<String>,
    pub keypoints: Option<(usize, usize)>,
    pub matches: Option<usize>,
    pub inliers: Option<usize>,
    pub rms_px: Option<f64>,
    pub median_px: Option<f64>,
    pub weights: Option<(f64, f64, f64)>,
    pub valid_fraction: Option<f64>,
    pub metrics: Option<serde_json::Value>,
    pub output: Option<String>,
    pub thumbnail: Option<String>,
    pub decode_ms: f64,
    pub compute_ms: f64,
    pub encode_ms: f64,
    pub report: Option<serde_json::Value>,
}

/// A pair as the report and the resume logic read it back.
#[derive(Clone, Debug, PartialEq)]
pub struct StoredPair {
    pub id: String,
    pub seq: usize,
    pub t: f64,
    pub thermal: String,
    pub rgb: String,
    pub status: PairStatus,
    pub reason: Option<String>,
    pub registration: Option<String>,
    pub h: Option<[[f64; 3]; 3]>,
    pub flagged: bool,
    pub flag: Option<String>,
    pub inliers: Option<i64>,
    pub rms_px: Option<f64>,
    pub alpha: Option<f64>,
    pub metrics: Option<serde_json::Value>,
    pub output: Option<String>,
    pub thumbnail: Option<String>,
}

/// A homography as stored: row-major 3×3.
pub type Rows3 = [[f64; 3]; 3];

pub struct RunDb {
    conn: Connection,
    path: PathBuf,
}

fn db_err(path: &Path, e: rusqlite::Error) -> Error {
    Error::Processing(format!("{}: database: {e}", path.display()))
}

pub fn now_s() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

impl RunDb {
    fn connect(path: &Path) -> Result<Connection> {
        let conn = Connection::open(path).map_err(|e| db_err(path, e))?;
        // WAL keeps readers (sqlite3, db summary) off the writer's back and survives a killed
        // process; NORMAL sync is durable against process crashes, which is what a kill is.
        conn.execute_batch(
            "PRAGMA journal_mode = WAL; PRAGMA synchronous = NORMAL; PRAGMA busy_timeout = 5000;",
        )
        .map_err(|e| db_err(path, e))?;
        Ok(conn)
    }

    /// Opens an existing database written by irfuse, checking its schema version.
    pub fn open(path: &Path) -> Result<RunDb> {
        if !path.is_file() {
            return Err(Error::InvalidInput(format!(
                "{}: no such run database",
                path.display()
            )));
        }
        let conn = Self::connect(path)?;
        let mut db = RunDb {
            conn,
            path: path.to_path_buf(),
        };
        db.check_version()?;
        Ok(db)
    }

    fn check_version(&mut self) -> Result<()> {
        let v: Option<String> = self
            .conn
            .query_row(
                "SELECT value FROM meta WHERE key = 'schema_version'",
                [],
                |r| r.get(0),
            )
            .optional()
            .map_err(|e| {
                Error::InvalidInput(format!(
                    "{}: not an irfuse run database ({e})",
                    self.path.display()
                ))
            })?;
        match v.as_deref().map(str::parse::<i64>) {
            Some(Ok(v)) if v == schema::SCHEMA_VERSION => Ok(()),
            Some(Ok(1)) => self.migrate_1_to_2(),
            Some(Ok(other)) => Err(Error::InvalidInput(format!(
                "{}: schema version {other}, this irfuse reads version {}",
                self.path.display(),
                schema::SCHEMA_VERSION
            ))),
            _ => Err(Error::InvalidInput(format!(
                "{}: not an irfuse run database (no schema version)",
                self.path.display()
            ))),
        }
    }

    /// Creates the database for `flight`, or opens the one a previous run of the same flight
    /// left (resume). A database of another flight, or other options, is refused.
    pub fn create_or_open(path: &Path, flight: &FlightRecord) -> Result<RunDb> {
        let exists = path.is_file();
        let mut conn = Self::connect(path)?;
        let e = |e| db_err(path, e);
        if exists {
            let mut db = RunDb {
                conn,
                path: path.to_path_buf(),
            };
            db.check_version()?;
            let fp: Option<String> = db
                .conn
                .query_row("SELECT value FROM meta WHERE key = 'flight'", [], |r| {
                    r.get(0)
                })
                .optional()
                .map_err(e)?;
            if fp.as_deref() != Some(flight.fingerprint.as_str()) {
                let current = flight.meta.iter().find(|m| m.0 == "options");
                return Err(mismatch::explain(
                    &path.display().to_string(),
                    db.meta("options")?.as_deref(),
                    db.meta("irfuse_version")?.as_deref(),
                    current.map_or("null", |m| m.1.as_str()),
                ));
            }
            return Ok(db);
        }
        let tx = conn.transaction().map_err(e)?;
        tx.execute_batch(schema::CREATE).map_err(e)?;
        tx.execute_batch(schema::CREATE_HOTSPOTS).map_err(e)?;
        {
            let mut meta = tx
                .prepare("INSERT OR REPLACE INTO meta (key, value) VALUES (?1, ?2)")
                .map_err(e)?;
            meta.execute(params![
                "schema_version",
                schema::SCHEMA_VERSION.to_string()
            ])
            .map_err(e)?;
            meta.execute(params!["flight", flight.fingerprint])
                .map_err(e)?;
            meta.execute(params!["irfuse_version", env!("CARGO_PKG_VERSION")])
                .map_err(e)?;
            for (k, v) in &flight.meta {
                meta.execute(params![k, v]).map_err(e)?;
            }
            let mut fr = tx
                .prepare(
                    "INSERT INTO frames (stream, idx, name, location, t, pair_id)
                     VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
                )
                .map_err(e)?;
            for f in &flight.frames {
                fr.execute(params![f.stream, f.idx, f.name, f.location, f.t, f.pair_id])
                    .map_err(e)?;
            }
            let mut pr = tx
                .prepare(
                    "INSERT INTO pairs (id, seq, t, thermal, rgb, thermal_idx, rgb_idx, dt, offset_s)
                     VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9)",
                )
                .map_err(e)?;
            for p in &flight.pairs {
                pr.execute(params![
                    p.id,
                    p.seq,
                    p.t,
                    p.thermal,
                    p.rgb,
                    p.thermal_idx,
                    p.rgb_idx,
                    p.dt,
                    p.offset_s
                ])
                .map_err(e)?;
            }
        }
        tx.commit().map_err(e)?;
        Ok(RunDb {
            conn,
            path: path.to_path_buf(),
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn connection(&self) -> &Connection {
        &self.conn
    }

    /// Status and output of every pair (resume decides from these).
    pub fn statuses(&self) -> Result<HashMap<String, (PairStatus, Option<String>)>> {
        let e = |e| db_err(&self.path, e);
        let mut st = self
            .conn
            .prepare("SELECT id, status, output FROM pairs")
            .map_err(e)?;
        let rows = st
            .query_map([], |r| Ok((r.get(0)?, (r.get(1)?, r.get(2)?))))
            .map_err(e)?;
        rows.collect::<rusqlite::Result<_>>().map_err(e)
    }

    /// Every pair read back, in time order.
    pub fn pairs(&self) -> Result<Vec<StoredPair>> {
        let e = |e| db_err(&self.path, e);
        let mut st = self
            .conn
            .prepare(
                "SELECT id, seq, t, thermal, rgb, status, reason, registration, h, flagged, flag,
                        inliers, rms_px, alpha, metrics, output, thumbnail
                 FROM pairs ORDER BY seq",
            )
            .map_err(e)?;
        let rows = st
            .query_map([], |r| {
                let h: Option<String> = r.get(8)?;
                let metrics: Option<String> = r.get(14)?;
                Ok(StoredPair {
                    id: r.get(0)?,
                    seq: r.get::<_, i64>(1)? as usize,
                    t: r.get(2)?,
                    thermal: r.get(3)?,
                    rgb: r.get(4)?,
                    status: r.get(5)?,
                    reason: r.get(6)?,
                    registration: r.get(7)?,
                    h: h.and_then(|s| serde_json::from_str(&s).ok()),
                    flagged: r.get::<_, i64>(9)? != 0,
                    flag: r.get(10)?,
                    inliers: r.get(11)?,
                    rms_px: r.get(12)?,
                    alpha: r.get(13)?,
                    metrics: metrics.and_then(|s| serde_json::from_str(&s).ok()),
                    output: r.get(15)?,
                    thumbnail: r.get(16)?,
                })
            })
            .map_err(e)?;
        rows.collect::<rusqlite::Result<_>>().map_err(e)
    }

    /// Homographies of the finished pairs by sequence number: the temporal priors of a resumed run.
    pub fn done_homographies(&self) -> Result<BTreeMap<usize, (String, Rows3)>> {
        Ok(self
            .pairs()?
            .into_iter()
            .filter(|p| p.status == PairStatus::Done)
            .filter_map(|p| p.h.map(|h| (p.seq, (p.id, h))))
            .collect())
    }

    /// Stores one pair's result in its own transaction.
    pub fn record(&mut self, r: &PairResult, run: i64) -> Result<()> {
        let path = self.path.clone();
        let e = |e| db_err(&path, e);
        let json = |v: &Option<serde_json::Value>| v.as_ref().map(|v| v.to_string());
        let tx = self.conn.transaction().map_err(e)?;
        let n = tx
            .execute(
                "UPDATE pairs SET status = ?2, stage = ?3, reason = ?4, registration = ?5, h = ?6,
                    prior_from = ?7, jump_px = ?8, flagged = ?9, flag = ?10, keypoints_src = ?11,
                    keypoints_dst = ?12, matches = ?13, inliers = ?14, rms_px = ?15, median_px = ?16,
                    alpha = ?17, beta = ?18, gamma = ?19, valid_fraction = ?20, metrics = ?21,
                    output = ?22, thumbnail = ?23, decode_ms = ?24, compute_ms = ?25,
                    encode_ms = ?26, report = ?27, run = ?28, updated_at = ?29
                 WHERE id = ?1",
                params![
                    r.id,
                    r.status,
                    r.stage,
                    r.reason,
                    r.registration,
                    r.h.map(|h| serde_json::to_string(&h).unwrap_or_default()),
                    r.prior_from,
                    r.jump_px,
                    r.flag.is_some() as i64,
                    r.flag,
                    r.keypoints.map(|k| k.0 as i64),
                    r.keypoints.map(|k| k.1 as i64),
                    r.matches.map(|v| v as i64),
                    r.inliers.map(|v| v as i64),
                    r.rms_px,
                    r.median_px,
                    r.weights.map(|w| w.0),
                    r.weights.map(|w| w.1),
                    r.weights.map(|w| w.2),
                    r.valid_fraction,
                    json(&r.metrics),
                    r.output,
                    r.thumbnail,
                    r.decode_ms,
                    r.compute_ms,
                    r.encode_ms,
                    json(&r.report),
                    run,
                    now_s(),
                ],
            )
            .map_err(e)?;
        if n != 1 {
            return Err(Error::Processing(format!(
                "{}: no pair {} in the database",
                path.display(),
                r.id
            )));
        }
        metadata::record(&tx, &r.id, r.report.as_ref()).map_err(e)?;
        tx.commit().map_err(e)
    }

    pub fn begin_run(
        &mut self,
        command: &str,
        backend: &str,
        adapter: &str,
        jobs: usize,
        shard: Option<&str>,
    ) -> Result<i64> {
        let e = |e| db_err(&self.path, e);
        self.conn
            .execute(
                "INSERT INTO runs (started_at, command, backend, adapter, jobs, shard)
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
                params![now_s(), command, backend, adapter, jobs as i64, shard],
            )
            .map_err(e)?;
        Ok(self.conn.last_insert_rowid())
    }

    pub fn finish_run(
        &mut self,
        run: i64,
        processed: usize,
        done: usize,
        failed: usize,
        wall_s: f64,
        peak_rss_kb: Option<u64>,
    ) -> Result<()> {
        let e = |e| db_err(&self.path, e);
        self.conn
            .execute(
                "UPDATE runs SET finished_at = ?2, processed = ?3, done = ?4, failed = ?5,
                    wall_s = ?6, peak_rss_kb = ?7 WHERE run = ?1",
                params![
                    run,
                    now_s(),
                    processed as i64,
                    done as i64,
                    failed as i64,
                    wall_s,
                    peak_rss_kb.map(|v| v as i64)
                ],
            )
            .map_err(e)?;
        Ok(())
    }

    pub fn meta(&self, key: &str) -> Result<Option<String>> {
        self.conn
            .query_row("SELECT value FROM meta WHERE key = ?1", [key], |r| r.get(0))
            .optional()
            .map_err(|e| db_err(&self.path, e))
    }
}

/// FNV-1a over a canonical text: a stable fingerprint with no extra dependency.
pub fn fingerprint(text: &str) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in text.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{h:016x}")
}

#[cfg(test)]
mod tests;
