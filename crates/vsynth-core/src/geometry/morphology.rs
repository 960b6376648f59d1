//! Binary morphology with square structuring elements of radius `r`
//! (side `2r+1`), computed separably.

use super::BinaryMask;

fn pass(m: &BinaryMask, r: usize, horizontal: bool, want: bool) -> BinaryMask {
    let (w, h) = (m.width, m.height);
    let mut out = BinaryMask::new(w, h, !want);
    let r = r as isize;
    for y in 0..h {
        for x in 0..w {
            let mut hit = false;
            for d in -r..=r {
                let v = if horizontal {
                    let xx = x as isize + d;
                    if xx < 0 || xx >= w as isize {
                        !want
                    } else {
                        m.data[y * w + xx as usize]
                    }
                } else {
                    let yy = y as isize + d;
                    if yy < 0 || yy >= h as isize {
                        !want
                    } else {
                        m.data[yy as usize * w + x]
                    }
                };
                if v == want {
                    hit = true;
                    break;
                }
            }
            out.data[y * w + x] = if hit { want } else { !want };
        }
    }
    out
}

/// Set every pixel within Chebyshev distance `r` of a set pixel.
pub fn dilate(m: &BinaryMask, r: usize) -> BinaryMask {
    if r == 0 {
        return m.clone();
    }
    pass(&pass(m, r, true, true), r, false, true)
}

/// Keep pixels whose whole `(2r+1)²` neighbourhood is set (outside counts as unset).
pub fn erode(m: &BinaryMask, r: usize) -> BinaryMask {
    if r == 0 {
        return m.clone();
    }
    pass(&pass(m, r, true, false), r, false, false)
}

/// Erode then dilate: removes specks smaller than the element.
pub fn open(m: &BinaryMask, r: usize) -> BinaryMask {
    dilate(&erode(m, r), r)
}

/// Dilate then erode: fills gaps smaller than the element.
pub fn close(m: &BinaryMask, r: usize) -> BinaryMask {
    erode(&dilate(m, r), r)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn opening_removes_a_speck_and_keeps_a_block() {
        let m = BinaryMask::from_fn(20, 20, |x, y| {
            (x == 2 && y == 2) || ((8..16).contains(&x) && (8..16).contains(&y))
        });
        let o = open(&m, 1);
        assert!(!o.get(2, 2));
        assert_eq!(o.count(), 64);
        let d = dilate(&m, 1);
        assert_eq!(d.count(), 9 + 100);
    }

    #[test]
    fn closing_fills_a_one_pixel_gap() {
        let m = BinaryMask::from_fn(12, 5, |x, y| {
            (1..4).contains(&y) && (1..11).contains(&x) && x != 5
        });
        let c = close(&m, 1);
        assert!(c.get(5, 2));
    }
}
