//! Model building of the analysis (thesis §2.3.1.4, eq. 2.2): the PCA of a
//! vehicle's samples, autoregressive completion of the coefficients of the
//! frames left out, quantisation of the stored model and its reconstruction
//! quality.

use vsynth_core::Frame;

use super::planning::Plan;
use super::samplers::sample_window;
use super::AnalyzeParams;
use crate::extract::{Rgb3, WindowMap};
use crate::model::{quantise, round_f16, split_vector, VehicleModel};
use crate::pca::{self, Keep};
use crate::TrafficError;

/// Fit the PCA, complete the coefficients by AR and measure the reconstruction.
pub(super) fn build_model(
    p: Plan,
    background: &Frame,
    params: &AnalyzeParams,
) -> Result<VehicleModel, TrafficError> {
    let pca = pca::fit(
        &p.samples,
        Keep {
            k: params.components,
            energy: params.energy,
        },
    );
    let k = pca.basis.len();
    let n = p.observed.len();
    let obs_idx: Vec<usize> = (0..n).filter(|i| p.observed[*i]).collect();
    let mut coeffs = vec![0f32; n * k];
    for comp in 0..k {
        let mut series: Vec<Option<f64>> = vec![None; n];
        for (si, &fi) in obs_idx.iter().enumerate() {
            series[fi] = Some(pca.coeffs[si][comp] as f64);
        }
        let filled = crate::ar::fill_gaps(&series, params.ar_max_order, params.ar_slack);
        for (fi, v) in filled.iter().enumerate() {
            coeffs[fi * k + comp] = *v as f32;
        }
    }
    round_f16(&mut coeffs);
    let nv2 = 2 * p.polys.first().map(|q| q.len()).unwrap_or(0);
    let rms: Vec<f64> = pca
        .eigenvalues
        .iter()
        .map(|l| (l / p.samples.len().max(1) as f64).sqrt())
        .collect();
    let qz = quantise(
        &pca.mean,
        &pca.basis,
        nv2,
        p.w,
        &rms,
        params.quantisation_levels / 255.0,
    );
    let mut model = VehicleModel {
        id: p.name,
        lane: 0,
        first_frame: p.first,
        last_frame: p.last,
        trajectory: p.traj,
        sprite_width: p.w,
        sprite_height: p.h,
        n_vertices: p.polys.first().map(|q| q.len()).unwrap_or(0),
        vertex_scale: params.vertex_scale,
        mask_softness: params.mask_softness,
        dim: pca.dim,
        eigenvalues: pca.eigenvalues.clone(),
        mean_vertices: qz.mean_vertices,
        basis_vertices: qz.basis_vertices,
        mean_lo: qz.mean_lo,
        mean_step: qz.mean_step,
        basis_steps: qz.basis_steps,
        pixels_z: qz.pixels_z,
        coeffs,
        observed: p.observed,
        front_row: p.front_row,
        mask_width: p.mask_width,
        keyframes: Vec::new(),
        recon_psnr_db: 0.0,
        raw_window_bytes: p.raw_bytes,
    };
    // Reconstruction quality over the observed frames (windows composited on the background).
    let dec = model.decode()?;
    let mut se = 0.0;
    let mut count = 0usize;
    for (si, &fi) in obs_idx.iter().enumerate() {
        let win = p.windows[fi];
        let map = WindowMap {
            window: win,
            w: p.w,
            h: p.h,
        };
        let bgw = sample_window(background, &map);
        let orig = split_vector(&model, &p.samples[si], win);
        let rec =
            crate::pca::reconstruct(&dec.mean, &dec.basis, &model.coeffs[fi * k..(fi + 1) * k]);
        let rec = split_vector(&model, &rec, win);
        se += composite_se(&orig, &rec, &bgw);
        count += 3 * p.w * p.h;
    }
    drop(dec);
    model.recon_psnr_db = psnr(se / count.max(1) as f64);
    Ok(model)
}

/// Sum of squared differences between two appearances composited over `bg`.
pub fn composite_se(a: &crate::model::Appearance, b: &crate::model::Appearance, bg: &Rgb3) -> f64 {
    let mut se = 0.0;
    for i in 0..a.mask.data.len() {
        for (c, bgc) in bg.iter().enumerate() {
            let g = bgc.data[i];
            let va = a.mask.data[i] * a.sprite[c].data[i]
                + (1.0 - a.mask.data[i]) * g * a.shadow[c].data[i];
            let vb = b.mask.data[i] * b.sprite[c].data[i]
                + (1.0 - b.mask.data[i]) * g * b.shadow[c].data[i];
            let d = (va.clamp(0.0, 1.0) - vb.clamp(0.0, 1.0)) as f64;
            se += d * d;
        }
    }
    se
}

