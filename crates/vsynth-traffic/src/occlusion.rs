//! The occlusion map (thesis §2.3.1.2): a pixel is "possibly foreground"
//! (white) once its sum of squared colour differences to the background, with
//! values scaled to 0..1, exceeds the threshold `T` (0.012) in some frame;
//! pixels that never do are static (black: background or occluder) and no
//! sprite is ever drawn over them. Frames are examined in order and a pixel
//! that turned white is not examined again. A user-edited map can replace the
//! computed one ([`OcclusionMap::from_image`]).

use image::{GrayImage, Luma};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use vsynth_core::geometry::{connected_components, BinaryMask};
use vsynth_core::video::FrameSource;
use vsynth_core::{Frame, Progress};

use crate::TrafficError;
use vsynth_core::progress::checkpoint;

/// Parameters of [`occlusion_map`].
#[cfg_attr(feature = "schema", derive(utoipa::ToSchema))]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OcclusionParams {
    /// Threshold `T` on the per-pixel sum of squared RGB differences (values in 0..1).
    pub threshold: f64,
    /// Examine every `step`-th frame.
    pub step: u64,
    /// White components smaller than this many pixels are turned black (noise specks); 0 keeps all.
    pub min_white_area: usize,
    /// Black holes smaller than this many pixels inside white areas are turned white; 0 keeps all.
    pub max_black_hole_area: usize,
}

impl Default for OcclusionParams {
    fn default() -> Self {
        Self {
            threshold: 0.012,
            step: 1,
            min_white_area: 4,
            max_black_hole_area: 0,
        }
    }
}

/// Per pixel: true = fluctuating ("possibly foreground", white), false = static.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OcclusionMap {
    pub width: u32,
    pub height: u32,
    pub fluctuating: Vec<bool>,
}

impl OcclusionMap {
    /// As a black/white image (white = fluctuating).
    pub fn to_image(&self) -> GrayImage {
        GrayImage::from_fn(self.width, self.height, |x, y| {
            Luma([if self.fluctuating[(y * self.width + x) as usize] {
                255
            } else {
                0
            }])
        })
    }

    /// From a (possibly user-edited) image: pixels ≥ 128 are fluctuating.
    pub fn from_image(img: &GrayImage) -> Self {
        Self {
            width: img.width(),
            height: img.height(),
            fluctuating: img.pixels().map(|p| p[0] >= 128).collect(),
        }
    }

    #[inline]
    pub fn is_fluctuating(&self, x: u32, y: u32) -> bool {
        self.fluctuating[(y * self.width + x) as usize]
    }
}

/// Sum of squared RGB differences (0..1 scale) between two pixels.
#[inline]
pub fn ssd(a: &image::Rgb<u8>, b: &image::Rgb<u8>) -> f64 {
    (0..3)
        .map(|c| {
            let d = (a[c] as f64 - b[c] as f64) / 255.0;
            d * d
        })
        .sum()
}

/// Compute the occlusion map of `source` against `background`.
pub fn occlusion_map(
    source: &mut dyn FrameSource,
    background: &Frame,
    params: &OcclusionParams,
    progress: &dyn Progress,
) -> Result<OcclusionMap, TrafficError> {
    if !(params.threshold.is_finite() && params.threshold > 0.0) {
        return Err(TrafficError::invalid(
            "occlusion.threshold",
            "a positive number",
            params.threshold,
        ));
    }
    if params.step == 0 {
        return Err(TrafficError::invalid("occlusion.step", "at least 1", 0));
    }
    let info = source.info().clone();
    if background.dimensions() != (info.width, info.height) {
        return Err(TrafficError::invalid(
            "background",
            format!("{}x{}", info.width, info.height),
            format!("{}x{}", background.width(), background.height()),
        ));
    }
    let (w, h) = (info.width, info.height);
    let mut white = vec![false; (w * h) as usize];
    // ssd > T  ⇔  Σ d² > T·255² on 8-bit differences (integer arithmetic, rows in parallel).
    let limit = params.threshold * 255.0 * 255.0;
    let chunk = (w as usize * 16).max(1);
    let bg = background.as_raw();
    let mut f = 0;
    while f < info.frame_count {
        checkpoint(progress)?;
        let frame = source.frame(f)?;
        if frame.dimensions() != (w, h) {
            return Err(TrafficError::invalid(
                format!("frame {f}"),
                format!("{w}x{h}"),
                format!("{}x{}", frame.width(), frame.height()),
            ));
        }
        white
            .par_chunks_mut(chunk)
            .zip(frame.as_raw().par_chunks(3 * chunk))
            .zip(bg.par_chunks(3 * chunk))
            .for_each(|((wh, fr), bb)| {
                for (i, m) in wh.iter_mut().enumerate() {
                    if *m {
                        continue;
                    }
                    let o = 3 * i;
                    let d: i32 = (0..3)
                        .map(|c| {
                            let d = fr[o + c] as i32 - bb[o + c] as i32;
                            d * d
                        })
                        .sum();
                    if d as f64 > limit {
                        *m = true;
                    }
                }
            });
        progress.report("occlusion map", f as f64 / info.frame_count as f64, "");
        f += params.step;
    }
    let mut map = OcclusionMap {
        width: w,
        height: h,
        fluctuating: white,
    };
    clean(&mut map, params);
    Ok(map)
}

