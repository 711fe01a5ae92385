//! Frame times from a CSV, from EXIF, or from the file name (`docs/FLIGHTS.md`, "Time sources").
//!
//! Calendar times (EXIF, date-time file names) become seconds since 1970-01-01 00:00:00 UTC when
//! the time-zone offset is known, and seconds since the same instant of the camera's wall clock
//! otherwise: a camera set to local time is then off by its zone, which the clock offset between
//! the two streams absorbs.

use crate::{Error, Result};
use std::path::Path;

/// One row of a times CSV.
#[derive(Clone, Debug, PartialEq)]
pub struct CsvRow {
    /// 1-based line number in the file, for messages.
    pub line: usize,
    pub path: String,
    pub t: f64,
}

/// Reads a `path,timestamp` CSV (header required; timestamps in seconds; fields may be quoted
/// with `"`, a doubled `""` inside quotes being one quote; blank lines skipped).
pub fn read_times_csv(csv: &Path) -> Result<Vec<CsvRow>> {
    let bytes = std::fs::read(csv).map_err(|e| Error::io(csv, e))?;
    let text = String::from_utf8(bytes).map_err(|_| {
        Error::InvalidInput(format!(
            "{}: the times CSV is not UTF-8 text",
            csv.display()
        ))
    })?;
    parse_times_csv(&text).map_err(|m| Error::InvalidInput(format!("{}: {m}", csv.display())))
}

pub(crate) fn parse_times_csv(text: &str) -> std::result::Result<Vec<CsvRow>, String> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut rows: Vec<CsvRow> = Vec::new();
    let mut seen = std::collections::HashMap::new();
    let mut header = false;
    for (n, raw) in text.split('\n').enumerate() {
        let line = n + 1;
        let l = raw.strip_suffix('\r').unwrap_or(raw);
        if l.trim().is_empty() {
            continue;
        }
        let fields = split_fields(l).map_err(|m| format!("line {line}: {m}"))?;
        if !header {
            let ok = fields.len() == 2
                && fields[0].trim().eq_ignore_ascii_case("path")
                && fields[1].trim().eq_ignore_ascii_case("timestamp");
            if !ok {
                return Err(format!(
                    "line {line}: expected the header `path,timestamp`, found `{l}`"
                ));
            }
            header = true;
            continue;
        }
        if fields.len() != 2 {
            return Err(format!(
                "line {line}: expected 2 fields (path,timestamp), found {}",
                fields.len()
            ));
        }
        let path = fields[0].clone();
        if path.is_empty() {
            return Err(format!("line {line}: empty path"));
        }
        let ts = fields[1].trim();
        let t: f64 = ts
            .parse()
            .ok()
            .filter(|t: &f64| t.is_finite())
            .ok_or_else(|| format!("line {line}: `{ts}` is not a time in seconds"))?;
        if let Some(first) = seen.insert(path.clone(), line) {
            return Err(format!(
                "line {line}: {path} is already listed on line {first}"
            ));
        }
        rows.push(CsvRow { line, path, t });
    }
    if !header {
        return Err("empty file: expected the header `path,timestamp`".into());
    }
    if rows.is_empty() {
        return Err("no rows after the header".into());
    }
    Ok(rows)
}

fn split_fields(line: &str) -> std::result::Result<Vec<String>, String> {
    let mut out = Vec::new();
    let mut chars = line.chars().peekable();
    loop {
        // Leading blanks before a quote are not part of the field.
        while chars.peek().is_some_and(|c| *c == ' ' || *c == '\t') {
            chars.next();
        }
        let mut field = String::new();
        if chars.peek() == Some(&'"') {
            chars.next();
            loop {
                match chars.next() {
                    Some('"') if chars.peek() == Some(&'"') => {
                        chars.next();
                        field.push('"');
                    }
                    Some('"') => break,
                    Some(c) => field.push(c),
                    None => return Err("unterminated quoted field".into()),
                }
            }
            while chars.peek().is_some_and(|c| *c == ' ' || *c == '\t') {
                chars.next();
            }
            match chars.next() {
                None => {
                    out.push(field);
                    return Ok(out);
                }
                Some(',') => out.push(field),
                Some(c) => return Err(format!("unexpected `{c}` after a quoted field")),
            }
        } else {
            loop {
                match chars.next() {
                    None => {
                        out.push(field.trim().to_string());
                        return Ok(out);
                    }
                    Some(',') => break,
                    Some(c) => field.push(c),
                }
            }
            out.push(field.trim().to_string());
        }
    }
}