/// PSNR (dB) of a mean squared error on a 0..1 scale.
pub fn psnr(mse: f64) -> f64 {
    if mse <= 1e-12 {
        120.0
    } else {
        vsynth_core::metrics::psnr(mse, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::super::planning::plan_vehicle;
    use super::super::samplers::sample_frame;
    use super::super::test_clip::{clip, CLIP_FRAMES, CLIP_H, CLIP_W};
    use super::*;
    use crate::occlusion::OcclusionMap;
    use vsynth_core::video::FrameSource;

    #[test]
    fn psnr_is_capped_for_a_perfect_reconstruction() {
        assert_eq!(psnr(0.0), 120.0);
        assert!((psnr(0.01) - 20.0).abs() < 1e-9);
    }

    #[test]
    fn a_rigid_box_is_modelled_with_a_high_reconstruction_psnr() {
        let (mut src, v) = clip();
        let occ = OcclusionMap {
            width: CLIP_W,
            height: CLIP_H,
            fluctuating: vec![true; (CLIP_W * CLIP_H) as usize],
        };
        let params = AnalyzeParams::default();
        let mut plan =
            plan_vehicle(0, &v[0], &occ, &params, CLIP_FRAMES, &mut Vec::new()).expect("plans");
        let frame = src.frame(3).expect("frame");
        let background = src.frame(CLIP_FRAMES - 1).expect("frame");
        sample_frame(&mut plan, 0, 3, &frame, &background, &[], &params);
        assert_eq!(plan.samples.len(), 1);
        let model = build_model(
            plan_with_all_samples(&mut src, &v, &params),
            &background,
            &params,
        )
        .expect("model");
        assert!(model.recon_psnr_db > 20.0, "{}", model.recon_psnr_db);
        assert_eq!(
            model.coeffs.len(),
            CLIP_FRAMES as usize * model.eigenvalues.len()
        );
        assert_eq!(model.id, "box0");
        let bgw = sample_window(
            &background,
            &WindowMap {
                window: model.trajectory.at(3.0),
                w: model.sprite_width,
                h: model.sprite_height,
            },
        );
        let dec = model.decode().expect("decodes");
        let k = model.eigenvalues.len();
        let rec = crate::pca::reconstruct(&dec.mean, &dec.basis, &model.coeffs[3 * k..4 * k]);
        let a = split_vector(&model, &rec, model.trajectory.at(3.0));
        assert_eq!(composite_se(&a, &a, &bgw), 0.0);
    }

    /// Plan vehicle 0 and sample every frame of its span.
    fn plan_with_all_samples(
        src: &mut dyn FrameSource,
        v: &[crate::annotation::VehicleAnnotation],
        params: &AnalyzeParams,
    ) -> Plan {
        let occ = OcclusionMap {
            width: CLIP_W,
            height: CLIP_H,
            fluctuating: vec![true; (CLIP_W * CLIP_H) as usize],
        };
        let mut plan =
            plan_vehicle(0, &v[0], &occ, params, CLIP_FRAMES, &mut Vec::new()).expect("plans");
        let background = Frame::from_pixel(CLIP_W, CLIP_H, image::Rgb([95, 100, 105]));
        for t in plan.first..=plan.last {
            let f = src.frame(t as u64).expect("frame");
            sample_frame(&mut plan, 0, t, &f, &background, &[], params);
        }
        plan
    }

    #[test]
    fn frames_left_out_get_their_coefficients_by_autoregression() {
        let (mut src, v) = clip();
        let params = AnalyzeParams::default();
        let mut plan = plan_with_all_samples(&mut src, &v, &params);
        // Leave frame 10 out of the PCA.
        plan.observed[10] = false;
        plan.samples.remove(10);
        let background = Frame::from_pixel(CLIP_W, CLIP_H, image::Rgb([95, 100, 105]));
        let model = build_model(plan, &background, &params).expect("model");
        let k = model.eigenvalues.len();
        assert!(!model.observed[10]);
        assert!(model.coeffs[10 * k..11 * k].iter().all(|c| c.is_finite()));
    }
}
