//! MOTChallenge ground truth (MOT17 `gt.txt`) and a TrackEval-ready sequence
//! layout (`<seq>/seqinfo.ini`, `<seq>/gt/gt.txt`).
//!
//! A line is `frame,id,bb_left,bb_top,bb_width,bb_height,conf,class,visibility`
//! with 1-based frames, the public track id, the box of the *whole* vehicle
//! (its mask polygon, unoccluded and unclipped, as MOT17 boxes cover occluded
//! parts) in MOTChallenge's 1-based pixel convention (the top-left pixel is
//! (1, 1): vsynth's centre coordinates + 1.5; motmetrics subtracts 1 on load), `conf` = 1 (the row is evaluated), the MOT17 class and the
//! visibility: visible mask pixels over the mask area, from the exact masks.
//!
//! MOT17 class ids: 1 pedestrian, 2 person on vehicle, **3 car**, 4 bicycle,
//! 5 motorbike, 6 non-motorized vehicle, 7 static person, 8 distractor,
//! 9 occluder, 10 occluder on the ground, 11 occluder full, 12 reflection.
//! Every synthesised vehicle is a car ([`CLASS_CAR`]). A row is written for
//! each vehicle with at least one visible pixel.

use std::io::{Seek, Write};

use super::masks::zip_error;
use super::FrameTruth;
use crate::TrafficError;

/// MOT17 class id of a car.
pub const CLASS_CAR: u32 = 3;

/// MOTChallenge lines of one frame.
pub fn mot_lines(t: &FrameTruth) -> String {
    let mut s = String::new();
    for o in t.objects.iter().filter(|o| o.bbox.is_some()) {
        let b = o.full_bbox;
        let (x, y) = (b[0] + 1.5, b[1] + 1.5);
        s.push_str(&format!(
            "{},{},{:.2},{:.2},{:.2},{:.2},1,{CLASS_CAR},{:.4}\n",
            t.frame + 1,
            o.public_id(),
            x,
            y,
            b[2],
            b[3],
            o.visible_fraction.clamp(0.0, 1.0)
        ));
    }
    s
}

/// MOTChallenge CSV of a whole video.
pub fn export_mot(frames: &[FrameTruth]) -> String {
    frames.iter().map(mot_lines).collect()
}

/// Sequence facts written to `seqinfo.ini`.
#[derive(Debug, Clone, PartialEq)]
pub struct SeqInfo {
    /// Sequence (folder) name.
    pub name: String,
    pub frame_rate: f64,
    pub length: u64,
    pub width: u32,
    pub height: u32,
}

impl SeqInfo {
    /// The `seqinfo.ini` text TrackEval and the MOTChallenge devkit read.
    pub fn ini(&self) -> String {
        format!(
            "[Sequence]\nname={}\nimDir=img1\nframeRate={}\nseqLength={}\nimWidth={}\nimHeight={}\nimExt=.png\n",
            self.name,
            self.frame_rate.round().max(1.0) as u64,
            self.length,
            self.width,
            self.height
        )
    }
}

/// Write the TrackEval layout of one sequence into a ZIP archive:
/// `<name>/seqinfo.ini` and `<name>/gt/gt.txt` (unzip it into
/// `data/gt/mot_challenge/<benchmark>-<split>/`).
pub fn write_trackeval_zip<W: Write + Seek>(
    info: &SeqInfo,
    gt: &str,
    out: W,
) -> Result<W, TrafficError> {
    let mut z = zip::ZipWriter::new(out);
    let opts = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated);
    for (path, body) in [
        (format!("{}/seqinfo.ini", info.name), info.ini()),
        (format!("{}/gt/gt.txt", info.name), gt.to_string()),
    ] {
        z.start_file(path, opts).map_err(zip_error)?;
        z.write_all(body.as_bytes())
            .map_err(|e| TrafficError::Core(e.into()))?;
    }
    z.finish().map_err(zip_error)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::truth::tests::truth;
    use std::io::Read;

    #[test]
    fn mot_lines_are_one_based_cars_with_the_whole_box_and_the_visibility() {
        assert_eq!(
            mot_lines(&truth()),
            "5,3,11.50,21.50,5.00,8.00,1,3,0.7500\n"
        );
    }

    #[test]
    fn an_invisible_vehicle_has_no_row() {
        let mut t = truth();
        t.objects[0].bbox = None;
        assert_eq!(mot_lines(&t), "");
    }

    #[test]
    fn the_trackeval_zip_holds_seqinfo_and_gt() {
        let info = SeqInfo {
            name: "vsynth-01".into(),
            frame_rate: 25.0,
            length: 75,
            width: 64,
            height: 48,
        };
        let bytes = write_trackeval_zip(&info, "1,1,0,0,1,1,1,3,1\n", std::io::Cursor::new(vec![]))
            .unwrap()
            .into_inner();
        let mut z = zip::ZipArchive::new(std::io::Cursor::new(bytes)).unwrap();
        let mut ini = String::new();
        z.by_name("vsynth-01/seqinfo.ini")
            .unwrap()
            .read_to_string(&mut ini)
            .unwrap();
        assert!(ini.contains("seqLength=75\n") && ini.contains("frameRate=25\n"));
        assert!(ini.starts_with("[Sequence]\nname=vsynth-01\n"));
        let mut gt = String::new();
        z.by_name("vsynth-01/gt/gt.txt")
            .unwrap()
            .read_to_string(&mut gt)
            .unwrap();
        assert_eq!(gt, "1,1,0,0,1,1,1,3,1\n");
    }
}
