//! Hot spots of a radiometric thermal frame: pixels at or above an absolute temperature
//! (`above`) and/or at least `delta` °C above their surroundings (the mean of the finite
//! temperatures in the (2R+1)² window around them, R = `background_radius` thermal px), grouped
//! into 8-connected components of at least `min_area` pixels. Each becomes a box in the thermal
//! frame (the component's bounding box) and, through the report's homography, in the RGB frame
//! (clipped to the valid area; absent when outside it), with the box's temperatures
//! ([`super::stats`]), its size in mm when the ground sample distance is known, and the frame's
//! GPS position when known. Order: hottest first (ties: top to bottom, left to right).
use super::context::{Frame, Gps, PairContext};
use super::labels::{Label, Shape};
use super::map::{self, MapOptions};
use super::stats::{self, RegionTemps};
use crate::image::Plane;
use crate::{Error, Result};
use serde::Serialize;
use std::fmt::Write as _;
use std::str::FromStr;

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct HotspotOptions {
    pub above: Option<f64>,
    pub delta: Option<f64>,
    pub min_area: usize,
    pub background_radius: usize,
    pub ring_px: usize,
}

pub const DEFAULT_MIN_AREA: usize = 4;
pub const DEFAULT_BACKGROUND_RADIUS: usize = 15;

impl Default for HotspotOptions {
    fn default() -> Self {
        HotspotOptions {
            above: None,
            delta: None,
            min_area: DEFAULT_MIN_AREA,
            background_radius: DEFAULT_BACKGROUND_RADIUS,
            ring_px: stats::DEFAULT_RING_PX,
        }
    }
}

impl HotspotOptions {
    pub fn validate(&self) -> Result<()> {
        if self.above.is_none() && self.delta.is_none() {
            return Err(Error::InvalidInput(
                "hot spots need a threshold: above=C (absolute °C) and/or delta=C (°C above the \
                 surroundings)"
                    .into(),
            ));
        }
        if self.above.is_some_and(|v| !v.is_finite())
            || self.delta.is_some_and(|v| !(v.is_finite() && v > 0.0))
        {
            return Err(Error::InvalidInput(
                "hot-spot thresholds must be numbers (delta greater than 0)".into(),
            ));
        }
        if self.min_area == 0 || self.background_radius == 0 {
            return Err(Error::InvalidInput(
                "hot-spot min-area and background radius must be at least 1".into(),
            ));
        }
        Ok(())
    }
}

/// `above=45,delta=5,min-area=9,radius=15,ring=3` (any subset; at least one threshold).
impl FromStr for HotspotOptions {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let mut o = HotspotOptions::default();
        for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let (k, v) = part
                .split_once('=')
                .ok_or_else(|| format!("'{part}': expected KEY=VALUE"))?;
            let f = || {
                v.parse::<f64>()
                    .map_err(|_| format!("'{part}': not a number"))
            };
            let n = || {
                v.parse::<usize>()
                    .map_err(|_| format!("'{part}': not a count"))
            };
            match k {
                "above" => o.above = Some(f()?),
                "delta" => o.delta = Some(f()?),
                "min-area" => o.min_area = n()?,
                "radius" => o.background_radius = n()?,
                "ring" => o.ring_px = n()?,
                _ => {
                    return Err(format!(
                        "'{k}': expected above, delta, min-area, radius or ring"
                    ))
                }
            }
        }
        o.validate().map_err(|e| e.to_string())?;
        Ok(o)
    }
}

/// One connected hot region: its pixels' bounding box (inclusive px) and peak.
#[derive(Clone, Debug, PartialEq)]
pub struct Component {
    pub x0: usize,
    pub y0: usize,
    pub x1: usize,
    pub y1: usize,
    pub area: usize,
    pub peak: (usize, usize),
    pub peak_c: f64,
}

