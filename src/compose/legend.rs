//! The colour-bar legend: the palette as a vertical bar, hot at the top, with tick labels in
//! the span's unit ("°C" after temperatures; counts and gray levels are plain numbers), on a
//! darkened box at the right edge of the composite, vertically centred.
//!
//! Layout at scale s = clamp(min(W, H) / 240, 1, 4) (font pixels per image pixel): margin 3s to
//! the image edge, padding 3s, bar 6s wide and H/2 tall, tick marks 2s long, labels 2s right of
//! them. n = clamp(bar height / (14s), 2, 5) ticks at equal steps from the span's low end
//! (bottom) to its high end (top); decimals: 0 for steps ≥ 5, 1 for ≥ 0.5, 2 for ≥ 0.05, else 3.
//! The box darkens what it covers to 30% (c·3/10) so the labels read on any scene. When the
//! layout does not fit, the scale drops; then the labels go; an image too small even for the
//! bar gets no legend (the report says so) — drawing never fails.
//!
//! Bar rows whose value lies in the isotherm are drawn in the isotherm's colour, as on the
//! cameras' own scales.
use super::font::{self, HEIGHT};
use super::isotherm::{Color, Isotherm};
use super::span::{ResolvedSpan, ValueUnit};
use crate::image::Rgb8;

/// Where the legend went and what it says, for the report.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LegendReport {
    /// The backing box, image pixels.
    pub x: usize,
    pub y: usize,
    pub width: usize,
    pub height: usize,
    pub scale: usize,
    /// Tick values, bottom (span low end) to top, and their labels (empty when they did not fit).
    pub ticks: Vec<f64>,
    pub labels: Vec<String>,
}

struct Layout {
    s: usize,
    bar_h: usize,
    labels: bool,
    box_w: usize,
    box_h: usize,
}

/// Labels of `n` ticks from lo to hi.
pub fn tick_labels(span: &ResolvedSpan, n: usize) -> (Vec<f64>, Vec<String>) {
    let n = if span.hi > span.lo { n.max(2) } else { 1 };
    let step = if n > 1 {
        (span.hi - span.lo) / (n - 1) as f64
    } else {
        0.0
    };
    let decimals = if n == 1 || step >= 5.0 {
        0
    } else if step >= 0.5 {
        1
    } else if step >= 0.05 {
        2
    } else {
        3
    };
    let values: Vec<f64> = (0..n).map(|k| span.lo + step * k as f64).collect();
    let labels = values
        .iter()
        .map(|&v| {
            let mut t = format!("{v:.decimals$}");
            // "-0.0" reads as a sign error on a scale.
            if t.starts_with('-') && t[1..].chars().all(|c| c == '0' || c == '.') {
                t.remove(0);
            }
            if span.unit == ValueUnit::Celsius {
                t.push_str("°C");
            }
            t
        })
        .collect();
    (values, labels)
}

fn ticks_for(bar_h: usize, s: usize) -> usize {
    (bar_h / (14 * s)).clamp(2, 5)
}

fn layout(w: usize, h: usize, span: &ResolvedSpan) -> Option<Layout> {
    let s0 = (w.min(h) / 240).clamp(1, 4);
    let try_fit = |s: usize, labels: bool| -> Option<Layout> {
        let (m, p, bw) = (3 * s, 3 * s, 6 * s);
        let text_h = if labels { HEIGHT * s } else { 0 };
        // The bar gets half the height, less when the box would not fit otherwise.
        let room = h.checked_sub(2 * m + 2 * p + text_h)?;
        let bar_h = (h / 2).min(room);
        if bar_h < 8 {
            return None;
        }
        let label_w = if labels {
            let (_, l) = tick_labels(span, ticks_for(bar_h, s));
            l.iter().map(|t| font::text_width(t, s)).max().unwrap_or(0) + 4 * s
        } else {
            0
        };
        let box_w = p + bw + label_w + p;
        let box_h = p + text_h + bar_h + p;
        (box_w + 2 * m <= w).then_some(Layout {
            s,
            bar_h,
            labels,
            box_w,
            box_h,
        })
    };
    (1..=s0)
        .rev()
        .find_map(|s| try_fit(s, true))
        .or_else(|| try_fit(1, false))
}

