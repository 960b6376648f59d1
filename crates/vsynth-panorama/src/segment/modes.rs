//! Recurring colour modes of the dynamic background (an extension of §4.3.4).
//!
//! The X84 rule compares a pixel with one static background colour, so
//! water, a turning wheel or foliage — background that keeps changing — is
//! flagged as foreground whenever it differs from the frame the static
//! background was taken from. Per mosaic pixel we therefore keep a small
//! codebook (after Kim et al. 2005) of the colours observed over time, in
//! frame order, and count the *runs* of every codeword: a new run starts when
//! the codeword matches again after at least `gap` observations that did not
//! match it. A mode seen in at least `min_runs` separate runs recurs and is
//! dynamic background. An actor — walking by, or standing still for most of
//! the clip — arrives once and leaves once, so its colours form one run and
//! are never absorbed; this is the same reasoning as the persistence prior
//! of the static background.

/// Parameters of the recurring-mode model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModeParams {
    /// Separate runs for a mode to count as recurring background (0 disables the model).
    pub min_runs: usize,
    /// Observations without a match that end a run.
    pub gap: usize,
    /// Codewords kept per pixel at most.
    pub codewords: usize,
    /// Squared radius of a codeword in (0..255 units)², summed over channels.
    pub radius_sq: f32,
}

#[derive(Clone, Copy)]
struct Codeword {
    sum: [f32; 3],
    count: u32,
    runs: u32,
    last: usize,
    /// The static background was seen since this codeword's last match.
    bg_since: bool,
}

impl Codeword {
    fn centre(&self) -> [f32; 3] {
        self.sum.map(|s| s / self.count as f32)
    }
}

/// Recurring modes of one pixel's samples (in frame order), excluding the
/// ones within `radius_sq` of `background`.
pub fn recurring_modes(samples: &[[u8; 3]], background: [u8; 3], p: &ModeParams) -> Vec<[u8; 3]> {
    if p.min_runs == 0 || samples.len() < p.min_runs {
        return Vec::new();
    }
    let mut book: Vec<Codeword> = Vec::with_capacity(p.codewords);
    let d2 =
        |a: [f32; 3], b: [u8; 3]| -> f32 { (0..3).map(|c| (a[c] - b[c] as f32).powi(2)).sum() };
    let bgf = background.map(|v| v as f32);
    for (k, &s) in samples.iter().enumerate() {
        if d2(bgf, s) <= p.radius_sq {
            for c in &mut book {
                c.bg_since = true;
            }
        }
        let best = book
            .iter()
            .enumerate()
            .map(|(i, c)| (i, d2(c.centre(), s)))
            .filter(|&(_, d)| d <= p.radius_sq)
            .min_by(|a, b| a.1.total_cmp(&b.1));
        match best {
            Some((i, _)) => {
                let c = &mut book[i];
                if k > c.last + p.gap && c.bg_since {
                    c.runs += 1;
                }
                c.last = k;
                c.bg_since = false;
                c.count += 1;
                for (sum, &v) in c.sum.iter_mut().zip(&s) {
                    *sum += v as f32;
                }
            }
            None if book.len() < p.codewords => book.push(Codeword {
                sum: s.map(|v| v as f32),
                count: 1,
                runs: 1,
                last: k,
                bg_since: false,
            }),
            None => {}
        }
    }
    book.iter()
        .filter(|c| c.runs as usize >= p.min_runs)
        .map(|c| c.centre())
        .filter(|&c| d2(bgf, c.map(|v| v.round() as u8)) > p.radius_sq)
        .map(|c| c.map(|v| v.round().clamp(0.0, 255.0) as u8))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: ModeParams = ModeParams {
        min_runs: 3,
        gap: 3,
        codewords: 8,
        radius_sq: 300.0,
    };

    #[test]
    fn a_periodic_colour_recurs_and_a_lingering_one_does_not() {
        let bg = [200, 190, 150];
        let spoke = [90, 56, 25];
        // A spoke passing every 15 observations for 4 of them.
        let wheel: Vec<[u8; 3]> = (0..120)
            .map(|k| if k % 15 < 4 { spoke } else { bg })
            .collect();
        assert_eq!(recurring_modes(&wheel, bg, &P), vec![spoke]);
        // An actor arriving once and staying for most of the clip, with noise.
        let actor: Vec<[u8; 3]> = (0..120)
            .map(|k| {
                if (10..100).contains(&k) {
                    [30 + (k % 5) as u8, 60, 200]
                } else {
                    bg
                }
            })
            .collect();
        assert!(recurring_modes(&actor, bg, &P).is_empty());
        // Disabled model.
        let off = ModeParams { min_runs: 0, ..P };
        assert!(recurring_modes(&wheel, bg, &off).is_empty());
    }
}
