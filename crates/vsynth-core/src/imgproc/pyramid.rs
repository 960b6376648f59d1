//! Gaussian image pyramids for coarse-to-fine algorithms (Lucas–Kanade tracking).

use rayon::prelude::*;

use super::Plane;

/// Blur with the 5-tap binomial kernel `[1 4 6 4 1]/16` and keep every second
/// pixel. The output is `ceil(w/2) × ceil(h/2)`; sample `(x, y)` of the output
/// sits at `(2x, 2y)` of the input. Borders are clamped.
///
/// Each output row is one vertical pass over five contiguous input rows (which
/// autovectorises) followed by the horizontal taps at even columns; rows are
/// computed in parallel.
pub fn downsample(plane: &Plane) -> Plane {
    let (w, h) = (plane.width, plane.height);
    let (ow, oh) = (w.div_ceil(2), h.div_ceil(2));
    let mut out = Plane::new(ow, oh, 0.0);
    if ow == 0 || oh == 0 {
        return out;
    }
    let row = |y: isize| {
        let y = y.clamp(0, h as isize - 1) as usize;
        &plane.data[y * w..y * w + w]
    };
    out.data
        .par_chunks_mut(ow)
        .enumerate()
        .with_min_len(8)
        .for_each_init(
            || vec![0f32; w],
            |tmp, (oy, orow)| {
                let cy = 2 * oy as isize;
                let (r0, r1, r2, r3, r4) =
                    (row(cy - 2), row(cy - 1), row(cy), row(cy + 1), row(cy + 2));
                let rows = r0.iter().zip(r4).zip(r1.iter().zip(r3)).zip(r2);
                for (t, (((a, e), (b, d)), c)) in tmp.iter_mut().zip(rows) {
                    *t = (a + e) * (1.0 / 16.0) + (b + d) * (4.0 / 16.0) + c * (6.0 / 16.0);
                }
                let at = |x: isize| tmp[x.clamp(0, w as isize - 1) as usize];
                let tap = |c: isize| {
                    (at(c - 2) + at(c + 2)) * (1.0 / 16.0)
                        + (at(c - 1) + at(c + 1)) * (4.0 / 16.0)
                        + at(c) * (6.0 / 16.0)
                };
                // Interior columns need no clamping.
                let lo = 1usize.min(ow);
                let hi = if w >= 3 { (w - 3) / 2 + 1 } else { 0 }.max(lo).min(ow);
                for (ox, o) in orow.iter_mut().enumerate().take(lo) {
                    *o = tap(2 * ox as isize);
                }
                // Output `ox` reads `tmp[2ox-2 ..= 2ox+2]`.
                let windows = tmp[2 * lo - 2..].windows(5).step_by(2);
                for (o, t) in orow[lo..hi].iter_mut().zip(windows) {
                    *o = (t[0] + t[4]) * (1.0 / 16.0)
                        + (t[1] + t[3]) * (4.0 / 16.0)
                        + t[2] * (6.0 / 16.0);
                }
                for (ox, o) in orow.iter_mut().enumerate().skip(hi) {
                    *o = tap(2 * ox as isize);
                }
            },
        );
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

    /// The obvious per-pixel definition, to check the fast rows against.
    fn reference_downsample(p: &Plane) -> Plane {
        const K: [f32; 5] = [1.0, 4.0, 6.0, 4.0, 1.0];
        let (ow, oh) = (p.width.div_ceil(2), p.height.div_ceil(2));
        let mut out = Plane::new(ow, oh, 0.0);
        for oy in 0..oh {
            for ox in 0..ow {
                let mut acc = 0.0;
                for (j, kj) in K.iter().enumerate() {
                    for (i, ki) in K.iter().enumerate() {
                        acc += ki
                            * kj
                            * p.get_clamped(
                                2 * ox as isize + i as isize - 2,
                                2 * oy as isize + j as isize - 2,
                            );
                    }
                }
                out.set(ox, oy, acc / 256.0);
            }
        }
        out
    }

    #[test]
    fn fast_downsample_matches_the_per_pixel_definition_at_borders_and_odd_sizes() {
        for (w, h) in [(1, 1), (2, 3), (5, 4), (6, 6), (37, 21), (64, 9)] {
            let mut s = 7u32;
            let data = (0..w * h)
                .map(|_| {
                    s = s.wrapping_mul(1664525).wrapping_add(1013904223);
                    (s >> 8) as f32 / (1u32 << 24) as f32
                })
                .collect();
            let p = Plane::from_vec(w, h, data).unwrap();
            let (a, b) = (downsample(&p), reference_downsample(&p));
            assert_eq!((a.width, a.height), (b.width, b.height));
            for (x, y) in a.data.iter().zip(&b.data) {
                assert!((x - y).abs() < 1e-5, "{w}x{h}: {x} vs {y}");
            }
        }
    }
}