/// Draws the legend of `span` (palette `lut`) onto `img`; None when the image is too small.
pub fn draw_legend(
    img: &mut Rgb8,
    lut: &[[u8; 3]; 256],
    span: &ResolvedSpan,
    isotherm: Option<(&Isotherm, Color)>,
) -> Option<LegendReport> {
    let (w, h) = (img.width, img.height);
    let l = layout(w, h, span)?;
    let s = l.s;
    let (m, p, bw) = (3 * s, 3 * s, 6 * s);
    let (bx, by) = (w - m - l.box_w, (h - l.box_h) / 2);
    for y in by..by + l.box_h {
        for x in bx..bx + l.box_w {
            let c = img.get(x, y);
            img.set(x, y, c.map(|v| (v as u16 * 3 / 10) as u8));
        }
    }
    let text_h = if l.labels { HEIGHT * s } else { 0 };
    // The bar's top row sits half a label below the box's inner top, so the top label centres on it.
    let (bar_x, bar_y) = (bx + p, by + p + text_h / 2);
    let last = (l.bar_h - 1).max(1);
    for r in 0..l.bar_h {
        let f = (l.bar_h - 1 - r) as f64 / last as f64;
        let i = (255.0 * f).round() as u8;
        let mut c = lut[i as usize];
        if let Some((iso, col)) = isotherm {
            if iso.contains(span.value_at(i)) {
                c = col.0;
            }
        }
        font::fill(img, bar_x as isize, (bar_y + r) as isize, bw as isize, 1, c);
    }
    let (ticks, labels) = tick_labels(span, ticks_for(l.bar_h, s));
    let n = ticks.len();
    let white = [255, 255, 255];
    for (k, label) in labels.iter().enumerate() {
        let f = if n > 1 {
            k as f64 / (n - 1) as f64
        } else {
            0.5
        };
        let row = bar_y + ((1.0 - f) * (l.bar_h - 1) as f64).round() as usize;
        let tx = bar_x + bw;
        font::fill(
            img,
            tx as isize,
            row as isize,
            2 * s as isize,
            s as isize,
            white,
        );
        if l.labels {
            let ty = row as isize - (HEIGHT * s / 2) as isize;
            font::draw_text(img, (tx + 4 * s) as isize, ty, label, s, white);
        }
    }
    Some(LegendReport {
        x: bx,
        y: by,
        width: l.box_w,
        height: l.box_h,
        scale: s,
        ticks,
        labels: if l.labels { labels } else { Vec::new() },
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compose::Palette;

    fn span(lo: f64, hi: f64, unit: ValueUnit) -> ResolvedSpan {
        ResolvedSpan {
            rule: format!("{lo}:{hi}"),
            lo,
            hi,
            unit,
            below_fraction: 0.0,
            above_fraction: 0.0,
        }
    }

    #[test]
    fn bar_and_labels_are_drawn() {
        let lut = Palette::Iron.lut();
        let mut img = Rgb8::from_vec(640, 480, vec![200; 640 * 480 * 3]);
        let sp = span(20.0, 60.0, ValueUnit::Celsius);
        let r = draw_legend(&mut img, &lut, &sp, None).unwrap();
        let s = r.scale;
        assert_eq!(s, 2);
        assert_eq!(r.labels, ["20°C", "30°C", "40°C", "50°C", "60°C"]);
        assert!(r.x + r.width <= 640 && r.y + r.height <= 480 && r.x > 320);
        // The bar: hottest palette colour at its top, coldest at its bottom.
        let bar_x = r.x + 3 * s + 2;
        let top = r.y + 3 * s + HEIGHT * s / 2;
        let bottom = top + 240 - 1;
        assert_eq!(img.get(bar_x, top), lut[255]);
        assert_eq!(img.get(bar_x, bottom), lut[0]);
        assert_eq!(img.get(bar_x, (top + bottom) / 2), lut[128]);
        // The backing box darkens the scene; outside it nothing changes.
        assert_eq!(img.get(r.x + 1, r.y + 1), [60, 60, 60]);
        assert_eq!(img.get(r.x - 1, r.y), [200, 200, 200]);
        assert_eq!(img.get(10, 10), [200, 200, 200]);
        // Label ink (white) sits right of the bar, beside each tick.
        let label_x = r.x + 3 * s + 6 * s + 4 * s;
        let white_in = |y0: usize, y1: usize| {
            (y0..y1).any(|y| (label_x..r.x + r.width).any(|x| img.get(x, y) == [255; 3]))
        };
        assert!(white_in(bottom - 3 * s, bottom + 4 * s), "the bottom label");
        assert!(white_in(top - 3 * s, top + 4 * s), "the top label");
        // "60°C" is drawn with the font's glyphs: compare with the text drawn on its own.
        let (tw, th) = (font::text_width("60°C", s), HEIGHT * s);
        let mut solo = Rgb8::new(tw, th);
        font::draw_text(&mut solo, 0, 0, "60°C", s, [255; 3]);
        let ty = top - HEIGHT * s / 2;
        for y in 0..th {
            for x in 0..tw {
                let on = img.get(label_x + x, ty + y) == [255; 3];
                assert_eq!(on, solo.get(x, y) == [255; 3], "({x},{y})");
            }
        }
    }

    #[test]
    fn isotherm_rows_of_the_bar_take_its_colour() {
        let lut = Palette::Gray.lut();
        let mut img = Rgb8::new(400, 400);
        let sp = span(0.0, 100.0, ValueUnit::Celsius);
        let iso = Isotherm::Above(75.0);
        let r = draw_legend(&mut img, &lut, &sp, Some((&iso, Color([0, 255, 0])))).unwrap();
        let s = r.scale;
        let bar_x = r.x + 3 * s + 2;
        let top = r.y + 3 * s + HEIGHT * s / 2;
        assert_eq!(img.get(bar_x, top), [0, 255, 0]);
        assert_eq!(img.get(bar_x, top + 199), lut[0]);
        let green = (0..200)
            .filter(|&k| img.get(bar_x, top + k) == [0, 255, 0])
            .count();
        assert!((45..=55).contains(&green), "{green} of 200 rows");
    }

    #[test]
    fn scale_grows_with_the_image_and_labels_choose_decimals() {
        let lut = Palette::Iron.lut();
        let mut big = Rgb8::new(1920, 1080);
        let r = draw_legend(&mut big, &lut, &span(0.0, 255.0, ValueUnit::Gray), None).unwrap();
        assert_eq!(r.scale, 4);
        assert_eq!(r.labels, ["0", "64", "128", "191", "255"]);
        let (_, l) = tick_labels(&span(20.0, 22.0, ValueUnit::Celsius), 5);
        assert_eq!(l, ["20.0°C", "20.5°C", "21.0°C", "21.5°C", "22.0°C"]);
        let (_, l) = tick_labels(&span(-0.01, 0.01, ValueUnit::Counts), 3);
        assert_eq!(l, ["-0.010", "0.000", "0.010"]);
        let (_, l) = tick_labels(&span(-2.0, 2.0, ValueUnit::Counts), 5);
        assert_eq!(l, ["-2.0", "-1.0", "0.0", "1.0", "2.0"]);
        let (_, l) = tick_labels(&span(7.0, 7.0, ValueUnit::Celsius), 5);
        assert_eq!(l, ["7°C"]);
    }

    #[test]
    fn tiny_images_never_panic() {
        let lut = Palette::Iron.lut();
        let sp = span(-40.0, 150.0, ValueUnit::Celsius);
        for (w, h) in [
            (0, 0),
            (1, 1),
            (5, 5),
            (12, 30),
            (30, 12),
            (40, 40),
            (24, 64),
            (64, 24),
        ] {
            let mut img = Rgb8::new(w, h);
            if let Some(r) = draw_legend(&mut img, &lut, &sp, None) {
                assert!(r.x + r.width <= w && r.y + r.height <= h, "{w}x{h}: {r:?}");
            }
        }
        // 40×40 has room for a bar but not the labels.
        let r = draw_legend(&mut Rgb8::new(40, 40), &lut, &sp, None).unwrap();
        assert!(r.labels.is_empty());
        assert!(draw_legend(&mut Rgb8::new(5, 5), &lut, &sp, None).is_none());
    }
}
