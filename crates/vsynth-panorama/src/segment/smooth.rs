//! MRF smoothing of a foreground mask (the "clean-up" of §4.3.4 as an
//! energy instead of morphology): binary labels per pixel, a unary from the
//! X84 statistic and a colour-edge-aware Potts pairwise term (Boykov & Jolly
//! 2001), minimised by the shared BP solver of `vsynth_core::mrf` (its
//! two-label Potts kernels, `solve_binary_potts`).
//!
//! With `s` the normalised squared distance of a pixel (eq. 4.20) and `τ` the
//! χ²₃ threshold, the unary is `U_bg = min(s/τ, 2)`, `U_fg = 1` (so a lone
//! pixel decides as the X84 rule does, and no pixel is more than one unit
//! sure). Neighbours `p, q` with different labels pay
//! `λ·exp(−‖I_p − I_q‖² / (2⟨‖ΔI‖²⟩))`: cuts along colour edges of the frame
//! are cheap, cuts through uniform colour are expensive. Only the pixels
//! the X84 rule flags (`s > τ`), grown by a margin, are nodes; the rest is
//! background. The candidates come bit-packed (`PackedMask`), so growing
//! them and visiting the region costs a few word operations per 64 pixels.

use crate::error::PanoramaError;
use vsynth_core::geometry::{BinaryMask, PackedMask};
use vsynth_core::mrf::{solve_binary_potts, BinaryPotts, BpParams, Schedule};
use vsynth_core::NoProgress;

/// Margin (pixels) around candidate components solved by the MRF.
const MARGIN: usize = 2;

/// Share of the Potts weight paid even across a strong colour edge, so that
/// specks on texture still cost their boundary.
const FLOOR: f64 = 0.4;

/// Squared colour differences below this have their Potts weight computed
/// once per mask (most neighbours differ by little).
const MEMO: usize = 4096;

/// Smooth the decision `s > τ` over a `width × height` box.
///
/// `stat[j]` is the X84 statistic of pixel `j` (`None` = not seen: always
/// background), `rgb` the box's interleaved colours, `lambda` the pairwise
/// weight and `iterations` the BP iterations.
pub fn smooth_mask(
    width: usize,
    height: usize,
    stat: &[Option<f32>],
    rgb: &[u8],
    threshold: f32,
    lambda: f32,
    iterations: usize,
) -> Result<BinaryMask, PanoramaError> {
    let cand = PackedMask::from_fn(width, height, |y, i| {
        let row = &stat[y * width..(y + 1) * width];
        row.iter()
            .skip(64 * i)
            .take(64)
            .enumerate()
            .fold(0u64, |w, (b, s)| {
                w | (u64::from(s.is_some_and(|s| s > threshold)) << b)
            })
    });
    smooth_candidates(&cand, |j| stat[j], rgb, threshold, lambda, iterations)
}

/// [`smooth_mask`] given the candidates `s > τ` packed (`cand`) and the
/// statistic as a function of the pixel index (only read inside the
/// region solved).
pub(crate) fn smooth_candidates(
    cand: &PackedMask,
    stat: impl Fn(usize) -> Option<f32>,
    rgb: &[u8],
    threshold: f32,
    lambda: f32,
    iterations: usize,
) -> Result<BinaryMask, PanoramaError> {
    let mut out = BinaryMask::new(cand.width(), cand.height(), false);
    if cand.is_empty() {
        return Ok(out);
    }
    let (problem, pixels) = clean_up_problem(cand, stat, rgb, threshold, lambda);
    let bp = BpParams {
        max_iterations: iterations.max(1),
        schedule: Schedule::Coloured,
        ..BpParams::default()
    };
    let sol =
        solve_binary_potts(&problem, &bp, &NoProgress).map_err(vsynth_core::CoreError::from)?;
    for (&l, &j) in sol.labels.iter().zip(&pixels) {
        if l == 1 {
            out.data[j as usize] = true;
        }
    }
    Ok(out)
}