/// Window means of the finite values (integral images, f64).
fn background(t: &Plane<f32>, r: usize) -> Vec<f64> {
    let (w, h) = (t.width, t.height);
    let mut s = vec![0.0f64; (w + 1) * (h + 1)];
    let mut c = vec![0u32; (w + 1) * (h + 1)];
    for y in 0..h {
        for x in 0..w {
            let v = t.get(x, y) as f64;
            let (vv, n) = if v.is_finite() { (v, 1) } else { (0.0, 0) };
            let i = (y + 1) * (w + 1) + x + 1;
            s[i] = vv + s[i - 1] + s[i - (w + 1)] - s[i - (w + 2)];
            c[i] = n + c[i - 1] + c[i - (w + 1)] - c[i - (w + 2)];
        }
    }
    let mut out = vec![f64::NAN; w * h];
    for y in 0..h {
        let (ya, yb) = (y.saturating_sub(r), (y + r + 1).min(h));
        for x in 0..w {
            let (xa, xb) = (x.saturating_sub(r), (x + r + 1).min(w));
            let at = |xx: usize, yy: usize| yy * (w + 1) + xx;
            let sum = s[at(xb, yb)] - s[at(xa, yb)] - s[at(xb, ya)] + s[at(xa, ya)];
            let n = c[at(xb, yb)] + c[at(xa, ya)] - c[at(xa, yb)] - c[at(xb, ya)];
            if n > 0 {
                out[y * w + x] = sum / n as f64;
            }
        }
    }
    out
}