/// Remove small white specks and fill small black holes.
pub fn clean(map: &mut OcclusionMap, params: &OcclusionParams) {
    let (w, h) = (map.width as usize, map.height as usize);
    for (target, limit) in [
        (true, params.min_white_area),
        (false, params.max_black_hole_area),
    ] {
        if limit == 0 {
            continue;
        }
        let m = BinaryMask {
            width: w,
            height: h,
            data: map.fluctuating.iter().map(|v| *v == target).collect(),
        };
        let (labels, comps) = connected_components(&m, true);
        for (i, l) in labels.iter().enumerate() {
            if *l > 0 {
                let c = &comps[*l as usize - 1];
                let touches_border =
                    c.bbox.0 == 0 || c.bbox.1 == 0 || c.bbox.2 == w - 1 || c.bbox.3 == h - 1;
                if c.area < limit && (target || !touches_border) {
                    map.fluctuating[i] = !target;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::Rgb;
    use vsynth_core::video::MemorySource;
    use vsynth_core::NoProgress;

    #[test]
    fn pixels_crossed_by_a_moving_block_turn_white_and_an_occluder_stays_black() {
        let bg = Frame::from_pixel(40, 20, Rgb([100, 100, 100]));
        let frames: Vec<Frame> = (0..10)
            .map(|i| {
                let mut f = bg.clone();
                for y in 5..15 {
                    for x in (i * 3)..(i * 3 + 6) {
                        // Columns 20..23 are an occluder in front of the block.
                        if !(20..23).contains(&x) {
                            f.put_pixel(x as u32, y, Rgb([200, 50, 50]));
                        }
                    }
                }
                f
            })
            .collect();
        let mut src = MemorySource::new(frames, 25.0).unwrap();
        let m = occlusion_map(&mut src, &bg, &OcclusionParams::default(), &NoProgress).unwrap();
        assert!(m.is_fluctuating(10, 10));
        assert!(!m.is_fluctuating(21, 10));
        assert!(!m.is_fluctuating(10, 2));
        let round = OcclusionMap::from_image(&m.to_image());
        assert_eq!(round, m);
    }

    #[test]
    fn differences_below_the_threshold_stay_black() {
        let bg = Frame::from_pixel(8, 8, Rgb([100, 100, 100]));
        // sqrt(0.012/3)*255 ≈ 16 levels per channel is the boundary.
        let f1 = Frame::from_pixel(8, 8, Rgb([110, 110, 110]));
        let f2 = Frame::from_pixel(8, 8, Rgb([120, 120, 120]));
        let mut s1 = MemorySource::new(vec![f1], 25.0).unwrap();
        let mut s2 = MemorySource::new(vec![f2], 25.0).unwrap();
        let p = OcclusionParams::default();
        assert!(!occlusion_map(&mut s1, &bg, &p, &NoProgress)
            .unwrap()
            .fluctuating
            .iter()
            .any(|v| *v));
        assert!(occlusion_map(&mut s2, &bg, &p, &NoProgress)
            .unwrap()
            .fluctuating
            .iter()
            .all(|v| *v));
    }
}