pub use crate::io::calendar::{calendar_seconds, civil_from_days, days_from_civil};

/// A frame time read from EXIF or a file name.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StampedTime {
    pub t: f64,
    /// The finest step the source can express, in seconds (1 for whole seconds).
    pub resolution_s: f64,
}

/// An EXIF date and time as seconds since 1970, read as if UTC (None: not a valid date).
pub(crate) fn exif_seconds(dt: &exif::DateTime) -> Option<f64> {
    calendar_seconds(
        dt.year as i64,
        dt.month as u32,
        dt.day as u32,
        dt.hour as u32,
        dt.minute as u32,
        dt.second as u32,
    )
}

/// The EXIF capture time of `path`: DateTimeOriginal + SubSecTimeOriginal, shifted to UTC by
/// OffsetTimeOriginal when present. `Ok(Err(reason))` when the file has no usable EXIF time.
pub fn exif_time(path: &Path) -> Result<std::result::Result<StampedTime, String>> {
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut r = std::io::BufReader::new(file);
    let exif = match exif::Reader::new().read_from_container(&mut r) {
        Ok(x) => x,
        Err(exif::Error::Io(e)) if e.kind() != std::io::ErrorKind::UnexpectedEof => {
            return Err(Error::io(path, e))
        }
        Err(exif::Error::NotFound(_)) => return Ok(Err("no EXIF data".into())),
        Err(e) => return Ok(Err(format!("unreadable EXIF ({e})"))),
    };
    let ascii = |tag: exif::Tag| -> Option<Vec<u8>> {
        match &exif.get_field(tag, exif::In::PRIMARY)?.value {
            exif::Value::Ascii(v) => v.first().cloned(),
            _ => None,
        }
    };
    let Some(dto) = ascii(exif::Tag::DateTimeOriginal) else {
        return Ok(Err("no EXIF DateTimeOriginal".into()));
    };
    let mut dt = match exif::DateTime::from_ascii(&dto) {
        Ok(d) => d,
        Err(e) => return Ok(Err(format!("bad EXIF DateTimeOriginal ({e})"))),
    };
    let mut resolution_s = 1.0;
    if let Some(sub) = ascii(exif::Tag::SubSecTimeOriginal) {
        let digits = sub.iter().take_while(|c| c.is_ascii_digit()).count().min(9);
        if dt.parse_subsec(&sub).is_ok() && digits > 0 {
            resolution_s = 1.0 / 10f64.powi(digits as i32);
        } else {
            dt.nanosecond = None;
        }
    }
    if let Some(off) = ascii(exif::Tag::OffsetTimeOriginal) {
        if let Err(e) = dt.parse_offset(&off) {
            return Ok(Err(format!("bad EXIF OffsetTimeOriginal ({e})")));
        }
    }
    let Some(base) = exif_seconds(&dt) else {
        return Ok(Err(format!(
            "EXIF DateTimeOriginal {dt} is not a valid date"
        )));
    };
    let t = base + dt.nanosecond.unwrap_or(0) as f64 * 1e-9
        - dt.offset.map_or(0.0, |m| m as f64 * 60.0);
    Ok(Ok(StampedTime { t, resolution_s }))
}

