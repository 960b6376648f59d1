//! A cheap upper bound on the visits of the multi-modal test
//! ([`super::multimodal`], step 5 of [`super::static_camera`]): most of the
//! tests that fail are actors in front of dynamic background, and proving
//! that they fail used to mean scanning the whole neighbourhood.
//!
//! The time axis is cut into aligned windows of `run_gap + 1` frames. Two
//! visits (runs of matching frames separated by more than `run_gap` frames)
//! cannot start in the same window: their first frames would be at most
//! `run_gap` apart. So the number of visits of a colour is at most the number
//! of windows in which *some* pixel of the neighbourhood comes within the
//! channel reach of it, and per window the colour bounding box of the
//! neighbourhood (per-pixel window bounds, then a separable min/max filter
//! over the `(2r + 1)²` square) tells which windows can. A test with fewer
//! such windows than `min_runs` fails without a scan; the statistic is the
//! same as with the scan.

use rayon::prelude::*;

use super::series::PixelSeries;

/// Per pixel and window, the per-channel minimum and maximum of the colours
/// of the pixel's neighbourhood (its in-bounds `(2r + 1)²` square).
pub struct WindowBounds {
    /// Frames per window (`run_gap + 1`).
    frames: usize,
    /// Windows (`n / frames`, rounded up).
    windows: usize,
    /// Minima, `3 · windows` per pixel (window-major, then channel).
    lo: Vec<u8>,
    /// Maxima, the same layout.
    hi: Vec<u8>,
}

impl WindowBounds {
    /// The bounds of `series` (`width` pixels per row) for neighbourhoods of
    /// `radius` and visits separated by more than `run_gap` frames.
    pub fn new(series: &PixelSeries, width: usize, radius: usize, run_gap: usize) -> Self {
        let n = series.n;
        let frames = (run_gap + 1).min(n.max(1));
        let windows = n.div_ceil(frames);
        let row = 3 * windows;
        let pixels = series.pixels;
        let height = pixels / width.max(1);
        // The pixel's own bounds.
        let mut lo = vec![0u8; pixels * row];
        let mut hi = vec![0u8; pixels * row];
        lo.par_chunks_mut(row)
            .zip(hi.par_chunks_mut(row))
            .enumerate()
            .for_each(|(j, (lo, hi))| {
                for c in 0..3 {
                    let ch = &series.channel(j, c)[..n];
                    for (w, block) in ch.chunks(frames).enumerate() {
                        let (a, b) = block
                            .iter()
                            .fold((u8::MAX, 0u8), |(a, b), &v| (a.min(v), b.max(v)));
                        lo[3 * w + c] = a;
                        hi[3 * w + c] = b;
                    }
                }
            });
        if radius > 0 {
            for (buf, min) in [(&mut lo, true), (&mut hi, false)] {
                let across = filter(buf, height, width, row, radius, min);
                *buf = filter(&across, 1, height, width * row, radius, min);
            }
        }
        Self {
            frames,
            windows,
            lo,
            hi,
        }
    }

    /// Whether colour `p` can have `min_runs` visits at pixel `j` outside
    /// the frames `skip` (half-open): the number of windows not inside `skip`
    /// whose neighbourhood box, widened by `reach`, holds `p`, is at least
    /// `min_runs`. `false` proves the test fails.
    pub fn may_visit(
        &self,
        j: usize,
        p: [u8; 3],
        reach: [u8; 3],
        skip: (usize, usize),
        n: usize,
        min_runs: usize,
    ) -> bool {
        if min_runs == 0 {
            return true;
        }
        let row = 3 * self.windows;
        let (lo, hi) = (
            &self.lo[j * row..(j + 1) * row],
            &self.hi[j * row..(j + 1) * row],
        );
        let mut found = 0usize;
        for w in 0..self.windows {
            let (a, b) = (w * self.frames, ((w + 1) * self.frames).min(n));
            if a >= skip.0 && b <= skip.1 {
                continue;
            }
            let near = (0..3).all(|c| {
                p[c] >= lo[3 * w + c].saturating_sub(reach[c])
                    && p[c] <= hi[3 * w + c].saturating_add(reach[c])
            });
            if near {
                found += 1;
                if found >= min_runs {
                    return true;
                }
            }
        }
        false
    }
}

