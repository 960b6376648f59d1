//! Gaussian image pyramids for coarse-to-fine algorithms (Lucas–Kanade tracking).

use rayon::prelude::*;

use super::Plane;

/// Blur with the 5-tap binomial kernel `[1 4 6 4 1]/16` and keep every second
/// pixel. The output is `ceil(w/2) × ceil(h/2)`; sample `(x, y)` of the output
/// sits at `(2x, 2y)` of the input. Borders are clamped.
///
/// Each output row is one vertical pass over five contiguous input rows that
/// writes the even and the odd columns to two separate buffers, then the
/// horizontal taps read those contiguously (both passes vectorise); rows are
/// computed in parallel. On x86-64 CPUs with AVX2 the row kernel is compiled
/// a second time for AVX2 and chosen at run time.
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
    #[cfg(target_arch = "x86_64")]
    let avx2 = std::arch::is_x86_feature_detected!("avx2");
    out.data
        .par_chunks_mut(ow)
        .enumerate()
        .with_min_len(8)
        .for_each_init(
            || (vec![0f32; w], vec![0f32; ow], vec![0f32; w / 2]),
            |(tmp, even, odd), (oy, orow)| {
                let cy = 2 * oy as isize;
                let rows = [row(cy - 2), row(cy - 1), row(cy), row(cy + 1), row(cy + 2)];
                #[cfg(target_arch = "x86_64")]
                if avx2 {
                    // SAFETY: the CPU supports AVX2, checked above.
                    unsafe { downsample_row_avx2(rows, tmp, even, odd, orow) };
                    return;
                }
                downsample_row(rows, tmp, even, odd, orow);
            },
        );
    out
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn downsample_row_avx2(
    rows: [&[f32]; 5],
    tmp: &mut [f32],
    even: &mut [f32],
    odd: &mut [f32],
    out: &mut [f32],
) {
    downsample_row(rows, tmp, even, odd, out);
}

/// One output row from its five input rows (each `w` long): `tmp` holds `w`
/// values, `even` `ceil(w/2)`, `odd` `floor(w/2)`, `out` `ceil(w/2)`.
#[inline(always)]
fn downsample_row(
    rows: [&[f32]; 5],
    tmp: &mut [f32],
    even: &mut [f32],
    odd: &mut [f32],
    out: &mut [f32],
) {
    let w = rows[2].len();
    let half = w / 2;
    // Vertical taps over contiguous rows into `tmp`, then split into the
    // even and odd columns.
    let [r0, r1, r2, r3, r4] = rows;
    let taps = r0.iter().zip(r4).zip(r1.iter().zip(r3)).zip(r2);
    for (t, (((a, e), (b, d)), c)) in tmp.iter_mut().zip(taps) {
        *t = (a + e) * (1.0 / 16.0) + (b + d) * (4.0 / 16.0) + c * (6.0 / 16.0);
    }
    for ((pair, e), o) in tmp.chunks_exact(2).zip(even.iter_mut()).zip(odd.iter_mut()) {
        *e = pair[0];
        *o = pair[1];
    }
    if w % 2 == 1 {
        even[half] = tmp[w - 1];
    }
    let (ev, od): (&[f32], &[f32]) = (even, odd);
    // Input column x of the vertical result, clamped to the row.
    let at = |x: isize| {
        let x = x.clamp(0, w as isize - 1) as usize;
        if x.is_multiple_of(2) {
            ev[x / 2]
        } else {
            od[x / 2]
        }
    };
    let tap = |c: isize| {
        (at(c - 2) + at(c + 2)) * (1.0 / 16.0)
            + (at(c - 1) + at(c + 1)) * (4.0 / 16.0)
            + at(c) * (6.0 / 16.0)
    };
    let ow = out.len();
    // Interior columns need no clamping: output `ox` reads input columns
    // `2ox-2 ..= 2ox+2`, i.e. even[ox-1..=ox+1] and odd[ox-1..=ox].
    let lo = 1usize.min(ow);
    let hi = if w >= 3 { (w - 3) / 2 + 1 } else { 0 }.max(lo).min(ow);
    for (ox, o) in out.iter_mut().enumerate().take(lo) {
        *o = tap(2 * ox as isize);
    }
    if hi > lo {
        let (em, e0, ep) = (&ev[lo - 1..hi - 1], &ev[lo..hi], &ev[lo + 1..hi + 1]);
        let (om, o0) = (&od[lo - 1..hi - 1], &od[lo..hi]);
        let o = &mut out[lo..hi];
        for i in 0..o.len() {
            o[i] = (em[i] + ep[i]) * (1.0 / 16.0)
                + (om[i] + o0[i]) * (4.0 / 16.0)
                + e0[i] * (6.0 / 16.0);
        }
    }
    for (ox, o) in out.iter_mut().enumerate().skip(hi) {
        *o = tap(2 * ox as isize);
    }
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