/// DJI's XMP `UTCAtExposure` of `path` (read from the file's first 512 KiB, where DJI writes
/// its XMP), or None when the file has none.
pub fn xmp_utc_time(path: &Path) -> Result<Option<StampedTime>> {
    use std::io::Read;
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut head = Vec::new();
    file.take(512 * 1024)
        .read_to_end(&mut head)
        .map_err(|e| Error::io(path, e))?;
    let m = crate::io::metadata::metadata_from_bytes(&head);
    Ok(match (m.capture_is_utc, m.capture_s, &m.capture_time) {
        (true, Some((t, resolution_s)), Some(s)) if s.ends_with('Z') => {
            Some(StampedTime { t, resolution_s })
        }
        _ => None,
    })
}

/// The time in a file stem, by the first of these patterns that matches:
/// 1. a date-time `YYYYMMDD?HHMMSS` (`?`: nothing, `_`, `-` or `T`; the fields must form a valid
///    date and time) anywhere in the stem, not inside a longer digit run, optionally followed by
///    a fraction: `.` and 1–9 digits, or `_`/`-` and exactly 3 digits (milliseconds);
/// 2. a number of milliseconds at the end of the stem: digits (optionally `.digits`) then `ms`.
pub fn file_name_time(stem: &str) -> Option<StampedTime> {
    date_time_in(stem.as_bytes()).or_else(|| millis_suffix(stem.as_bytes()))
}

fn digits_at(b: &[u8], i: usize, n: usize) -> Option<u32> {
    let s = b.get(i..i + n)?;
    if !s.iter().all(u8::is_ascii_digit) {
        return None;
    }
    Some(s.iter().fold(0u32, |a, &c| a * 10 + (c - b'0') as u32))
}

fn is_digit_at(b: &[u8], i: usize) -> bool {
    b.get(i).is_some_and(u8::is_ascii_digit)
}

fn date_time_in(b: &[u8]) -> Option<StampedTime> {
    for start in 0..b.len() {
        if !is_digit_at(b, start) || (start > 0 && is_digit_at(b, start - 1)) {
            continue;
        }
        if let Some(t) = date_time_at(b, start) {
            return Some(t);
        }
    }
    None
}

fn date_time_at(b: &[u8], i: usize) -> Option<StampedTime> {
    let y = digits_at(b, i, 4)?;
    let mo = digits_at(b, i + 4, 2)?;
    let d = digits_at(b, i + 6, 2)?;
    let mut j = i + 8;
    if matches!(b.get(j), Some(b'_' | b'-' | b'T')) {
        j += 1;
    }
    let h = digits_at(b, j, 2)?;
    let mi = digits_at(b, j + 2, 2)?;
    let s = digits_at(b, j + 4, 2)?;
    j += 6;
    if is_digit_at(b, j) {
        return None;
    }
    let base = calendar_seconds(y as i64, mo, d, h, mi, s)?;
    let (frac, resolution_s) = match b.get(j) {
        Some(b'.') => {
            let n = b[j + 1..].iter().take_while(|c| c.is_ascii_digit()).count();
            if (1..=9).contains(&n) {
                (
                    digits_at(b, j + 1, n)? as f64 / 10f64.powi(n as i32),
                    1.0 / 10f64.powi(n as i32),
                )
            } else {
                (0.0, 1.0)
            }
        }
        Some(b'_' | b'-') if digits_at(b, j + 1, 3).is_some() && !is_digit_at(b, j + 4) => {
            (digits_at(b, j + 1, 3)? as f64 / 1000.0, 1e-3)
        }
        _ => (0.0, 1.0),
    };
    Some(StampedTime {
        t: base + frac,
        resolution_s,
    })
}

