//! AVX2 + FMA versions of the Lucas–Kanade window kernels of
//! [`super::lucas_kanade`] (the tracker of thesis §4.3.2.1 and §3.3.1),
//! eight `f32` lanes per instruction. [`super::lucas_kanade`] calls them only
//! after checking that the CPU has both features, and only for windows that
//! lie inside the image; the portable loops there are the reference (the
//! unit tests compare the two).

use std::arch::x86_64::*;

/// Horizontal sum of the eight lanes.
#[inline(always)]
unsafe fn hsum(v: __m256) -> f32 {
    let mut a = [0f32; 8];
    _mm256_storeu_ps(a.as_mut_ptr(), v);
    a.iter().sum()
}

/// Bilinear interpolation of one row: `out[k] = w₀·r0[k] + w₁·r0[k+1] +
/// w₂·r1[k] + w₃·r1[k+1]`. `r0` and `r1` hold at least `out.len() + 1`
/// values (shorter rows leave `out` unchanged).
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn interp_row(r0: &[f32], r1: &[f32], w: [f32; 4], out: &mut [f32]) {
    let cols = out.len();
    if r0.len() <= cols || r1.len() <= cols {
        return;
    }
    let (a, b, c, d) = (
        _mm256_set1_ps(w[0]),
        _mm256_set1_ps(w[1]),
        _mm256_set1_ps(w[2]),
        _mm256_set1_ps(w[3]),
    );
    let (p, q, o) = (r0.as_ptr(), r1.as_ptr(), out.as_mut_ptr());
    let mut x = 0;
    // SAFETY (pointer reads): x + 8 ≤ cols < len, so x + 1 + 8 ≤ len.
    while x + 8 <= cols {
        let v = _mm256_mul_ps(b, _mm256_loadu_ps(p.add(x + 1)));
        let v = _mm256_fmadd_ps(a, _mm256_loadu_ps(p.add(x)), v);
        let v = _mm256_fmadd_ps(c, _mm256_loadu_ps(q.add(x)), v);
        let v = _mm256_fmadd_ps(d, _mm256_loadu_ps(q.add(x + 1)), v);
        _mm256_storeu_ps(o.add(x), v);
        x += 8;
    }
    while x < cols {
        out[x] = w[0] * r0[x] + w[1] * r0[x + 1] + w[2] * r1[x] + w[3] * r1[x + 1];
        x += 1;
    }
}

/// Lanes `0..n` set (all for `n ≥ 8`, none for `n ≤ 0`).
#[inline(always)]
unsafe fn lanes_below(n: isize) -> __m256 {
    let n = n.clamp(0, 8) as i32;
    let idx = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    _mm256_castsi256_ps(_mm256_cmpgt_epi32(_mm256_set1_epi32(n), idx))
}

/// The template (interior of `patch`) and its Scharr derivatives, rows of
/// `stride` values with the columns from `side` on set to zero, and the
/// structure tensor `[Σ gx², Σ gx·gy, Σ gy²]`. `patch` holds `side + 2` rows
/// of `stride + 2` values; `stride` is a multiple of 8; the outputs hold
/// `side · stride` values (otherwise nothing is written and the tensor is 0).
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn scharr_tensor(
    patch: &[f32],
    side: usize,
    stride: usize,
    tmpl: &mut [f32],
    gx: &mut [f32],
    gy: &mut [f32],
) -> [f32; 3] {
    let ps = stride + 2;
    let n = side * stride;
    if !stride.is_multiple_of(8)
        || patch.len() < (side + 2) * ps
        || tmpl.len() < n
        || gx.len() < n
        || gy.len() < n
    {
        return [0.0; 3];
    }
    let (k3, k10, k32) = (
        _mm256_set1_ps(3.0),
        _mm256_set1_ps(10.0),
        _mm256_set1_ps(1.0 / 32.0),
    );
    let (mut xx, mut xy, mut yy) = (
        _mm256_setzero_ps(),
        _mm256_setzero_ps(),
        _mm256_setzero_ps(),
    );
    let p = patch.as_ptr();
    for y in 0..side {
        let (rm, r0, rp) = (p.add(y * ps), p.add((y + 1) * ps), p.add((y + 2) * ps));
        let o = y * stride;
        // SAFETY: x + 2 + 8 ≤ stride + 2 = ps within each patch row, and
        // o + x + 8 ≤ side · stride in the outputs (lengths checked above).
        for x in (0..stride).step_by(8) {
            let m = lanes_below(side as isize - x as isize);
            let dx = _mm256_add_ps(
                _mm256_sub_ps(_mm256_loadu_ps(rm.add(x + 2)), _mm256_loadu_ps(rm.add(x))),
                _mm256_sub_ps(_mm256_loadu_ps(rp.add(x + 2)), _mm256_loadu_ps(rp.add(x))),
            );
            let gxv = _mm256_mul_ps(
                _mm256_fmadd_ps(
                    k3,
                    dx,
                    _mm256_mul_ps(
                        k10,
                        _mm256_sub_ps(_mm256_loadu_ps(r0.add(x + 2)), _mm256_loadu_ps(r0.add(x))),
                    ),
                ),
                k32,
            );
            let dy = _mm256_add_ps(
                _mm256_sub_ps(_mm256_loadu_ps(rp.add(x)), _mm256_loadu_ps(rm.add(x))),
                _mm256_sub_ps(
                    _mm256_loadu_ps(rp.add(x + 2)),
                    _mm256_loadu_ps(rm.add(x + 2)),
                ),
            );
            let gyv = _mm256_mul_ps(
                _mm256_fmadd_ps(
                    k3,
                    dy,
                    _mm256_mul_ps(
                        k10,
                        _mm256_sub_ps(
                            _mm256_loadu_ps(rp.add(x + 1)),
                            _mm256_loadu_ps(rm.add(x + 1)),
                        ),
                    ),
                ),
                k32,
            );
            let (gxv, gyv) = (_mm256_and_ps(gxv, m), _mm256_and_ps(gyv, m));
            _mm256_storeu_ps(
                tmpl.as_mut_ptr().add(o + x),
                _mm256_and_ps(_mm256_loadu_ps(r0.add(x + 1)), m),
            );
            _mm256_storeu_ps(gx.as_mut_ptr().add(o + x), gxv);
            _mm256_storeu_ps(gy.as_mut_ptr().add(o + x), gyv);
            xx = _mm256_fmadd_ps(gxv, gxv, xx);
            xy = _mm256_fmadd_ps(gxv, gyv, xy);
            yy = _mm256_fmadd_ps(gyv, gyv, yy);
        }
    }
    [hsum(xx), hsum(xy), hsum(yy)]
}

