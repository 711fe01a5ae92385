//! `report.html`: a contact sheet of the run that a person opens in a browser. Flagged and
//! failed pairs come first; each thumbnail links to its composite. A small script counts the
//! images that did not load into `data-broken` on the body, which the browser test reads.
use crate::rundb::{PairStatus, RunDb, StoredPair};
use crate::Result;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

pub(super) fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Relative paths from the database are written as URL paths (ids are file-name safe already).
fn href(rel: &str) -> String {
    rel.split('/')
        .map(|seg| {
            seg.bytes()
                .map(|b| match b {
                    b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'-' | b'_' | b'.' | b'~' => {
                        (b as char).to_string()
                    }
                    _ => format!("%{b:02X}"),
                })
                .collect::<String>()
        })
        .collect::<Vec<_>>()
        .join("/")
}

fn rank(p: &StoredPair) -> u8 {
    match (p.status, p.flagged) {
        (PairStatus::Failed, _) => 0,
        (_, true) => 1,
        (PairStatus::Done, false) => 2,
        _ => 3,
    }
}

fn metric(p: &StoredPair, key: &str) -> Option<f64> {
    p.metrics.as_ref()?.get(key)?.as_f64()
}

pub fn render(pairs: &[StoredPair], title: &str, summary: &str) -> String {
    let mut order: Vec<&StoredPair> = pairs.iter().collect();
    order.sort_by_key(|p| (rank(p), p.seq));
    let mut h = String::new();
    let _ = write!(
        h,
        r#"<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{title}</title>
<style>
body {{ font: 14px/1.4 system-ui, sans-serif; margin: 1.5em; background: #f4f4f2; color: #222; }}
h1 {{ font-size: 1.4em; margin: 0 0 .3em; }}
pre.summary {{ background: #fff; padding: .8em; border: 1px solid #ddd; }}
.sheet {{ display: flex; flex-wrap: wrap; gap: 12px; }}
.card {{ background: #fff; border: 2px solid #ccc; width: 340px; padding: 8px; box-sizing: border-box; }}
.card.failed {{ border-color: #c0392b; }} .card.flagged {{ border-color: #e67e22; }}
.card img {{ width: 320px; display: block; background: #ddd; }}
.card .none {{ width: 320px; height: 120px; display: flex; align-items: center;
  justify-content: center; background: #eee; color: #c0392b; }}
.card table {{ width: 100%; border-collapse: collapse; font-size: 12px; }}
.card td {{ padding: 1px 3px; }} .card td:first-child {{ color: #666; }}
.note {{ font-size: 12px; margin-top: 4px; }} .failed .note {{ color: #c0392b; }}
.flagged .note {{ color: #a0522d; }}
</style></head>
<body data-pairs="{n}">
<h1>{title}</h1>
<pre class="summary">{summary}</pre>
<div class="sheet">
"#,
        title = esc(title),
        n = pairs.len(),
        summary = esc(summary)
    );
    for p in order {
        let class = match rank(p) {
            0 => "card failed",
            1 => "card flagged",
            _ => "card",
        };
        let _ = write!(h, "<div class=\"{class}\" id=\"{}\">", esc(&p.id));
        match (&p.thumbnail, &p.output, p.status) {
            (Some(t), Some(o), PairStatus::Done) => {
                let _ = write!(
                    h,
                    "<a href=\"{}\"><img src=\"{}\" alt=\"{}\" loading=\"eager\"></a>",
                    href(o),
                    href(t),
                    esc(&p.id)
                );
            }
            (None, Some(o), PairStatus::Done) => {
                let _ = write!(
                    h,
                    "<a href=\"{}\"><div class=\"none\">composite</div></a>",
                    href(o)
                );
            }
            _ => {
                let _ = write!(h, "<div class=\"none\">{}</div>", esc(p.status.name()));
            }
        }
        let mut rows = vec![
            ("pair", format!("{} (t = {:.3} s)", p.id, p.t)),
            ("frames", format!("{} + {}", p.thermal, p.rgb)),
        ];
        if let Some(r) = &p.registration {
            rows.push(("registration", r.clone()));
        }
        if let (Some(i), Some(r)) = (p.inliers, p.rms_px) {
            rows.push(("inliers / rms", format!("{i} / {r:.2} px")));
        }
        if let Some(a) = p.alpha {
            rows.push(("α", format!("{a:.3}")));
        }
        let ms: Vec<String> = ["EN", "SSIM", "Qabf", "MI"]
            .iter()
            .filter_map(|k| metric(p, k).map(|v| format!("{k} {v:.3}")))
            .collect();
        if !ms.is_empty() {
            rows.push(("metrics", ms.join(", ")));
        }
        let _ = write!(h, "<table>");
        for (k, v) in rows {
            let _ = write!(h, "<tr><td>{}</td><td>{}</td></tr>", esc(k), esc(&v));
        }
        let _ = write!(h, "</table>");
        if let Some(n) = p.reason.as_ref().or(p.flag.as_ref()) {
            let _ = write!(h, "<div class=\"note\">{}</div>", esc(n));
        }
        let _ = writeln!(h, "</div>");
    }
    h.push_str(
        r#"</div>
<script>
window.addEventListener("load", function () {
  var imgs = document.images, broken = 0;
  for (var i = 0; i < imgs.length; i++) {
    if (!imgs[i].complete || imgs[i].naturalWidth === 0) broken++;
  }
  document.body.setAttribute("data-images", imgs.length);
  document.body.setAttribute("data-broken", broken);
});
</script>
</body></html>
"#,
    );
    h
}

/// Writes `<dir>/report.html` from the database (atomically) and returns its path.
pub fn write_html(db: &RunDb, dir: &Path) -> Result<PathBuf> {
    let pairs = db.pairs()?;
    let s = crate::rundb::summary(db)?;
    let title = format!(
        "irfuse flight report — {}",
        db.meta("thermal_source")?.unwrap_or_default()
    );
    let path = dir.join("report.html");
    let mut page = render(&pairs, &title, &s.text);
    let rig = super::rig::html_section(db)?;
    if let Some(at) = page.find("<div class=\"sheet\">") {
        page.insert_str(at, &rig);
    }
    let spots = db.hotspots()?;
    if !spots.is_empty() {
        if let Some(at) = page.find("<div class=\"sheet\">") {
            page.insert_str(at, &hotspot_section(&spots));
        }
    }
    crate::io::write::write_bytes_atomic(&path, page.as_bytes())?;
    Ok(path)
}

/// The hot spots of `batch --hotspots`, hottest first, each linked to its pair's card.
pub fn hotspot_section(spots: &[(String, serde_json::Value)]) -> String {
    let mut order: Vec<&(String, serde_json::Value)> = spots.iter().collect();
    let max = |v: &serde_json::Value| {
        v.pointer("/temperatures/max_c")
            .and_then(|x| x.as_f64())
            .unwrap_or(f64::NEG_INFINITY)
    };
    order.sort_by(|a, b| max(&b.1).total_cmp(&max(&a.1)));
    let num = |v: &serde_json::Value, p: &str| {
        v.pointer(p)
            .and_then(|x| x.as_f64())
            .map_or("–".to_string(), |x| format!("{x:.1}"))
    };
    let boxed = |v: &serde_json::Value, k: &str| {
        v.get(k)
            .and_then(|b| b.as_array())
            .map(|b| {
                let n: Vec<String> = b
                    .iter()
                    .filter_map(|x| x.as_f64())
                    .map(|x| format!("{x:.0}"))
                    .collect();
                n.join(", ")
            })
            .unwrap_or_else(|| "–".into())
    };
    let mut h = format!(
        "<h2 id=\"hotspots\">Hot spots ({})</h2>\n<table class=\"hotspots\" data-hotspots=\"{}\">\
         <tr><th>pair</th><th>rank</th><th>max °C</th><th>mean °C</th><th>ΔT °C</th>\
         <th>thermal box</th><th>RGB box</th><th>GPS</th></tr>\n",
        spots.len(),
        spots.len()
    );
    for (pair, v) in order {
        let gps = match (
            v.pointer("/gps/latitude").and_then(|x| x.as_f64()),
            v.pointer("/gps/longitude").and_then(|x| x.as_f64()),
        ) {
            (Some(la), Some(lo)) => format!("{la:.6}, {lo:.6}"),
            _ => "–".into(),
        };
        let _ = writeln!(
            h,
            "<tr><td><a href=\"#{}\">{}</a></td><td>{}</td><td>{}</td><td>{}</td><td>{}</td>\
             <td>{}</td><td>{}</td><td>{}</td></tr>",
            esc(pair),
            esc(pair),
            v.get("rank").and_then(|x| x.as_u64()).unwrap_or(0),
            num(v, "/temperatures/max_c"),
            num(v, "/temperatures/mean_c"),
            num(v, "/temperatures/delta_t_c"),
            boxed(v, "thermal_box_px"),
            boxed(v, "rgb_box_px"),
            esc(&gps)
        );
    }
    h.push_str("</table>\n");
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pair(id: &str, seq: usize, status: &str, flag: Option<&str>) -> StoredPair {
        StoredPair {
            id: id.into(),
            seq,
            t: seq as f64,
            thermal: format!("{id}_t.png"),
            rgb: format!("{id}_v.png"),
            status: PairStatus::from_name(status).unwrap(),
            reason: (status == "failed").then(|| "cannot decode".into()),
            registration: Some("features".into()),
            h: None,
            flagged: flag.is_some(),
            flag: flag.map(str::to_string),
            inliers: Some(40),
            rms_px: Some(0.5),
            alpha: Some(0.4),
            metrics: None,
            output: Some(format!("composites/{id}.png")),
            thumbnail: Some(format!("thumbs/{id}.jpg")),
        }
    }

    #[test]
    fn failed_then_flagged_pairs_come_first_and_text_is_escaped() {
        let pairs = vec![
            pair("a", 0, "done", None),
            pair("b<x>", 1, "done", Some("jump")),
            pair("c", 2, "failed", None),
        ];
        let h = render(&pairs, "t & t", "s");
        let (ia, ib, ic) = (
            h.find("id=\"a\"").unwrap(),
            h.find("id=\"b&lt;x&gt;\"").unwrap(),
            h.find("id=\"c\"").unwrap(),
        );
        assert!(ic < ib && ib < ia);
        assert!(h.contains("t &amp; t"));
        assert!(h.contains("src=\"thumbs/b%3Cx%3E.jpg\""));
        // A failed pair shows no image, only its reason.
        assert!(!h.contains("thumbs/c.jpg"));
        assert!(h.contains("cannot decode"));
    }

    #[test]
    fn hotspots_are_listed_hottest_first() {
        let spots = vec![
            (
                "p1".to_string(),
                serde_json::json!({"rank": 1, "temperatures": {"max_c": 40.0},
                "thermal_box_px": [1.0, 2.0, 3.0, 4.0]}),
            ),
            (
                "p<2>".to_string(),
                serde_json::json!({"rank": 1, "temperatures": {"max_c": 70.5},
                "gps": {"latitude": 54.0, "longitude": 9.5}}),
            ),
        ];
        let h = hotspot_section(&spots);
        assert!(h.contains("data-hotspots=\"2\""));
        let (a, b) = (h.find("70.5").unwrap(), h.find("40.0").unwrap());
        assert!(a < b);
        assert!(h.contains("href=\"#p&lt;2&gt;\"") && h.contains("54.000000, 9.500000"));
    }
}
