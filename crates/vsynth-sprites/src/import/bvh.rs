//! BVH (Biovision Hierarchy) parsing and forward kinematics for any rig.
//!
//! Channels may come in any order and subset per joint; rotations are applied
//! in the listed order (`R = R_first · R_second · R_third`, column vectors),
//! translation is `OFFSET + position channels`. The parser is iterative with
//! explicit limits ([`MAX_BVH_JOINTS`], [`MAX_BVH_DEPTH`], [`MAX_BVH_FRAMES`],
//! [`MAX_BVH_JOINT_FRAMES`], [`MAX_BVH_VALUES`]) so hostile files fail with
//! an error instead of exhausting memory or the stack.

use nalgebra::{Matrix3, Rotation3, Vector3};

use super::mocap::Motion3d;
use crate::SpritesError;

/// Most joints (including end sites) a BVH file may declare.
pub const MAX_BVH_JOINTS: usize = 10_000;
/// Deepest joint nesting accepted.
pub const MAX_BVH_DEPTH: usize = 256;
/// Most motion values (frames × channels) accepted.
pub const MAX_BVH_VALUES: usize = 200_000_000;
/// Most motion frames accepted (a rig without channels has frames of no values).
pub const MAX_BVH_FRAMES: usize = 1_000_000;
/// Most joint positions (frames × joints) forward kinematics may produce.
pub const MAX_BVH_JOINT_FRAMES: usize = 20_000_000;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    Xpos,
    Ypos,
    Zpos,
    Xrot,
    Yrot,
    Zrot,
}

/// One joint of a BVH hierarchy.
#[derive(Debug, Clone)]
pub struct BvhJoint {
    pub name: String,
    pub parent: Option<usize>,
    pub offset: [f64; 3],
    pub channels: Vec<Channel>,
    pub is_end_site: bool,
    /// Index of this joint's first channel in a motion line.
    pub channel_start: usize,
}

/// A parsed BVH file.
#[derive(Debug, Clone)]
pub struct Bvh {
    pub joints: Vec<BvhJoint>,
    pub frame_time: f64,
    /// `motion[f]` holds all channel values of frame `f`.
    pub motion: Vec<Vec<f64>>,
}

struct Tokens<'a> {
    toks: Vec<(&'a str, usize)>,
    pos: usize,
}

impl<'a> Tokens<'a> {
    fn new(text: &'a str) -> Self {
        let mut toks = Vec::new();
        for (ln, line) in text.lines().enumerate() {
            for t in line.split_whitespace() {
                toks.push((t, ln + 1));
            }
        }
        Self { toks, pos: 0 }
    }
    fn line(&self) -> usize {
        self.toks
            .get(self.pos.min(self.toks.len().saturating_sub(1)))
            .map_or(0, |t| t.1)
    }
    fn next(&mut self) -> Result<&'a str, SpritesError> {
        let t = self
            .toks
            .get(self.pos)
            .ok_or_else(|| SpritesError::parse("BVH", self.line(), "unexpected end of file"))?;
        self.pos += 1;
        Ok(t.0)
    }
    fn peek(&self) -> Option<&'a str> {
        self.toks.get(self.pos).map(|t| t.0)
    }
    fn expect(&mut self, word: &str) -> Result<(), SpritesError> {
        let line = self.line();
        let t = self.next()?;
        if t.eq_ignore_ascii_case(word) {
            Ok(())
        } else {
            Err(SpritesError::parse(
                "BVH",
                line,
                format!("expected `{word}`, got `{t}`"),
            ))
        }
    }
    fn number(&mut self) -> Result<f64, SpritesError> {
        let line = self.line();
        let t = self.next()?;
        let v: f64 = t.parse().map_err(|_| {
            SpritesError::parse("BVH", line, format!("expected a number, got `{t}`"))
        })?;
        if !v.is_finite() {
            return Err(SpritesError::parse(
                "BVH",
                line,
                format!("non-finite number `{t}`"),
            ));
        }
        Ok(v)
    }
}

