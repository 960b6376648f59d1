//! Gaussian image pyramids for coarse-to-fine algorithms (Lucas–Kanade tracking).

use super::Plane;

/// Blur with the 5-tap binomial kernel `[1 4 6 4 1]/16` and keep every second
/// pixel. The output is `ceil(w/2) × ceil(h/2)`; sample `(x, y)` of the output
/// sits at `(2x, 2y)` of the input.
pub fn downsample(plane: &Plane) -> Plane {
    const K: [f32; 5] = [1.0 / 16.0, 4.0 / 16.0, 6.0 / 16.0, 4.0 / 16.0, 1.0 / 16.0];
    let (w, h) = (plane.width, plane.height);
    let (ow, oh) = (w.div_ceil(2), h.div_ceil(2));
    // Horizontal pass at output columns only.
    let mut tmp = Plane::new(ow, h, 0.0);
    for y in 0..h {
        for ox in 0..ow {
            let cx = (2 * ox) as isize;
            let mut acc = 0.0;
            for (i, k) in K.iter().enumerate() {
                acc += k * plane.get_clamped(cx + i as isize - 2, y as isize);
            }
            tmp.data[y * ow + ox] = acc;
        }
    }
    let mut out = Plane::new(ow, oh, 0.0);
    for oy in 0..oh {
        let cy = (2 * oy) as isize;
        for ox in 0..ow {
            let mut acc = 0.0;
            for (i, k) in K.iter().enumerate() {
                acc += k * tmp.get_clamped(ox as isize, cy + i as isize - 2);
            }
            out.data[oy * ow + ox] = acc;
        }
    }
    out
}

/// A Gaussian pyramid: level 0 is the input, each further level half the size.
#[derive(Debug, Clone)]
pub struct Pyramid {
    pub levels: Vec<Plane>,
}

impl Pyramid {
    /// Build up to `levels` levels (at least one), stopping early when a level
    /// would be smaller than 8 pixels on a side.
    pub fn new(plane: Plane, levels: usize) -> Self {
        let mut out = vec![plane];
        while out.len() < levels.max(1) {
            let Some(last) = out.last() else { break };
            if last.width < 16 || last.height < 16 {
                break;
            }
            let next = downsample(last);
            out.push(next);
        }
        Self { levels: out }
    }

    pub fn len(&self) -> usize {
        self.levels.len()
    }

    pub fn is_empty(&self) -> bool {
        self.levels.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pyramid_halves_each_level_and_keeps_constant_images_constant() {
        let p = Pyramid::new(Plane::new(100, 61, 0.3), 4);
        let dims: Vec<_> = p.levels.iter().map(|l| (l.width, l.height)).collect();
        assert_eq!(dims, vec![(100, 61), (50, 31), (25, 16), (13, 8)]);
        assert!(p.levels[3].data.iter().all(|v| (v - 0.3).abs() < 1e-6));
    }

    #[test]
    fn downsampled_sample_sits_at_twice_its_coordinates() {
        // A linear ramp survives the symmetric kernel exactly away from borders.
        let p = Plane::from_vec(32, 32, (0..1024).map(|i| (i % 32) as f32).collect()).unwrap();
        let d = downsample(&p);
        assert!((d.get(5, 5) - 10.0).abs() < 1e-4);
    }
}
