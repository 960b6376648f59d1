//! Security limits through the real server: key lookup by prefix with a
//! constant-time hash comparison, per-tenant storage and upload-rate quotas,
//! request size limits, CORS (off by default) and security headers.

mod common;

use common::{problem_type, TestServer};
use serde_json::Value;
use vsynth_core::video::OutputFormat;

async fn problem(r: reqwest::Response) -> (u16, Value) {
    let s = r.status().as_u16();
    assert_eq!(
        r.headers()["content-type"],
        "application/problem+json",
        "status {s}"
    );
    (s, r.json().await.unwrap())
}

#[tokio::test]
async fn a_key_sharing_the_public_prefix_but_not_the_secret_is_refused() {
    let t = TestServer::start();
    let good = t.server.key.clone();
    // Same 12-character prefix, different secret.
    let mut forged = good.clone();
    let last = forged.pop().unwrap();
    forged.push(if last == '0' { '1' } else { '0' });
    let r = t
        .client
        .get(t.url("/v1/assets"))
        .header("authorization", format!("Bearer {forged}"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.headers()["www-authenticate"], "Bearer");
    let (s, body) = problem(r).await;
    assert_eq!((s, problem_type(&body)), (401, "unauthorized"));
    // A second key of the same tenant with an unrelated prefix works alongside.
    let other = t.create_key("second");
    for key in [&good, &other] {
        let r = t
            .client
            .get(t.url("/v1/assets"))
            .header("authorization", format!("Bearer {key}"))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 200);
    }
}

#[tokio::test]
async fn the_storage_quota_refuses_an_upload_that_does_not_fit_with_507() {
    let t = TestServer::start_with(&["--tenant-max-storage-bytes", "200000"]);
    // 64×48×10 Y4M ≈ 46 KB: fits; then uploads until the quota is reached.
    let clip = t.dir.path().join("clip.y4m");
    common::write_video(
        &mut common::shapes_scene(64, 48, 10),
        &clip,
        OutputFormat::Y4m,
    );
    let size = std::fs::metadata(&clip).unwrap().len();
    let mut stored = 0;
    loop {
        let r = t.upload(&clip, "video/x-yuv4mpeg").await;
        if r.status() == 201 {
            stored += size;
            assert!(stored <= 200_000);
            continue;
        }
        let (s, body) = problem(r).await;
        assert_eq!(
            (s, problem_type(&body)),
            (507, "insufficient-storage"),
            "{body}"
        );
        assert!(body["detail"].as_str().unwrap().contains("quota"), "{body}");
        break;
    }
    assert!(stored + size > 200_000, "refused although it fitted");
    // A tus creation that declares more than the headroom is refused up front.
    let r = t
        .post("/v1/uploads")
        .header("tus-resumable", "1.0.0")
        .header("upload-length", "150000")
        .send()
        .await
        .unwrap();
    assert_eq!(problem(r).await.0, 507);
    // Deleting an asset makes room again.
    let page: Value = t.get_json("/v1/assets").await;
    let id = page["assets"][0]["id"].as_str().unwrap();
    let r = t
        .client
        .delete(t.url(&format!("/v1/assets/{id}")))
        .header("authorization", t.auth())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 204);
    assert_eq!(t.upload(&clip, "video/x-yuv4mpeg").await.status(), 201);
}

#[tokio::test]
async fn the_upload_rate_limit_answers_429_with_retry_after_per_tenant() {
    let t = TestServer::start_with(&["--tenant-uploads-per-minute", "3"]);
    let clip = t.dir.path().join("clip.y4m");
    common::write_video(
        &mut common::shapes_scene(32, 32, 3),
        &clip,
        OutputFormat::Y4m,
    );
    for _ in 0..3 {
        assert_eq!(t.upload(&clip, "video/x-yuv4mpeg").await.status(), 201);
    }
    let r = t.upload(&clip, "video/x-yuv4mpeg").await;
    let retry: u64 = r.headers()["retry-after"]
        .to_str()
        .unwrap()
        .parse()
        .unwrap();
    assert!((1..=60).contains(&retry), "{retry}");
    let (s, body) = problem(r).await;
    assert_eq!((s, problem_type(&body)), (429, "too-many-requests"));
    // Another tenant has its own budget; reads are not limited.
    let other = t.create_key("other");
    assert_eq!(
        t.upload_as(&other, &clip, "video/x-yuv4mpeg")
            .await
            .status(),
        201
    );
    assert_eq!(t.get("/v1/assets").send().await.unwrap().status(), 200);
}

#[tokio::test]
async fn oversized_headers_and_uris_get_431_and_414_problems() {
    let t = TestServer::start();
    let r = t
        .get("/v1/assets")
        .header("x-padding", "a".repeat(20_000))
        .send()
        .await
        .unwrap();
    let (s, body) = problem(r).await;
    assert_eq!((s, problem_type(&body)), (431, "headers-too-large"));
    let long = format!("/v1/assets?cursor={}", "b".repeat(9000));
    let (s, body) = problem(t.get(&long).send().await.unwrap()).await;
    assert_eq!((s, problem_type(&body)), (414, "uri-too-long"));
    // The server is unaffected.
    assert_eq!(t.get("/v1/assets").send().await.unwrap().status(), 200);
}

async fn preflight(t: &TestServer, origin: &str) -> reqwest::Response {
    t.client
        .request(reqwest::Method::OPTIONS, t.url("/v1/jobs"))
        .header("origin", origin)
        .header("access-control-request-method", "POST")
        .header(
            "access-control-request-headers",
            "authorization,content-type",
        )
        .send()
        .await
        .unwrap()
}

#[tokio::test]
async fn cors_is_off_by_default_and_allows_only_the_configured_origins() {
    let t = TestServer::start();
    let r = preflight(&t, "https://studio.example").await;
    assert!(r.headers().get("access-control-allow-origin").is_none());
    let r = t
        .get("/v1/assets")
        .header("origin", "https://studio.example")
        .send()
        .await
        .unwrap();
    assert!(r.headers().get("access-control-allow-origin").is_none());
    for (name, value) in [
        ("x-content-type-options", "nosniff"),
        ("referrer-policy", "no-referrer"),
        ("x-frame-options", "DENY"),
    ] {
        assert_eq!(r.headers()[name], value, "{name}");
    }

    let t = TestServer::start_with(&["--cors-origin", "https://studio.example"]);
    let r = preflight(&t, "https://studio.example").await;
    assert_eq!(
        r.headers()["access-control-allow-origin"],
        "https://studio.example"
    );
    let allowed = r.headers()["access-control-allow-headers"]
        .to_str()
        .unwrap()
        .to_ascii_lowercase();
    assert!(allowed.contains("authorization"), "{allowed}");
    let r = preflight(&t, "https://evil.example").await;
    assert!(r.headers().get("access-control-allow-origin").is_none());
    let r = t
        .get("/v1/assets")
        .header("origin", "https://studio.example")
        .send()
        .await
        .unwrap();
    assert_eq!(
        r.headers()["access-control-allow-origin"],
        "https://studio.example"
    );
}
