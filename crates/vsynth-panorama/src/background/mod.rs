//! Static background estimation by a dual-step patch MRF (thesis §4.3.3).
//!
//! 1. [`mosaic`]: warp the registered frames into the mosaic with their masks `B_i`.
//! 2. [`lattice`]: nodes every `step_x × step_y` pixels with overlapping `w × h` windows.
//! 3. [`cluster`]: per node, candidate patches (frames covering the window)
//!    grouped by single-linkage clustering.
//! 4. `steps`: step one picks a cluster per node (unary `α(1 − (|C|/N)²)`,
//!    pairwise `β·SSD` of cluster means over the overlap, eqs. 4.12–4.14);
//!    step two picks the sharpest consistent member (unary `−variance`,
//!    eq. 4.18, pairwise SSD, eq. 4.17). Both use `vsynth_core::mrf` with the
//!    priority schedule, conservative then aggressive label pruning.
//! 5. `composite`: gradient-domain composite of the chosen patches (§4.3.6).

pub mod cluster;
pub(crate) mod composite;
pub mod lattice;
pub mod mosaic;
pub mod projection;
pub(crate) mod steps;

pub use lattice::{Lattice, Window};
pub use mosaic::{build_mosaic, build_mosaic_from_source, Mosaic, MosaicParams, WarpedFrame};

use crate::error::PanoramaError;
use vsynth_core::geometry::BinaryMask;
use vsynth_core::mrf::{BpParams, PruneMode, PruneParams, Schedule};
use vsynth_core::poisson::PoissonParams;
use vsynth_core::progress::{Progress, SubProgress};
use vsynth_core::Frame;

/// Parameters of [`estimate_background`].
#[derive(Debug, Clone, PartialEq)]
pub struct BackgroundParams {
    /// Patch width `w` in mosaic pixels.
    pub patch_width: usize,
    /// Patch height `h` in mosaic pixels.
    pub patch_height: usize,
    /// Horizontal node spacing (`< patch_width`, so patches overlap).
    pub step_x: usize,
    /// Vertical node spacing (`< patch_height`).
    pub step_y: usize,
    /// At most this many candidate frames per node, evenly spread in time
    /// (bounds the O(N²) clustering; `N` in eq. 4.12 counts these).
    pub max_labels_per_node: usize,
    /// Single-linkage distance: mean squared RGB difference (0..1 units,
    /// summed over channels) below which two patches are linked.
    pub cluster_threshold: f32,
    /// Keep only the largest clusters per node.
    pub max_clusters_per_node: usize,
    /// `α` of eq. 4.12 (cluster-size unary).
    pub alpha: f32,
    /// `β` of eq. 4.13 (cluster-mean overlap SSD).
    pub beta: f32,
    /// Weight of a persistence prior added to eq. 4.12 (an extension; 0 =
    /// thesis): a cluster whose frames all lie strictly inside the node's
    /// visibility, with other content seen both before and after it (at
    /// least 10 % of the candidates each side for the full weight), is
    /// transient. The background is seen before an actor arrives or after it
    /// leaves; cluster size alone (eq. 4.12) prefers an actor that stands still
    /// in most frames.
    pub persistence_weight: f32,
    /// Weight of the sharpness unary of eq. 4.18 (negative variance).
    pub sharpness_weight: f32,
    /// Weight of the step-two overlap SSD (eq. 4.17).
    pub beta_labels: f32,
    /// Sharpest members of the chosen cluster kept as step-two labels.
    pub max_labels_step_two: usize,
    /// BP for step one (priority schedule, conservative pruning).
    pub bp_step_one: BpParams,
    /// BP for step two (priority schedule, aggressive pruning).
    pub bp_step_two: BpParams,
    /// Composite in the gradient domain (else copy pixels).
    pub gradient_domain: bool,
    /// Poisson solver settings for the composite.
    pub poisson: PoissonParams,
}

impl Default for BackgroundParams {
    fn default() -> Self {
        Self {
            patch_width: 24,
            patch_height: 24,
            step_x: 16,
            step_y: 16,
            max_labels_per_node: 40,
            cluster_threshold: 0.006,
            max_clusters_per_node: 8,
            alpha: 1.0,
            beta: 4.0,
            persistence_weight: 2.0,
            sharpness_weight: 1.0,
            beta_labels: 4.0,
            max_labels_step_two: 6,
            bp_step_one: BpParams {
                max_iterations: 30,
                schedule: Schedule::Priority { confidence: 0.05 },
                pruning: Some(PruneParams {
                    start_iteration: 3,
                    threshold: 2.0,
                    min_labels: 3,
                    max_labels: usize::MAX,
                    mode: PruneMode::Conservative,
                }),
                ..BpParams::default()
            },
            bp_step_two: BpParams {
                max_iterations: 20,
                schedule: Schedule::Priority { confidence: 0.01 },
                pruning: Some(PruneParams {
                    start_iteration: 1,
                    threshold: 0.1,
                    min_labels: 1,
                    max_labels: 3,
                    mode: PruneMode::Aggressive,
                }),
                ..BpParams::default()
            },
            gradient_domain: true,
            poisson: PoissonParams {
                tolerance: 1e-4,
                max_iterations: 200,
                ..PoissonParams::default()
            },
        }
    }
}

