//! The pose-synthesis pipeline (thesis §3.4, Figures 3.14–3.15): validate the
//! inputs, segment each sprite, select body parts, mesh and classify each
//! sprite, place the selected parts in the target pose (skinning + ARAP),
//! keep confident parts as fixed content and fuse the uncertain overlaps with
//! the patch MRF (or average them, the baseline), then compose the RGBA sprite,
//! an optional composite and debug images.

use crate::classify::{classify, TriangleClass};
use crate::error::checkpoint;
use crate::fusion::{fuse, FusionInput, FusionMode, FusionParams};
use crate::mesh::{build_mesh, Mesh, MeshParams};
use crate::parts::{part_joints, select_parts, Part, PartChoice, PARTS};
use crate::segment::{segment, SpriteSource};
use crate::warp::{place, render_layer, Layer};
use crate::PoseError;
use image::{Rgb, RgbImage, Rgba, RgbaImage};
use rayon::prelude::*;
use vsynth_core::geometry::BinaryMask;
use vsynth_core::mrf::BpParams;
use vsynth_core::progress::SubProgress;
use vsynth_core::Progress;
use vsynth_skeleton::cost::CostParams;
use vsynth_skeleton::{SkeletonFrame, Topology};

/// Fewest and most input images accepted.
pub const MIN_INPUTS: usize = 2;
pub const MAX_INPUTS: usize = 8;

/// One input photo.
#[derive(Debug, Clone)]
pub struct PoseInput {
    pub image: RgbImage,
    /// Its 21-joint skeleton (required; `None` is reported as an error naming the input).
    pub skeleton: Option<SkeletonFrame>,
    /// How to cut out the sprite.
    pub sprite: SpriteSource,
}

/// Parameters of [`synthesize_pose`] (JSON: any subset of the fields).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PoseParams {
    /// α of eq. 3.4 (agreement with fixed content).
    pub alpha: f32,
    /// β of eq. 3.5 (continuity across patch overlaps).
    pub beta: f32,
    /// Side of the fusion patches (pixels, >= 2).
    pub patch_size: usize,
    /// Overlap between neighbouring patches (pixels, < patch_size).
    pub overlap: usize,
    /// Parts whose skeleton cost is within this of the best are all kept (§3.4.1.1).
    pub ambiguity: f32,
    /// Deform placed parts with ARAP (joints as handles); off = bone skinning only.
    pub arap: bool,
    /// Skeleton cost weights (eq. 3.3).
    pub cost: CostParams,
    /// Mesh construction.
    pub mesh: MeshParams,
    /// MRF fusion or the averaging baseline.
    pub fusion: FusionMode,
    /// Per-pixel cost of content a fusion label cannot supply (colours 0–1).
    pub miss_cost: f32,
    /// BP solver settings.
    pub bp: BpParams,
    /// Placed triangles whose edges stretch or shrink by more than this factor
    /// (or flip) are dropped rather than smeared (>= 1).
    pub max_stretch: f64,
}

impl Default for PoseParams {
    fn default() -> Self {
        Self {
            alpha: 10.0,
            beta: 1.0,
            patch_size: 16,
            overlap: 6,
            ambiguity: 0.02,
            arap: true,
            cost: CostParams::default(),
            mesh: MeshParams::default(),
            fusion: FusionMode::Mrf,
            miss_cost: 0.05,
            bp: BpParams::default(),
            max_stretch: 2.5,
        }
    }
}

/// Debug images.
#[derive(Debug, Clone)]
pub struct PoseDebug {
    /// Target-space map: fixed pixels in their part colour, fused pixels grey.
    pub part_map: RgbImage,
    /// Per input: its image with the mesh drawn over it (confident triangles'
    /// edges in their part colour, uncertain ones white).
    pub meshes: Vec<RgbImage>,
    /// Target-space map of the input each fused pixel came from.
    pub fusion_labels: RgbImage,
}

/// Numbers describing a run.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PoseStats {
    /// Mean distance of ARAP handles to their target joints (pixels; 0 without ARAP).
    pub arap_residual_px: f64,
    pub mesh_vertices: Vec<usize>,
    pub mesh_triangles: Vec<usize>,
    pub fixed_pixels: usize,
    pub fused_pixels: usize,
    pub overlap_pixels: usize,
    pub fusion_nodes: usize,
    pub bp_iterations: usize,
    pub bp_energy: f64,
}

