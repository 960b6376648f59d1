//! Signed URLs: short-lived read access to one media path without an
//! `Authorization` header (a `<video src>`, `<img src>` or a download link
//! cannot send one).
//!
//! A signed URL is the path plus `?kid=<key id>&exp=<unix seconds>&sig=<hex>`
//! where `sig` is HMAC-SHA256 over `vsynth-signed-url-v1\n{kid}\n{exp}\n{path}`
//! keyed with the signing API key's stored hash. So a URL:
//! - reads only the path it was made for (other query parameters such as
//!   `format` may vary: they select a view of the same resource),
//! - is refused after `exp`, and at once when its key is revoked (every use
//!   reads the key, as Bearer authentication does),
//! - works on every replica that shares the database (no server secret),
//! - cannot be made without an API key of the tenant.
//!
//! Only `GET`/`HEAD` of the paths of [`signable`] accept a signature.

use hmac::{Hmac, Mac};
use sha2::Sha256;

/// Lifetime of a signed URL when the caller does not ask for one.
pub const DEFAULT_TTL_SECS: u64 = 3600;
/// Longest lifetime a caller may ask for.
pub const MAX_TTL_SECS: u64 = 12 * 3600;

const DOMAIN: &str = "vsynth-signed-url-v1";

/// The query parameters of a signature.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Signature {
    pub kid: String,
    pub exp: u64,
    pub sig: String,
}

/// Why a signature is refused (all answer 401; the reason is logged).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refused {
    Malformed,
    Expired,
    NotSignable,
    BadSignature,
}

/// One path segment of a signable path: unreserved characters only, so the
/// path has one spelling (no percent-encoding, no dot segments).
fn plain_segment(s: &str) -> bool {
    !s.is_empty()
        && s != "."
        && s != ".."
        && s.len() <= 128
        && s.bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'.' | b'_' | b'-' | b'~'))
}

/// Whether `path` is a media read that may be signed: a job output or one of
/// its frames, a frame of an asset, a vehicle preview of a traffic scene.
pub fn signable(path: &str) -> bool {
    let Some(rest) = path.strip_prefix("/v1/") else {
        return false;
    };
    let segs: Vec<&str> = rest.split('/').collect();
    if !segs.iter().all(|s| plain_segment(s)) {
        return false;
    }
    matches!(
        segs.as_slice(),
        ["jobs", _, "outputs", _]
            | ["jobs", _, "outputs", _, "frames", _]
            | ["assets", _, "frames", _]
            | ["traffic", "scenes", _, "vehicles", _, "preview"]
    )
}

fn mac(key_hash: &str, kid: &str, exp: u64, path: &str) -> Hmac<Sha256> {
    // HMAC takes keys of any length.
    let mut m = match Hmac::<Sha256>::new_from_slice(key_hash.as_bytes()) {
        Ok(m) => m,
        Err(_) => unreachable!("HMAC-SHA256 accepts keys of any length"),
    };
    m.update(format!("{DOMAIN}\n{kid}\n{exp}\n{path}").as_bytes());
    m
}

/// The signature of `path` for key `kid` (whose stored hash is `key_hash`), valid until `exp`.
pub fn sign(key_hash: &str, kid: &str, exp: u64, path: &str) -> Signature {
    Signature {
        kid: kid.to_string(),
        exp,
        sig: hex::encode(mac(key_hash, kid, exp, path).finalize().into_bytes()),
    }
}

/// The query string of a signature (`kid=…&exp=…&sig=…`).
pub fn query(s: &Signature) -> String {
    format!("kid={}&exp={}&sig={}", s.kid, s.exp, s.sig)
}

