//! Every real mocap file in the shared data folder imports with the right
//! joint and frame counts and plausible 2D bone lengths.

use vsynth_sprites::import::{self, asf, bvh, Camera, Motion3d};
use vsynth_sprites::skeleton::{joints as J, SkeletonSequence};

fn data(name: &str) -> Option<String> {
    let p = vsynth_core::testing::shared_file(&format!("mocap/{name}"))?;
    std::fs::read(&p)
        .ok()
        .map(|b| String::from_utf8_lossy(&b).into_owned())
}

fn dist3(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// 3D bone lengths from FK stay constant over time.
fn assert_rigid_bones(m: &Motion3d) {
    for j in 0..m.names.len() {
        let Some(p) = m.parents[j] else { continue };
        let l0 = dist3(m.frames[0][j], m.frames[0][p]);
        for f in &m.frames {
            let l = dist3(f[j], f[p]);
            assert!(
                (l - l0).abs() <= 1e-6 * (1.0 + l0),
                "bone {} changes length: {l0} vs {l}",
                m.names[j]
            );
        }
    }
}

/// All 21 joints known except possibly `allowed_missing`; bones plausibly sized.
fn assert_plausible_2d(s: &SkeletonSequence, cam: &Camera) {
    s.validate(Some((cam.width, cam.height))).unwrap();
    let len = |f: usize, a: usize, b: usize| {
        let (p, q) = (
            s.frames[f].joints[a].unwrap(),
            s.frames[f].joints[b].unwrap(),
        );
        ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt()
    };
    let mut max_thigh = 0.0f32;
    for f in 0..s.len() {
        assert!(
            s.frames[f].joints.iter().all(|j| j.is_some()),
            "frame {f} has unknown joints"
        );
        // Head above pelvis (y down) in every frame of these upright motions.
        assert!(
            s.frames[f].joints[J::HEAD].unwrap()[1] < s.frames[f].joints[J::PELVIS].unwrap()[1],
            "frame {f}"
        );
        let thigh = len(f, J::LEFT_HIP, J::LEFT_KNEE);
        let torso = len(f, J::PELVIS, J::NECK);
        assert!(
            torso > 20.0 && torso < cam.height as f32 * 0.6,
            "frame {f}: torso {torso}"
        );
        assert!(thigh < cam.height as f32 * 0.45, "frame {f}: thigh {thigh}");
        max_thigh = max_thigh.max(thigh);
        // Left and right shins agree (same actor) up to strong foreshortening.
        let (ls, rs) = (
            len(f, J::LEFT_KNEE, J::LEFT_ANKLE),
            len(f, J::RIGHT_KNEE, J::RIGHT_ANKLE),
        );
        assert!(
            ls < 5.0 * rs + 10.0 && rs < 5.0 * ls + 10.0,
            "frame {f}: shins {ls} {rs}"
        );
    }
    assert!(max_thigh > 20.0, "thighs never longer than {max_thigh}px");
}

#[test]
fn cmu_bvh_walk_and_hop_import_with_31_joints() {
    for (name, frames) in [("cmu_131_01_walk.bvh", 994), ("cmu_131_03_hop.bvh", 1102)] {
        let Some(text) = data(name) else { return };
        let b = bvh::parse(&text).unwrap();
        let m = b.forward_kinematics();
        assert_eq!(m.joint_count(), 31, "{name}");
        assert_eq!(m.frames.len(), frames, "{name}");
        assert!((m.fps - 120.0).abs() < 0.1, "{name}: {}", m.fps);
        assert_rigid_bones(&m);
        let cam = Camera::default();
        let s = m.to_human21(&cam).unwrap();
        assert_eq!(s.len(), frames);
        assert_plausible_2d(&s, &cam);
    }
}

#[test]
fn cmu_asf_amc_with_crlf_imports_343_frames() {
    let (Some(asf_text), Some(amc_text)) = (data("cmu_12.asf"), data("cmu_02_01_walk.amc")) else {
        return;
    };
    assert!(amc_text.contains("\r\n"));
    let sk = asf::parse_asf(&asf_text).unwrap();
    assert!(sk.degrees);
    assert_eq!(sk.bones.len(), 31); // root + 30 bones
    let m = asf::parse_amc(&sk, &amc_text).unwrap();
    assert_eq!(m.frames.len(), 343);
    assert_eq!(m.joint_count(), 31);
    assert_rigid_bones(&m);
    let cam = Camera {
        yaw_deg: 30.0,
        ..Camera::default()
    };
    let s = m.to_human21(&cam).unwrap();
    assert_plausible_2d(&s, &cam);
    // Through the generic entry point too.
    let s2 = import::import(
        import::SkeletonFormat::Amc,
        &import::ImportInput {
            text: &amc_text,
            asf: Some(&asf_text),
        },
        &import::ImportParams {
            camera: cam.clone(),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(s2, s);
}

#[test]
fn mixamo_and_mocapbank_bvh_dialects_import() {
    for (name, frames, joints) in [("mixamo_freebvh.bvh", 69, 55), ("mocapbank.bvh", 455, 19)] {
        let Some(text) = data(name) else { return };
        let b = bvh::parse(&text).unwrap();
        let m = b.forward_kinematics();
        assert_eq!(m.frames.len(), frames, "{name}");
        assert_eq!(m.joint_count(), joints, "{name}");
        assert!((m.fps - 30.0).abs() < 0.1, "{name}: {}", m.fps);
        assert_rigid_bones(&m);
        let cam = Camera::default();
        let s = b.to_human21(&cam).unwrap();
        assert_plausible_2d(&s, &cam);
    }
}
