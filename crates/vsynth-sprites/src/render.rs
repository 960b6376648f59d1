//! Rendering the new animation by reordering source frames (thesis §3.3.2),
//! optionally cutting the sprite out by background subtraction and
//! compositing it onto a new background.

use vsynth_core::video::{FrameSink, FrameSource};
use vsynth_core::{Frame, Progress};

use crate::SpritesError;

/// Sprite cut-out settings: pixels differing from `plate` (the source's clean
/// background, e.g. its temporal median) by more than `threshold` in any
/// channel are foreground; the mask is cleaned by a 3×3 majority filter and
/// the sprite is drawn onto `background` shifted by `offset`.
#[derive(Debug, Clone)]
pub struct Cutout {
    pub plate: Frame,
    pub background: Frame,
    pub threshold: u8,
    pub offset: [i32; 2],
}

/// Parameters of [`render_animation`].
#[derive(Debug, Clone, Default)]
pub struct RenderParams {
    /// Cut the sprite out and composite it (None = show the source frame as is).
    pub cutout: Option<Cutout>,
}

/// Foreground mask of `frame` against `plate` (true = sprite).
pub fn foreground_mask(
    frame: &Frame,
    plate: &Frame,
    threshold: u8,
) -> Result<Vec<bool>, SpritesError> {
    if frame.dimensions() != plate.dimensions() {
        return Err(SpritesError::invalid(
            "cutout.plate size",
            format!("{}x{}", frame.width(), frame.height()),
            format!("{}x{}", plate.width(), plate.height()),
        ));
    }
    let (w, h) = (frame.width() as usize, frame.height() as usize);
    let raw: Vec<bool> = frame
        .pixels()
        .zip(plate.pixels())
        .map(|(a, b)| (0..3).any(|c| a[c].abs_diff(b[c]) > threshold))
        .collect();
    let mut out = vec![false; w * h];
    for y in 0..h {
        for x in 0..w {
            let mut n = 0;
            for dy in -1i64..=1 {
                for dx in -1i64..=1 {
                    let (xx, yy) = (x as i64 + dx, y as i64 + dy);
                    if xx >= 0
                        && yy >= 0
                        && (xx as usize) < w
                        && (yy as usize) < h
                        && raw[yy as usize * w + xx as usize]
                    {
                        n += 1;
                    }
                }
            }
            out[y * w + x] = n >= 5;
        }
    }
    Ok(out)
}

/// Composite the foreground of `frame` onto a copy of `cut.background`.
pub fn composite(frame: &Frame, cut: &Cutout) -> Result<Frame, SpritesError> {
    let mask = foreground_mask(frame, &cut.plate, cut.threshold)?;
    let mut out = cut.background.clone();
    let w = frame.width() as usize;
    for (i, m) in mask.iter().enumerate() {
        if !*m {
            continue;
        }
        let (x, y) = (
            (i % w) as i64 + cut.offset[0] as i64,
            (i / w) as i64 + cut.offset[1] as i64,
        );
        if x >= 0 && y >= 0 && (x as u32) < out.width() && (y as u32) < out.height() {
            out.put_pixel(
                x as u32,
                y as u32,
                *frame.get_pixel((i % w) as u32, (i / w) as u32),
            );
        }
    }
    Ok(out)
}

/// Emit source frame `chosen[i]` for every target frame `i` (cut out and
/// composited when asked) through `sink`.
pub fn render_animation(
    source: &mut dyn FrameSource,
    chosen: &[usize],
    params: &RenderParams,
    sink: &mut dyn FnMut(&Frame) -> Result<(), SpritesError>,
    progress: &dyn Progress,
) -> Result<(), SpritesError> {
    let count = source.info().frame_count;
    if let Some((i, &j)) = chosen.iter().enumerate().find(|(_, &j)| j as u64 >= count) {
        return Err(SpritesError::invalid(
            format!("chosen[{i}]"),
            format!("a source frame < {count}"),
            j,
        ));
    }
    let mut cache: Option<(usize, Frame)> = None;
    for (i, &j) in chosen.iter().enumerate() {
        crate::checkpoint(progress)?;
        let frame = match &cache {
            Some((k, f)) if *k == j => f.clone(),
            _ => {
                let f = source.frame(j as u64)?;
                let f = match &params.cutout {
                    Some(c) => composite(&f, c)?,
                    None => f,
                };
                cache = Some((j, f.clone()));
                f
            }
        };
        sink(&frame)?;
        if i % 16 == 0 {
            progress.report("rendering", i as f64 / chosen.len().max(1) as f64, "");
        }
    }
    progress.report("rendering", 1.0, "done");
    Ok(())
}

/// [`render_animation`] into a [`FrameSink`] (finished on success).
pub fn render_to_sink(
    source: &mut dyn FrameSource,
    chosen: &[usize],
    params: &RenderParams,
    mut sink: Box<dyn FrameSink>,
    progress: &dyn Progress,
) -> Result<(), SpritesError> {
    render_animation(
        source,
        chosen,
        params,
        &mut |f| sink.push(f).map_err(SpritesError::from),
        progress,
    )?;
    sink.finish()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::Rgb;
    use vsynth_core::video::MemorySource;
    use vsynth_core::NoProgress;

    #[test]
    fn frames_are_emitted_in_the_chosen_order() {
        let frames: Vec<Frame> = (0..5)
            .map(|i| Frame::from_pixel(4, 4, Rgb([i * 10, 0, 0])))
            .collect();
        let mut src = MemorySource::new(frames, 10.0).unwrap();
        let mut got = Vec::new();
        render_animation(
            &mut src,
            &[3, 3, 1, 4],
            &RenderParams::default(),
            &mut |f| {
                got.push(f.get_pixel(0, 0)[0]);
                Ok(())
            },
            &NoProgress,
        )
        .unwrap();
        assert_eq!(got, vec![30, 30, 10, 40]);
        assert!(render_animation(
            &mut src,
            &[9],
            &RenderParams::default(),
            &mut |_| Ok(()),
            &NoProgress
        )
        .is_err());
    }

    #[test]
    fn cutout_moves_only_the_sprite_onto_the_new_background() {
        let plate = Frame::from_pixel(20, 20, Rgb([50, 50, 50]));
        let mut f = plate.clone();
        for y in 5..10 {
            for x in 5..10 {
                f.put_pixel(x, y, Rgb([250, 0, 0]));
            }
        }
        let cut = Cutout {
            plate,
            background: Frame::from_pixel(30, 30, Rgb([0, 0, 200])),
            threshold: 30,
            offset: [10, 0],
        };
        let out = composite(&f, &cut).unwrap();
        assert_eq!(*out.get_pixel(17, 7), Rgb([250, 0, 0]));
        assert_eq!(*out.get_pixel(7, 7), Rgb([0, 0, 200]));
        assert_eq!(*out.get_pixel(1, 1), Rgb([0, 0, 200]));
    }
}