/// Result of [`synthesize_pose`].
#[derive(Debug, Clone)]
pub struct PoseOutput {
    /// The synthesised sprite in the target pose (alpha 255 on the figure).
    pub sprite: RgbaImage,
    /// The sprite over the background, when one was given.
    pub composite: Option<RgbImage>,
    /// Part selection (costs and retained inputs per part).
    pub parts: Vec<PartChoice>,
    /// Pixels fused from two or more candidates.
    pub overlap: BinaryMask,
    pub debug: PoseDebug,
    pub stats: PoseStats,
}

fn check_skeleton(field: &str, sk: &SkeletonFrame, n: usize) -> Result<(), PoseError> {
    if sk.joints.len() != n {
        return Err(PoseError::invalid(
            field,
            format!("{n} joints (human21)"),
            sk.joints.len(),
        ));
    }
    for (j, p) in sk.joints.iter().enumerate() {
        match p {
            Some(p) if vsynth_skeleton::coordinate_ok(*p) => {}
            Some(p) => {
                return Err(PoseError::invalid(
                    format!("{field}.joints[{j}]"),
                    format!(
                        "finite coordinates within ±{}",
                        vsynth_skeleton::MAX_COORDINATE
                    ),
                    format!("{p:?}"),
                ))
            }
            None => {
                return Err(PoseError::invalid(
                    format!("{field}.joints[{j}]"),
                    "a known joint",
                    "null",
                ))
            }
        }
    }
    Ok(())
}

fn validate(
    inputs: &[PoseInput],
    topology: &Topology,
    target: &SkeletonFrame,
    background: Option<&RgbImage>,
    params: &PoseParams,
) -> Result<(), PoseError> {
    if !(MIN_INPUTS..=MAX_INPUTS).contains(&inputs.len()) {
        return Err(PoseError::InputCount {
            expected: format!("{MIN_INPUTS} to {MAX_INPUTS}"),
            got: inputs.len(),
        });
    }
    if !topology.is_human21() {
        return Err(PoseError::invalid(
            "topology",
            "the human21 skeleton",
            format!("a topology of {} joints", topology.len()),
        ));
    }
    check_skeleton("target", target, topology.len())?;
    for (i, inp) in inputs.iter().enumerate() {
        let Some(sk) = &inp.skeleton else {
            return Err(PoseError::MissingSkeleton { input: i });
        };
        if inp.image.width() < 8 || inp.image.height() < 8 {
            return Err(PoseError::InputMismatch {
                input: i,
                field: "image",
                expected: "at least 8x8 pixels".into(),
                got: format!("{}x{}", inp.image.width(), inp.image.height()),
            });
        }
        check_skeleton(&format!("inputs[{i}].skeleton"), sk, topology.len())?;
    }
    if let Some(bg) = background {
        if bg.width() == 0 || bg.height() == 0 {
            return Err(PoseError::invalid(
                "background",
                "a non-empty image",
                "0 pixels",
            ));
        }
    }
    params.validate()
}

/// Largest fusion patch side (pixels).
pub const MAX_PATCH_SIZE: usize = 128;

impl PoseParams {
    /// Check the ranges of every field (done by [`synthesize_pose`] first;
    /// job adapters call it at submission).
    pub fn validate(&self) -> Result<(), PoseError> {
        for (name, v) in [
            ("alpha", self.alpha),
            ("beta", self.beta),
            ("ambiguity", self.ambiguity),
            ("miss_cost", self.miss_cost),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(PoseError::invalid(name, "a finite number >= 0", v));
            }
        }
        if !(self.max_stretch.is_finite() && self.max_stretch >= 1.0) {
            return Err(PoseError::invalid(
                "max_stretch",
                "a finite number >= 1",
                self.max_stretch,
            ));
        }
        if !(2..=MAX_PATCH_SIZE).contains(&self.patch_size) {
            return Err(PoseError::invalid(
                "patch_size",
                format!("2..={MAX_PATCH_SIZE}"),
                self.patch_size,
            ));
        }
        if self.overlap >= self.patch_size {
            return Err(PoseError::invalid(
                "overlap",
                format!("less than patch_size ({})", self.patch_size),
                self.overlap,
            ));
        }
        self.mesh.validate()
    }
}

