//! The committed OpenAPI document is what the code generates, and every path in
//! it is routed by the running server.

mod common;

use common::TestServer;

#[test]
fn committed_openapi_json_matches_the_code() {
    let generated = vsynth::routes::openapi().to_pretty_json().unwrap();
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/openapi/openapi.json");
    if std::env::var("VSYNTH_UPDATE_OPENAPI").is_ok() {
        std::fs::write(path, format!("{generated}\n")).unwrap();
    }
    let committed = std::fs::read_to_string(path).unwrap_or_default();
    assert_eq!(
        committed.trim_end(),
        generated.trim_end(),
        "openapi/openapi.json is stale: run `VSYNTH_UPDATE_OPENAPI=1 cargo test --test openapi`"
    );
}

#[tokio::test]
async fn every_documented_path_is_routed() {
    let spec = vsynth::routes::openapi();
    let t = TestServer::start();
    let mut checked = 0;
    for (path, item) in spec.paths.paths.iter() {
        let concrete = path
            .split('/')
            .map(|seg| if seg.starts_with('{') { "0" } else { seg })
            .collect::<Vec<_>>()
            .join("/");
        let methods: Vec<reqwest::Method> = [
            (item.get.is_some(), reqwest::Method::GET),
            (item.post.is_some(), reqwest::Method::POST),
            (item.patch.is_some(), reqwest::Method::PATCH),
            (item.delete.is_some(), reqwest::Method::DELETE),
            (item.head.is_some(), reqwest::Method::HEAD),
            (item.options.is_some(), reqwest::Method::OPTIONS),
        ]
        .into_iter()
        .filter_map(|(has, m)| has.then_some(m))
        .collect();
        assert!(!methods.is_empty(), "{path} has no operation");
        for m in methods {
            let r = t
                .client
                .request(m.clone(), t.url(&concrete))
                .header("authorization", t.auth())
                .send()
                .await
                .unwrap();
            let status = r.status();
            // An event stream never ends: being answered with one is being routed.
            let streaming = r
                .headers()
                .get("content-type")
                .is_some_and(|v| v.as_bytes().starts_with(b"text/event-stream"));
            let body = if streaming {
                String::new()
            } else {
                r.text().await.unwrap_or_default()
            };
            assert!(
                !body.contains("route-not-found") && status != 405,
                "{m} {path} is documented but not routed ({status}: {body})"
            );
            checked += 1;
        }
    }
    assert!(checked >= 15, "only {checked} operations documented");
    // And the server serves the same document.
    let served: serde_json::Value = t
        .client
        .get(t.url("/openapi.json"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(served, serde_json::to_value(&spec).unwrap());
}