fn millis_suffix(b: &[u8]) -> Option<StampedTime> {
    let num = b.strip_suffix(b"ms")?;
    let mut k = num.len();
    while k > 0 && (num[k - 1].is_ascii_digit() || num[k - 1] == b'.') {
        k -= 1;
    }
    let s = std::str::from_utf8(&num[k..]).ok()?;
    if s.is_empty() || !s.as_bytes()[0].is_ascii_digit() || s.ends_with('.') {
        return None;
    }
    let v: f64 = s.parse().ok()?;
    let decimals = s.split_once('.').map_or(0, |(_, f)| f.len());
    Some(StampedTime {
        t: v / 1000.0,
        resolution_s: 1e-3 / 10f64.powi(decimals as i32),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn civil_dates_round_trip_and_match_known_epochs() {
        assert_eq!(days_from_civil(1970, 1, 1), 0);
        assert_eq!(days_from_civil(2000, 3, 1), 11_017);
        // 2023-06-12 14:23:01 UTC is 1686579781 (`date -u -d @1686579781`).
        assert_eq!(
            calendar_seconds(2023, 6, 12, 14, 23, 1),
            Some(1_686_579_781.0)
        );
        for z in [-800_000i64, -1, 0, 59, 60, 365, 11_016, 19_520, 2_000_000] {
            let (y, m, d) = civil_from_days(z);
            assert_eq!(days_from_civil(y, m, d), z);
        }
        assert_eq!(calendar_seconds(2023, 2, 29, 0, 0, 0), None);
        assert!(calendar_seconds(2024, 2, 29, 0, 0, 0).is_some());
        assert_eq!(calendar_seconds(2023, 13, 1, 0, 0, 0), None);
        assert_eq!(calendar_seconds(2023, 1, 1, 24, 0, 0), None);
    }

    #[test]
    fn file_name_patterns() {
        let base = 1_686_579_781.0;
        let t = |s: &str| file_name_time(s).map(|x| (x.t, x.resolution_s));
        assert_eq!(t("T_20230612_142301_123"), Some((base + 0.123, 1e-3)));
        assert_eq!(t("IMG-20230612-142301.5"), Some((base + 0.5, 0.1)));
        assert_eq!(t("20230612T142301"), Some((base, 1.0)));
        // DJI: the trailing _0001 is a sequence number (4 digits), not milliseconds.
        assert_eq!(t("DJI_20230612142301_0001_T"), Some((base, 1.0)));
        // A sequence number before the stamp is skipped; an invalid date is not a stamp.
        assert_eq!(t("0007_20230612_142301_250"), Some((base + 0.25, 1e-3)));
        assert_eq!(t("x_20231312_142301"), None);
        // Inside a longer digit run: not a stamp.
        assert_eq!(t("120230612142301"), None);
        assert_eq!(t("202306121423011"), None);
        let (v, r) = t("frame_000123456ms").unwrap();
        assert!((v - 123.456).abs() < 1e-12 && r == 1e-3);
        let (v, r) = t("cam_12.5ms").unwrap();
        assert!((v - 0.0125).abs() < 1e-15 && (r - 1e-4).abs() < 1e-18);
        assert_eq!(t("frame_0001"), None);
        assert_eq!(t("ms"), None);
        assert_eq!(t("a.ms"), None);
    }

    #[test]
    fn csv_parsing_and_errors() {
        let rows = parse_times_csv(
            "\u{feff}path,timestamp\r\na.png,1.5\r\n\n\"b, c.png\" , 2\n\"q\"\"x.png\",-3e-1\n",
        )
        .unwrap();
        assert_eq!(
            rows,
            vec![
                CsvRow {
                    line: 2,
                    path: "a.png".into(),
                    t: 1.5
                },
                CsvRow {
                    line: 4,
                    path: "b, c.png".into(),
                    t: 2.0
                },
                CsvRow {
                    line: 5,
                    path: "q\"x.png".into(),
                    t: -0.3
                },
            ]
        );
        let err = |s: &str| parse_times_csv(s).unwrap_err();
        assert!(err("file,time\na,1\n").contains("header"));
        assert!(err("").contains("header"));
        assert!(err("path,timestamp\n").contains("no rows"));
        assert!(err("path,timestamp\na,1,2\n").contains("line 2"));
        assert!(err("path,timestamp\na,x\n").contains("`x` is not a time"));
        assert!(err("path,timestamp\na,inf\n").contains("not a time"));
        assert!(err("path,timestamp\na,1\na,2\n").contains("already listed on line 2"));
        assert!(err("path,timestamp\n\"a,1\n").contains("unterminated"));
        assert!(err("path,timestamp\n,1\n").contains("empty path"));
    }
}
