//! Natural ("human") ordering of frame file names: `f2.png` < `f10.png`.

use std::cmp::Ordering;

/// Compare two names, treating each run of ASCII digits as one number.
pub(crate) fn natural_cmp(a: &str, b: &str) -> Ordering {
    let (mut a, mut b) = (a.as_bytes(), b.as_bytes());
    loop {
        match (a.first(), b.first()) {
            (None, None) => return Ordering::Equal,
            (None, Some(_)) => return Ordering::Less,
            (Some(_), None) => return Ordering::Greater,
            (Some(x), Some(y)) if x.is_ascii_digit() && y.is_ascii_digit() => {
                let (da, ra) = split_digits(a);
                let (db, rb) = split_digits(b);
                // Compare numerically without parsing (runs may exceed u64):
                // strip leading zeros, then longer is bigger, then lexicographic.
                let (ta, tb) = (trim_zeros(da), trim_zeros(db));
                let ord = ta
                    .len()
                    .cmp(&tb.len())
                    .then_with(|| ta.cmp(tb))
                    .then_with(|| da.len().cmp(&db.len()));
                if ord != Ordering::Equal {
                    return ord;
                }
                a = ra;
                b = rb;
            }
            (Some(x), Some(y)) => {
                if x != y {
                    return x.cmp(y);
                }
                a = &a[1..];
                b = &b[1..];
            }
        }
    }
}

fn split_digits(s: &[u8]) -> (&[u8], &[u8]) {
    let n = s.iter().take_while(|c| c.is_ascii_digit()).count();
    s.split_at(n)
}

fn trim_zeros(s: &[u8]) -> &[u8] {
    let n = s.iter().take_while(|&&c| c == b'0').count();
    &s[n..]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_in_names_sort_by_value_not_by_character() {
        let mut v = vec![
            "f10.png",
            "f2.png",
            "f1.png",
            "f0002.png",
            "e99.png",
            "f1a.png",
        ];
        v.sort_by(|a, b| natural_cmp(a, b));
        assert_eq!(
            v,
            [
                "e99.png",
                "f1.png",
                "f1a.png",
                "f2.png",
                "f0002.png",
                "f10.png"
            ]
        );
        assert_eq!(
            natural_cmp(
                "x99999999999999999999999.png",
                "x100000000000000000000000.png"
            ),
            Ordering::Less
        );
    }
}
