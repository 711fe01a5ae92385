//! `irfuse db summary`: what a run database holds, in a few lines.
use super::RunDb;
use crate::Result;
use std::fmt::Write as _;

#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Summary {
    pub pairs: usize,
    pub done: usize,
    pub failed: usize,
    pub pending: usize,
    pub flagged: usize,
    pub unpaired_thermal: usize,
    pub unpaired_rgb: usize,
    /// Registration path -> pairs ("features", "features+prior", "prior").
    pub registration: Vec<(String, usize)>,
    /// Failure stage and reason -> pairs, most frequent first.
    pub failures: Vec<(String, usize)>,
    pub median_inliers: Option<f64>,
    pub median_rms_px: Option<f64>,
    pub offset_s: Option<String>,
    pub runs: usize,
    pub text: String,
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    })
}

fn grouped(conn: &rusqlite::Connection, sql: &str) -> rusqlite::Result<Vec<(String, usize)>> {
    let mut st = conn.prepare(sql)?;
    let rows = st.query_map([], |r| {
        Ok((
            r.get::<_, Option<String>>(0)?.unwrap_or_default(),
            r.get::<_, i64>(1)? as usize,
        ))
    })?;
    rows.collect()
}

pub fn summary(db: &RunDb) -> Result<Summary> {
    let conn = db.connection();
    let e = |e| super::db_err(db.path(), e);
    let pairs = db.pairs()?;
    let count = |s: super::PairStatus| pairs.iter().filter(|p| p.status == s).count();
    let unpaired = |stream: &str| -> Result<usize> {
        conn.query_row(
            "SELECT COUNT(*) FROM frames WHERE stream = ?1 AND pair_id IS NULL",
            [stream],
            |r| r.get::<_, i64>(0),
        )
        .map(|n| n as usize)
        .map_err(e)
    };
    let mut s = Summary {
        pairs: pairs.len(),
        done: count(super::PairStatus::Done),
        failed: count(super::PairStatus::Failed),
        pending: count(super::PairStatus::Pending),
        flagged: pairs.iter().filter(|p| p.flagged).count(),
        unpaired_thermal: unpaired("thermal")?,
        unpaired_rgb: unpaired("rgb")?,
        registration: grouped(
            conn,
            "SELECT registration, COUNT(*) FROM pairs WHERE status = 'done'
             GROUP BY registration ORDER BY COUNT(*) DESC, registration",
        )
        .map_err(e)?,
        failures: grouped(
            conn,
            "SELECT stage || ': ' || reason, COUNT(*) FROM pairs WHERE status = 'failed'
             GROUP BY stage, reason ORDER BY COUNT(*) DESC, stage, reason LIMIT 10",
        )
        .map_err(e)?,
        median_inliers: median(
            pairs
                .iter()
                .filter(|p| p.status == super::PairStatus::Done)
                .filter_map(|p| p.inliers.map(|v| v as f64))
                .collect(),
        ),
        median_rms_px: median(
            pairs
                .iter()
                .filter(|p| p.status == super::PairStatus::Done)
                .filter_map(|p| p.rms_px)
                .collect(),
        ),
        offset_s: db.meta("offset_s")?,
        runs: conn
            .query_row("SELECT COUNT(*) FROM runs", [], |r| r.get::<_, i64>(0))
            .map_err(e)? as usize,
        text: String::new(),
    };
    let mut t = String::new();
    let _ = writeln!(t, "run database {}", db.path().display());
    for key in ["thermal_source", "rgb_source"] {
        if let Some(v) = db.meta(key)? {
            let _ = writeln!(t, "  {key}: {v}");
        }
    }
    if let Some(o) = &s.offset_s {
        let how = db.meta("offset_estimated")?.unwrap_or_default();
        let how = if how == "true" { "estimated" } else { "given" };
        let _ = writeln!(t, "  clock offset: {o} s ({how})");
    }
    let _ = writeln!(
        t,
        "  pairs: {} ({} done, {} failed, {} pending, {} flagged)",
        s.pairs, s.done, s.failed, s.pending, s.flagged
    );
    let _ = writeln!(
        t,
        "  unpaired frames: {} thermal, {} rgb",
        s.unpaired_thermal, s.unpaired_rgb
    );
    if !s.registration.is_empty() {
        let parts: Vec<String> = s
            .registration
            .iter()
            .map(|(k, n)| format!("{k} {n}"))
            .collect();
        let _ = writeln!(t, "  registration: {}", parts.join(", "));
    }
    if let (Some(i), Some(r)) = (s.median_inliers, s.median_rms_px) {
        let _ = writeln!(t, "  median inliers {i:.0}, median rms {r:.2} px");
    }
    for (reason, n) in &s.failures {
        let _ = writeln!(t, "  failed ×{n}: {reason}");
    }
    let _ = writeln!(t, "  runs: {}", s.runs);
    s.text = t;
    Ok(s)
}