/// Per-input work products.
struct Prepared {
    mask: BinaryMask,
    mesh: Mesh,
    classes: Vec<TriangleClass>,
    layer: Layer,
    residual: f64,
}

/// Synthesise the figure in the `target` pose from 2–8 input photos with skeletons.
///
/// The output canvas is the background's size when one is given, else the
/// first input's. Progress stages: `segment`, `mesh`, `place`, `fuse`.
pub fn synthesize_pose(
    inputs: &[PoseInput],
    topology: &Topology,
    target: &SkeletonFrame,
    background: Option<&RgbImage>,
    params: &PoseParams,
    progress: &dyn Progress,
) -> Result<PoseOutput, PoseError> {
    validate(inputs, topology, target, background, params)?;
    let (cw, ch) = match background {
        Some(bg) => (bg.width() as usize, bg.height() as usize),
        None => (
            inputs[0].image.width() as usize,
            inputs[0].image.height() as usize,
        ),
    };
    let skels: Vec<&SkeletonFrame> = inputs.iter().filter_map(|i| i.skeleton.as_ref()).collect();
    let parts = select_parts(topology, &skels, target, &params.cost, params.ambiguity);
    let choice = |p: Part| &parts[p.index()];
    // Which inputs supply which parts; their joints become ARAP handles.
    let uses = |i: usize| -> Vec<Part> {
        PARTS
            .iter()
            .copied()
            .filter(|&p| choice(p).candidates.contains(&i))
            .collect()
    };
    progress.report("segment", 0.0, "segmenting sprites");
    let masks: Vec<BinaryMask> = inputs
        .par_iter()
        .enumerate()
        .map(|(i, inp)| segment(i, &inp.image, &inp.sprite))
        .collect::<Result<_, _>>()?;
    checkpoint(progress)?;
    progress.report("mesh", 0.1, "meshing sprites");
    let prepared: Vec<Prepared> = inputs
        .par_iter()
        .zip(masks)
        .enumerate()
        .map(|(i, (inp, mask))| -> Result<Prepared, PoseError> {
            checkpoint(progress)?;
            let sk = skels[i];
            let mesh = build_mesh(i, &inp.image, &mask, topology, sk, &params.mesh)?;
            let classes = classify(&mesh, topology, sk);
            let used = uses(i);
            let mut handles: Vec<usize> = Vec::new();
            if params.arap && !used.is_empty() {
                for p in used.iter().copied().chain([Part::Torso]) {
                    for j in part_joints(topology, p) {
                        if !handles.contains(&j) {
                            handles.push(j);
                        }
                    }
                }
            }
            let (pos, residual) = place(i, &mesh, topology, sk, target, &handles)?;
            let layer = render_layer(
                &inp.image,
                &mask,
                &mesh,
                &classes,
                &pos,
                cw,
                ch,
                params.max_stretch,
            );
            Ok(Prepared {
                mask,
                mesh,
                classes,
                layer,
                residual,
            })
        })
        .collect::<Result<_, _>>()?;
    checkpoint(progress)?;
    progress.report("place", 0.6, "selecting pixels");
    // Fixed content: confident pixels of uniquely matched parts from their winner.
    let n = cw * ch;
    let mut fixed: Vec<Option<[f32; 3]>> = vec![None; n];
    let mut fixed_part: Vec<Option<Part>> = vec![None; n];
    for (i, pr) in prepared.iter().enumerate() {
        for k in 0..n {
            let t = pr.layer.triangle[k];
            if t == u32::MAX {
                continue;
            }
            let c = pr.classes[t as usize];
            let ch = choice(c.part);
            if c.confident && ch.is_unique() && ch.candidates[0] == i {
                let better = fixed_part[k].is_none_or(|q| c.part.layer() > q.layer());
                if better {
                    fixed[k] = pr.layer.colour[k];
                    fixed_part[k] = Some(c.part);
                }
            }
        }
    }
    // Pool: uncertain pixels of inputs selected for both nearby parts, and
    // confident pixels of ambiguous parts from their candidates.
    let pool: Vec<Vec<Option<[f32; 3]>>> = prepared
        .iter()
        .enumerate()
        .map(|(i, pr)| {
            (0..n)
                .map(|k| {
                    let t = pr.layer.triangle[k];
                    if t == u32::MAX || fixed[k].is_some() {
                        return None;
                    }
                    let c = pr.classes[t as usize];
                    let sel = |p: Part| choice(p).candidates.contains(&i);
                    let ok = if c.confident {
                        !choice(c.part).is_unique() && sel(c.part)
                    } else {
                        // Only inputs that carry both neighbouring parts
                        // in the target pose; others would leave torn slivers.
                        sel(c.part) && sel(c.second)
                    };
                    if ok {
                        pr.layer.colour[k]
                    } else {
                        None
                    }
                })
                .collect()
        })
        .collect();
    checkpoint(progress)?;
    progress.report("fuse", 0.7, "fusing overlaps");
    let fparams = FusionParams {
        patch: params.patch_size,
        overlap: params.overlap,
        alpha: params.alpha,
        beta: params.beta,
        miss_cost: params.miss_cost,
        bp: params.bp,
        mode: params.fusion,
    };
    let fin = FusionInput {
        width: cw,
        height: ch,
        fixed: &fixed,
        pool,
        full: prepared.iter().map(|p| p.layer.colour.as_slice()).collect(),
    };
    let sub = SubProgress::new(progress, 0.7, 0.95);
    let fused = fuse(&fin, &fparams, &sub)?;
    // Compose.
    let to8 = |c: [f32; 3]| [0, 1, 2].map(|i| (c[i] * 255.0).round().clamp(0.0, 255.0) as u8);
    let mut sprite = RgbaImage::new(cw as u32, ch as u32);
    let mut part_map = RgbImage::new(cw as u32, ch as u32);
    let mut labels_img = RgbImage::new(cw as u32, ch as u32);
    let palette = [
        [230u8, 80, 80],
        [80, 200, 90],
        [80, 120, 240],
        [240, 200, 60],
        [200, 90, 220],
        [60, 210, 220],
        [250, 150, 60],
        [160, 160, 160],
    ];
    let (mut nfixed, mut nfused) = (0usize, 0usize);
    for k in 0..n {
        let (x, y) = ((k % cw) as u32, (k / cw) as u32);
        let c = if let Some(c) = fixed[k] {
            nfixed += 1;
            if let Some(p) = fixed_part[k] {
                part_map.put_pixel(x, y, Rgb(p.colour()));
            }
            Some(c)
        } else if let Some(c) = fused.colour[k] {
            nfused += 1;
            part_map.put_pixel(x, y, Rgb([128, 128, 128]));
            let s = fused.source[k];
            labels_img.put_pixel(
                x,
                y,
                Rgb(if s == u8::MAX {
                    [255, 255, 255]
                } else {
                    palette[s as usize % 8]
                }),
            );
            Some(c)
        } else {
            None
        };
        if let Some(c) = c {
            let [r, g, b] = to8(c);
            sprite.put_pixel(x, y, Rgba([r, g, b, 255]));
        }
    }
    let composite = background.map(|bg| {
        let mut out = bg.clone();
        for (x, y, p) in sprite.enumerate_pixels() {
            if p[3] > 0 {
                out.put_pixel(x, y, Rgb([p[0], p[1], p[2]]));
            }
        }
        out
    });
    let meshes = inputs
        .iter()
        .zip(&prepared)
        .map(|(inp, pr)| draw_mesh(&inp.image, &pr.mesh, &pr.classes))
        .collect();
    let used_res: Vec<f64> = prepared
        .iter()
        .filter(|p| p.residual > 0.0)
        .map(|p| p.residual)
        .collect();
    let arap_residual_px = if used_res.is_empty() {
        0.0
    } else {
        used_res.iter().sum::<f64>() / used_res.len() as f64
    };
    let overlap = BinaryMask {
        width: cw,
        height: ch,
        data: fused.overlap.clone(),
    };
    let stats = PoseStats {
        arap_residual_px,
        mesh_vertices: prepared.iter().map(|p| p.mesh.vertices.len()).collect(),
        mesh_triangles: prepared.iter().map(|p| p.mesh.triangles.len()).collect(),
        fixed_pixels: nfixed,
        fused_pixels: nfused,
        overlap_pixels: overlap.count(),
        fusion_nodes: fused.nodes,
        bp_iterations: fused.iterations,
        bp_energy: fused.energy,
    };
    let _ = prepared.iter().map(|p| p.mask.count()).sum::<usize>();
    progress.report("fuse", 1.0, "done");
    Ok(PoseOutput {
        sprite,
        composite,
        parts,
        overlap,
        debug: PoseDebug {
            part_map,
            meshes,
            fusion_labels: labels_img,
        },
        stats,
    })
}

