//! One stream timed in UTC, the other on a wall clock: DJI's XMP `UTCAtExposure` is UTC, while
//! EXIF DateTimeOriginal without `OffsetTimeOriginal` is the camera's wall clock, which read as
//! UTC is off by the time zone — hours, beyond the ±30 s offset search. The zone is measured on
//! the UTC stream itself: its files carry an EXIF DateTimeOriginal on the same aircraft's wall
//! clock too, and wall clock − UTCAtExposure, rounded to a quarter of an hour, is the zone.
//!
//! The other stream's times are converted to UTC by that zone only when every check holds, so
//! a flight that pairs today is never changed: the clock offset is estimated (not given), the
//! wall-clock stream's first file has no `OffsetTimeOriginal` (its times are not UTC already),
//! the sampled frames of the UTC stream agree on one nonzero zone (each within 5 s of a quarter
//! hour), and the two streams' spans do not overlap as they are (within the search range) but
//! do once converted. Whatever the outcome, a note on the stream says what was done or why not.

use super::{FrameLoc, Stream, TimeSource};
use std::path::Path;

const QUARTER_HOUR_S: f64 = 900.0;
/// Frames of the UTC stream whose wall clock is compared, spread over the flight.
const SAMPLES: usize = 8;
/// Largest |wall clock − UTC − zone|: whole-second EXIF against microsecond UTC, plus the drift
/// between the aircraft's clock and GPS time.
const MAX_RESIDUAL_S: f64 = 5.0;

/// Converts the wall-clock stream of a mixed pair of streams to UTC when that is safe (module
/// notes). `max_offset_s` is the offset search's range.
pub fn align_time_zones(thermal: &mut Stream, rgb: &mut Stream, max_offset_s: f64) {
    match (thermal.time_source, rgb.time_source) {
        (TimeSource::XmpUtc, TimeSource::Exif) => align(thermal, rgb, max_offset_s),
        (TimeSource::Exif, TimeSource::XmpUtc) => align(rgb, thermal, max_offset_s),
        _ => {}
    }
}

fn file(loc: &FrameLoc) -> Option<&Path> {
    match loc {
        FrameLoc::File(p) => Some(p),
        FrameLoc::Video { .. } => None,
    }
}

fn exif_of(path: &Path) -> Option<exif::Exif> {
    let f = std::fs::File::open(path).ok()?;
    exif::Reader::new()
        .read_from_container(&mut std::io::BufReader::new(f))
        .ok()
}

fn ascii(x: &exif::Exif, tag: exif::Tag) -> Option<Vec<u8>> {
    match &x.get_field(tag, exif::In::PRIMARY)?.value {
        exif::Value::Ascii(v) => v.first().cloned(),
        _ => None,
    }
}

/// EXIF DateTimeOriginal as seconds since 1970 read as if UTC, ignoring any zone tag.
fn wall_clock(path: &Path) -> Option<f64> {
    let x = exif_of(path)?;
    let dt = exif::DateTime::from_ascii(&ascii(&x, exif::Tag::DateTimeOriginal)?).ok()?;
    super::times::exif_seconds(&dt)
}

/// The zone (seconds east of UTC) the UTC stream's wall clock shows, when its sampled frames
/// agree on one.
fn zone_of(utc: &Stream) -> Result<f64, String> {
    let n = utc.frames.len();
    let step = n.div_ceil(SAMPLES).max(1);
    let mut zone = None;
    for f in utc.frames.iter().step_by(step) {
        let Some(wall) = file(&f.loc).and_then(wall_clock) else {
            return Err(format!("{} has no EXIF DateTimeOriginal", f.name));
        };
        let d = wall - f.t;
        let z = (d / QUARTER_HOUR_S).round() * QUARTER_HOUR_S;
        if (d - z).abs() > MAX_RESIDUAL_S {
            return Err(format!(
                "{}: its EXIF wall clock is {d:.1} s from UTCAtExposure, not a whole time zone",
                f.name
            ));
        }
        match zone {
            None => zone = Some(z),
            Some(z0) if z0 == z => {}
            Some(z0) => {
                return Err(format!(
                    "its frames show two time zones ({} and {})",
                    zone_name(z0),
                    zone_name(z)
                ))
            }
        }
    }
    zone.ok_or_else(|| "it has no frames".into())
}

fn zone_name(z: f64) -> String {
    let m = (z / 60.0).round() as i64;
    format!(
        "{}{:02}:{:02}",
        if m < 0 { '-' } else { '+' },
        m.abs() / 60,
        m.abs() % 60
    )
}

fn span(s: &Stream) -> Option<(f64, f64)> {
    let lo = s.frames.iter().map(|f| f.t).fold(f64::INFINITY, f64::min);
    let hi = s
        .frames
        .iter()
        .map(|f| f.t)
        .fold(f64::NEG_INFINITY, f64::max);
    (lo.is_finite() && hi.is_finite()).then_some((lo, hi))
}

fn align(utc: &Stream, wall: &mut Stream, max_off: f64) {
    let Some(first) = wall.frames.first().and_then(|f| file(&f.loc)) else {
        return;
    };
    if exif_of(first).is_some_and(|x| ascii(&x, exif::Tag::OffsetTimeOriginal).is_some()) {
        return;
    }
    let what = format!(
        "{} is timed by EXIF wall clock, {} by UTCAtExposure (UTC)",
        wall.source.display(),
        utc.source.display()
    );
    let zone = match zone_of(utc) {
        Ok(z) => z,
        Err(why) => {
            wall.notes.push(format!(
                "{what}; no time zone could be measured on {} ({why}): if the pairing is \
                 wrong, give the clock offset or times CSVs",
                utc.source.display()
            ));
            return;
        }
    };
    if zone == 0.0 {
        return;
    }
    let (Some((t0, t1)), Some((u0, u1))) = (span(utc), span(wall)) else {
        return;
    };
    let overlaps = |shift: f64| u0 - shift - t1 <= max_off && u1 - shift - t0 >= -max_off;
    let z = zone_name(zone);
    if overlaps(0.0) {
        wall.notes.push(format!(
            "{what}; the time zone {z} of {} was not applied: the streams overlap in time as \
             they are (a camera set to UTC?); if the pairing is wrong, give the clock offset",
            utc.source.display()
        ));
        return;
    }
    if !overlaps(zone) {
        wall.notes.push(format!(
            "{what}; the time zone {z} of {} was not applied: the streams would not overlap in \
             time with it either",
            utc.source.display()
        ));
        return;
    }
    for f in &mut wall.frames {
        f.t -= zone;
    }
    wall.notes.push(format!(
        "{what}; its times were converted to UTC with the time zone {z} that {}'s EXIF wall \
         clock shows against UTCAtExposure",
        utc.source.display()
    ));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zone_names() {
        assert_eq!(zone_name(7200.0), "+02:00");
        assert_eq!(zone_name(-34_200.0), "-09:30");
        assert_eq!(zone_name(20_700.0), "+05:45");
    }
}