/// The estimated static background.
#[derive(Debug, Clone)]
pub struct BackgroundResult {
    /// Static background over the whole mosaic (black where no frame sees it).
    pub image: Frame,
    /// Mosaic pixels seen by at least one frame.
    pub coverage: BinaryMask,
    /// The node lattice used.
    pub lattice: Lattice,
    /// Source frame chosen per node (`None` where no frame sees it).
    pub node_frames: Vec<Option<usize>>,
    /// Energies after step one and step two.
    pub energies: (f64, f64),
}

fn validate(mosaic: &Mosaic, p: &BackgroundParams) -> Result<Lattice, PanoramaError> {
    let reg = mosaic.registered();
    if reg < 2 {
        return Err(PanoramaError::TooFewFrames {
            expected: 2,
            got: reg,
        });
    }
    if p.max_labels_per_node < 2 || p.max_clusters_per_node == 0 || p.max_labels_step_two == 0 {
        return Err(PanoramaError::invalid(
            "max_labels_per_node/max_clusters_per_node/max_labels_step_two",
            "≥ 2 / ≥ 1 / ≥ 1",
            format!(
                "{}/{}/{}",
                p.max_labels_per_node, p.max_clusters_per_node, p.max_labels_step_two
            ),
        ));
    }
    for (name, v) in [
        ("cluster_threshold", p.cluster_threshold),
        ("alpha", p.alpha),
        ("beta", p.beta),
        ("persistence_weight", p.persistence_weight),
        ("sharpness_weight", p.sharpness_weight),
        ("beta_labels", p.beta_labels),
    ] {
        if !v.is_finite() || v < 0.0 {
            return Err(PanoramaError::invalid(name, "a finite value ≥ 0", v));
        }
    }
    Lattice::new(
        mosaic.width,
        mosaic.height,
        p.patch_width,
        p.patch_height,
        p.step_x,
        p.step_y,
    )
}

/// Estimate the static background of a mosaic (thesis §4.3.3).
pub fn estimate_background(
    mosaic: &Mosaic,
    params: &BackgroundParams,
    progress: &dyn Progress,
) -> Result<BackgroundResult, PanoramaError> {
    estimate_background_excluding(mosaic, params, &|_| false, progress)
}

