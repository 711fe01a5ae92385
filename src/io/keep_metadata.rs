//! Outputs that keep their source's metadata, so photogrammetry and GIS tools can place them.
//!
//! - Composites (PNG, JPEG) get the RGB frame's EXIF block verbatim (GPS included) and its XMP
//!   packet (DJI's drone-dji fields included), through `img-parts`: it rewrites a JPEG's APP
//!   segments or a PNG's chunks without re-encoding the pixels. A PNG carries EXIF in an `eXIf`
//!   chunk and XMP in an `iTXt` chunk keyed `XML:com.adobe.xmp`.
//! - TIFFs (temperature maps, TIFF composites) are written with the `tiff` crate and get the
//!   source's fields as TIFF tags: Make, Model, an EXIF IFD (DateTimeOriginal, SubSecTimeOriginal,
//!   OffsetTimeOriginal, FocalLength, BodySerialNumber), a GPS IFD (GPSVersionID 2.3.0.0,
//!   latitude, longitude, altitude with their refs), the XMP packet (tag 700), and for
//!   temperatures GDAL's no-data (42113, "nan") and metadata (42112: the unit) tags.

use crate::image::{Plane, Rgb8};
use crate::io::metadata::{metadata_from_bytes, Metadata};
use crate::{Error, Result};
use img_parts::{Bytes, ImageEXIF};
use std::path::Path;
use tiff::encoder::{colortype, Rational, TiffEncoder};
use tiff::tags::Tag;

/// What an output keeps of a source file.
#[derive(Clone, Debug, Default)]
pub struct SourceMetadata {
    /// The EXIF block (TIFF structure, without JPEG's "Exif\0\0" prefix).
    pub exif: Option<Vec<u8>>,
    /// The XMP packet (`<x:xmpmeta>...</x:xmpmeta>`), only when it parses.
    pub xmp: Option<Vec<u8>>,
    pub fields: Metadata,
}

impl SourceMetadata {
    pub fn is_empty(&self) -> bool {
        self.exif.is_none() && self.xmp.is_none() && self.fields.is_empty()
    }
}

/// Reads what an output should keep of the file at `path` (None when it cannot be read).
pub fn read_source(path: &Path) -> Option<SourceMetadata> {
    std::fs::read(path).ok().map(|b| source_metadata(&b))
}

pub fn source_metadata(bytes: &[u8]) -> SourceMetadata {
    let exif = if bytes.starts_with(&[0xFF, 0xD8]) {
        crate::io::flir::jpeg_segments(bytes).ok().and_then(|segs| {
            segs.iter()
                .find(|s| s.marker == 0xE1 && s.payload.starts_with(b"Exif\0\0"))
                .map(|s| s.payload[6..].to_vec())
        })
    } else if bytes.starts_with(b"\x89PNG") {
        img_parts::png::Png::from_bytes(Bytes::copy_from_slice(bytes))
            .ok()
            .and_then(|p| p.exif())
            .map(|b| b.to_vec())
    } else {
        None
    };
    let xmp = xmp_packet(bytes);
    SourceMetadata {
        exif: exif.filter(|e| e.len() >= 8),
        xmp,
        fields: metadata_from_bytes(bytes),
    }
}

fn xmp_packet(bytes: &[u8]) -> Option<Vec<u8>> {
    let hay = crate::io::metadata::xmp_segment(bytes).unwrap_or(bytes);
    let start = crate::io::metadata::find(hay, b"<x:xmpmeta")?;
    let end_tag = b"</x:xmpmeta>";
    let len = crate::io::metadata::find(&hay[start..], end_tag)?;
    let x = &hay[start..start + len + end_tag.len()];
    let ok = std::str::from_utf8(x)
        .ok()
        .is_some_and(|t| roxmltree::Document::parse(t).is_ok());
    ok.then(|| x.to_vec())
}

const XMP_APP1: &[u8] = b"http://ns.adobe.com/xap/1.0/\0";
/// The most an APP1 segment holds after its length field.
const APP1_MAX: usize = 65_533;

