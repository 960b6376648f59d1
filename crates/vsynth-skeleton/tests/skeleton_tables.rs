//! The 21-joint parent table has one Rust home, `vsynth_skeleton`
//! (`HUMAN21_PARENTS`, also the procedural puppet's table in `vsynth-scenes`),
//! and one copy in the web studio's `web/skeleton.js` (`PARENTS`). These
//! tests keep the studio's copy and the `human21` topology equal to it.

use vsynth_skeleton::{human21, HUMAN21_PARENTS};

/// The entries of `export const PARENTS = [...]` in `web/skeleton.js`.
fn studio_parents() -> Vec<Option<usize>> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../web/skeleton.js");
    let js = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("reading {path}: {e}"));
    let head = "export const PARENTS = [";
    let start = js.find(head).expect("web/skeleton.js exports PARENTS");
    let body = &js[start + head.len()..];
    let body = &body[..body.find(']').expect("PARENTS is closed")];
    body.split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| match s {
            "null" => None,
            n => Some(
                n.parse()
                    .unwrap_or_else(|e| panic!("PARENTS entry {n:?}: {e}")),
            ),
        })
        .collect()
}

#[test]
fn the_studio_parent_table_matches_the_rust_table() {
    assert_eq!(studio_parents(), HUMAN21_PARENTS.to_vec());
}

#[test]
fn the_human21_topology_has_the_parent_table() {
    let topo = human21();
    let parents: Vec<Option<usize>> = topo.joints.iter().map(|j| j.parent).collect();
    assert_eq!(parents, HUMAN21_PARENTS.to_vec());
}