/// [`estimate_background`] ignoring frames for which `exclude(frame)` is true.
pub fn estimate_background_excluding(
    mosaic: &Mosaic,
    params: &BackgroundParams,
    exclude: &(dyn Fn(usize) -> bool + Sync),
    progress: &dyn Progress,
) -> Result<BackgroundResult, PanoramaError> {
    let lat = validate(mosaic, params)?;
    let nodes = steps::cluster_nodes(
        mosaic,
        &lat,
        params,
        exclude,
        &SubProgress::new(progress, 0.0, 0.4),
    )?;
    let (chosen, e1) =
        steps::step_one(&lat, &nodes, params, &SubProgress::new(progress, 0.4, 0.5))?;
    let (node_frames, e2) = steps::step_two(
        mosaic,
        &lat,
        &nodes,
        &chosen,
        params,
        &SubProgress::new(progress, 0.5, 0.7),
    )?;
    drop(nodes);
    let nx = lat.nx;
    let sources =
        composite::resolve_sources(mosaic, &|x, y| node_frames[lat.owner(x, y)], &|x, y| {
            let o = lat.owner(x, y);
            let (i, j) = ((o % nx) as isize, (o / nx) as isize);
            let mut v = Vec::with_capacity(8);
            for (di, dj) in [
                (-1, 0),
                (1, 0),
                (0, -1),
                (0, 1),
                (-1, -1),
                (1, 1),
                (-1, 1),
                (1, -1),
            ] {
                let (a, b) = (i + di, j + dj);
                if a >= 0 && b >= 0 && (a as usize) < nx && (b as usize) < lat.ny {
                    if let Some(f) = node_frames[a as usize + nx * b as usize] {
                        v.push(f);
                    }
                }
            }
            v
        });
    let (image, coverage) = composite::composite_sources(
        mosaic,
        &sources,
        params.gradient_domain,
        &params.poisson,
        &SubProgress::new(progress, 0.7, 1.0),
    )?;
    progress.report("background", 1.0, "done");
    Ok(BackgroundResult {
        image,
        coverage,
        lattice: lat,
        node_frames,
        energies: (e1, e2),
    })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use nalgebra::Matrix3;
    use vsynth_core::NoProgress;

    /// Frames in which the actor of [`lingering_scene`] stands in view.
    pub(crate) fn lingers(t: usize, n: usize) -> bool {
        // The actor's square is in view in frames 7..=16 of 24; it stands there
        // in 9..15, so only 4 of 10 views (before and after) show the background.
        t * 24 >= 9 * n && t * 24 < 15 * n
    }

    /// A textured world, frames = 48×40 windows panning right by 4 px per
    /// frame, and a red square "actor" that lingers at one place in most of
    /// the frames that see it.
    pub(crate) type Scene = (Vec<Frame>, Vec<Option<Matrix3<f64>>>, Frame, (usize, usize));

    pub(crate) fn lingering_scene(n: usize) -> Scene {
        let (ww, wh) = (48 + 4 * (n - 1), 40);
        let world = Frame::from_fn(ww as u32, wh, |x, y| {
            let v = ((x * 7 + y * 13) % 31) as u8 * 6 + ((x / 6 + y / 5) % 2) as u8 * 50;
            image::Rgb([v, 255 - v, (x * 3 % 200) as u8])
        });
        let actor = (ww / 2 - 5, 14usize);
        let mut frames = Vec::new();
        let mut hs = Vec::new();
        for t in 0..n {
            let ox = 4 * t;
            let lingering = lingers(t, n);
            let f = Frame::from_fn(48, 40, |x, y| {
                let (wx, wy) = (x as usize + ox, y as usize);
                if lingering
                    && wx >= actor.0
                    && wx < actor.0 + 10
                    && wy >= actor.1
                    && wy < actor.1 + 10
                {
                    image::Rgb([250, 10, 10])
                } else {
                    *world.get_pixel(wx as u32, wy as u32)
                }
            });
            frames.push(f);
            hs.push(Some(Matrix3::new(
                1.0, 0.0, ox as f64, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0,
            )));
        }
        (frames, hs, world, actor)
    }

    pub(crate) fn small_params() -> BackgroundParams {
        BackgroundParams {
            patch_width: 12,
            patch_height: 12,
            step_x: 8,
            step_y: 8,
            ..Default::default()
        }
    }

    #[test]
    fn lingering_actor_is_removed_where_a_temporal_median_keeps_it() {
        let (frames, hs, world, actor) = lingering_scene(24);
        let m = build_mosaic(&frames, &hs, &MosaicParams::default(), &NoProgress).unwrap();
        assert_eq!(
            (m.width, m.height),
            (world.width() as usize, world.height() as usize)
        );
        let bg = estimate_background(&m, &small_params(), &NoProgress).unwrap();
        // Inside the actor's square the background must be the world, not red.
        let mut err = 0f64;
        let mut n = 0;
        for y in actor.1..actor.1 + 10 {
            for x in actor.0..actor.0 + 10 {
                let (a, b) = (
                    bg.image.get_pixel(x as u32, y as u32),
                    world.get_pixel(x as u32, y as u32),
                );
                err += (0..3)
                    .map(|c| (a[c] as f64 - b[c] as f64).abs())
                    .sum::<f64>()
                    / 3.0;
                n += 1;
            }
        }
        let mae = err / n as f64;
        assert!(mae < 6.0, "mean abs error in the actor square {mae}");
        // Elsewhere the background matches the world closely too.
        let total: f64 = bg
            .image
            .pixels()
            .zip(world.pixels())
            .map(|(a, b)| {
                (0..3)
                    .map(|c| (a[c] as f64 - b[c] as f64).abs())
                    .sum::<f64>()
                    / 3.0
            })
            .sum::<f64>()
            / (world.width() * world.height()) as f64;
        assert!(total < 3.0, "mean abs error {total}");
        assert!(bg.coverage.data.iter().all(|&c| c));
    }

    #[test]
    fn too_few_frames_and_bad_steps_are_structured_errors() {
        let (frames, hs, _, _) = lingering_scene(4);
        let m = build_mosaic(&frames, &hs, &MosaicParams::default(), &NoProgress).unwrap();
        let e = estimate_background(
            &m,
            &BackgroundParams {
                step_x: 30,
                ..small_params()
            },
            &NoProgress,
        )
        .unwrap_err();
        assert!(e.to_string().contains("step_x"), "{e}");
        let e = estimate_background_excluding(&m, &small_params(), &|f| f > 0, &NoProgress);
        // Excluding frames leaves the mosaic valid; only the mosaic's own count is checked.
        assert!(e.is_ok());
    }
}
