//! A PNG plot of the chosen source frame against the target frame (thesis
//! Figures 3.11–3.12), with motion-block boundaries, drawn pixel by pixel.

use image::{Rgb, RgbImage};

use super::MatchResult;
use crate::SpritesError;

/// Plot size and content options.
#[derive(Debug, Clone, PartialEq)]
pub struct PlotParams {
    pub width: u32,
    pub height: u32,
    /// Also draw the first (unrefined) pass in light grey.
    pub show_first_pass: bool,
}

impl Default for PlotParams {
    fn default() -> Self {
        Self {
            width: 800,
            height: 500,
            show_first_pass: true,
        }
    }
}

const MARGIN: i64 = 30;

fn put(img: &mut RgbImage, x: i64, y: i64, c: Rgb<u8>) {
    vsynth_core::draw::put(img, x, y, c.0);
}

fn line(img: &mut RgbImage, a: (i64, i64), b: (i64, i64), c: Rgb<u8>) {
    let f = |p: (i64, i64)| [p.0 as f64, p.1 as f64];
    vsynth_core::draw::line(img, f(a), f(b), c.0);
}

/// Draw the plot: x = target frame, y = source frame (0 at the bottom).
/// Vertical dashed lines mark target blocks, horizontal ones source blocks.
pub fn plot_matching(
    result: &MatchResult,
    source_frames: usize,
    params: &PlotParams,
) -> Result<RgbImage, SpritesError> {
    if params.width < 100 || params.height < 100 || params.width > 8192 || params.height > 8192 {
        return Err(SpritesError::invalid(
            "plot size",
            "100..=8192 pixels per side",
            format!("{}x{}", params.width, params.height),
        ));
    }
    let (w, h) = (params.width as i64, params.height as i64);
    let mut img = RgbImage::from_pixel(params.width, params.height, Rgb([255, 255, 255]));
    let t = result.chosen.len().max(2) as i64;
    let s = source_frames.max(2) as i64;
    let px = |i: i64| MARGIN + i * (w - 2 * MARGIN) / (t - 1);
    let py = |j: i64| h - MARGIN - j * (h - 2 * MARGIN) / (s - 1);
    // Block boundaries.
    for b in result.target_blocks.iter().skip(1) {
        let x = px(b.start as i64);
        for y in (MARGIN..h - MARGIN).step_by(2) {
            put(&mut img, x, y, Rgb([120, 160, 255]));
        }
    }
    for b in result.source_blocks.iter().skip(1) {
        let y = py(b.start as i64);
        for x in (MARGIN..w - MARGIN).step_by(2) {
            put(&mut img, x, y, Rgb([255, 170, 120]));
        }
    }
    // Axes.
    line(
        &mut img,
        (MARGIN, h - MARGIN),
        (w - MARGIN, h - MARGIN),
        Rgb([0, 0, 0]),
    );
    line(
        &mut img,
        (MARGIN, MARGIN),
        (MARGIN, h - MARGIN),
        Rgb([0, 0, 0]),
    );
    for k in 0..=10 {
        let x = MARGIN + k * (w - 2 * MARGIN) / 10;
        line(
            &mut img,
            (x, h - MARGIN),
            (x, h - MARGIN + 4),
            Rgb([0, 0, 0]),
        );
        let y = MARGIN + k * (h - 2 * MARGIN) / 10;
        line(&mut img, (MARGIN - 4, y), (MARGIN, y), Rgb([0, 0, 0]));
    }
    let mut draw_path = |path: &[usize], c: Rgb<u8>, dot: bool| {
        for (i, w2) in path.windows(2).enumerate() {
            line(
                &mut img,
                (px(i as i64), py(w2[0] as i64)),
                (px(i as i64 + 1), py(w2[1] as i64)),
                c,
            );
        }
        if dot {
            for (i, &j) in path.iter().enumerate() {
                let (x, y) = (px(i as i64), py(j as i64));
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        put(&mut img, x + dx, y + dy, c);
                    }
                }
            }
        }
    };
    if params.show_first_pass && result.first_pass != result.chosen {
        draw_path(&result.first_pass, Rgb([190, 190, 190]), false);
    }
    draw_path(&result.chosen, Rgb([200, 20, 20]), true);
    Ok(img)
}

/// Encode an image as PNG bytes.
pub fn encode_png(img: &RgbImage) -> Result<Vec<u8>, SpritesError> {
    vsynth_core::png::encode(img).map_err(|e| SpritesError::Image(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plot_draws_the_chosen_path_and_encodes_as_png() {
        let r = MatchResult {
            chosen: (0..50).collect(),
            cost: vec![0.0; 50],
            best_cost: vec![0.0; 50],
            total_cost: 0.0,
            first_pass: (0..50).collect(),
            target_blocks: vec![0..25, 25..50],
            source_blocks: std::iter::once(0..100).collect(),
            block_assignment: vec![0, 0],
            max_freeze_frames: 1,
            fluctuations: 0,
        };
        let img = plot_matching(&r, 100, &PlotParams::default()).unwrap();
        // The start of the path (target 0, source 0) is at the bottom-left corner.
        assert_eq!(*img.get_pixel(30, 470), Rgb([200, 20, 20]));
        let png = encode_png(&img).unwrap();
        assert_eq!(&png[1..4], b"PNG");
    }
}