/// The signature in a query string, if it carries one (`sig` present).
/// `Err` when it is present but malformed or given twice.
pub fn from_query(q: Option<&str>) -> Result<Option<Signature>, Refused> {
    let Some(q) = q else { return Ok(None) };
    let (mut kid, mut exp, mut sig) = (None, None, None);
    for pair in q.split('&') {
        let (k, v) = pair.split_once('=').unwrap_or((pair, ""));
        let slot = match k {
            "kid" => &mut kid,
            "exp" => &mut exp,
            "sig" => &mut sig,
            _ => continue,
        };
        if slot.replace(v).is_some() {
            return Err(Refused::Malformed);
        }
    }
    let Some(sig) = sig else { return Ok(None) };
    let kid = kid.filter(|k| plain_segment(k)).ok_or(Refused::Malformed)?;
    let exp = exp
        .and_then(|e| e.parse::<u64>().ok())
        .ok_or(Refused::Malformed)?;
    if sig.len() != 64 || !sig.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(Refused::Malformed);
    }
    Ok(Some(Signature {
        kid: kid.to_string(),
        exp,
        sig: sig.to_ascii_lowercase(),
    }))
}

/// Check a signature of `path` at time `now` (unix seconds) against the
/// signing key's stored hash (constant-time comparison).
pub fn verify(s: &Signature, key_hash: &str, path: &str, now: u64) -> Result<(), Refused> {
    if !signable(path) {
        return Err(Refused::NotSignable);
    }
    if now > s.exp {
        return Err(Refused::Expired);
    }
    let Ok(bytes) = hex::decode(&s.sig) else {
        return Err(Refused::Malformed);
    };
    mac(key_hash, &s.kid, s.exp, path)
        .verify_slice(&bytes)
        .map_err(|_| Refused::BadSignature)
}

/// Seconds since the Unix epoch.
pub fn now_secs() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: &str = "/v1/jobs/j1/outputs/video";

    #[test]
    fn a_signature_verifies_for_its_path_until_it_expires() {
        let s = sign("hash", "k1", 100, P);
        assert_eq!(verify(&s, "hash", P, 100), Ok(()));
        assert_eq!(verify(&s, "hash", P, 101), Err(Refused::Expired));
    }

    #[test]
    fn a_signature_does_not_open_another_path_key_or_expiry() {
        let s = sign("hash", "k1", 100, P);
        let other = "/v1/jobs/j2/outputs/video";
        assert_eq!(verify(&s, "hash", other, 0), Err(Refused::BadSignature));
        assert_eq!(verify(&s, "other", P, 0), Err(Refused::BadSignature));
        let later = Signature {
            exp: 200,
            ..s.clone()
        };
        assert_eq!(verify(&later, "hash", P, 0), Err(Refused::BadSignature));
        let kid = Signature {
            kid: "k2".into(),
            ..s
        };
        assert_eq!(verify(&kid, "hash", P, 0), Err(Refused::BadSignature));
    }

    #[test]
    fn only_media_reads_with_plain_segments_are_signable() {
        assert!(signable(P));
        assert!(signable("/v1/jobs/j/outputs/video/frames/3"));
        assert!(signable("/v1/assets/a/frames/0"));
        assert!(signable("/v1/traffic/scenes/j/vehicles/2/preview"));
        for p in [
            "/v1/jobs/j",
            "/v1/assets",
            "/v1/drafts/x",
            "/v1/jobs/j/outputs/..",
            "/v1/jobs/j/outputs/a%2Fb",
            "/v1/jobs//outputs/video",
            "/v1/jobs/j/outputs/video/",
            "/v1/events",
        ] {
            assert!(!signable(p), "{p}");
        }
    }

    #[test]
    fn a_query_round_trips_and_malformed_ones_are_refused() {
        let s = sign("hash", "k1", 100, P);
        let q = format!("format=mp4&{}", query(&s));
        assert_eq!(from_query(Some(&q)), Ok(Some(s)));
        assert_eq!(from_query(Some("format=mp4")), Ok(None));
        assert_eq!(from_query(None), Ok(None));
        assert_eq!(
            from_query(Some("kid=k&exp=x&sig=00")),
            Err(Refused::Malformed)
        );
        let twice = format!("kid=k&kid=j&exp=1&sig={}", "0".repeat(64));
        assert_eq!(from_query(Some(&twice)), Err(Refused::Malformed));
    }
}
