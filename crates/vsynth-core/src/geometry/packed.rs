//! Bit-packed binary masks: 64 pixels per word, each row starting on a new
//! word, for masks that are mostly empty and handled many times (one per
//! frame, as in the clean-up of the thesis §4.3.4 segmentation): a dilation
//! costs a few word operations per 64 pixels, and the set
//! pixels are visited in raster order without scanning the empty ones.

use super::BinaryMask;

/// A `width × height` binary mask, row `y` in
/// `words[y * words_per_row .. (y + 1) * words_per_row]`, pixel `x` at bit
/// `x % 64` of word `x / 64` of its row. Bits past `width` are always 0.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PackedMask {
    width: usize,
    height: usize,
    words: Vec<u64>,
}

impl PackedMask {
    /// Words per row of a mask `width` pixels wide.
    pub fn words_per_row(width: usize) -> usize {
        width.div_ceil(64)
    }

    /// A mask whose word `i` of row `y` is `word(y, i)` (bits past `width` are dropped).
    pub fn from_fn(width: usize, height: usize, mut word: impl FnMut(usize, usize) -> u64) -> Self {
        let wpr = Self::words_per_row(width);
        let mut words = Vec::with_capacity(wpr * height);
        for y in 0..height {
            for i in 0..wpr {
                words.push(word(y, i) & Self::valid_bits(width, i));
            }
        }
        Self {
            width,
            height,
            words,
        }
    }

    /// The bits of word `i` of a row that hold pixels.
    fn valid_bits(width: usize, i: usize) -> u64 {
        let left = width - 64 * i;
        if left >= 64 {
            u64::MAX
        } else {
            (1u64 << left) - 1
        }
    }

    /// The packed form of `m`.
    pub fn from_mask(m: &BinaryMask) -> Self {
        let width = m.width;
        Self::from_fn(width, m.height, |y, i| {
            let row = &m.data[y * width..(y + 1) * width];
            row.iter()
                .skip(64 * i)
                .take(64)
                .enumerate()
                .fold(0u64, |w, (b, &v)| w | (u64::from(v) << b))
        })
    }

    /// The unpacked form.
    pub fn to_mask(&self) -> BinaryMask {
        BinaryMask::from_fn(self.width, self.height, |x, y| self.get(x, y))
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// All words, row after row.
    pub fn words(&self) -> &[u64] {
        &self.words
    }

    /// Value of pixel `(x, y)` (panics outside the mask, like slice indexing).
    #[inline]
    pub fn get(&self, x: usize, y: usize) -> bool {
        assert!(x < self.width, "x = {x} outside a mask {} wide", self.width);
        let w = self.words[y * Self::words_per_row(self.width) + x / 64];
        (w >> (x % 64)) & 1 == 1
    }

    /// Number of set pixels.
    pub fn count(&self) -> usize {
        self.words.iter().map(|w| w.count_ones() as usize).sum()
    }

    /// True when no pixel is set.
    pub fn is_empty(&self) -> bool {
        self.words.iter().all(|&w| w == 0)
    }

    /// Call `f(x, y)` for every set pixel, in raster order.
    pub fn for_each_set(&self, mut f: impl FnMut(usize, usize)) {
        let wpr = Self::words_per_row(self.width());
        for (k, &w) in self.words().iter().enumerate() {
            let mut bits = w;
            while bits != 0 {
                let x = 64 * (k % wpr) + bits.trailing_zeros() as usize;
                bits &= bits - 1;
                f(x, k / wpr);
            }
        }
    }

    /// Set every pixel within Chebyshev distance `r` of a set pixel: the
    /// same mask as [`super::dilate`] of the unpacked mask.
    pub fn dilate(&self, r: usize) -> Self {
        let wpr = Self::words_per_row(self.width);
        if wpr == 0 || r == 0 {
            return self.clone();
        }
        // Horizontal: r one-pixel steps, carrying bits across the words of a row.
        let mut rows = self.words.clone();
        let mut step = vec![0u64; wpr];
        for _ in 0..r {
            for row in rows.chunks_exact_mut(wpr) {
                for (i, s) in step.iter_mut().enumerate() {
                    let w = row[i];
                    let from_left = if i > 0 { row[i - 1] >> 63 } else { 0 };
                    let from_right = if i + 1 < wpr { row[i + 1] << 63 } else { 0 };
                    *s = (w | (w << 1) | from_left | (w >> 1) | from_right)
                        & Self::valid_bits(self.width, i);
                }
                row.copy_from_slice(&step);
            }
        }
        // Vertical: each row is the union of the rows within r.
        let h = self.height;
        let mut words = vec![0u64; wpr * h];
        for (y, out) in words.chunks_exact_mut(wpr).enumerate() {
            for src in rows[wpr * y.saturating_sub(r)..wpr * (y + r + 1).min(h)].chunks_exact(wpr) {
                for (o, &s) in out.iter_mut().zip(src) {
                    *o |= s;
                }
            }
        }
        Self {
            width: self.width,
            height: h,
            words,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::dilate;
    use crate::rng::SplitMix64;

    #[test]
    fn packing_round_trips_and_dilation_matches_the_unpacked_dilation() {
        let mut rng = SplitMix64::new(11);
        for (w, h) in [
            (1, 1),
            (5, 3),
            (63, 4),
            (64, 7),
            (65, 5),
            (130, 9),
            (200, 2),
        ] {
            for density in [0.0, 0.02, 0.2] {
                let m = BinaryMask::from_fn(w, h, |_, _| rng.unit() < density);
                let p = PackedMask::from_mask(&m);
                assert_eq!(p.to_mask(), m, "{w}×{h}");
                assert_eq!(p.count(), m.count());
                assert_eq!(p.is_empty(), m.count() == 0);
                let mut set = Vec::new();
                p.for_each_set(|x, y| set.push((x, y)));
                let want: Vec<(usize, usize)> = (0..h)
                    .flat_map(|y| (0..w).map(move |x| (x, y)))
                    .filter(|&(x, y)| m.get(x, y))
                    .collect();
                assert_eq!(set, want, "{w}×{h}");
                for r in 0..4 {
                    let d = p.dilate(r);
                    assert_eq!(d.to_mask(), dilate(&m, r), "{w}×{h}, r = {r}");
                    // No bit past the width is ever set.
                    assert_eq!(d.count(), dilate(&m, r).count());
                }
            }
        }
    }

    #[test]
    fn bits_past_the_width_are_dropped() {
        let p = PackedMask::from_fn(70, 2, |_, _| u64::MAX);
        assert_eq!(p.count(), 140);
        assert!(p.get(69, 1));
        assert_eq!(PackedMask::words_per_row(70), 2);
    }
}
