//! The sensor model of the traffic scene: `supersampling`² stratified
//! samples per pixel (n-rooks), the Gaussian optical point-spread, and the
//! seeded hash noise that textures the road and drives the sensor noise.

use vsynth_core::rng::SplitMix64;

/// n×n stratified sub-pixel offsets in `(-0.5, 0.5)²` with distinct columns and rows
/// (n-rooks): sample (i, j) sits in cell (i, j) of the n×n grid, at sub-cell (j, i).
pub(super) fn sample_pattern(n: u32) -> Vec<(f64, f64)> {
    let n = n.max(1) as usize;
    let nf = n as f64;
    let mut out = Vec::with_capacity(n * n);
    for j in 0..n {
        for i in 0..n {
            let sx = (i as f64 + (j as f64 + 0.5) / nf) / nf - 0.5;
            let sy = (j as f64 + (i as f64 + 0.5) / nf) / nf - 0.5;
            out.push((sx, sy));
        }
    }
    out
}

/// Normalised Gaussian taps of std-dev `sigma` pixels over `-r..=r`, `r = ⌈3σ⌉` ([1] when σ ≤ 0).
pub(super) fn psf_taps(sigma: f64) -> Vec<f64> {
    if !(sigma.is_finite() && sigma > 0.0) {
        return vec![1.0];
    }
    let r = (3.0 * sigma).ceil() as i64;
    let taps: Vec<f64> = (-r..=r)
        .map(|k| (-(k * k) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let sum: f64 = taps.iter().sum();
    taps.into_iter().map(|t| t / sum).collect()
}

/// Separable convolution of a `w`×`h` image (row order) with `taps`, edges replicated.
pub(super) fn convolve(img: &[[f64; 3]], w: usize, h: usize, taps: &[f64]) -> Vec<[f64; 3]> {
    if taps.len() <= 1 || w == 0 || h == 0 {
        return img.to_vec();
    }
    let r = (taps.len() / 2) as i64;
    let mut tmp = vec![[0.0; 3]; w * h];
    for y in 0..h {
        let row = &img[y * w..(y + 1) * w];
        for x in 0..w {
            let mut acc = [0.0; 3];
            for (k, t) in taps.iter().enumerate() {
                let xx = (x as i64 + k as i64 - r).clamp(0, w as i64 - 1) as usize;
                for c in 0..3 {
                    acc[c] += t * row[xx][c];
                }
            }
            tmp[y * w + x] = acc;
        }
    }
    let mut out = vec![[0.0; 3]; w * h];
    for y in 0..h {
        for (k, t) in taps.iter().enumerate() {
            let yy = (y as i64 + k as i64 - r).clamp(0, h as i64 - 1) as usize;
            let src = &tmp[yy * w..(yy + 1) * w];
            let dst = &mut out[y * w..(y + 1) * w];
            for (d, s) in dst.iter_mut().zip(src) {
                for c in 0..3 {
                    d[c] += t * s[c];
                }
            }
        }
    }
    out
}

/// A hash of `x` uniform in `[0, 1)`: the first draw of SplitMix64 seeded with `x`.
pub(super) fn unit(x: u64) -> f64 {
    SplitMix64::new(x).unit()
}

pub(super) fn value_noise(seed: u64, x: f64, y: f64) -> f64 {
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let (sx, sy) = (fx * fx * (3.0 - 2.0 * fx), fy * fy * (3.0 - 2.0 * fy));
    let g = |i: f64, j: f64| {
        unit(
            seed ^ ((i as i64 as u64).wrapping_mul(73_856_093))
                ^ ((j as i64 as u64).wrapping_mul(19_349_663)),
        )
    };
    let a = g(x0, y0);
    let b = g(x0 + 1.0, y0);
    let c = g(x0, y0 + 1.0);
    let d = g(x0 + 1.0, y0 + 1.0);
    (a * (1.0 - sx) + b * sx) * (1.0 - sy) + (c * (1.0 - sx) + d * sx) * sy
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sample_pattern_has_one_sample_per_sub_column_and_sub_row() {
        for n in 1..=5u32 {
            let p = sample_pattern(n);
            assert_eq!(p.len(), (n * n) as usize);
            let m = (n * n) as f64;
            let mut cols: Vec<i64> = p.iter().map(|s| ((s.0 + 0.5) * m).floor() as i64).collect();
            let mut rows: Vec<i64> = p.iter().map(|s| ((s.1 + 0.5) * m).floor() as i64).collect();
            cols.sort();
            rows.sort();
            let all: Vec<i64> = (0..(n * n) as i64).collect();
            assert_eq!(cols, all);
            assert_eq!(rows, all);
        }
        let t = psf_taps(0.5);
        assert_eq!(t.len(), 5);
        assert!((t.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert_eq!(psf_taps(0.0), vec![1.0]);
    }
}
