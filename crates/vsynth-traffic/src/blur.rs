//! The workspace's blurs: fast Gaussian approximations for sprite-sized
//! planes (an exact separable Gaussian is too slow per frame): repeated
//! binomial `[1 2 1]/4` passes (variance ½ each) for mask softening, and three
//! running-sum box passes (cost independent of σ) for the wide fill around
//! sprites.

use vsynth_core::imgproc::Plane;

fn binomial_pass(p: &mut Plane, tmp: &mut Vec<f32>) {
    let (w, h) = (p.width, p.height);
    if w == 0 || h == 0 {
        return;
    }
    tmp.resize(w * h, 0.0);
    for y in 0..h {
        let r = &p.data[y * w..(y + 1) * w];
        let o = &mut tmp[y * w..(y + 1) * w];
        for x in 0..w {
            let l = r[x.saturating_sub(1)];
            let rr = r[(x + 1).min(w - 1)];
            o[x] = 0.25 * l + 0.5 * r[x] + 0.25 * rr;
        }
    }
    for y in 0..h {
        let up = y.saturating_sub(1);
        let dn = (y + 1).min(h - 1);
        for x in 0..w {
            p.data[y * w + x] =
                0.25 * tmp[up * w + x] + 0.5 * tmp[y * w + x] + 0.25 * tmp[dn * w + x];
        }
    }
}

/// Approximate a Gaussian of `sigma` by `round(2σ²)` binomial passes (border clamped).
pub fn soften(p: &mut Plane, sigma: f32) {
    let passes = (2.0 * sigma * sigma).round() as usize;
    let mut tmp = Vec::new();
    for _ in 0..passes.min(64) {
        binomial_pass(p, &mut tmp);
    }
}

fn box_1d(src: &[f32], dst: &mut [f32], n: usize, stride: usize, r: usize) {
    // Running sum with clamped borders.
    let at = |i: isize| src[(i.clamp(0, n as isize - 1) as usize) * stride];
    let norm = 1.0 / (2 * r + 1) as f32;
    let mut acc = 0.0f32;
    for i in -(r as isize)..=(r as isize) {
        acc += at(i);
    }
    for i in 0..n {
        dst[i * stride] = acc * norm;
        acc += at(i as isize + r as isize + 1) - at(i as isize - r as isize);
    }
}

/// Approximate a Gaussian of `sigma` by three box passes per axis.
pub fn box_blur3(p: &Plane, sigma: f32) -> Plane {
    let (w, h) = (p.width, p.height);
    let mut a = p.clone();
    if w == 0 || h == 0 || sigma <= 0.0 {
        return a;
    }
    // Three boxes of width 2r+1 have variance 3·((2r+1)²−1)/12.
    let r = (((4.0 * sigma * sigma + 1.0).sqrt() - 1.0) / 2.0)
        .round()
        .max(1.0) as usize;
    let mut b = a.clone();
    for _ in 0..3 {
        for y in 0..h {
            box_1d(&a.data[y * w..], &mut b.data[y * w..], w, 1, r);
        }
        for x in 0..w {
            box_1d(&b.data[x..], &mut a.data[x..], h, w, r);
        }
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_blurs_keep_constants_and_mass_and_spread_an_impulse() {
        let mut c = Plane::new(9, 7, 0.5);
        soften(&mut c, 1.0);
        assert!(c.data.iter().all(|v| (v - 0.5).abs() < 1e-6));
        let mut imp = Plane::new(41, 41, 0.0);
        imp.set(20, 20, 1.0);
        let b = box_blur3(&imp, 3.0);
        let s: f32 = b.data.iter().sum();
        assert!((s - 1.0).abs() < 1e-4);
        // Variance of the result along x ≈ σ².
        let var: f32 = (0..41)
            .map(|x| (0..41).map(|y| b.get(x, y)).sum::<f32>() * ((x as f32 - 20.0).powi(2)))
            .sum();
        assert!((var - 9.0).abs() < 3.5, "{var}");
        let mut s2 = imp.clone();
        soften(&mut s2, 0.71);
        assert!((s2.get(20, 20) - 0.25).abs() < 1e-6 && (s2.get(21, 20) - 0.125).abs() < 1e-6);
    }
}
