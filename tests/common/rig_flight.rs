//! A synthetic flight cut from ONE registered thermal/visible pair, for the rig-model tests: a
//! window moves over the pair, the thermal frame is a 1:1 crop of the infrared image and the
//! RGB frame is the visible image seen through a fixed rig homography G around the same window,
//! so every pair's true thermal -> RGB homography is G. Optionally the visible frames are made
//! low-light (darkened, with sensor noise), as at night. Test-data generation, not library code.
#![allow(dead_code)]
use irfuse::image::{Gray8, Rgb8};
use std::path::{Path, PathBuf};

pub struct RigFlightSpec {
    pub ir: PathBuf,
    pub vi: PathBuf,
    pub frames: usize,
    /// Thermal frame size (a 1:1 crop of the infrared image).
    pub thermal_size: (usize, usize),
    /// RGB frame size.
    pub rgb_size: (usize, usize),
    /// Scale of the rig, RGB px per thermal px, and its rotation (degrees).
    pub scale: f64,
    pub rotation_deg: f64,
    /// Where the thermal frame's centre lies from the RGB frame's, RGB px (the cameras'
    /// baseline and mounting: a real rig is not centred).
    pub offset: (f64, f64),
    /// Visible gain and Gaussian noise σ (gray levels): 1.0 / 0.0 leave it as it is.
    pub gain: f64,
    pub noise: f64,
    pub seed: u64,
    /// The pair's own registration, infrared px -> visible px (row-major; identity when the
    /// pair is exactly registered, else its verified correction).
    pub correction: [f64; 9],
}

impl RigFlightSpec {
    /// The tests' rig: 160×120 thermal, 320×240 RGB, scale 1.8, 1°, the thermal centre 20, −14
    /// RGB px off the RGB centre, seed 14; `low_light`: visible ×0.3 with noise σ 5.
    pub fn standard(
        ir: PathBuf,
        vi: PathBuf,
        frames: usize,
        low_light: bool,
        correction: [f64; 9],
    ) -> RigFlightSpec {
        RigFlightSpec {
            ir,
            vi,
            frames,
            thermal_size: (160, 120),
            rgb_size: (320, 240),
            scale: 1.8,
            rotation_deg: 1.0,
            offset: (20.0, -14.0),
            gain: if low_light { 0.3 } else { 1.0 },
            noise: if low_light { 5.0 } else { 0.0 },
            seed: 14,
            correction,
        }
    }

    /// The same flight through the held-out rig of docs/BATCH.md: scale 2.0, −1.5°, the thermal
    /// centre −18, +10 RGB px off, seed 31.
    pub fn on_second_rig(self) -> RigFlightSpec {
        RigFlightSpec {
            scale: 2.0,
            rotation_deg: -1.5,
            offset: (-18.0, 10.0),
            seed: 31,
            ..self
        }
    }
}

