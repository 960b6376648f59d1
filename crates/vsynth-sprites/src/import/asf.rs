//! CMU ASF (skeleton) and AMC (motion) parsing and forward kinematics.
//!
//! Handles CRLF line ends, `:units` (`angle deg|rad`, `length`), `:DEGREES` /
//! `:RADIANS` in the AMC header, per-bone `axis ax ay az ORDER` and `dof`
//! lists in any order. FK per bone (Acclaim convention):
//! `L = Lparent · C · M · C⁻¹`, `end = start + length · L · direction`, where
//! `C` is the bone's axis rotation and `M` the AMC rotation, both composed in
//! their declared axis order (first letter applied first). The 3D joint of a
//! bone sits at its start (its parent's end) so names mean the same as in BVH;
//! each bone without children adds an end site at its tip.

use std::collections::HashMap;

use nalgebra::{Matrix3, Vector3};

use super::bvh::axis_rotation;
use super::mocap::Motion3d;
use crate::SpritesError;

/// Most bones an ASF file may declare.
pub const MAX_ASF_BONES: usize = 10_000;
/// Deepest bone chain accepted.
pub const MAX_ASF_DEPTH: usize = 256;
/// Most AMC frames accepted.
pub const MAX_AMC_FRAMES: usize = 2_000_000;
/// Most bone-frames (frames × bones) an AMC file may fill: every frame
/// number line reserves a value slot per bone, so without this a file of
/// bare frame numbers on a large skeleton would allocate without bound.
pub const MAX_AMC_BONE_FRAMES: usize = 10_000_000;

/// One ASF bone.
#[derive(Debug, Clone)]
pub struct AsfBone {
    pub name: String,
    pub direction: [f64; 3],
    pub length: f64,
    /// Axis rotation angles (in the file's angle unit, converted to degrees).
    pub axis_deg: [f64; 3],
    /// Axis order, e.g. `[0, 1, 2]` for `XYZ`.
    pub axis_order: [usize; 3],
    /// DOFs in AMC value order: 0..3 = rx, ry, rz; 3..6 = tx, ty, tz; 6 = l.
    pub dof: Vec<usize>,
    pub parent: Option<usize>,
}

/// A parsed ASF skeleton. Bone 0 is the root.
#[derive(Debug, Clone)]
pub struct AsfSkeleton {
    pub bones: Vec<AsfBone>,
    /// True when angles are in degrees (`:units angle deg`).
    pub degrees: bool,
    /// Root value order (`:root order`), as dof codes.
    pub root_order: Vec<usize>,
    pub root_axis_order: [usize; 3],
    pub root_position: [f64; 3],
    pub root_orientation: [f64; 3],
}

fn parse_order(s: &str, line: usize) -> Result<[usize; 3], SpritesError> {
    let s = s.to_ascii_uppercase();
    let mut out = [0usize; 3];
    if s.len() != 3 {
        return Err(SpritesError::parse(
            "ASF",
            line,
            format!("bad axis order `{s}`"),
        ));
    }
    for (i, c) in s.chars().enumerate() {
        out[i] = match c {
            'X' => 0,
            'Y' => 1,
            'Z' => 2,
            _ => {
                return Err(SpritesError::parse(
                    "ASF",
                    line,
                    format!("bad axis order `{s}`"),
                ))
            }
        };
    }
    Ok(out)
}

fn dof_code(s: &str, line: usize, fmt: &'static str) -> Result<usize, SpritesError> {
    Ok(match s.to_ascii_lowercase().as_str() {
        "rx" => 0,
        "ry" => 1,
        "rz" => 2,
        "tx" => 3,
        "ty" => 4,
        "tz" => 5,
        "l" => 6,
        _ => return Err(SpritesError::parse(fmt, line, format!("unknown dof `{s}`"))),
    })
}

fn num(s: &str, line: usize, fmt: &'static str) -> Result<f64, SpritesError> {
    let v: f64 = s
        .parse()
        .map_err(|_| SpritesError::parse(fmt, line, format!("expected a number, got `{s}`")))?;
    if !v.is_finite() {
        return Err(SpritesError::parse(
            fmt,
            line,
            format!("non-finite number `{s}`"),
        ));
    }
    Ok(v)
}