/// Parse BVH text (hierarchy and motion).
pub fn parse(text: &str) -> Result<Bvh, SpritesError> {
    let mut tk = Tokens::new(text);
    tk.expect("HIERARCHY")?;
    let mut joints: Vec<BvhJoint> = Vec::new();
    let mut stack: Vec<usize> = Vec::new();
    let mut n_channels = 0usize;
    let mut roots = 0;
    loop {
        let line = tk.line();
        let t = tk.next()?;
        let upper = t.to_ascii_uppercase();
        match upper.as_str() {
            "ROOT" | "JOINT" | "END" => {
                if upper == "ROOT" {
                    roots += 1;
                    if !stack.is_empty() {
                        return Err(SpritesError::parse(
                            "BVH",
                            line,
                            "ROOT inside another joint",
                        ));
                    }
                } else if stack.is_empty() {
                    return Err(SpritesError::parse(
                        "BVH",
                        line,
                        format!("{t} outside a ROOT"),
                    ));
                }
                let is_end = upper == "END";
                let name = if is_end {
                    tk.expect("Site")?;
                    let p = stack
                        .last()
                        .map_or("root".to_string(), |&p| joints[p].name.clone());
                    format!("{p}_end")
                } else {
                    let mut name = tk.next()?.to_string();
                    // Names may contain spaces: take tokens up to `{`.
                    while tk.peek().is_some_and(|p| p != "{") {
                        name.push(' ');
                        name.push_str(tk.next()?);
                    }
                    name
                };
                if joints.len() >= MAX_BVH_JOINTS {
                    return Err(SpritesError::LimitExceeded {
                        what: "BVH joints".into(),
                        limit: MAX_BVH_JOINTS as u64,
                        got: joints.len() as u64 + 1,
                    });
                }
                if stack.len() >= MAX_BVH_DEPTH {
                    return Err(SpritesError::LimitExceeded {
                        what: "BVH hierarchy depth".into(),
                        limit: MAX_BVH_DEPTH as u64,
                        got: stack.len() as u64 + 1,
                    });
                }
                tk.expect("{")?;
                let mut j = BvhJoint {
                    name,
                    parent: stack.last().copied(),
                    offset: [0.0; 3],
                    channels: Vec::new(),
                    is_end_site: is_end,
                    channel_start: n_channels,
                };
                // OFFSET and CHANNELS in any order before children.
                loop {
                    match tk.peek().map(|s| s.to_ascii_uppercase()) {
                        Some(s) if s == "OFFSET" => {
                            tk.next()?;
                            j.offset = [tk.number()?, tk.number()?, tk.number()?];
                        }
                        Some(s) if s == "CHANNELS" => {
                            tk.next()?;
                            let cl = tk.line();
                            let n = tk.number()?;
                            if !(0.0..=6.0).contains(&n) || n.fract() != 0.0 {
                                return Err(SpritesError::parse(
                                    "BVH",
                                    cl,
                                    format!("channel count {n} not in 0..=6"),
                                ));
                            }
                            for _ in 0..n as usize {
                                let cl = tk.line();
                                let c = tk.next()?;
                                let ch = match c.to_ascii_lowercase().as_str() {
                                    "xposition" => Channel::Xpos,
                                    "yposition" => Channel::Ypos,
                                    "zposition" => Channel::Zpos,
                                    "xrotation" => Channel::Xrot,
                                    "yrotation" => Channel::Yrot,
                                    "zrotation" => Channel::Zrot,
                                    _ => {
                                        return Err(SpritesError::parse(
                                            "BVH",
                                            cl,
                                            format!("unknown channel `{c}`"),
                                        ))
                                    }
                                };
                                j.channels.push(ch);
                            }
                            n_channels += j.channels.len();
                        }
                        _ => break,
                    }
                }
                joints.push(j);
                stack.push(joints.len() - 1);
            }
            "}" => {
                if stack.pop().is_none() {
                    return Err(SpritesError::parse("BVH", line, "unbalanced `}`"));
                }
            }
            "MOTION" => {
                if !stack.is_empty() {
                    return Err(SpritesError::parse(
                        "BVH",
                        line,
                        "MOTION before the hierarchy is closed",
                    ));
                }
                break;
            }
            _ => {
                return Err(SpritesError::parse(
                    "BVH",
                    line,
                    format!("unexpected `{t}` in hierarchy"),
                ))
            }
        }
    }
    if roots == 0 {
        return Err(SpritesError::parse("BVH", tk.line(), "no ROOT joint"));
    }
    tk.expect("Frames:")?;
    let fl = tk.line();
    let frames = tk.number()?;
    if frames < 0.0 || frames.fract() != 0.0 {
        return Err(SpritesError::parse(
            "BVH",
            fl,
            format!("bad frame count {frames}"),
        ));
    }
    let frames = frames as usize;
    tk.expect("Frame")?;
    tk.expect("Time:")?;
    let tl = tk.line();
    let frame_time = tk.number()?;
    if frame_time <= 0.0 {
        return Err(SpritesError::parse(
            "BVH",
            tl,
            format!("Frame Time must be positive, got {frame_time}"),
        ));
    }
    if frames > MAX_BVH_FRAMES {
        return Err(SpritesError::LimitExceeded {
            what: "BVH motion frames".into(),
            limit: MAX_BVH_FRAMES as u64,
            got: frames as u64,
        });
    }
    let positions = frames.saturating_mul(joints.len());
    if positions > MAX_BVH_JOINT_FRAMES {
        return Err(SpritesError::LimitExceeded {
            what: "BVH joint positions (frames × joints)".into(),
            limit: MAX_BVH_JOINT_FRAMES as u64,
            got: positions as u64,
        });
    }
    let total = frames.saturating_mul(n_channels);
    if total > MAX_BVH_VALUES {
        return Err(SpritesError::LimitExceeded {
            what: "BVH motion values".into(),
            limit: MAX_BVH_VALUES as u64,
            got: total as u64,
        });
    }
    // Reserve no more than the values the file actually holds: the declared
    // count is untrusted and a short file must fail fast, not allocate.
    let remaining = tk.toks.len() - tk.pos;
    let mut motion = Vec::with_capacity(frames.min(remaining / n_channels.max(1)));
    for _ in 0..frames {
        let mut row = Vec::with_capacity(n_channels);
        for _ in 0..n_channels {
            row.push(tk.number()?);
        }
        motion.push(row);
    }
    Ok(Bvh {
        joints,
        frame_time,
        motion,
    })
}

