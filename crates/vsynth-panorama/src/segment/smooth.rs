//! MRF smoothing of a foreground mask (the "clean-up" of §4.3.4 as an
//! energy instead of morphology): binary labels per pixel, a unary from the
//! X84 statistic and a colour-edge-aware Potts pairwise term (Boykov & Jolly
//! 2001), minimised by the shared BP solver of `vsynth_core::mrf`.
//!
//! With `s` the normalised squared distance of a pixel (eq. 4.20) and `τ` the
//! χ²₃ threshold, the unary is `U_bg = min(s/τ, 2)`, `U_fg = 1` (so a lone
//! pixel decides as the X84 rule does, and no pixel is more than one unit
//! sure). Neighbours `p, q` with different labels pay
//! `λ·exp(−‖I_p − I_q‖² / (2⟨‖ΔI‖²⟩))`: cuts along colour edges of the frame
//! are cheap, cuts through uniform colour are expensive. Only the pixels
//! the X84 rule flags (`s > τ`), grown by a margin, are nodes; the rest is
//! background.

use crate::error::PanoramaError;
use vsynth_core::geometry::{dilate, BinaryMask};
use vsynth_core::mrf::{solve, BpParams, Graph, Potentials, Schedule};
use vsynth_core::NoProgress;

/// Margin (pixels) around candidate components solved by the MRF.
const MARGIN: usize = 2;

/// Share of the Potts weight paid even across a strong colour edge, so that
/// specks on texture still cost their boundary.
const FLOOR: f64 = 0.4;

struct MaskPotentials {
    unary: Vec<[f32; 2]>,
    weights: Vec<f32>,
}

impl Potentials for MaskPotentials {
    fn unary(&self, node: usize, label: usize) -> f32 {
        self.unary[node][label]
    }
    fn pairwise(&self, edge: usize, a: usize, b: usize) -> f32 {
        if a == b {
            0.0
        } else {
            self.weights[edge]
        }
    }
}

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
    let mut out = BinaryMask::new(width, height, false);
    let cand = BinaryMask {
        width,
        height,
        data: stat
            .iter()
            .map(|s| s.is_some_and(|s| s > threshold))
            .collect(),
    };
    if cand.count() == 0 {
        return Ok(out);
    }
    // One graph over the candidates grown by the margin; pixels outside are
    // background, so their Potts cost moves into the unary of their neighbours.
    let region = dilate(&cand, MARGIN);
    let mut node_of = vec![u32::MAX; width * height];
    let mut pixels = Vec::new();
    for (j, &r) in region.data.iter().enumerate() {
        if r {
            node_of[j] = pixels.len() as u32;
            pixels.push(j);
        }
    }
    let diff2 = |a: usize, b: usize| -> f64 {
        (0..3)
            .map(|c| (rgb[3 * a + c] as f64 - rgb[3 * b + c] as f64).powi(2))
            .sum()
    };
    // ⟨‖ΔI‖²⟩ over the right/down neighbour pairs inside the region.
    let (mut sum, mut count) = (0f64, 0usize);
    let mut edges = Vec::with_capacity(2 * pixels.len());
    for (n, &j) in pixels.iter().enumerate() {
        let (x, y) = (j % width, j / width);
        for (ok, k) in [(x + 1 < width, j + 1), (y + 1 < height, j + width)] {
            if ok && node_of[k] != u32::MAX {
                edges.push((n, node_of[k] as usize));
                sum += diff2(j, k);
                count += 1;
            }
        }
    }
    let mean = (sum / count.max(1) as f64).max(1.0);
    let weight = |a: usize, b: usize| -> f32 {
        (lambda as f64 * (FLOOR + (1.0 - FLOOR) * (-diff2(a, b) / (2.0 * mean)).exp())) as f32
    };
    let mut unary: Vec<[f32; 2]> = pixels
        .iter()
        .map(|&j| match stat[j] {
            Some(s) => [(s / threshold).min(2.0), 1.0],
            None => [0.0, 1e6],
        })
        .collect();
    for (n, &j) in pixels.iter().enumerate() {
        let (x, y) = (j % width, j / width);
        let around = [
            (x > 0, j.wrapping_sub(1)),
            (x + 1 < width, j + 1),
            (y > 0, j.wrapping_sub(width)),
            (y + 1 < height, j + width),
        ];
        for (ok, k) in around {
            if ok && node_of[k] == u32::MAX {
                unary[n][1] += weight(j, k);
            }
        }
    }
    let weights = edges
        .iter()
        .map(|&(a, b)| weight(pixels[a], pixels[b]))
        .collect();
    let graph = Graph::new(vec![2; pixels.len()], edges).map_err(vsynth_core::CoreError::from)?;
    let bp = BpParams {
        max_iterations: iterations.max(1),
        schedule: Schedule::Coloured,
        ..BpParams::default()
    };
    let pot = MaskPotentials { unary, weights };
    let sol = solve(&graph, &pot, &bp, &NoProgress).map_err(vsynth_core::CoreError::from)?;
    for (n, &l) in sol.labels.iter().enumerate() {
        if l == 1 {
            out.data[pixels[n]] = true;
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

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
        // Unseen pixels are never foreground.
        let none = vec![None; w * h];
        assert_eq!(
            smooth_mask(w, h, &none, &rgb, tau, 1.0, 5).unwrap().count(),
            0
        );
    }
}