fn nums3(w: &[&str], line: usize, fmt: &'static str) -> Result<[f64; 3], SpritesError> {
    if w.len() < 3 {
        return Err(SpritesError::parse(fmt, line, "expected three numbers"));
    }
    Ok([
        num(w[0], line, fmt)?,
        num(w[1], line, fmt)?,
        num(w[2], line, fmt)?,
    ])
}

/// Parse ASF text.
pub fn parse_asf(text: &str) -> Result<AsfSkeleton, SpritesError> {
    let mut sk = AsfSkeleton {
        bones: vec![AsfBone {
            name: "root".into(),
            direction: [0.0; 3],
            length: 0.0,
            axis_deg: [0.0; 3],
            axis_order: [0, 1, 2],
            dof: vec![],
            parent: None,
        }],
        degrees: true,
        root_order: vec![3, 4, 5, 0, 1, 2],
        root_axis_order: [0, 1, 2],
        root_position: [0.0; 3],
        root_orientation: [0.0; 3],
    };
    #[derive(PartialEq)]
    enum Sec {
        None,
        Units,
        Root,
        Bones,
        Hier,
        Other,
    }
    let mut sec = Sec::None;
    let mut cur: Option<AsfBone> = None;
    let mut raw_axes: Vec<[f64; 3]> = vec![[0.0; 3]];
    let mut hier: Vec<(usize, Vec<String>)> = Vec::new();
    let mut root_orient_raw = [0.0; 3];
    for (ln, line) in text.lines().enumerate() {
        let ln = ln + 1;
        let line = line.trim_end_matches('\r').trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let w: Vec<&str> = line.split_whitespace().collect();
        if w[0].starts_with(':') {
            sec = match w[0].to_ascii_lowercase().as_str() {
                ":units" => Sec::Units,
                ":root" => Sec::Root,
                ":bonedata" => Sec::Bones,
                ":hierarchy" => Sec::Hier,
                _ => Sec::Other,
            };
            continue;
        }
        match sec {
            Sec::Units if w[0].eq_ignore_ascii_case("angle") && w.len() > 1 => {
                sk.degrees = !w[1].to_ascii_lowercase().starts_with("rad");
            }
            Sec::Root => match w[0].to_ascii_lowercase().as_str() {
                "order" => {
                    sk.root_order = w[1..]
                        .iter()
                        .map(|s| dof_code(s, ln, "ASF"))
                        .collect::<Result<_, _>>()?;
                }
                "axis" if w.len() > 1 => sk.root_axis_order = parse_order(w[1], ln)?,
                "position" => sk.root_position = nums3(&w[1..], ln, "ASF")?,
                "orientation" => root_orient_raw = nums3(&w[1..], ln, "ASF")?,
                _ => {}
            },
            Sec::Bones => match w[0].to_ascii_lowercase().as_str() {
                "begin" => {
                    if sk.bones.len() + usize::from(cur.is_some()) > MAX_ASF_BONES {
                        return Err(SpritesError::LimitExceeded {
                            what: "ASF bones".into(),
                            limit: MAX_ASF_BONES as u64,
                            got: sk.bones.len() as u64 + 1,
                        });
                    }
                    cur = Some(AsfBone {
                        name: String::new(),
                        direction: [0.0, 1.0, 0.0],
                        length: 0.0,
                        axis_deg: [0.0; 3],
                        axis_order: [0, 1, 2],
                        dof: vec![],
                        parent: None,
                    });
                    raw_axes.push([0.0; 3]);
                }
                "end" => {
                    let b = cur
                        .take()
                        .ok_or_else(|| SpritesError::parse("ASF", ln, "`end` without `begin`"))?;
                    if b.name.is_empty() {
                        return Err(SpritesError::parse("ASF", ln, "bone without a name"));
                    }
                    sk.bones.push(b);
                }
                key => {
                    let b = cur.as_mut().ok_or_else(|| {
                        SpritesError::parse("ASF", ln, format!("`{key}` outside begin/end"))
                    })?;
                    match key {
                        "name" if w.len() > 1 => b.name = w[1].to_string(),
                        "direction" => b.direction = nums3(&w[1..], ln, "ASF")?,
                        "length" if w.len() > 1 => b.length = num(w[1], ln, "ASF")?,
                        "axis" => {
                            let a = nums3(&w[1..], ln, "ASF")?;
                            if let Some(last) = raw_axes.last_mut() {
                                *last = a;
                            }
                            if w.len() > 4 {
                                b.axis_order = parse_order(w[4], ln)?;
                            }
                        }
                        "dof" => {
                            b.dof = w[1..]
                                .iter()
                                .map(|s| dof_code(s, ln, "ASF"))
                                .collect::<Result<_, _>>()?
                        }
                        _ => {}
                    }
                }
            },
            Sec::Hier => {
                let k = w[0].to_ascii_lowercase();
                if k == "begin" || k == "end" {
                    continue;
                }
                hier.push((ln, w.iter().map(|s| s.to_string()).collect()));
            }
            _ => {}
        }
    }
    let to_deg = |v: f64| if sk.degrees { v } else { v.to_degrees() };
    for (b, a) in sk.bones.iter_mut().zip(&raw_axes) {
        b.axis_deg = a.map(to_deg);
    }
    sk.root_orientation = root_orient_raw.map(to_deg);
    let index: HashMap<String, usize> = sk
        .bones
        .iter()
        .enumerate()
        .map(|(i, b)| (b.name.to_ascii_lowercase(), i))
        .collect();
    for (ln, names) in hier {
        let p = *index.get(&names[0].to_ascii_lowercase()).ok_or_else(|| {
            SpritesError::parse(
                "ASF",
                ln,
                format!("unknown bone `{}` in hierarchy", names[0]),
            )
        })?;
        for c in &names[1..] {
            let ci = *index.get(&c.to_ascii_lowercase()).ok_or_else(|| {
                SpritesError::parse("ASF", ln, format!("unknown bone `{c}` in hierarchy"))
            })?;
            if ci == 0 || ci == p || sk.bones[ci].parent.is_some() {
                return Err(SpritesError::parse(
                    "ASF",
                    ln,
                    format!("bone `{c}` cannot be a child of `{}`", names[0]),
                ));
            }
            sk.bones[ci].parent = Some(p);
        }
    }
    // Every bone must reach the root through a finite, acyclic chain.
    for (i, b) in sk.bones.iter().enumerate().skip(1) {
        let mut cur = i;
        let mut depth = 0;
        loop {
            match sk.bones[cur].parent {
                Some(0) => break,
                Some(p) => {
                    depth += 1;
                    if depth > MAX_ASF_DEPTH || depth > sk.bones.len() {
                        return Err(SpritesError::invalid(
                            format!("ASF hierarchy at bone `{}`", b.name),
                            format!("an acyclic chain to the root at most {MAX_ASF_DEPTH} deep"),
                            "cyclic or too deep",
                        ));
                    }
                    cur = p;
                }
                None => {
                    return Err(SpritesError::invalid(
                        format!("ASF hierarchy at bone `{}`", b.name),
                        "a parent chain reaching the root",
                        "unattached bone",
                    ))
                }
            }
        }
    }
    Ok(sk)
}

