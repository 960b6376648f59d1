//! The single-channel float image type and conversions to/from RGB frames.

use crate::{CoreError, Frame};

/// A single-channel `f32` image in row-major order.
#[derive(Debug, Clone, PartialEq)]
pub struct Plane {
    pub width: usize,
    pub height: usize,
    pub data: Vec<f32>,
}

impl Plane {
    /// A plane filled with `value`.
    pub fn new(width: usize, height: usize, value: f32) -> Self {
        Self {
            width,
            height,
            data: vec![value; width * height],
        }
    }

    /// Wrap existing data; its length must be `width * height`.
    pub fn from_vec(width: usize, height: usize, data: Vec<f32>) -> Result<Self, CoreError> {
        if data.len() != width * height {
            return Err(CoreError::invalid(
                "data.len()",
                format!("{}", width * height),
                data.len(),
            ));
        }
        Ok(Self {
            width,
            height,
            data,
        })
    }

    #[inline]
    pub fn get(&self, x: usize, y: usize) -> f32 {
        self.data[y * self.width + x]
    }

    #[inline]
    pub fn set(&mut self, x: usize, y: usize, v: f32) {
        self.data[y * self.width + x] = v;
    }

    /// Value at integer coordinates clamped to the border.
    #[inline]
    pub fn get_clamped(&self, x: isize, y: isize) -> f32 {
        let xi = x.clamp(0, self.width as isize - 1) as usize;
        let yi = y.clamp(0, self.height as isize - 1) as usize;
        self.data[yi * self.width + xi]
    }

    /// Bilinear sample at real coordinates (pixel centres at integers), clamped to the border.
    pub fn sample(&self, x: f32, y: f32) -> f32 {
        let x0 = x.floor();
        let y0 = y.floor();
        let fx = x - x0;
        let fy = y - y0;
        let (xi, yi) = (x0 as isize, y0 as isize);
        let a = self.get_clamped(xi, yi);
        let b = self.get_clamped(xi + 1, yi);
        let c = self.get_clamped(xi, yi + 1);
        let d = self.get_clamped(xi + 1, yi + 1);
        (a * (1.0 - fx) + b * fx) * (1.0 - fy) + (c * (1.0 - fx) + d * fx) * fy
    }

    /// Luma (Rec. 601) of an RGB frame, scaled to 0..1.
    pub fn luma(frame: &Frame) -> Self {
        let data = frame
            .pixels()
            .map(|p| (0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32) / 255.0)
            .collect();
        Self {
            width: frame.width() as usize,
            height: frame.height() as usize,
            data,
        }
    }
}

/// Split an RGB frame into three planes scaled to 0..1.
pub fn planes_from_rgb(frame: &Frame) -> [Plane; 3] {
    let (w, h) = (frame.width() as usize, frame.height() as usize);
    let mut out = [
        Plane::new(w, h, 0.0),
        Plane::new(w, h, 0.0),
        Plane::new(w, h, 0.0),
    ];
    for (i, p) in frame.pixels().enumerate() {
        for c in 0..3 {
            out[c].data[i] = p[c] as f32 / 255.0;
        }
    }
    out
}

/// Merge three 0..1 planes of one size into an RGB frame (values clamped and rounded).
pub fn rgb_from_planes(planes: &[Plane; 3]) -> Frame {
    let (w, h) = (planes[0].width, planes[0].height);
    let mut out = Frame::new(w as u32, h as u32);
    for (i, p) in out.pixels_mut().enumerate() {
        for c in 0..3 {
            p[c] = (planes[c].data[i] * 255.0).round().clamp(0.0, 255.0) as u8;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bilinear_sample_interpolates_between_pixel_centres() {
        let p = Plane::from_vec(2, 1, vec![0.0, 1.0]).unwrap();
        assert!((p.sample(0.25, 0.0) - 0.25).abs() < 1e-6);
        assert_eq!(p.sample(-3.0, 0.0), 0.0);
        assert_eq!(p.sample(5.0, 0.0), 1.0);
    }

    #[test]
    fn rgb_round_trips_through_planes() {
        let f = Frame::from_fn(3, 2, |x, y| image::Rgb([x as u8 * 80, y as u8 * 100, 7]));
        assert_eq!(rgb_from_planes(&planes_from_rgb(&f)), f);
    }
}
