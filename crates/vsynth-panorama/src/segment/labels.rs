//! Viewable images of a segmentation (thesis §4.3.4–4.3.5): foreground masks
//! as black/white frames and the static/dynamic background labels painted
//! over the background (dynamic in orange).

use image::Rgb;
use vsynth_core::geometry::BinaryMask;
use vsynth_core::Frame;

use crate::background::Lattice;

/// The orange of a dynamic-background pixel in a labels image (keeps a
/// little of the pixel's green so the scene stays readable).
pub fn paint_dynamic(p: &mut Rgb<u8>) {
    p.0 = [255, (p.0[1] / 2).saturating_add(60), 0];
}

/// A binary mask as a black/white `width × height` frame (white = set). A
/// missing mask, or one of another size, gives an all-black frame.
pub fn mask_frame(m: Option<&BinaryMask>, width: u32, height: u32) -> Frame {
    let mut f = Frame::new(width, height);
    if let Some(m) = m.filter(|m| m.width == width as usize && m.height == height as usize) {
        for (p, &v) in f.pixels_mut().zip(&m.data) {
            if v {
                p.0 = [255, 255, 255];
            }
        }
    }
    f
}

/// The background with the lattice nodes whose labels are dynamic
/// (eq. 4.23) painted orange, each over its `step_x × step_y` cell.
pub fn lattice_labels(background: &Frame, lattice: &Lattice, dynamic_nodes: &[bool]) -> Frame {
    let mut labels = background.clone();
    let lat = lattice;
    let (w, h) = (
        lat.width.min(labels.width() as usize),
        lat.height.min(labels.height() as usize),
    );
    for (n, &dynamic) in dynamic_nodes.iter().enumerate() {
        if !dynamic || lat.nx == 0 {
            continue;
        }
        let (x0, y0) = ((n % lat.nx) * lat.step_x, (n / lat.nx) * lat.step_y);
        for y in y0..(y0 + lat.step_y).min(h) {
            for x in x0..(x0 + lat.step_x).min(w) {
                paint_dynamic(labels.get_pixel_mut(x as u32, y as u32));
            }
        }
    }
    labels
}

/// The background with the pixels of a dynamic mask painted orange.
pub fn pixel_labels(background: &Frame, dynamic: &BinaryMask) -> Frame {
    let mut labels = background.clone();
    for (px, &d) in labels.pixels_mut().zip(&dynamic.data) {
        if d {
            paint_dynamic(px);
        }
    }
    labels
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mask_becomes_white_on_black_and_a_mismatched_one_stays_black() {
        let m = BinaryMask::from_fn(4, 3, |x, y| x == y);
        let f = mask_frame(Some(&m), 4, 3);
        assert_eq!(f.get_pixel(1, 1).0, [255, 255, 255]);
        assert_eq!(f.get_pixel(2, 1).0, [0, 0, 0]);
        let white: usize = f.pixels().filter(|p| p.0 == [255, 255, 255]).count();
        assert_eq!(white, 3);
        assert!(mask_frame(Some(&m), 5, 3)
            .pixels()
            .all(|p| p.0 == [0, 0, 0]));
        assert!(mask_frame(None, 2, 2).pixels().all(|p| p.0 == [0, 0, 0]));
    }

    #[test]
    fn dynamic_pixels_turn_orange_keeping_half_their_green() {
        let mut p = Rgb([10, 100, 200]);
        paint_dynamic(&mut p);
        assert_eq!(p.0, [255, 110, 0]);
        let mut bright = Rgb([0, 255, 0]);
        paint_dynamic(&mut bright);
        assert_eq!(bright.0, [255, 187, 0]);
    }

    #[test]
    fn only_the_cells_of_dynamic_nodes_and_pixels_are_painted() {
        let bg = Frame::from_pixel(8, 4, Rgb([0, 40, 0]));
        let lattice = Lattice {
            nx: 2,
            ny: 1,
            step_x: 4,
            step_y: 4,
            patch_w: 4,
            patch_h: 4,
            width: 8,
            height: 4,
        };
        let l = lattice_labels(&bg, &lattice, &[false, true]);
        assert_eq!(l.get_pixel(3, 2).0, [0, 40, 0]);
        assert_eq!(l.get_pixel(4, 0).0, [255, 80, 0]);
        assert_eq!(l.get_pixel(7, 3).0, [255, 80, 0]);
        let m = BinaryMask::from_fn(8, 4, |x, _| x == 0);
        let p = pixel_labels(&bg, &m);
        assert_eq!(p.get_pixel(0, 3).0, [255, 80, 0]);
        assert_eq!(p.get_pixel(1, 3).0, [0, 40, 0]);
    }
}