fn euler(order: [usize; 3], deg: [f64; 3]) -> Matrix3<f64> {
    // First letter applied first: R = R_third · R_second · R_first.
    axis_rotation(order[2], deg[order[2]])
        * axis_rotation(order[1], deg[order[1]])
        * axis_rotation(order[0], deg[order[0]])
}

/// AMC motion on an ASF skeleton.
#[derive(Debug, Clone)]
pub struct Amc {
    /// `frames[f][bone]` = the 7 dof values (rx, ry, rz, tx, ty, tz, l) in degrees/units.
    pub frames: Vec<Vec<[f64; 7]>>,
}

/// Parse AMC text against `skel` and run forward kinematics at 120 fps (CMU's rate).
pub fn parse_amc(skel: &AsfSkeleton, text: &str) -> Result<Motion3d, SpritesError> {
    let amc = parse_amc_values(skel, text)?;
    Ok(forward_kinematics(skel, &amc, 120.0))
}

/// Parse the AMC values (angles converted to degrees).
pub fn parse_amc_values(skel: &AsfSkeleton, text: &str) -> Result<Amc, SpritesError> {
    let index: HashMap<String, usize> = skel
        .bones
        .iter()
        .enumerate()
        .map(|(i, b)| (b.name.to_ascii_lowercase(), i))
        .collect();
    let mut degrees = skel.degrees;
    let mut frames: Vec<Vec<[f64; 7]>> = Vec::new();
    for (ln, line) in text.lines().enumerate() {
        let ln = ln + 1;
        let line = line.trim_end_matches('\r').trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        if line.starts_with(':') {
            let l = line.to_ascii_uppercase();
            if l.starts_with(":RADIANS") {
                degrees = false;
            } else if l.starts_with(":DEGREES") {
                degrees = true;
            }
            continue;
        }
        let w: Vec<&str> = line.split_whitespace().collect();
        if w.len() == 1 && w[0].chars().all(|c| c.is_ascii_digit()) {
            if frames.len() >= MAX_AMC_FRAMES {
                return Err(SpritesError::LimitExceeded {
                    what: "AMC frames".into(),
                    limit: MAX_AMC_FRAMES as u64,
                    got: frames.len() as u64 + 1,
                });
            }
            let slots = (frames.len() + 1).saturating_mul(skel.bones.len());
            if slots > MAX_AMC_BONE_FRAMES {
                return Err(SpritesError::LimitExceeded {
                    what: "AMC bone-frames (frames × bones)".into(),
                    limit: MAX_AMC_BONE_FRAMES as u64,
                    got: slots as u64,
                });
            }
            frames.push(vec![[0.0; 7]; skel.bones.len()]);
            continue;
        }
        let frame = frames.last_mut().ok_or_else(|| {
            SpritesError::parse("AMC", ln, "bone values before the first frame number")
        })?;
        let bi = *index
            .get(&w[0].to_ascii_lowercase())
            .ok_or_else(|| SpritesError::parse("AMC", ln, format!("unknown bone `{}`", w[0])))?;
        let dofs: &[usize] = if bi == 0 {
            &skel.root_order
        } else {
            &skel.bones[bi].dof
        };
        if w.len() - 1 != dofs.len() {
            return Err(SpritesError::parse(
                "AMC",
                ln,
                format!(
                    "bone `{}` expects {} values, got {}",
                    w[0],
                    dofs.len(),
                    w.len() - 1
                ),
            ));
        }
        for (d, s) in dofs.iter().zip(&w[1..]) {
            let mut v = num(s, ln, "AMC")?;
            if *d < 3 && !degrees {
                v = v.to_degrees();
            }
            frame[bi][*d] = v;
        }
    }
    Ok(Amc { frames })
}

