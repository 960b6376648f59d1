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
    // Compared as text parsed by the same parser: serde_json's default float
    // parsing does not round-trip every f32 default exactly.
    let generated: serde_json::Value =
        serde_json::from_str(&spec.to_pretty_json().unwrap()).unwrap();
    assert_eq!(served, generated);
}

/// Resolve a `#/components/schemas/X` reference in the document.
fn resolve<'a>(doc: &'a serde_json::Value, r: &serde_json::Value) -> &'a serde_json::Value {
    let name = r["$ref"]
        .as_str()
        .and_then(|r| r.strip_prefix("#/components/schemas/"))
        .unwrap_or_else(|| panic!("not a schema reference: {r}"));
    let s = &doc["components"]["schemas"][name];
    assert!(s.is_object(), "{name} is not in the document");
    s
}

#[test]
fn create_job_is_one_variant_per_kind_with_its_inputs_and_params_schema() {
    let doc = serde_json::to_value(vsynth::routes::openapi()).unwrap();
    let create = &doc["components"]["schemas"]["CreateJob"];
    assert_eq!(create["discriminator"]["propertyName"], "kind");
    let variants = create["oneOf"].as_array().expect("CreateJob is a oneOf");
    let kinds = vsynth::jobs::Registry::builtin().names();
    assert_eq!(variants.len(), kinds.len());
    for (v, kind) in variants.iter().zip(&kinds) {
        let v = resolve(&doc, v);
        assert_eq!(v["properties"]["kind"]["enum"], serde_json::json!([kind]));
        assert_eq!(
            create["discriminator"]["mapping"][kind],
            serde_json::json!(format!("#/components/schemas/CreateJob.{kind}"))
        );
        let params = resolve(&doc, &v["properties"]["params"]);
        assert_eq!(params["type"], "object", "{kind}: {params}");
        assert_eq!(params["additionalProperties"], false, "{kind}: {params}");
        assert!(v["properties"]["priority"].is_object(), "{kind}: envelope");
    }
    // Defaults, bounds and enums come from the structs the kinds deserialise.
    let median = &doc["components"]["schemas"]["Params.background.median"];
    assert_eq!(median["properties"]["step"]["default"], 1);
    assert_eq!(median["properties"]["step"]["minimum"], 1);
    let transcode = &doc["components"]["schemas"]["Params.media.transcode"];
    let format = resolve(&doc, &transcode["properties"]["format"]);
    assert_eq!(
        format["enum"],
        serde_json::json!(["mp4", "mkv", "y4m", "zip"])
    );
    let analyze = &doc["components"]["schemas"]["Params.traffic.analyze"];
    let options = resolve(&doc, &analyze["properties"]["options"]);
    assert!(options["properties"]["components"].is_object(), "{options}");
    let track = &doc["components"]["schemas"]["Params.sprites.track"];
    let options = resolve(&doc, &track["properties"]["options"]);
    assert!(
        options["properties"]["corrections"].is_object(),
        "{options}"
    );
    assert_eq!(options["additionalProperties"], false);
    let job = &doc["components"]["schemas"]["Job"];
    assert_eq!(
        job["properties"]["status"]["enum"],
        serde_json::json!(["queued", "running", "succeeded", "failed", "canceled"])
    );
    let synth = &doc["components"]["schemas"]["CreateJob.traffic.synthesize"];
    assert_eq!(synth["required"], serde_json::json!(["kind", "inputs"]));
    assert_eq!(
        synth["properties"]["inputs"]["required"],
        serde_json::json!(["scene"])
    );
}

#[tokio::test]
async fn v1_kinds_serves_a_self_contained_params_schema_per_kind() {
    let t = TestServer::start();
    let list = t.get_json("/v1/kinds").await;
    let kinds = list["kinds"].as_array().unwrap();
    assert_eq!(kinds.len(), vsynth::jobs::Registry::builtin().names().len());
    let text = serde_json::to_string(&list).unwrap();
    assert!(
        !text.contains("#/components/"),
        "a reference was left in: {text}"
    );
    let augment = kinds
        .iter()
        .find(|k| k["name"] == "panorama.augment")
        .unwrap();
    assert_eq!(augment["inputs"][1]["name"], "registration");
    assert_eq!(augment["inputs"][1]["kind"], "job_output");
    assert_eq!(augment["inputs"][1]["job_kind"], "panorama.register");
    assert!(augment["outputs"]
        .as_array()
        .unwrap()
        .contains(&serde_json::json!("video")));
    let params = &augment["params"];
    assert_eq!(params["properties"]["zoom"]["exclusiveMinimum"], 0.05);
    assert_eq!(params["properties"]["zoom"]["maximum"], 20.0);
    // Keyframes are inlined from the crate's own type.
    let keyframe = &params["properties"]["keyframes"]["items"];
    assert!(keyframe["properties"]["pan_deg"].is_object(), "{params}");
    // An unauthenticated caller gets a problem.
    let r = t.client.get(t.url("/v1/kinds")).send().await.unwrap();
    assert_eq!(r.status(), 401);
}