/// `encoded` (a PNG or JPEG as written) with `src`'s EXIF and XMP added; other formats come
/// back unchanged. An XMP packet too large for one JPEG segment is left out.
pub fn embed(encoded: Vec<u8>, src: &SourceMetadata) -> Result<Vec<u8>> {
    if src.exif.is_none() && src.xmp.is_none() {
        return Ok(encoded);
    }
    let err = |e: img_parts::Error| Error::Processing(format!("cannot add metadata: {e}"));
    if encoded.starts_with(&[0xFF, 0xD8]) {
        let mut j = img_parts::jpeg::Jpeg::from_bytes(encoded.into()).map_err(err)?;
        j.set_exif(src.exif.clone().map(Bytes::from));
        if let Some(x) = src
            .xmp
            .as_ref()
            .filter(|x| x.len() + XMP_APP1.len() <= APP1_MAX)
        {
            let mut c = XMP_APP1.to_vec();
            c.extend_from_slice(x);
            let seg = img_parts::jpeg::JpegSegment::new_with_contents(
                img_parts::jpeg::markers::APP1,
                c.into(),
            );
            // After SOI's APP0/APP1 (EXIF) segments, before anything else.
            let segs = j.segments_mut();
            let pos = segs
                .iter()
                .position(|s| {
                    !(s.marker() == img_parts::jpeg::markers::APP0
                        || s.marker() == img_parts::jpeg::markers::APP1)
                })
                .unwrap_or(segs.len());
            segs.insert(pos, seg);
        }
        return Ok(j.encoder().bytes().to_vec());
    }
    if encoded.starts_with(b"\x89PNG") {
        let mut p = img_parts::png::Png::from_bytes(encoded.into()).map_err(err)?;
        p.set_exif(src.exif.clone().map(Bytes::from));
        if let Some(x) = &src.xmp {
            // iTXt: keyword, NUL, compression flag 0, method 0, empty language and translated
            // keyword (each NUL-terminated), then the UTF-8 text.
            let mut c = b"XML:com.adobe.xmp\0\0\0\0\0".to_vec();
            c.extend_from_slice(x);
            let chunk = img_parts::png::PngChunk::new(*b"iTXt", c.into());
            let chunks = p.chunks_mut();
            let pos = chunks.len().min(1);
            chunks.insert(pos, chunk);
        }
        return Ok(p.encoder().bytes().to_vec());
    }
    Ok(encoded)
}

fn rational(v: f64, d: u32) -> Rational {
    Rational {
        n: (v.abs() * d as f64).round().min(u32::MAX as f64) as u32,
        d,
    }
}

fn dms(v: f64) -> [Rational; 3] {
    let a = v.abs();
    let deg = a.floor();
    let min = ((a - deg) * 60.0).floor();
    let sec = (a - deg - min / 60.0) * 3600.0;
    [rational(deg, 1), rational(min, 1), rational(sec, 10_000)]
}

/// EXIF's `YYYY:MM:DD HH:MM:SS`, its sub-seconds and its offset from an ISO 8601 capture time.
fn exif_time(iso: &str) -> Option<(String, Option<String>, Option<String>)> {
    let b = iso.as_bytes();
    if b.len() < 19 {
        return None;
    }
    let base = format!(
        "{}:{}:{} {}",
        &iso[0..4],
        &iso[5..7],
        &iso[8..10],
        &iso[11..19]
    );
    let rest = &iso[19..];
    let (sub, zone) = match rest.strip_prefix('.') {
        Some(r) => {
            let n = r.bytes().take_while(u8::is_ascii_digit).count();
            (Some(r[..n].to_string()), &r[n..])
        }
        None => (None, rest),
    };
    let zone = match zone {
        "" => None,
        "Z" => Some("+00:00".to_string()),
        z => Some(z.to_string()),
    };
    Some((base, sub, zone))
}

/// Writes a one-image TIFF of `data` with `src`'s fields and the `extra` ASCII tags.
fn tiff_with_tags<C>(
    w: u32,
    h: u32,
    data: &[C::Inner],
    src: Option<&SourceMetadata>,
    extra: &[(u16, String)],
) -> Result<Vec<u8>>
where
    C: colortype::ColorType,
    [C::Inner]: tiff::encoder::TiffValue,
{
    let err = |e: tiff::TiffError| Error::Processing(format!("TIFF encoder: {e}"));
    let mut buf = std::io::Cursor::new(Vec::new());
    let mut enc = TiffEncoder::new(&mut buf).map_err(err)?;
    let m = src.map(|s| &s.fields);
    let mut exif_ifd = None;
    let mut gps_ifd = None;
    if let Some(m) = m {
        let t = m.capture_time.as_deref().and_then(exif_time);
        let has_exif = t.is_some() || m.focal_length_mm.is_some() || m.serial.is_some();
        if has_exif {
            let mut d = enc.extra_directory().map_err(err)?;
            if let Some((base, sub, zone)) = &t {
                d.write_tag(Tag::Unknown(36867), base.as_str())
                    .map_err(err)?;
                if let Some(s) = sub {
                    d.write_tag(Tag::Unknown(37521), s.as_str()).map_err(err)?;
                }
                if let Some(z) = zone {
                    d.write_tag(Tag::Unknown(36881), z.as_str()).map_err(err)?;
                }
            }
            if let Some(f) = m.focal_length_mm {
                d.write_tag(Tag::Unknown(37386), rational(f, 1000))
                    .map_err(err)?;
            }
            if let Some(s) = &m.serial {
                d.write_tag(Tag::Unknown(42033), s.as_str()).map_err(err)?;
            }
            exif_ifd = Some(d.finish_with_offsets().map_err(err)?.offset);
        }
        if let Some(g) = &m.gps {
            let mut d = enc.extra_directory().map_err(err)?;
            d.write_tag(Tag::Unknown(0), &[2u8, 3, 0, 0][..])
                .map_err(err)?;
            if let (Some(lat), Some(lon)) = (g.latitude, g.longitude) {
                d.write_tag(Tag::Unknown(1), if lat < 0.0 { "S" } else { "N" })
                    .map_err(err)?;
                d.write_tag(Tag::Unknown(2), &dms(lat)[..]).map_err(err)?;
                d.write_tag(Tag::Unknown(3), if lon < 0.0 { "W" } else { "E" })
                    .map_err(err)?;
                d.write_tag(Tag::Unknown(4), &dms(lon)[..]).map_err(err)?;
            }
            if let Some(a) = g.altitude_m {
                d.write_tag(Tag::Unknown(5), &[u8::from(a < 0.0)][..])
                    .map_err(err)?;
                d.write_tag(Tag::Unknown(6), rational(a, 1000))
                    .map_err(err)?;
            }
            gps_ifd = Some(d.finish_with_offsets().map_err(err)?.offset);
        }
    }
    let mut img = enc.new_image::<C>(w, h).map_err(err)?;
    {
        let d = img.encoder();
        if let Some(m) = m {
            if let Some(v) = &m.make {
                d.write_tag(Tag::Make, v.as_str()).map_err(err)?;
            }
            if let Some(v) = &m.model {
                d.write_tag(Tag::Model, v.as_str()).map_err(err)?;
            }
        }
        if let Some(x) = src.and_then(|s| s.xmp.as_ref()) {
            d.write_tag(Tag::Unknown(700), &x[..]).map_err(err)?;
        }
        if let Some(o) = exif_ifd {
            // LONG, not the IFD type: EXIF readers (kamadak-exif among them) expect LONG.
            d.write_tag(Tag::ExifDirectory, o).map_err(err)?;
        }
        if let Some(o) = gps_ifd {
            d.write_tag(Tag::GpsDirectory, o).map_err(err)?;
        }
        for (tag, v) in extra {
            d.write_tag(Tag::Unknown(*tag), v.as_str()).map_err(err)?;
        }
    }
    img.write_data(data).map_err(err)?;
    Ok(buf.into_inner())
}