pub(crate) fn axis_rotation(axis: usize, deg: f64) -> Matrix3<f64> {
    let a = deg.to_radians();
    let v = match axis {
        0 => Vector3::x_axis(),
        1 => Vector3::y_axis(),
        _ => Vector3::z_axis(),
    };
    *Rotation3::from_axis_angle(&v, a).matrix()
}

impl Bvh {
    pub fn fps(&self) -> f64 {
        1.0 / self.frame_time
    }

    /// Forward kinematics: world positions of all joints (end sites included) per frame.
    pub fn forward_kinematics(&self) -> Motion3d {
        let n = self.joints.len();
        let mut frames = Vec::with_capacity(self.motion.len());
        let mut rot = vec![Matrix3::identity(); n];
        let mut pos = vec![Vector3::zeros(); n];
        for row in &self.motion {
            for (i, j) in self.joints.iter().enumerate() {
                let mut t = Vector3::new(j.offset[0], j.offset[1], j.offset[2]);
                let mut r = Matrix3::identity();
                for (c, ch) in j.channels.iter().enumerate() {
                    let v = row.get(j.channel_start + c).copied().unwrap_or(0.0);
                    match ch {
                        Channel::Xpos => t.x += v,
                        Channel::Ypos => t.y += v,
                        Channel::Zpos => t.z += v,
                        Channel::Xrot => r *= axis_rotation(0, v),
                        Channel::Yrot => r *= axis_rotation(1, v),
                        Channel::Zrot => r *= axis_rotation(2, v),
                    }
                }
                // Parents precede children in file order.
                match j.parent {
                    Some(p) if p < i => {
                        pos[i] = pos[p] + rot[p] * t;
                        rot[i] = rot[p] * r;
                    }
                    _ => {
                        pos[i] = t;
                        rot[i] = r;
                    }
                }
            }
            frames.push(pos.iter().map(|p| [p.x, p.y, p.z]).collect());
        }
        Motion3d {
            names: self.joints.iter().map(|j| j.name.clone()).collect(),
            parents: self.joints.iter().map(|j| j.parent).collect(),
            is_end_site: self.joints.iter().map(|j| j.is_end_site).collect(),
            fps: self.fps(),
            frames,
        }
    }