/// The hot components of `t` (°C), in raster order of their first pixel.
pub fn components(t: &Plane<f32>, o: &HotspotOptions) -> Vec<Component> {
    let (w, h) = (t.width, t.height);
    let bg = o.delta.map(|_| background(t, o.background_radius));
    let hot: Vec<bool> = (0..w * h)
        .map(|i| {
            let v = t.data[i] as f64;
            v.is_finite()
                && o.above.map_or(true, |a| v >= a)
                && match (&bg, o.delta) {
                    (Some(b), Some(d)) => b[i].is_finite() && v - b[i] >= d,
                    _ => true,
                }
        })
        .collect();
    let mut seen = vec![false; w * h];
    let mut out = Vec::new();
    let mut stack = Vec::new();
    for start in 0..w * h {
        if !hot[start] || seen[start] {
            continue;
        }
        seen[start] = true;
        stack.push(start);
        let (sx, sy) = (start % w, start / w);
        let mut c = Component {
            x0: sx,
            y0: sy,
            x1: sx,
            y1: sy,
            area: 0,
            peak: (sx, sy),
            peak_c: f64::NEG_INFINITY,
        };
        while let Some(i) = stack.pop() {
            let (x, y) = (i % w, i / w);
            c.area += 1;
            c.x0 = c.x0.min(x);
            c.x1 = c.x1.max(x);
            c.y0 = c.y0.min(y);
            c.y1 = c.y1.max(y);
            let v = t.data[i] as f64;
            if v > c.peak_c || (v == c.peak_c && (y, x) < (c.peak.1, c.peak.0)) {
                c.peak_c = v;
                c.peak = (x, y);
            }
            for dy in -1i64..=1 {
                for dx in -1i64..=1 {
                    let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                    if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                        continue;
                    }
                    let j = ny as usize * w + nx as usize;
                    if hot[j] && !seen[j] {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
        }
        if c.area >= o.min_area {
            out.push(c);
        }
    }
    out
}

#[derive(Clone, Debug, Serialize)]
pub struct Hotspot {
    /// 1-based rank within its pair (hottest first).
    pub rank: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pair: Option<String>,
    /// x0, y0, x1, y1 in thermal px (edge coordinates).
    pub thermal_box_px: [f64; 4],
    /// The same box in RGB px; absent when it falls outside the RGB frame's valid area.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rgb_box_px: Option<[f64; 4]>,
    /// Hot pixels of the component, and its hottest pixel (thermal px).
    pub area_px: usize,
    pub peak_px: [usize; 2],
    pub temperatures: RegionTemps,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub size_mm: Option<[f64; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gps: Option<Gps>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub capture_time: Option<String>,
}

impl Hotspot {
    /// The row the run database stores for this spot.
    #[cfg(feature = "batch")]
    pub fn row(&self) -> crate::rundb::HotspotRow {
        let t = &self.temperatures;
        crate::rundb::HotspotRow {
            rank: self.rank,
            thermal_box_px: self.thermal_box_px,
            rgb_box_px: self.rgb_box_px,
            area_px: self.area_px,
            celsius: [t.min_c, t.max_c, t.mean_c, t.p95_c],
            ring_mean_c: t.ring_mean_c,
            delta_t_c: t.delta_t_c,
            latitude: self.gps.as_ref().and_then(|g| g.latitude),
            longitude: self.gps.as_ref().and_then(|g| g.longitude),
            json: serde_json::to_string(self).unwrap_or_default(),
        }
    }
}

/// Hot spots of one pair: `t` is the thermal frame's temperature map (report geometry).
pub fn of_pair(
    ctx: &PairContext,
    t: &Plane<f32>,
    o: &HotspotOptions,
    pair: Option<&str>,
) -> Result<Vec<Hotspot>> {
    if (t.width, t.height) != ctx.thermal_size {
        return Err(Error::InvalidInput(format!(
            "the temperature map is {}×{} but the report's thermal frame is {}×{}",
            t.width, t.height, ctx.thermal_size.0, ctx.thermal_size.1
        )));
    }
    let comps = components(t, o);
    let labels: Vec<Label> = comps
        .iter()
        .enumerate()
        .map(|(i, c)| Label {
            class: 0,
            shape: Shape::Box(
                c.x0 as f64,
                c.y0 as f64,
                c.x1 as f64 + 1.0,
                c.y1 as f64 + 1.0,
            ),
            line: i + 1,
        })
        .collect();
    let mapped = map::map_labels(
        ctx,
        Frame::Thermal,
        Frame::Rgb,
        &labels,
        &MapOptions {
            uncertainty_px: 0.0,
            min_iou_margin: 0.0,
            min_visible: 0.0,
        },
    );
    let mut out: Vec<Hotspot> = Vec::new();
    for ((c, l), m) in comps.iter().zip(&labels).zip(mapped) {
        let Some(temps) = stats::region_temperatures(t, &l.shape, o.ring_px) else {
            continue;
        };
        let b = l.shape.bbox();
        let thermal_box_px = [b.0, b.1, b.2, b.3];
        out.push(Hotspot {
            rank: 0,
            pair: pair.map(str::to_string),
            thermal_box_px,
            rgb_box_px: m.target_box_px,
            area_px: c.area,
            peak_px: [c.peak.0, c.peak.1],
            temperatures: temps,
            size_mm: stats::size_mm(thermal_box_px, ctx.gsd(Frame::Thermal)),
            gps: ctx.gps.clone(),
            capture_time: ctx.capture_time.clone(),
        });
    }
    out.sort_by(|a, b| {
        b.temperatures
            .max_c
            .total_cmp(&a.temperatures.max_c)
            .then(a.peak_px[1].cmp(&b.peak_px[1]))
            .then(a.peak_px[0].cmp(&b.peak_px[0]))
    });
    for (i, h) in out.iter_mut().enumerate() {
        h.rank = i + 1;
    }
    Ok(out)
}

fn opt(v: Option<f64>) -> String {
    v.map_or(String::new(), |v| format!("{v:.3}"))
}

/// Degrees of latitude or longitude to 8 places (about 1 mm).
fn deg(v: Option<f64>) -> String {
    v.map_or(String::new(), |v| format!("{v:.8}"))
}

pub const CSV_HEADER: &str = "pair,rank,thermal_x0,thermal_y0,thermal_x1,thermal_y1,rgb_x0,rgb_y0,\
rgb_x1,rgb_y1,area_px,peak_x,peak_y,min_c,max_c,mean_c,p95_c,ring_mean_c,delta_t_c,width_mm,\
height_mm,latitude,longitude,altitude_m,capture_time";

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

pub fn to_csv(spots: &[Hotspot]) -> String {
    let mut s = String::from(CSV_HEADER);
    s.push('\n');
    for h in spots {
        let t = &h.temperatures;
        let rgb = h.rgb_box_px.map(|b| b.map(Some)).unwrap_or([None; 4]);
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{:.3},{:.3},{:.3},{:.3},{},{},{},{},{},{},{},{}",
            csv_field(h.pair.as_deref().unwrap_or("")),
            h.rank,
            h.thermal_box_px[0],
            h.thermal_box_px[1],
            h.thermal_box_px[2],
            h.thermal_box_px[3],
            opt(rgb[0]),
            opt(rgb[1]),
            opt(rgb[2]),
            opt(rgb[3]),
            h.area_px,
            h.peak_px[0],
            h.peak_px[1],
            t.min_c,
            t.max_c,
            t.mean_c,
            t.p95_c,
            opt(t.ring_mean_c),
            opt(t.delta_t_c),
            opt(h.size_mm.map(|m| m[0])),
            opt(h.size_mm.map(|m| m[1])),
            deg(h.gps.as_ref().and_then(|g| g.latitude)),
            deg(h.gps.as_ref().and_then(|g| g.longitude)),
            opt(h.gps.as_ref().and_then(|g| g.altitude_m)),
            csv_field(h.capture_time.as_deref().unwrap_or("")),
        );
    }
    s
}

/// A GeoJSON FeatureCollection: one Point feature per hot spot at its frame's GPS position
/// (the camera's position, not the spot's: irfuse does not project onto the ground), or with a
/// null geometry when the frame has none.
pub fn to_geojson(spots: &[Hotspot]) -> String {
    let features: Vec<serde_json::Value> = spots
        .iter()
        .map(|h| {
            let position = h
                .gps
                .as_ref()
                .and_then(|g| Some((g.longitude?, g.latitude?, g)));
            let geometry = match position {
                Some((lon, lat, g)) => {
                    let mut c = vec![lon, lat];
                    if let Some(a) = g.altitude_m {
                        c.push(a);
                    }
                    serde_json::json!({"type": "Point", "coordinates": c})
                }
                None => serde_json::Value::Null,
            };
            let mut props = serde_json::to_value(h).unwrap_or_default();
            if let Some(o) = props.as_object_mut() {
                o.remove("gps");
            }
            serde_json::json!({"type": "Feature", "geometry": geometry, "properties": props})
        })
        .collect();
    let doc = serde_json::json!({"type": "FeatureCollection", "features": features});
    serde_json::to_string_pretty(&doc).unwrap_or_default() + "\n"
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame() -> Plane<f32> {
        let mut t = Plane::<f32>::new(64, 48);
        t.data.fill(20.0);
        // A 4×3 spot at 60 °C and a single hot pixel (below min-area).
        for y in 10..13 {
            for x in 30..34 {
                t.set(x, y, 60.0);
            }
        }
        t.set(5, 40, 80.0);
        t
    }

    #[test]
    fn absolute_and_relative_thresholds_find_the_spot() {
        let t = frame();
        let o: HotspotOptions = "above=50,min-area=4".parse().unwrap();
        let c = components(&t, &o);
        assert_eq!(c.len(), 1);
        assert_eq!(
            (c[0].x0, c[0].y0, c[0].x1, c[0].y1, c[0].area),
            (30, 10, 33, 12, 12)
        );
        let o: HotspotOptions = "delta=10,min-area=1".parse().unwrap();
        let c = components(&t, &o);
        assert_eq!(c.len(), 2);
        assert!("min-area=3".parse::<HotspotOptions>().is_err());
        assert!("above=x".parse::<HotspotOptions>().is_err());
    }

    #[test]
    fn hotspots_of_a_pair_carry_boxes_and_temperatures() {
        let ctx = PairContext {
            h: crate::geometry::Homography::new(2.0, 0.0, 0.5, 0.0, 2.0, 0.5, 0.0, 0.0, 1.0),
            registration: "features".into(),
            thermal_size: (64, 48),
            rgb_size: (128, 96),
            rms_px: None,
            gsd_mm: (Some(10.0), None),
            gps: Some(Gps {
                latitude: Some(54.1),
                longitude: Some(9.2),
                altitude_m: Some(80.0),
                relative_altitude_m: None,
            }),
            capture_time: None,
            thermal_source: None,
        };
        let o: HotspotOptions = "above=50,min-area=1".parse().unwrap();
        let s = of_pair(&ctx, &frame(), &o, Some("p1")).unwrap();
        assert_eq!(s.len(), 2);
        assert_eq!(s[0].temperatures.max_c, 80.0);
        assert_eq!(s[1].thermal_box_px, [30.0, 10.0, 34.0, 13.0]);
        assert_eq!(s[1].rgb_box_px, Some([60.0, 20.0, 68.0, 26.0]));
        assert_eq!(s[1].size_mm, Some([40.0, 30.0]));
        assert_eq!(s[1].temperatures.delta_t_c, Some(40.0));
        let csv = to_csv(&s);
        assert_eq!(csv.lines().count(), 3);
        assert!(csv
            .lines()
            .nth(2)
            .unwrap()
            .starts_with("p1,2,30,10,34,13,60.000,"));
        let g: serde_json::Value = serde_json::from_str(&to_geojson(&s)).unwrap();
        assert_eq!(g["features"][0]["geometry"]["coordinates"][1], 54.1);
    }
}

/// What [`from_run`] found: the spots of every finished pair, and the pairs it could not
/// search (no temperatures, a video frame, a missing file), with the reason.
#[cfg(feature = "batch")]
#[derive(Clone, Debug, Default, Serialize)]
pub struct RunHotspots {
    pub spots: Vec<Hotspot>,
    pub pairs_searched: usize,
    pub skipped: Vec<(String, String)>,
}

/// Hot spots of every finished pair of a run, from the stored reports and the thermal files;
/// with `store`, each pair's spots replace its rows of the `hotspots` table.
#[cfg(feature = "batch")]
pub fn from_run(
    db: &mut crate::rundb::RunDb,
    o: &HotspotOptions,
    store: bool,
) -> Result<RunHotspots> {
    o.validate()?;
    let options = db
        .meta("options")?
        .and_then(|s| serde_json::from_str::<serde_json::Value>(&s).ok())
        .unwrap_or_default();
    let rig = match super::context::calib_of(&options) {
        Some(p) => Some(crate::calib::read_rig(&p)?),
        None => None,
    };
    let mut out = RunHotspots::default();
    for e in db.pair_entries()? {
        if e.status != crate::rundb::PairStatus::Done {
            continue;
        }
        let p = &e.pair;
        let found = (|| -> Result<Vec<Hotspot>> {
            let report = p
                .report
                .as_ref()
                .ok_or_else(|| Error::InvalidInput("no stored report".into()))?;
            let ctx = PairContext::from_value(report, &format!("pair {}", p.id))?;
            let path = std::path::PathBuf::from(&p.thermal_location);
            if !path.is_file() {
                return Err(Error::InvalidInput(format!(
                    "thermal frame {} is not a file (video frames carry no temperatures)",
                    p.thermal_location
                )));
            }
            // The run's own SDK and measurement parameters, not only the environment's.
            let opts = super::context::run_thermal_options(&options, report);
            let t = super::context::temperatures_with(&path, rig.as_ref(), &opts)?;
            of_pair(&ctx, &t, o, Some(&p.id))
        })();
        match found {
            Ok(spots) => {
                if store {
                    db.replace_hotspots(
                        &p.id,
                        &spots.iter().map(Hotspot::row).collect::<Vec<_>>(),
                    )?;
                }
                out.pairs_searched += 1;
                out.spots.extend(spots);
            }
            Err(err) => {
                if store {
                    db.replace_hotspots(&p.id, &[])?;
                }
                out.skipped.push((p.id.clone(), err.to_string()));
            }
        }
    }
    Ok(out)
}