/// Forward kinematics. Joints: the root, then every bone at its start, then an
/// end site at the tip of each bone without children.
pub fn forward_kinematics(skel: &AsfSkeleton, amc: &Amc, fps: f64) -> Motion3d {
    let nb = skel.bones.len();
    let mut has_child = vec![false; nb];
    for b in &skel.bones {
        if let Some(p) = b.parent {
            has_child[p] = true;
        }
    }
    // Topological order (parents first) without recursion.
    let mut order = vec![0usize];
    let mut k = 0;
    while k < order.len() {
        let p = order[k];
        for (i, b) in skel.bones.iter().enumerate() {
            if b.parent == Some(p) {
                order.push(i);
            }
        }
        k += 1;
    }
    let mut names: Vec<String> = skel.bones.iter().map(|b| b.name.clone()).collect();
    let mut parents: Vec<Option<usize>> = skel.bones.iter().map(|b| b.parent).collect();
    let mut is_end = vec![false; nb];
    let leaves: Vec<usize> = (0..nb).filter(|&i| i != 0 && !has_child[i]).collect();
    for &l in &leaves {
        names.push(format!("{}_end", skel.bones[l].name));
        parents.push(Some(l));
        is_end.push(true);
    }
    let c: Vec<Matrix3<f64>> = skel
        .bones
        .iter()
        .map(|b| euler(b.axis_order, b.axis_deg))
        .collect();
    let croot = euler(skel.root_axis_order, skel.root_orientation);
    let mut frames = Vec::with_capacity(amc.frames.len());
    let mut rot = vec![Matrix3::identity(); nb];
    let mut start = vec![Vector3::zeros(); nb];
    let mut end = vec![Vector3::zeros(); nb];
    for f in &amc.frames {
        for &i in &order {
            let v = f[i];
            let m = euler([0, 1, 2], [v[0], v[1], v[2]]);
            if i == 0 {
                let m = euler(skel.root_axis_order, [v[0], v[1], v[2]]);
                rot[0] = croot * m * croot.transpose();
                let p = Vector3::new(
                    skel.root_position[0] + v[3],
                    skel.root_position[1] + v[4],
                    skel.root_position[2] + v[5],
                );
                start[0] = p;
                end[0] = p;
                continue;
            }
            let p = skel.bones[i].parent.unwrap_or(0);
            let b = &skel.bones[i];
            let m = if b.axis_order == [0, 1, 2] {
                m
            } else {
                euler(b.axis_order, [v[0], v[1], v[2]])
            };
            rot[i] = rot[p] * c[i] * m * c[i].transpose();
            let dir = Vector3::new(b.direction[0], b.direction[1], b.direction[2]);
            start[i] = end[p];
            end[i] = start[i] + rot[i] * dir * (b.length + v[6]);
        }
        let mut pos: Vec<[f64; 3]> = start.iter().map(|p| [p.x, p.y, p.z]).collect();
        for &l in &leaves {
            pos.push([end[l].x, end[l].y, end[l].z]);
        }
        frames.push(pos);
    }
    Motion3d {
        names,
        parents,
        is_end_site: is_end,
        fps,
        frames,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ASF: &str = ":version 1.10\r\n:units\r\n  mass 1.0\r\n  length 1\r\n  angle rad\r\n:root\r\n   order TX TY TZ RX RY RZ\r\n   axis XYZ\r\n   position 0 0 0\r\n   orientation 0 0 0\r\n:bonedata\r\n  begin\r\n     id 1\r\n     name up\r\n     direction 0 1 0\r\n     length 2\r\n     axis 0 0 0 XYZ\r\n     dof rz\r\n  end\r\n  begin\r\n     name tip\r\n     direction 0 1 0\r\n     length 1\r\n     axis 0 0 1.5707963267948966 XYZ\r\n  end\r\n:hierarchy\r\n  begin\r\n    root up\r\n    up tip\r\n  end\r\n";

    #[test]
    fn crlf_asf_in_radians_rotates_bones_about_their_axes() {
        let sk = parse_asf(ASF).unwrap();
        assert!(!sk.degrees);
        assert_eq!(sk.bones.len(), 3);
        assert!((sk.bones[2].axis_deg[2] - 90.0).abs() < 1e-9);
        let amc =
            ":FULLY-SPECIFIED\r\n:RADIANS\r\n1\r\nroot 1 0 0 0 0 0\r\nup 1.5707963267948966\r\n";
        let m = parse_amc(&sk, amc).unwrap();
        assert_eq!(m.frames.len(), 1);
        // `up` rotated +90° about z: its y direction points to −x. Its tip is `tip`'s start.
        let tip_start = m.frames[0][2];
        assert!(
            (tip_start[0] - (1.0 - 2.0)).abs() < 1e-9 && tip_start[1].abs() < 1e-9,
            "{tip_start:?}"
        );
        // End site of `tip` one unit further along −x.
        let end = m.frames[0][3];
        assert!((end[0] + 2.0).abs() < 1e-9, "{end:?}");
    }

    #[test]
    fn amc_with_wrong_value_counts_or_unknown_bones_is_rejected() {
        let sk = parse_asf(ASF).unwrap();
        assert!(parse_amc(&sk, "1\nup 1 2\n").is_err());
        assert!(parse_amc(&sk, "1\nnope 1\n").is_err());
        let cyc = ASF.replace("    up tip\r\n", "    up tip\r\n    tip up\r\n");
        assert!(parse_asf(&cyc).is_err());
    }
}