/// The MRF of the clean-up: one node per pixel of the candidates grown by
/// the margin, in raster order (the pixel of each node is returned beside
/// the problem), edges to the right and lower neighbour inside the region.
/// Pixels outside are background, so their Potts cost moves into the unary
/// of their neighbours.
fn clean_up_problem(
    cand: &PackedMask,
    stat: impl Fn(usize) -> Option<f32>,
    rgb: &[u8],
    threshold: f32,
    lambda: f32,
) -> (BinaryPotts, Vec<u32>) {
    let (width, height) = (cand.width(), cand.height());
    let region = cand.dilate(MARGIN);
    let wpr = PackedMask::words_per_row(width);
    let words = region.words();
    // Node index of a region pixel: set bits before it in raster order.
    let mut before = Vec::with_capacity(words.len());
    let mut nodes = 0u32;
    for &w in words {
        before.push(nodes);
        nodes += w.count_ones();
    }
    let word_at = |x: usize, y: usize| y * wpr + x / 64;
    let inside = |x: usize, y: usize| (words[word_at(x, y)] >> (x % 64)) & 1 == 1;
    let node_at = |x: usize, y: usize| {
        let k = word_at(x, y);
        before[k] + (words[k] & ((1u64 << (x % 64)) - 1)).count_ones()
    };
    let diff2 = |a: usize, b: usize| -> u32 {
        (0..3)
            .map(|c| {
                let d = i32::from(rgb[3 * a + c]) - i32::from(rgb[3 * b + c]);
                (d * d) as u32
            })
            .sum()
    };
    let mut pixels = Vec::with_capacity(nodes as usize);
    let mut edges = Vec::with_capacity(2 * nodes as usize);
    let mut edge_d2 = Vec::with_capacity(2 * nodes as usize);
    region.for_each_set(|x, y| {
        let j = y * width + x;
        let n = pixels.len() as u32;
        pixels.push(j as u32);
        if x + 1 < width && inside(x + 1, y) {
            edges.push((n, n + 1));
            edge_d2.push(diff2(j, j + 1));
        }
        if y + 1 < height && inside(x, y + 1) {
            edges.push((n, node_at(x, y + 1)));
            edge_d2.push(diff2(j, j + width));
        }
    });
    // ⟨‖ΔI‖²⟩ over the right/down neighbour pairs inside the region.
    let sum: u64 = edge_d2.iter().map(|&d| u64::from(d)).sum();
    let mean = (sum as f64 / edges.len().max(1) as f64).max(1.0);
    let exact = |d2: u32| -> f32 {
        (lambda as f64 * (FLOOR + (1.0 - FLOOR) * (-(d2 as f64) / (2.0 * mean)).exp())) as f32
    };
    let mut memo = vec![f32::NAN; MEMO];
    let mut weight = |d2: u32| -> f32 {
        match memo.get_mut(d2 as usize) {
            Some(m) if !m.is_nan() => *m,
            Some(m) => {
                *m = exact(d2);
                *m
            }
            None => exact(d2),
        }
    };
    let mut unary = Vec::with_capacity(pixels.len());
    region.for_each_set(|x, y| {
        let j = y * width + x;
        let mut u = match stat(j) {
            Some(s) => [(s / threshold).min(2.0), 1.0],
            None => [0.0, 1e6],
        };
        let around = [
            (x > 0, x.wrapping_sub(1), y),
            (x + 1 < width, x + 1, y),
            (y > 0, x, y.wrapping_sub(1)),
            (y + 1 < height, x, y + 1),
        ];
        for (ok, kx, ky) in around {
            if ok && !inside(kx, ky) {
                u[1] += weight(diff2(j, ky * width + kx));
            }
        }
        unary.push(u);
    });
    let weights = edge_d2.iter().map(|&d| weight(d)).collect();
    (
        BinaryPotts {
            unary,
            edges,
            weights,
        },
        pixels,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use vsynth_core::mrf::{solve, Graph, TablePotentials};

    #[test]
    fn specks_vanish_holes_fill_and_the_cut_follows_the_colour_edge() {
        // A 20×12 box: a red square at x in 5..13 (colour edge at x = 5 and 13)
        // whose X84 statistic is high except a hole at (8, 6); a lone speck at (1, 1);
        // and a halo of moderate statistic one pixel outside the square.
        let (w, h) = (20, 12);
        let tau = 16.0;
        let mut rgb = vec![0u8; 3 * w * h];
        let mut stat = vec![Some(0.0f32); w * h];
        for y in 0..h {
            for x in 0..w {
                let inside = (5..13).contains(&x) && (3..9).contains(&y);
                let j = y * w + x;
                if inside {
                    rgb[3 * j] = 220;
                    stat[j] = Some(80.0);
                } else {
                    rgb[3 * j..3 * j + 3].copy_from_slice(&[40, 90, 40]);
                }
            }
        }
        stat[6 * w + 8] = Some(2.0);
        stat[w + 1] = Some(30.0);
        for y in 3..9 {
            stat[y * w + 4] = Some(20.0);
            stat[y * w + 13] = Some(20.0);
        }
        let m = smooth_mask(w, h, &stat, &rgb, tau, 1.0, 20).unwrap();
        assert!(m.get(8, 6), "hole filled");
        assert!(!m.get(1, 1), "speck removed");
        for y in 0..h {
            for x in 0..w {
                let inside = (5..13).contains(&x) && (3..9).contains(&y);
                if (x, y) != (1, 1) && !(x == 4 || x == 13) {
                    assert_eq!(m.get(x, y), inside, "({x}, {y})");
                }
            }
        }
        // The X84 rule alone marks the halo (20 > τ); the cut follows the colour edge.
        assert!(
            !m.get(4, 5) && !m.get(13, 5),
            "halo outside the colour edge"
        );
        // The general solver on the same graph gives the same mask.
        let cand = PackedMask::from_mask(&BinaryMask {
            width: w,
            height: h,
            data: stat.iter().map(|s| s.is_some_and(|s| s > tau)).collect(),
        });
        let (p, pixels) = clean_up_problem(&cand, |j| stat[j], &rgb, tau, 1.0);
        assert_eq!(pixels.len(), cand.dilate(MARGIN).count());
        let g = Graph::new(
            vec![2; pixels.len()],
            p.edges
                .iter()
                .map(|&(a, b)| (a as usize, b as usize))
                .collect(),
        )
        .unwrap();
        let unary = p.unary.iter().map(|u| u.to_vec()).collect();
        let pot =
            TablePotentials::with_fn(&g, unary, |e, a, b| if a == b { 0.0 } else { p.weights[e] })
                .unwrap();
        let bp = BpParams {
            max_iterations: 20,
            ..BpParams::default()
        };
        let sol = solve(&g, &pot, &bp, &NoProgress).unwrap();
        let mut general = BinaryMask::new(w, h, false);
        for (&l, &j) in sol.labels.iter().zip(&pixels) {
            general.data[j as usize] = l == 1;
        }
        assert_eq!(general, m);
        // Unseen pixels are never foreground.
        let none = vec![None; w * h];
        assert_eq!(
            smooth_mask(w, h, &none, &rgb, tau, 1.0, 5).unwrap().count(),
            0
        );
    }
}