pub struct RigFlight {
    pub thermal: PathBuf,
    pub rgb: PathBuf,
    pub thermal_times: PathBuf,
    pub rgb_times: PathBuf,
    /// The true thermal -> RGB homography of every pair, row-major.
    pub truth: [[f64; 3]; 3],
    pub thermal_size: (usize, usize),
    /// The rig's scale, RGB px per thermal px: the flight's `--scale-hint`.
    pub scale: f64,
}

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e3779b97f4a7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58476d1ce4e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d049bb133111eb);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn gaussian(&mut self) -> f64 {
        let (u, v) = (self.next().max(1e-12), self.next());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

fn bilinear(img: &[f32], w: usize, h: usize, x: f64, y: f64) -> f32 {
    let x = x.clamp(0.0, (w - 1) as f64);
    let y = y.clamp(0.0, (h - 1) as f64);
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
    let a = img[y0 * w + x0] * (1.0 - fx) + img[y0 * w + x1] * fx;
    let b = img[y1 * w + x0] * (1.0 - fx) + img[y1 * w + x1] * fx;
    a * (1.0 - fy) + b * fy
}

fn gray_of(img: &Rgb8) -> Vec<f32> {
    img.data
        .chunks_exact(3)
        .map(|p| 0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32)
        .collect()
}

/// Writes the flight under `dir` (`thermal/`, `rgb/`, `thermal.csv`, `rgb.csv`).
pub fn write_rig_flight(dir: &Path, s: &RigFlightSpec) -> RigFlight {
    let ir = irfuse::io::read::load_rgb(&s.ir).expect("infrared image");
    let vi = irfuse::io::read::load_rgb(&s.vi).expect("visible image");
    assert_eq!(
        (ir.width, ir.height),
        (vi.width, vi.height),
        "a registered pair"
    );
    let (w, h) = (ir.width, ir.height);
    let (irg, vig) = (gray_of(&ir), gray_of(&vi));
    let (tw, th) = s.thermal_size;
    let (rw, rh) = s.rgb_size;
    // G: thermal px -> RGB px, a similarity centring the thermal window in the RGB frame.
    let (c, sn) = (
        s.rotation_deg.to_radians().cos() * s.scale,
        s.rotation_deg.to_radians().sin() * s.scale,
    );
    let (cx, cy) = (tw as f64 / 2.0, th as f64 / 2.0);
    let tx = rw as f64 / 2.0 + s.offset.0 - (c * cx - sn * cy);
    let ty = rh as f64 / 2.0 + s.offset.1 - (sn * cx + c * cy);
    let g = [[c, -sn, tx], [sn, c, ty], [0.0, 0.0, 1.0]];
    let det = c * c + sn * sn;
    let inv = |qx: f64, qy: f64| {
        let (dx, dy) = (qx - tx, qy - ty);
        ((c * dx + sn * dy) / det, (-sn * dx + c * dy) / det)
    };
    // The RGB frame's footprint around the window, in thermal px, bounds the path.
    let mut lo = (0.0f64, 0.0f64);
    let mut hi = (tw as f64, th as f64);
    for (qx, qy) in [
        (0.0, 0.0),
        (rw as f64, 0.0),
        (0.0, rh as f64),
        (rw as f64, rh as f64),
    ] {
        let (x, y) = inv(qx, qy);
        lo = (lo.0.min(x), lo.1.min(y));
        hi = (hi.0.max(x), hi.1.max(y));
    }
    // A margin for the correction's few pixels.
    let (x_min, x_max) = (-lo.0 + 16.0, w as f64 - hi.0 - 16.0);
    let (y_min, y_max) = (-lo.1 + 16.0, h as f64 - hi.1 - 16.0);
    assert!(x_max > x_min && y_max > y_min, "the frames fit the pair");
    let mut rng = Rng(s.seed);
    let (tdir, rdir) = (dir.join("thermal"), dir.join("rgb"));
    std::fs::create_dir_all(&tdir).unwrap();
    std::fs::create_dir_all(&rdir).unwrap();
    let mut tcsv = String::from("path,timestamp\n");
    let mut rcsv = String::from("path,timestamp\n");
    for k in 0..s.frames {
        let f = k as f64 / (s.frames.max(2) - 1) as f64;
        // A sweep across the pair with a sideways wobble (whole pixels: the crop is 1:1).
        let ox = (x_min + f * (x_max - x_min)).round();
        let wob = 0.5 + 0.35 * (f * std::f64::consts::TAU * 1.5).sin();
        let oy = (y_min + wob * (y_max - y_min)).round();
        let mut t = Gray8::new(tw, th);
        for y in 0..th {
            for x in 0..tw {
                let v = irg[(y + oy as usize) * w + x + ox as usize];
                t.data[y * tw + x] = v.round().clamp(0.0, 255.0) as u8;
            }
        }
        let mut r = Rgb8::new(rw, rh);
        for y in 0..rh {
            for x in 0..rw {
                let (px, py) = inv(x as f64, y as f64);
                let (ix, iy) = (px + ox, py + oy);
                let m = &s.correction;
                let z = m[6] * ix + m[7] * iy + m[8];
                let vx = (m[0] * ix + m[1] * iy + m[2]) / z;
                let vy = (m[3] * ix + m[4] * iy + m[5]) / z;
                let v = bilinear(&vig, w, h, vx, vy) as f64;
                let v = (s.gain * v + s.noise * rng.gaussian())
                    .round()
                    .clamp(0.0, 255.0) as u8;
                r.set(x, y, [v, v, v]);
            }
        }
        let (tp, rp) = (
            tdir.join(format!("T_{k:05}.png")),
            rdir.join(format!("V_{k:05}.png")),
        );
        irfuse::io::write::write_gray_atomic(&tp, &t).unwrap();
        irfuse::io::write::write_image_atomic(&rp, &r).unwrap();
        let time = 10.0 + k as f64;
        tcsv.push_str(&format!("{},{time:.6}\n", tp.display()));
        rcsv.push_str(&format!("{},{time:.6}\n", rp.display()));
    }
    let (tc, rc) = (dir.join("thermal.csv"), dir.join("rgb.csv"));
    std::fs::write(&tc, tcsv).unwrap();
    std::fs::write(&rc, rcsv).unwrap();
    RigFlight {
        thermal: tdir,
        rgb: rdir,
        thermal_times: tc,
        rgb_times: rc,
        truth: g,
        thermal_size: (tw, th),
        scale: s.scale,
    }
}