/// Elementwise min (or max) of each item with its `r` neighbours on both
/// sides along its line: `buf` is `lines × per_line` items of `item` bytes.
/// Rows of pixels: one line per image row, an item per pixel; columns: one
/// line of `height` items, each a whole image row.
fn filter(buf: &[u8], lines: usize, per_line: usize, item: usize, r: usize, min: bool) -> Vec<u8> {
    let mut out = vec![0u8; buf.len()];
    out.par_chunks_mut(item)
        .take(lines * per_line)
        .enumerate()
        .for_each(|(idx, dst)| {
            let (line, pos) = (idx / per_line, idx % per_line);
            let at = |k: usize| &buf[(line * per_line + k) * item..][..item];
            dst.copy_from_slice(at(pos));
            for k in pos.saturating_sub(r)..(pos + r + 1).min(per_line) {
                combine(dst, at(k), min);
            }
        });
    out
}

fn combine(dst: &mut [u8], src: &[u8], min: bool) {
    if min {
        for (d, &s) in dst.iter_mut().zip(src) {
            *d = (*d).min(s);
        }
    } else {
        for (d, &s) in dst.iter_mut().zip(src) {
            *d = (*d).max(s);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_boxes_hold_every_colour_of_the_neighbourhood_in_the_window_and_no_more() {
        // 4×3 pixels, 10 frames, windows of 4 frames (run_gap 3).
        let (w, h, n) = (4, 3, 10);
        let frames: Vec<Vec<u8>> = (0..n)
            .map(|t| {
                (0..w * h)
                    .flat_map(|j| {
                        [
                            (10 * j + t) as u8,
                            (200 - 7 * j - t) as u8,
                            ((j * 31 + t * 17) % 256) as u8,
                        ]
                    })
                    .collect()
            })
            .collect();
        let raw: Vec<&[u8]> = frames.iter().map(|f| f.as_slice()).collect();
        let series = PixelSeries::from_frames(&raw, w * h);
        let b = WindowBounds::new(&series, w, 1, 3);
        assert_eq!((b.frames, b.windows), (4, 3));
        for j in 0..w * h {
            let (x, y) = ((j % w) as isize, (j / w) as isize);
            for win in 0..3 {
                for c in 0..3 {
                    let mut vals = Vec::new();
                    for k in 0..w * h {
                        let (kx, ky) = ((k % w) as isize, (k / w) as isize);
                        if (kx - x).abs() <= 1 && (ky - y).abs() <= 1 {
                            for f in frames.iter().skip(4 * win).take(4) {
                                vals.push(f[3 * k + c]);
                            }
                        }
                    }
                    let lo = *vals.iter().min().unwrap();
                    let hi = *vals.iter().max().unwrap();
                    assert_eq!(b.lo[j * 9 + 3 * win + c], lo, "pixel {j} window {win}");
                    assert_eq!(b.hi[j * 9 + 3 * win + c], hi, "pixel {j} window {win}");
                }
            }
        }
    }

    #[test]
    fn a_colour_seen_in_fewer_windows_than_the_runs_asked_cannot_visit() {
        // One pixel, 12 frames: grey 50 except frames 0 and 9, grey 200.
        let n = 12;
        let frames: Vec<Vec<u8>> = (0..n)
            .map(|t| vec![if t == 0 || t == 9 { 200 } else { 50 }; 3])
            .collect();
        let raw: Vec<&[u8]> = frames.iter().map(|f| f.as_slice()).collect();
        let series = PixelSeries::from_frames(&raw, 1);
        let b = WindowBounds::new(&series, 1, 0, 3);
        let reach = [5; 3];
        // 200 is near in windows 0 and 2 only.
        assert!(b.may_visit(0, [200; 3], reach, (0, 0), n, 2));
        assert!(!b.may_visit(0, [200; 3], reach, (0, 0), n, 3));
        // With window 2 skipped, one window is left.
        assert!(!b.may_visit(0, [200; 3], reach, (8, 12), n, 2));
        // 50 is near every window. 120 is in the boxes (50..200) of windows
        // 0 and 2 although no frame has it: a bound, not an exact count.
        assert!(b.may_visit(0, [50; 3], reach, (0, 0), n, 3));
        assert!(b.may_visit(0, [120; 3], reach, (0, 0), n, 2));
        assert!(!b.may_visit(0, [120; 3], reach, (0, 0), n, 3));
        assert!(b.may_visit(0, [7; 3], reach, (0, 0), n, 0));
    }
}
