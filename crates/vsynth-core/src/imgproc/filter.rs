//! Separable linear filters on [`Plane`]s.

use super::Plane;

/// Normalised 1-D Gaussian kernel with radius `ceil(3σ)`.
pub fn gaussian_kernel(sigma: f32) -> Vec<f32> {
    if sigma <= 0.0 {
        return vec![1.0];
    }
    let r = (3.0 * sigma).ceil() as isize;
    let mut k: Vec<f32> = (-r..=r)
        .map(|i| (-(i * i) as f32 / (2.0 * sigma * sigma)).exp())
        .collect();
    let s: f32 = k.iter().sum();
    k.iter_mut().for_each(|v| *v /= s);
    k
}

/// Convolve with `kernel` horizontally then vertically (border clamped).
pub fn separable(plane: &Plane, kernel: &[f32]) -> Plane {
    let (w, h) = (plane.width, plane.height);
    let r = (kernel.len() / 2) as isize;
    let mut tmp = Plane::new(w, h, 0.0);
    for y in 0..h {
        for x in 0..w {
            let mut acc = 0.0;
            for (i, k) in kernel.iter().enumerate() {
                acc += k * plane.get_clamped(x as isize + i as isize - r, y as isize);
            }
            tmp.data[y * w + x] = acc;
        }
    }
    let mut out = Plane::new(w, h, 0.0);
    for y in 0..h {
        for x in 0..w {
            let mut acc = 0.0;
            for (i, k) in kernel.iter().enumerate() {
                acc += k * tmp.get_clamped(x as isize, y as isize + i as isize - r);
            }
            out.data[y * w + x] = acc;
        }
    }
    out
}

/// Gaussian blur with standard deviation `sigma` pixels.
pub fn gaussian_blur(plane: &Plane, sigma: f32) -> Plane {
    separable(plane, &gaussian_kernel(sigma))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaussian_blur_preserves_constant_images_and_mass_of_an_impulse() {
        let c = Plane::new(9, 7, 0.5);
        assert!(gaussian_blur(&c, 1.5)
            .data
            .iter()
            .all(|v| (v - 0.5).abs() < 1e-5));
        let mut imp = Plane::new(21, 21, 0.0);
        imp.set(10, 10, 1.0);
        let b = gaussian_blur(&imp, 1.0);
        let sum: f32 = b.data.iter().sum();
        assert!((sum - 1.0).abs() < 1e-4);
        assert!(b.get(10, 10) < 0.2 && b.get(10, 10) > b.get(11, 10));
    }
}
