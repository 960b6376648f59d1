//! Per-pixel colour time series of a static-camera clip, for
//! [`super::static_camera`] (thesis §4.3.4): the frames rearranged pixel-major
//! (structure of arrays: one contiguous run of `u8` per pixel and channel)
//! and the per-channel temporal median and MAD of eq. 4.19, read from a
//! 256-bin histogram instead of two selections.

use rayon::prelude::*;

/// Frames are padded to a multiple of this many values per channel, so scans
/// run over whole blocks.
pub use vsynth_core::lanes::LANES;

/// Pixels per work item of the transposition.
const CHUNK: usize = 64;

/// The `n` frames of a clip, pixel-major: channel `c` of pixel `j` over time
/// is `data[(3 * j + c) * stride..][..n]`, `stride` = `n` rounded up to
/// [`LANES`]; the padding is 0.
#[derive(Debug, Clone)]
pub struct PixelSeries {
    /// Frames.
    pub n: usize,
    /// Values per pixel and channel (`n` rounded up to [`LANES`]).
    pub stride: usize,
    /// Pixels.
    pub pixels: usize,
    data: Vec<u8>,
}

impl PixelSeries {
    /// Rearrange `frames` (each `3 × pixels` interleaved RGB bytes).
    pub fn from_frames(frames: &[&[u8]], pixels: usize) -> Self {
        let n = frames.len();
        let stride = n.div_ceil(LANES) * LANES;
        let mut data = vec![0u8; 3 * pixels * stride];
        data.par_chunks_mut(3 * stride * CHUNK)
            .enumerate()
            .for_each(|(ci, chunk)| {
                let j0 = ci * CHUNK;
                let count = chunk.len() / (3 * stride);
                for (t, f) in frames.iter().enumerate() {
                    let src = &f[3 * j0..3 * (j0 + count)];
                    for (q, &v) in src.iter().enumerate() {
                        chunk[q * stride + t] = v;
                    }
                }
            });
        Self {
            n,
            stride,
            pixels,
            data,
        }
    }

    /// Channel `c` of pixel `j` over time (`stride` values, the first `n` real).
    pub fn channel(&self, j: usize, c: usize) -> &[u8] {
        let o = (3 * j + c) * self.stride;
        &self.data[o..o + self.stride]
    }

    /// The three channels of pixel `j`.
    pub fn rgb(&self, j: usize) -> [&[u8]; 3] {
        [self.channel(j, 0), self.channel(j, 1), self.channel(j, 2)]
    }

    /// The colour of pixel `j` in frame `t`.
    pub fn at(&self, j: usize, t: usize) -> [u8; 3] {
        let o = 3 * j * self.stride + t;
        [
            self.data[o],
            self.data[o + self.stride],
            self.data[o + 2 * self.stride],
        ]
    }
}

/// The temporal median `m` of `values` (the element of rank `len / 2`, as
/// `select_nth_unstable(len / 2)` picks it) and the MAD, the value of the
/// same rank of `|v − m|`; `(0, 0)` for no values.
pub fn median_mad(values: &[u8]) -> (u8, u8) {
    if values.is_empty() {
        return (0, 0);
    }
    let mut hist = [0u32; 256];
    for &v in values {
        hist[v as usize] += 1;
    }
    // Rank `mid` (0-based): the smallest value with more than `mid` values ≤ it.
    let mid = (values.len() / 2) as u32;
    let mut below = 0u32;
    let mut m = 0usize;
    for (v, &c) in hist.iter().enumerate() {
        below += c;
        if below > mid {
            m = v;
            break;
        }
    }
    // The smallest d with more than `mid` values within d of m, growing
    // outwards from m.
    let mut within = hist[m];
    let mut d = 0usize;
    while within <= mid {
        d += 1;
        if d <= m {
            within += hist[m - d];
        }
        if m + d < 256 {
            within += hist[m + d];
        }
    }
    (m as u8, d as u8)
}

#[cfg(test)]
mod tests {
    use super::*;
    use vsynth_core::rng::SplitMix64;

    #[test]
    fn the_histogram_median_and_mad_equal_the_two_selections_on_random_data() {
        let mut rng = SplitMix64::new(20);
        for case in 0..2000 {
            let len = 1 + rng.below(300);
            // Narrow and wide spreads, clipped at both ends of the range.
            let centre = rng.below(256) as f64;
            let spread = [2.0, 20.0, 200.0][case % 3];
            let v: Vec<u8> = (0..len)
                .map(|_| (centre + spread * rng.normal()).round().clamp(0.0, 255.0) as u8)
                .collect();
            let mut s = v.clone();
            let mid = len / 2;
            let m = *s.select_nth_unstable(mid).1;
            for x in s.iter_mut() {
                *x = (*x as i16 - m as i16).unsigned_abs() as u8;
            }
            let mad = *s.select_nth_unstable(mid).1;
            assert_eq!(median_mad(&v), (m, mad), "case {case}: {v:?}");
        }
        assert_eq!(median_mad(&[]), (0, 0));
        assert_eq!(median_mad(&[0, 255]), (255, 255));
        assert_eq!(median_mad(&[7, 0, 255]), (7, 7));
    }

    #[test]
    fn the_series_hold_every_frame_of_every_pixel_and_zero_padding() {
        let (pixels, n) = (150, 21);
        let frames: Vec<Vec<u8>> = (0..n)
            .map(|t| (0..3 * pixels).map(|q| (q * 7 + t * 13) as u8).collect())
            .collect();
        let refs: Vec<&[u8]> = frames.iter().map(|f| f.as_slice()).collect();
        let s = PixelSeries::from_frames(&refs, pixels);
        assert_eq!((s.n, s.stride, s.pixels), (n, 32, pixels));
        for j in 0..pixels {
            for t in 0..n {
                let want = [0, 1, 2].map(|c| frames[t][3 * j + c]);
                assert_eq!(s.at(j, t), want, "pixel {j}, frame {t}");
                assert_eq!(s.rgb(j).map(|ch| ch[t]), want);
            }
            assert!(s.channel(j, 2)[n..].iter().all(|&v| v == 0));
        }
    }
}
