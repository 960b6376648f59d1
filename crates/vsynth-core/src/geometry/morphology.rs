//! Binary morphology with square structuring elements of radius `r`
//! (side `2r+1`), computed separably.

use super::BinaryMask;

/// One separable pass: a pixel becomes `want` when any pixel within `r`
/// along the pass direction is `want` (pixels outside the mask count as
/// `!want`). A running count of `want` pixels in the window makes it O(1)
/// per pixel whatever `r`; the vertical pass keeps one count per column, so
/// it runs along rows.
fn pass(m: &BinaryMask, r: usize, horizontal: bool, want: bool) -> BinaryMask {
    let (w, h) = (m.width, m.height);
    let mut out = BinaryMask::new(w, h, !want);
    let is = |v: bool| u32::from(v == want);
    if horizontal {
        for (row, orow) in m.data.chunks_exact(w).zip(out.data.chunks_exact_mut(w)) {
            let mut count: u32 = row[..r.min(w)].iter().map(|&v| is(v)).sum();
            for x in 0..w {
                if x + r < w {
                    count += is(row[x + r]);
                }
                if x > r {
                    count -= is(row[x - r - 1]);
                }
                orow[x] = if count > 0 { want } else { !want };
            }
        }
    } else {
        let mut counts = vec![0u32; w];
        let row = |y: usize| &m.data[y * w..(y + 1) * w];
        for y in 0..r.min(h) {
            for (c, &v) in counts.iter_mut().zip(row(y)) {
                *c += is(v);
            }
        }
        for y in 0..h {
            if y + r < h {
                for (c, &v) in counts.iter_mut().zip(row(y + r)) {
                    *c += is(v);
                }
            }
            if y > r {
                for (c, &v) in counts.iter_mut().zip(row(y - r - 1)) {
                    *c -= is(v);
                }
            }
            for (o, &c) in out.data[y * w..(y + 1) * w].iter_mut().zip(&counts) {
                *o = if c > 0 { want } else { !want };
            }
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

    /// The definition, tap by tap.
    fn naive_pass(m: &BinaryMask, r: usize, horizontal: bool, want: bool) -> BinaryMask {
        let (w, h) = (m.width as isize, m.height as isize);
        BinaryMask::from_fn(m.width, m.height, |x, y| {
            let hit = (-(r as isize)..=r as isize).any(|d| {
                let (xx, yy) = if horizontal {
                    (x as isize + d, y as isize)
                } else {
                    (x as isize, y as isize + d)
                };
                let inside = xx >= 0 && yy >= 0 && xx < w && yy < h;
                inside && m.get(xx as usize, yy as usize) == want
            });
            if hit {
                want
            } else {
                !want
            }
        })
    }

    #[test]
    fn running_counts_agree_with_the_definition_for_every_radius_and_direction() {
        let mut s = 0x2545_f491_4f6c_dd1du64;
        for (w, h) in [(1, 1), (7, 3), (23, 17), (5, 40)] {
            let m = BinaryMask::from_fn(w, h, |_, _| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                s.is_multiple_of(3)
            });
            for r in [1, 2, 3, 9, 50] {
                for horizontal in [true, false] {
                    for want in [true, false] {
                        assert_eq!(
                            pass(&m, r, horizontal, want).data,
                            naive_pass(&m, r, horizontal, want).data,
                            "{w}x{h} r={r} horizontal={horizontal} want={want}"
                        );
                    }
                }
            }
        }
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
