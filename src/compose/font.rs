//! A tiny bitmap font for legend labels: the digits, '.', '-', '°' and 'C', 7 rows tall, drawn
//! at an integer scale. Glyphs are this project's own, 5 columns at most; each row's bits are
//! left-aligned in the low 5 bits (bit 4 is the leftmost column).
use crate::image::Rgb8;

/// Glyph height in font pixels.
pub const HEIGHT: usize = 7;
/// Blank font columns between glyphs.
const SPACING: usize = 1;

struct Glyph {
    width: usize,
    rows: [u8; HEIGHT],
}

const fn g(width: usize, rows: [u8; HEIGHT]) -> Glyph {
    Glyph { width, rows }
}

const DIGITS: [Glyph; 10] = [
    g(
        5,
        [
            0b01110, 0b10001, 0b10011, 0b10101, 0b11001, 0b10001, 0b01110,
        ],
    ),
    g(
        5,
        [
            0b00100, 0b01100, 0b00100, 0b00100, 0b00100, 0b00100, 0b01110,
        ],
    ),
    g(
        5,
        [
            0b01110, 0b10001, 0b00001, 0b00010, 0b00100, 0b01000, 0b11111,
        ],
    ),
    g(
        5,
        [
            0b11111, 0b00010, 0b00100, 0b00010, 0b00001, 0b10001, 0b01110,
        ],
    ),
    g(
        5,
        [
            0b00010, 0b00110, 0b01010, 0b10010, 0b11111, 0b00010, 0b00010,
        ],
    ),
    g(
        5,
        [
            0b11111, 0b10000, 0b11110, 0b00001, 0b00001, 0b10001, 0b01110,
        ],
    ),
    g(
        5,
        [
            0b00110, 0b01000, 0b10000, 0b11110, 0b10001, 0b10001, 0b01110,
        ],
    ),
    g(
        5,
        [
            0b11111, 0b00001, 0b00010, 0b00100, 0b01000, 0b01000, 0b01000,
        ],
    ),
    g(
        5,
        [
            0b01110, 0b10001, 0b10001, 0b01110, 0b10001, 0b10001, 0b01110,
        ],
    ),
    g(
        5,
        [
            0b01110, 0b10001, 0b10001, 0b01111, 0b00001, 0b00010, 0b01100,
        ],
    ),
];
// Narrow glyphs keep their columns at the left (bit 4 downwards).
const DOT: Glyph = g(2, [0, 0, 0, 0, 0, 0b11000, 0b11000]);
const MINUS: Glyph = g(4, [0, 0, 0, 0b11110, 0, 0, 0]);
const DEGREE: Glyph = g(4, [0b01100, 0b10010, 0b01100, 0, 0, 0, 0]);
const C: Glyph = g(
    5,
    [
        0b01110, 0b10001, 0b10000, 0b10000, 0b10000, 0b10001, 0b01110,
    ],
);

fn glyph(c: char) -> Option<&'static Glyph> {
    match c {
        '0'..='9' => Some(&DIGITS[c as usize - '0' as usize]),
        '.' => Some(&DOT),
        '-' => Some(&MINUS),
        '°' => Some(&DEGREE),
        'C' => Some(&C),
        _ => None,
    }
}

/// Whether every character of `text` has a glyph.
pub fn supports(text: &str) -> bool {
    text.chars().all(|c| glyph(c).is_some())
}

/// Width in image pixels of `text` at `scale` (characters without a glyph take no room).
pub fn text_width(text: &str, scale: usize) -> usize {
    let cols: usize = text
        .chars()
        .filter_map(glyph)
        .map(|g| g.width + SPACING)
        .sum();
    cols.saturating_sub(SPACING) * scale
}

/// Draws `text` with its top-left corner at (x, y), each font pixel a `scale`×`scale` square in
/// `color`; whatever falls outside the image is clipped.
pub fn draw_text(img: &mut Rgb8, x: isize, y: isize, text: &str, scale: usize, color: [u8; 3]) {
    let s = scale.max(1) as isize;
    let mut pen = x;
    for g in text.chars().filter_map(glyph) {
        for (r, bits) in g.rows.iter().enumerate() {
            for c in 0..g.width {
                if bits & (0b10000 >> c) == 0 {
                    continue;
                }
                let (px, py) = (pen + c as isize * s, y + r as isize * s);
                fill(img, px, py, s, s, color);
            }
        }
        pen += (g.width + SPACING) as isize * s;
    }
}

/// Fills a w×h rectangle clipped to the image.
pub fn fill(img: &mut Rgb8, x: isize, y: isize, w: isize, h: isize, color: [u8; 3]) {
    let (iw, ih) = (img.width as isize, img.height as isize);
    let (x0, y0) = (x.max(0), y.max(0));
    let (x1, y1) = ((x + w).min(iw), (y + h).min(ih));
    for yy in y0..y1 {
        for xx in x0..x1 {
            img.set(xx as usize, yy as usize, color);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The glyph as drawn, one string per row ('#' = ink).
    fn render(text: &str) -> Vec<String> {
        let w = text_width(text, 1);
        let mut img = Rgb8::new(w, HEIGHT);
        draw_text(&mut img, 0, 0, text, 1, [255, 255, 255]);
        (0..HEIGHT)
            .map(|y| {
                (0..w)
                    .map(|x| if img.get(x, y)[0] > 0 { '#' } else { '.' })
                    .collect()
            })
            .collect()
    }

    #[test]
    fn digits_draw_their_bitmaps() {
        assert_eq!(
            render("1"),
            ["..#..", ".##..", "..#..", "..#..", "..#..", "..#..", ".###."]
        );
        assert_eq!(
            render("0-7"),
            [
                ".###.......#####",
                "#...#..........#",
                "#..##.........#.",
                "#.#.#.####...#..",
                "##..#.......#...",
                "#...#.......#...",
                ".###........#...",
            ]
            .map(String::from)
            .to_vec()
        );
        // Every digit differs from every other.
        let all: Vec<Vec<String>> = (0..10).map(|d| render(&d.to_string())).collect();
        for i in 0..10 {
            for j in 0..i {
                assert_ne!(all[i], all[j], "{i} vs {j}");
            }
        }
    }

    #[test]
    fn widths_scale_and_clipping() {
        assert_eq!(
            text_width("12.5°C", 1),
            5 + 1 + 5 + 1 + 2 + 1 + 5 + 1 + 4 + 1 + 5
        );
        assert_eq!(text_width("8", 3), 15);
        assert_eq!(text_width("", 2), 0);
        assert!(supports("-12.5°C") && !supports("12 K"));
        // Drawing partly or wholly outside a tiny image must not panic.
        let mut img = Rgb8::new(3, 2);
        draw_text(&mut img, -4, -3, "88.8°C", 2, [255, 0, 0]);
        draw_text(&mut img, 100, 100, "1", 1, [255, 0, 0]);
        draw_text(&mut Rgb8::new(0, 0), 0, 0, "1", 1, [1, 1, 1]);
        let mut big = Rgb8::new(20, 20);
        draw_text(&mut big, 0, 0, "1", 2, [255, 0, 0]);
        // the top row of "1" (column 2 at scale 2 -> pixels 4..6) is inked
        assert_eq!(big.get(4, 0), [255, 0, 0]);
        assert_eq!(big.get(5, 1), [255, 0, 0]);
        assert_eq!(big.get(3, 0), [0, 0, 0]);
    }
}
