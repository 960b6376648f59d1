//! vsynth-traffic: video-based synthesis for rigid objects (thesis chapter 2,
//! §2.3–2.4, "Video-Based Synthesis for Rigid Objects").
//!
//! Analysis ([`analyze`]): background, occlusion map (§2.3.1.2), polygon
//! masks for intermediate frames (§2.3.1.3), window trajectories (eq. 2.1),
//! sprites and shadow maps and a PCA appearance model per vehicle (eq. 2.2)
//! with autoregressive extrapolation of frames cut by the border or occluded.
//! Synthesis ([`synthesize`], §2.3.2): scenarios of vehicle instances with
//! speed profiles, a car-following model, back-to-front rendering with soft
//! masks and shadow maps, occlusion-map restoration and exact ground truth.
//! Proposals ([`propose`]) suggest annotations from background differences;
//! [`cvat`] imports CVAT video polygon tracks as annotations. Ground truth
//! is exported as MOT, COCO (RLE), KITTI and instance-mask PNGs ([`truth`]).

#![forbid(unsafe_code)]

pub mod analyze;
pub mod annotation;
pub mod ar;
pub mod blur;
pub mod cvat;
mod error;
pub mod extract;
pub mod follow;
pub mod masks;
pub mod model;
pub mod occlusion;
pub mod pca;
pub mod propose;
pub mod render;
pub mod scenario;
pub mod scene;
pub mod trajectory;
pub mod truth;

pub use error::TrafficError;

pub use analyze::{analyze, analyze_with_background, analyze_with_occlusion_image, AnalyzeParams};
pub use annotation::{Keyframe, Rect, VehicleAnnotation};
pub use propose::{propose, propose_with_background, Proposal, ProposeParams};
pub use render::{synthesize, SynthParams, SynthSummary};
pub use scenario::{preset, PresetParams, Scenario, SpeedProfile, VehicleInstance};
pub use scene::Scene;
pub use truth::coco::export_coco;
pub use truth::mot::export_mot;
pub use truth::{FrameTruth, ObjectTruth};