    /// FK, projection and mapping onto the 21 joints.
    pub fn to_human21(
        &self,
        camera: &super::Camera,
    ) -> Result<crate::skeleton::SkeletonSequence, SpritesError> {
        self.forward_kinematics().to_human21(camera)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::joints as J;

    const TINY: &str = "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n JOINT LeftUpLeg\n {\n  OFFSET 1 0 0\n  CHANNELS 3 Xrotation Zrotation Yrotation\n  JOINT LeftLeg\n  {\n   OFFSET 0 -4 0\n   CHANNELS 1 Xrotation\n   End Site\n   {\n    OFFSET 0 -4 0\n   }\n  }\n }\n}\nMOTION\nFrames: 2\nFrame Time: 0.04\n0 10 0 0 0 0 0 0 0 0\n5 10 0 90 0 0 0 0 0 90\n";

    #[test]
    fn tiny_bvh_forward_kinematics_follows_channel_order_and_offsets() {
        let b = parse(TINY).unwrap();
        assert_eq!(b.joints.len(), 4);
        assert!((b.fps() - 25.0).abs() < 1e-9);
        let m = b.forward_kinematics();
        assert_eq!(m.joint_count(), 3);
        // Frame 0: rest pose.
        assert!((m.frames[0][3][1] - 2.0).abs() < 1e-9);
        // Frame 1: hips rotated 90° about z: the +x leg offset points to +y.
        let leg = m.frames[1][1];
        assert!(
            (leg[0] - 5.0).abs() < 1e-9 && (leg[1] - 11.0).abs() < 1e-9,
            "{leg:?}"
        );
        // Bone lengths are preserved.
        let d = |a: [f64; 3], b: [f64; 3]| {
            ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
        };
        for f in &m.frames {
            assert!((d(f[1], f[2]) - 4.0).abs() < 1e-9 && (d(f[2], f[3]) - 4.0).abs() < 1e-9);
        }
        let s = b.to_human21(&super::super::Camera::default()).unwrap();
        assert!(
            s.frames[0].joints[J::LEFT_HIP].is_some() && s.frames[0].joints[J::LEFT_KNEE].is_some()
        );
    }

    #[test]
    fn truncated_or_malformed_bvh_is_a_parse_error_with_a_line() {
        let e = parse(&TINY[..TINY.len() - 10]).unwrap_err();
        assert!(matches!(e, SpritesError::Parse { .. }), "{e}");
        let e = parse(&TINY.replace("Xrotation Zrotation", "Wrotation Zrotation")).unwrap_err();
        assert!(e.to_string().contains("line 9"), "{e}");
    }

    #[test]
    fn a_million_nested_joints_fail_with_a_limit_error_not_a_stack_overflow() {
        let mut s = String::from("HIERARCHY\nROOT a\n{\n");
        for i in 0..1_000_000 {
            s.push_str(&format!("JOINT j{i}\n{{\nOFFSET 0 1 0\n"));
        }
        let e = parse(&s).unwrap_err();
        assert!(matches!(e, SpritesError::LimitExceeded { .. }), "{e}");
        let mut wide = String::from("HIERARCHY\nROOT a\n{\n");
        for i in 0..1_000_000 {
            wide.push_str(&format!("JOINT j{i}\n{{\nOFFSET 0 1 0\n}}\n"));
        }
        assert!(matches!(
            parse(&wide).unwrap_err(),
            SpritesError::LimitExceeded { .. }
        ));
    }
}
