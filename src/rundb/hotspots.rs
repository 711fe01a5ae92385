//! The `hotspots` table of a run database (schema version 2): the hot spots `batch --hotspots`
//! found in each finished pair, one row per spot, replaced as a whole per pair. Version 1 files
//! are migrated on open (the table is added in one transaction; nothing else changes).
use super::{db_err, RunDb};
use crate::Result;
use rusqlite::params;

/// A finished pair as the detection commands need it.
#[derive(Clone, Debug)]
pub struct DonePair {
    pub id: String,
    pub seq: usize,
    pub t: f64,
    /// The thermal and RGB frames' locations (paths, or `video#index`).
    pub thermal_location: String,
    pub rgb_location: String,
    pub output: Option<String>,
    pub report: Option<serde_json::Value>,
}

/// Every pair with its status and reason, in time order, and the frame locations.
#[derive(Clone, Debug)]
pub struct PairEntry {
    pub pair: DonePair,
    pub status: super::PairStatus,
    pub reason: Option<String>,
}

/// One hot spot as the `hotspots` table stores it (built by `crate::detect::hotspots`, so the
/// database does not depend on the detection types).
#[derive(Clone, Debug, PartialEq)]
pub struct HotspotRow {
    pub rank: usize,
    pub thermal_box_px: [f64; 4],
    pub rgb_box_px: Option<[f64; 4]>,
    pub area_px: usize,
    /// min, max, mean, p95 (°C).
    pub celsius: [f64; 4],
    pub ring_mean_c: Option<f64>,
    pub delta_t_c: Option<f64>,
    pub latitude: Option<f64>,
    pub longitude: Option<f64>,
    /// The whole spot as JSON.
    pub json: String,
}

impl RunDb {
    /// Adds what schema version 2 has and version 1 lacks.
    pub(super) fn migrate_1_to_2(&mut self) -> Result<()> {
        let path = self.path.clone();
        let e = |e| db_err(&path, e);
        let tx = self.conn.transaction().map_err(e)?;
        tx.execute_batch(super::schema::CREATE_HOTSPOTS)
            .map_err(e)?;
        tx.execute(
            "UPDATE meta SET value = '2' WHERE key = 'schema_version'",
            [],
        )
        .map_err(e)?;
        tx.commit().map_err(e)
    }

    /// Replaces the hot spots of `pair` (one transaction).
    pub fn replace_hotspots(&mut self, pair: &str, spots: &[HotspotRow]) -> Result<()> {
        let path = self.path.clone();
        let e = |e| db_err(&path, e);
        let tx = self.conn.transaction().map_err(e)?;
        tx.execute("DELETE FROM hotspots WHERE pair_id = ?1", [pair])
            .map_err(e)?;
        {
            let mut st = tx
                .prepare(
                    "INSERT INTO hotspots VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11,
                        ?12, ?13, ?14, ?15, ?16, ?17, ?18, ?19, ?20)",
                )
                .map_err(e)?;
            for s in spots {
                let t = &s.celsius;
                let b = s.thermal_box_px;
                let r = s.rgb_box_px;
                st.execute(params![
                    pair,
                    s.rank as i64,
                    b[0],
                    b[1],
                    b[2],
                    b[3],
                    r.map(|r| r[0]),
                    r.map(|r| r[1]),
                    r.map(|r| r[2]),
                    r.map(|r| r[3]),
                    s.area_px as i64,
                    t[0],
                    t[1],
                    t[2],
                    t[3],
                    s.ring_mean_c,
                    s.delta_t_c,
                    s.latitude,
                    s.longitude,
                    s.json,
                ])
                .map_err(e)?;
            }
        }
        tx.commit().map_err(e)
    }

    /// Every stored hot spot (its JSON), by pair time order then rank.
    pub fn hotspots(&self) -> Result<Vec<(String, serde_json::Value)>> {
        let e = |e| db_err(&self.path, e);
        let mut st = self
            .conn
            .prepare(
                "SELECT h.pair_id, h.spot FROM hotspots h JOIN pairs p ON p.id = h.pair_id
                 ORDER BY p.seq, h.rank",
            )
            .map_err(e)?;
        let rows = st
            .query_map([], |r| Ok((r.get::<_, String>(0)?, r.get::<_, String>(1)?)))
            .map_err(e)?;
        let rows: Vec<(String, String)> = rows.collect::<rusqlite::Result<_>>().map_err(e)?;
        Ok(rows
            .into_iter()
            .map(|(p, j)| (p, serde_json::from_str(&j).unwrap_or_default()))
            .collect())
    }

    /// Every pair in time order with its frames' locations and stored report.
    pub fn pair_entries(&self) -> Result<Vec<PairEntry>> {
        let e = |e| db_err(&self.path, e);
        let mut st = self
            .conn
            .prepare(
                "SELECT p.id, p.seq, p.t, ft.location, fr.location, p.output, p.report,
                        p.status, p.reason
                 FROM pairs p
                 LEFT JOIN frames ft ON ft.stream = 'thermal' AND ft.idx = p.thermal_idx
                 LEFT JOIN frames fr ON fr.stream = 'rgb' AND fr.idx = p.rgb_idx
                 ORDER BY p.seq",
            )
            .map_err(e)?;
        let rows = st
            .query_map([], |r| {
                let report: Option<String> = r.get(6)?;
                Ok(PairEntry {
                    pair: DonePair {
                        id: r.get(0)?,
                        seq: r.get::<_, i64>(1)? as usize,
                        t: r.get(2)?,
                        thermal_location: r.get::<_, Option<String>>(3)?.unwrap_or_default(),
                        rgb_location: r.get::<_, Option<String>>(4)?.unwrap_or_default(),
                        output: r.get(5)?,
                        report: report.and_then(|s| serde_json::from_str(&s).ok()),
                    },
                    status: r.get(7)?,
                    reason: r.get(8)?,
                })
            })
            .map_err(e)?;
        rows.collect::<rusqlite::Result<_>>().map_err(e)
    }
}