/// A single-channel float32 TIFF of `t` (°C, or raw counts when `unit` says so) with the
/// source's metadata and GDAL's no-data and unit tags.
pub fn temps_tiff(t: &Plane<f32>, unit: &str, src: Option<&SourceMetadata>) -> Result<Vec<u8>> {
    let gdal = format!(
        "<GDALMetadata>\n  <Item name=\"UNITS\" sample=\"0\" role=\"unittype\">{unit}</Item>\n  \
         <Item name=\"DESCRIPTION\" sample=\"0\" role=\"description\">{}</Item>\n</GDALMetadata>",
        if unit == "counts" {
            "raw sensor counts"
        } else {
            "temperature"
        }
    );
    let extra = [(42112u16, gdal), (42113u16, "nan".to_string())];
    tiff_with_tags::<colortype::Gray32Float>(t.width as u32, t.height as u32, &t.data, src, &extra)
}

/// An RGB TIFF of `img` with the source's metadata.
pub fn rgb_tiff(img: &Rgb8, src: Option<&SourceMetadata>) -> Result<Vec<u8>> {
    tiff_with_tags::<colortype::RGB8>(img.width as u32, img.height as u32, &img.data, src, &[])
}

/// Writes the composite `img` to `path` (format by extension, atomically) with the EXIF, GPS
/// and XMP of `source` (the RGB frame's, [`source_metadata`]), when it has any.
pub fn write_composite(path: &Path, img: &Rgb8, source: Option<&SourceMetadata>) -> Result<()> {
    crate::io::write::write_bytes_atomic(path, &encode_composite(path, img, source)?)
}

/// The bytes [`write_composite`] would write (encoding apart from writing, so a batch can time
/// the two stages separately).
pub fn encode_composite(
    path: &Path,
    img: &Rgb8,
    source: Option<&SourceMetadata>,
) -> Result<Vec<u8>> {
    let Some(src) = source.filter(|s| !s.is_empty()) else {
        return crate::io::write::encode_image(path, img);
    };
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    if matches!(ext.as_deref(), Some("tif" | "tiff")) {
        rgb_tiff(img, Some(src))
    } else {
        embed(crate::io::write::encode_image(path, img)?, src)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exif_times_and_angles() {
        assert_eq!(
            exif_time("2022-07-23T07:12:22.872778Z"),
            Some((
                "2022:07:23 07:12:22".into(),
                Some("872778".into()),
                Some("+00:00".into())
            ))
        );
        assert_eq!(
            exif_time("2022-07-23T15:12:19+08:00"),
            Some(("2022:07:23 15:12:19".into(), None, Some("+08:00".into())))
        );
        let d = dms(-79.7649628);
        let back = d[0].n as f64 + d[1].n as f64 / 60.0 + d[2].n as f64 / d[2].d as f64 / 3600.0;
        assert!((back - 79.7649628).abs() < 1e-7, "{back}");
    }
}