/// `Σ (t − j)·gx` and `Σ (t − j)·gy` over a window of `side` rows of
/// `stride` values (a multiple of 8), `j` interpolated with weights `w` from
/// `img` (row length `img_stride`) with the window's top-left sample at
/// `(left, top)`. The window and the extra column and row bilinear sampling
/// reads must lie inside `img`, and `t`, `gx`, `gy` hold `side · stride`
/// values (otherwise the result is `(0, 0)`).
#[allow(clippy::too_many_arguments)]
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn mismatch(
    img: &[f32],
    img_stride: usize,
    left: usize,
    top: usize,
    side: usize,
    stride: usize,
    w: [f32; 4],
    t: &[f32],
    gx: &[f32],
    gy: &[f32],
) -> (f32, f32) {
    let n = side * stride;
    let last = (top + side) * img_stride + left + stride;
    if !stride.is_multiple_of(8)
        || left + stride >= img_stride
        || last >= img.len()
        || t.len() < n
        || gx.len() < n
        || gy.len() < n
    {
        return (0.0, 0.0);
    }
    let (a, b, c, d) = (
        _mm256_set1_ps(w[0]),
        _mm256_set1_ps(w[1]),
        _mm256_set1_ps(w[2]),
        _mm256_set1_ps(w[3]),
    );
    let (mut bx, mut by) = (_mm256_setzero_ps(), _mm256_setzero_ps());
    let (mut bx2, mut by2) = (_mm256_setzero_ps(), _mm256_setzero_ps());
    let (tp, ap, bp) = (t.as_ptr(), gx.as_ptr(), gy.as_ptr());
    for row in 0..side {
        // SAFETY: the highest image index read is (top + side)·img_stride +
        // left + stride = `last` < img.len(); window indices < side · stride.
        let p = img.as_ptr().add((top + row) * img_stride + left);
        let q = p.add(img_stride);
        let o = row * stride;
        let mut x = 0;
        while x < stride {
            let j = _mm256_mul_ps(b, _mm256_loadu_ps(p.add(x + 1)));
            let j = _mm256_fmadd_ps(a, _mm256_loadu_ps(p.add(x)), j);
            let j = _mm256_fmadd_ps(c, _mm256_loadu_ps(q.add(x)), j);
            let j = _mm256_fmadd_ps(d, _mm256_loadu_ps(q.add(x + 1)), j);
            let e = _mm256_sub_ps(_mm256_loadu_ps(tp.add(o + x)), j);
            if (x / 8) % 2 == 0 {
                bx = _mm256_fmadd_ps(e, _mm256_loadu_ps(ap.add(o + x)), bx);
                by = _mm256_fmadd_ps(e, _mm256_loadu_ps(bp.add(o + x)), by);
            } else {
                bx2 = _mm256_fmadd_ps(e, _mm256_loadu_ps(ap.add(o + x)), bx2);
                by2 = _mm256_fmadd_ps(e, _mm256_loadu_ps(bp.add(o + x)), by2);
            }
            x += 8;
        }
    }
    (hsum(_mm256_add_ps(bx, bx2)), hsum(_mm256_add_ps(by, by2)))
}
