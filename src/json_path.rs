//! JSON deserialisation that names the offending field: request bodies (by
//! [`crate::extract::ApiJson`]) and job params (by the job kinds) share it, so
//! neither the worker code nor the database layer depends on the HTTP layer.

use serde::de::DeserializeOwned;

use crate::error::ApiError;

/// `prefix.path` with the root path (`.`) meaning `prefix` itself.
fn join(prefix: &str, path: &str) -> String {
    match (prefix.is_empty(), path) {
        (true, ".") => String::new(),
        (true, p) => p.to_string(),
        (false, ".") => prefix.to_string(),
        (false, p) => format!("{prefix}.{p}"),
    }
}

/// Parse JSON bytes, reporting the path of the first offending field under `prefix`.
pub fn parse_json<T: DeserializeOwned>(bytes: &[u8], prefix: &str) -> Result<T, ApiError> {
    let de = &mut serde_json::Deserializer::from_slice(bytes);
    serde_path_to_error::deserialize(de).map_err(|e| {
        let field = join(prefix, &e.path().to_string());
        let inner = e.into_inner();
        let detail = if field.is_empty() {
            format!("invalid JSON body: {inner}")
        } else {
            format!("invalid `{field}`: {inner}")
        };
        ApiError::Validation {
            detail,
            field: (!field.is_empty()).then_some(field),
        }
    })
}

/// Deserialize a JSON value, reporting the path of the first offending field under `prefix`.
pub fn from_value<T: DeserializeOwned>(
    value: &serde_json::Value,
    prefix: &str,
) -> Result<T, ApiError> {
    let bytes = serde_json::to_vec(value).map_err(ApiError::internal)?;
    parse_json(&bytes, prefix)
}

/// Job params into `T` (unknown fields rejected by `T`), `null` meaning `{}`,
/// errors naming `params.<field>`.
pub fn parse_params<T: DeserializeOwned>(params: &serde_json::Value) -> Result<T, ApiError> {
    if params.is_null() {
        from_value(&serde_json::json!({}), "params")
    } else {
        from_value(params, "params")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct P {
        #[serde(default)]
        step: u32,
        #[serde(default)]
        inner: Vec<Q>,
    }
    #[derive(Debug, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Q {
        x: f32,
    }

    fn field(e: ApiError) -> Option<String> {
        match e {
            ApiError::Validation { field, .. } => field,
            other => panic!("not a validation error: {other:?}"),
        }
    }

    #[test]
    fn a_bad_nested_value_is_reported_with_its_params_path() {
        let v = serde_json::json!({"inner": [{"x": 1.0}, {"x": "no"}]});
        let e = parse_params::<P>(&v).unwrap_err();
        assert_eq!(field(e).as_deref(), Some("params.inner[1].x"));
    }

    #[test]
    fn null_params_are_the_defaults_and_bytes_and_values_agree() {
        assert_eq!(parse_params::<P>(&serde_json::Value::Null).unwrap().step, 0);
        let e = parse_json::<P>(br#"{"step": -1}"#, "params").unwrap_err();
        assert_eq!(field(e).as_deref(), Some("params.step"));
        let e = parse_json::<P>(b"[1", "").unwrap_err();
        assert_eq!(field(e), None);
    }
}
