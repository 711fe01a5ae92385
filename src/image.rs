//! Plain image buffers shared by every stage. Row-major, no padding, top-left origin.
//! Pixel coordinates: the centre of the top-left pixel is (0, 0), x right, y down.

/// A single-channel image.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Plane<T> {
    pub width: usize,
    pub height: usize,
    pub data: Vec<T>,
}

pub type Gray8 = Plane<u8>;
pub type Gray16 = Plane<u16>;

impl<T: Copy + Default> Plane<T> {
    pub fn new(width: usize, height: usize) -> Self {
        Plane {
            width,
            height,
            data: vec![T::default(); width * height],
        }
    }

    pub fn from_vec(width: usize, height: usize, data: Vec<T>) -> Self {
        assert_eq!(data.len(), width * height, "plane buffer size mismatch");
        Plane {
            width,
            height,
            data,
        }
    }

    #[inline]
    pub fn get(&self, x: usize, y: usize) -> T {
        self.data[y * self.width + x]
    }

    #[inline]
    pub fn set(&mut self, x: usize, y: usize, v: T) {
        self.data[y * self.width + x] = v;
    }

    /// The `w`×`h` window whose top-left pixel is (`x0`, `y0`); it must lie inside the plane.
    pub fn crop(&self, x0: usize, y0: usize, w: usize, h: usize) -> Self {
        assert!(
            x0 + w <= self.width && y0 + h <= self.height,
            "crop {w}x{h} at ({x0}, {y0}) outside a {}x{} plane",
            self.width,
            self.height
        );
        let mut data = Vec::with_capacity(w * h);
        for y in y0..y0 + h {
            let row = y * self.width + x0;
            data.extend_from_slice(&self.data[row..row + w]);
        }
        Plane {
            width: w,
            height: h,
            data,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.width == 0 || self.height == 0
    }
}

/// An interleaved 8-bit RGB image (R, G, B per pixel).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Rgb8 {
    pub width: usize,
    pub height: usize,
    pub data: Vec<u8>,
}

impl Rgb8 {
    pub fn new(width: usize, height: usize) -> Self {
        Rgb8 {
            width,
            height,
            data: vec![0; width * height * 3],
        }
    }

    pub fn from_vec(width: usize, height: usize, data: Vec<u8>) -> Self {
        assert_eq!(data.len(), width * height * 3, "rgb buffer size mismatch");
        Rgb8 {
            width,
            height,
            data,
        }
    }

    #[inline]
    pub fn get(&self, x: usize, y: usize) -> [u8; 3] {
        let i = (y * self.width + x) * 3;
        [self.data[i], self.data[i + 1], self.data[i + 2]]
    }

    #[inline]
    pub fn set(&mut self, x: usize, y: usize, c: [u8; 3]) {
        let i = (y * self.width + x) * 3;
        self.data[i..i + 3].copy_from_slice(&c);
    }

    pub fn from_gray(g: &Gray8) -> Self {
        let mut data = Vec::with_capacity(g.data.len() * 3);
        for &v in &g.data {
            data.extend_from_slice(&[v, v, v]);
        }
        Rgb8 {
            width: g.width,
            height: g.height,
            data,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.width == 0 || self.height == 0
    }
}

crate::named_enum! {
    /// What the numbers of a [`ThermalValues`] plane are.
    pub enum ValueUnit {
        Celsius = "celsius",
        Counts = "counts",
        Gray = "gray",
    }
}

/// The thermal frame as numbers with a unit: what spans and isotherms are stated in.
#[derive(Clone, Debug, PartialEq)]
pub struct ThermalValues {
    pub plane: Plane<f32>,
    pub unit: ValueUnit,
}

impl ThermalValues {
    pub fn celsius(t: Plane<f32>) -> Self {
        ThermalValues {
            plane: t,
            unit: ValueUnit::Celsius,
        }
    }

    pub fn counts(raw: &Gray16) -> Self {
        ThermalValues {
            plane: Plane::from_vec(
                raw.width,
                raw.height,
                raw.data.iter().map(|&v| v as f32).collect(),
            ),
            unit: ValueUnit::Counts,
        }
    }

    pub fn gray(g: &Gray8) -> Self {
        ThermalValues {
            plane: Plane::from_vec(
                g.width,
                g.height,
                g.data.iter().map(|&v| v as f32).collect(),
            ),
            unit: ValueUnit::Gray,
        }
    }
}
