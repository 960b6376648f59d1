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

/// `POST /v1/signed-urls` as the tenant of `key`: (status, body).
async fn sign_as(t: &TestServer, key: &str, body: Value) -> (u16, Value) {
    let r = t
        .client
        .post(t.url("/v1/signed-urls"))
        .header("authorization", format!("Bearer {key}"))
        .json(&body)
        .send()
        .await
        .unwrap();
    (r.status().as_u16(), r.json().await.unwrap())
}

/// GET without an Authorization header.
async fn bare_get(t: &TestServer, url: &str, range: Option<&str>) -> reqwest::Response {
    let mut r = t.client.get(t.url(url));
    if let Some(range) = range {
        r = r.header("range", range);
    }
    r.send().await.unwrap()
}

#[tokio::test]
async fn a_signed_url_reads_its_one_path_with_ranges_until_it_expires_and_forgeries_are_refused() {
    let t = TestServer::start();
    let key = t.server.key.clone();
    let (_, asset) = t.upload_scene(64, 48, 9, OutputFormat::Zip).await;
    let asset_id = asset["id"].as_str().unwrap();
    let job = t
        .run_ok(
            common::median_job(asset_id),
            std::time::Duration::from_secs(60),
        )
        .await;
    let path = common::output_url(&job, "background");
    let size = job["outputs"][0]["bytes"].as_u64().unwrap();
    let full = t.get(&path).send().await.unwrap().bytes().await.unwrap();

    let (s, signed) = sign_as(&t, &key, serde_json::json!({ "path": path })).await;
    assert_eq!(s, 201, "{signed}");
    let url = signed["url"].as_str().unwrap().to_string();
    assert!(url.starts_with(&format!("{path}?")), "{url}");
    let exp = signed["expires_at"].as_u64().unwrap();
    let now = vsynth::signed_url::now_secs();
    assert!(
        (now + 3500..=now + 3700).contains(&exp),
        "default 1 h: {exp}"
    );

    // The same bytes as with the key, and ranges (what a <video> asks for).
    let r = bare_get(&t, &url, None).await;
    assert_eq!(r.status(), 200);
    assert_eq!(r.bytes().await.unwrap(), full);
    let r = bare_get(&t, &url, Some("bytes=4-11")).await;
    assert_eq!(r.status(), 206);
    assert_eq!(
        r.headers()["content-range"],
        format!("bytes 4-11/{size}").as_str()
    );
    assert_eq!(r.bytes().await.unwrap(), full[4..12]);
    // Frames of the asset are signable too, under their own path.
    let frame = format!("/v1/assets/{asset_id}/frames/0");
    let (_, fs) = sign_as(&t, &key, serde_json::json!({ "path": frame })).await;
    let r = bare_get(&t, fs["url"].as_str().unwrap(), None).await;
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()["content-type"], "image/png");

    // Forgeries: another path, a changed expiry, a changed signature, another key id.
    let query = &url[url.find('?').unwrap()..];
    let sig = &url[url.find("sig=").unwrap() + 4..];
    let flipped = {
        let mut c: Vec<char> = sig.chars().collect();
        c[0] = if c[0] == '0' { '1' } else { '0' };
        c.into_iter().collect::<String>()
    };
    let forged = [
        format!(
            "/v1/jobs/{}/outputs/nothing{query}",
            job["id"].as_str().unwrap()
        ),
        format!("/v1/assets/{asset_id}/frames/1{query}"),
        format!("/v1/jobs/{}{query}", job["id"].as_str().unwrap()),
        url.replace(&format!("exp={exp}"), &format!("exp={}", exp + 1)),
        url.replace(sig, &flipped),
        url.replace("kid=", "kid=0"),
        url.replace("sig=", "sig=0"),
        path.clone(),
    ];
    for f in &forged {
        let (s, body) = problem(bare_get(&t, f, None).await).await;
        assert_eq!((s, problem_type(&body)), (401, "unauthorized"), "{f}");
    }
    // Only reads: a signed URL does not authorize a write to the same path.
    let r = t.client.delete(t.url(&url)).send().await.unwrap();
    assert!(
        matches!(r.status().as_u16(), 401 | 405),
        "DELETE by signature: {}",
        r.status()
    );
    let r = t
        .client
        .post(t.url(&format!("/v1/signed-urls{query}")))
        .json(&serde_json::json!({ "path": path }))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 401, "signing needs a key, not a signature");

    // Another tenant's key signs, but its URL does not read this tenant's output.
    let other = t.create_key("other");
    let (s, theirs) = sign_as(&t, &other, serde_json::json!({ "path": path })).await;
    assert_eq!(s, 201);
    let r = bare_get(&t, theirs["url"].as_str().unwrap(), None).await;
    assert_eq!(r.status(), 404);

    // Bad requests name the field.
    for (body, field) in [
        (serde_json::json!({ "path": "/v1/jobs" }), "path"),
        (serde_json::json!({ "path": "/v1/drafts/x" }), "path"),
        (
            serde_json::json!({ "path": format!("{path}?format=mp4") }),
            "path",
        ),
        (
            serde_json::json!({ "path": path, "ttl_secs": 0 }),
            "ttl_secs",
        ),
        (
            serde_json::json!({ "path": path, "ttl_secs": 43201 }),
            "ttl_secs",
        ),
    ] {
        let (s, p) = sign_as(&t, &key, body.clone()).await;
        assert_eq!((s, p["field"].as_str()), (422, Some(field)), "{body}: {p}");
    }

    // Expiry: a one-second URL works now and is refused two seconds later.
    let (_, short) = sign_as(&t, &key, serde_json::json!({ "path": path, "ttl_secs": 1 })).await;
    let short = short["url"].as_str().unwrap().to_string();
    assert_eq!(bare_get(&t, &short, None).await.status(), 200);
    tokio::time::sleep(std::time::Duration::from_millis(2100)).await;
    let (s, _) = problem(bare_get(&t, &short, None).await).await;
    assert_eq!(s, 401, "expired");

    // Revoking the signing key revokes its URLs at once.
    let (s, _) = sign_as(&t, &other, serde_json::json!({ "path": frame })).await;
    assert_eq!(s, 201);
    let listed = t.cli(&["keys", "list"]);
    let other_id = listed
        .lines()
        .find(|l| l.split('\t').nth(2) == Some("other"))
        .and_then(|l| l.split('\t').next())
        .unwrap()
        .to_string();
    let other_asset = t
        .upload_as(&other, &t.dir.path().join("clip.zip"), "application/zip")
        .await
        .json::<Value>()
        .await
        .unwrap();
    let other_frame = format!(
        "/v1/assets/{}/frames/0",
        other_asset["id"].as_str().unwrap()
    );
    let (_, os) = sign_as(&t, &other, serde_json::json!({ "path": other_frame })).await;
    let other_url = os["url"].as_str().unwrap().to_string();
    assert_eq!(bare_get(&t, &other_url, None).await.status(), 200);
    t.cli(&["keys", "revoke", &other_id]);
    assert_eq!(
        bare_get(&t, &other_url, None).await.status(),
        401,
        "revoked"
    );
}