/// The input image with its mesh edges drawn in part colours (white = uncertain).
fn draw_mesh(image: &RgbImage, mesh: &Mesh, classes: &[TriangleClass]) -> RgbImage {
    let mut out = image.clone();
    for (t, c) in mesh.triangles.iter().zip(classes) {
        let col = if c.confident {
            c.part.colour()
        } else {
            [255, 255, 255]
        };
        for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
            vsynth_core::draw::line(&mut out, mesh.vertices[a], mesh.vertices[b], col);
        }
    }
    out
}

/// The `sprites.animate` fallback: synthesise one frame of a filmed sprite in
/// the `target` pose from `frames` of the same clip (with their skeletons and
/// the clip's clean background plate), composited over the plate.
///
/// Picks, per body part, the frame whose part matches best (plus the runner-up
/// for the torso so there is something to fuse), at most [`MAX_INPUTS`] frames.
#[allow(clippy::too_many_arguments)]
pub fn synthesize_frame(
    frames: &[&RgbImage],
    skeletons: &[SkeletonFrame],
    plate: &RgbImage,
    plate_threshold: f32,
    topology: &Topology,
    target: &SkeletonFrame,
    params: &PoseParams,
    progress: &dyn Progress,
) -> Result<RgbImage, PoseError> {
    if frames.len() != skeletons.len() {
        return Err(PoseError::invalid(
            "skeletons",
            format!("one per frame ({})", frames.len()),
            skeletons.len(),
        ));
    }
    if frames.len() < MIN_INPUTS {
        return Err(PoseError::InputCount {
            expected: format!("at least {MIN_INPUTS}"),
            got: frames.len(),
        });
    }
    check_skeleton("target", target, topology.len())?;
    for (i, s) in skeletons.iter().enumerate() {
        check_skeleton(&format!("inputs[{i}].skeleton"), s, topology.len())?;
    }
    let refs: Vec<&SkeletonFrame> = skeletons.iter().collect();
    let choice = select_parts(topology, &refs, target, &params.cost, 0.0);
    let mut pick: Vec<usize> = Vec::new();
    for c in &choice {
        let mut order: Vec<usize> = (0..c.costs.len()).collect();
        order.sort_by(|&a, &b| c.costs[a].total_cmp(&c.costs[b]));
        let take = if c.part == Part::Torso { 2 } else { 1 };
        for &i in order.iter().take(take) {
            if !pick.contains(&i) && pick.len() < MAX_INPUTS {
                pick.push(i);
            }
        }
    }
    if pick.len() < MIN_INPUTS {
        if let Some(i) = (0..frames.len()).find(|i| !pick.contains(i)) {
            pick.push(i);
        }
    }
    let inputs: Vec<PoseInput> = pick
        .iter()
        .map(|&i| PoseInput {
            image: frames[i].clone(),
            skeleton: Some(skeletons[i].clone()),
            sprite: SpriteSource::Plate {
                plate: plate.clone(),
                threshold: plate_threshold,
            },
        })
        .collect();
    let out = synthesize_pose(&inputs, topology, target, Some(plate), params, progress)?;
    out.composite
        .ok_or_else(|| PoseError::invalid("plate", "a background plate", "none"))
}
