//! API keys and tenants. Keys are random 256-bit secrets stored only as SHA-256 hashes.

use rand::RngCore;
use sha2::{Digest, Sha256};

use super::{now_ms, Db};

/// The authenticated caller (the tenant of a valid key): every `/v1` route
/// takes one, through the extractor in `crate::extract`.
#[derive(Debug, Clone)]
pub struct Tenant {
    pub tenant_id: String,
    pub key_id: String,
}

/// A newly created key: the secret is shown once and never stored.
pub struct NewKey {
    pub id: String,
    pub tenant_id: String,
    pub secret: String,
}

pub fn hash_key(secret: &str) -> String {
    hex::encode(Sha256::digest(secret.as_bytes()))
}

pub fn generate_secret() -> String {
    let mut b = [0u8; 32];
    rand::thread_rng().fill_bytes(&mut b);
    format!("vsk_{}", hex::encode(b))
}

/// Create a key; a new tenant named after the key unless `tenant_id` names an existing one.
pub async fn create(
    db: &Db,
    name: &str,
    tenant_id: Option<&str>,
    secret: Option<String>,
) -> Result<NewKey, sqlx::Error> {
    let secret = secret.unwrap_or_else(generate_secret);
    let now = now_ms();
    let mut tx = db.begin().await?;
    let tenant_id = match tenant_id {
        Some(t) => {
            sqlx::query("INSERT INTO tenants (id, name, created_at) VALUES ($1, $2, $3) ON CONFLICT (id) DO NOTHING")
                .bind(t)
                .bind(t)
                .bind(now)
                .execute(&mut *tx)
                .await?;
            t.to_string()
        }
        None => {
            let t = uuid::Uuid::now_v7().to_string();
            sqlx::query("INSERT INTO tenants (id, name, created_at) VALUES ($1, $2, $3)")
                .bind(&t)
                .bind(name)
                .bind(now)
                .execute(&mut *tx)
                .await?;
            t
        }
    };
    let id = uuid::Uuid::now_v7().to_string();
    sqlx::query(
        "INSERT INTO api_keys (id, tenant_id, name, key_hash, prefix, created_at) VALUES ($1, $2, $3, $4, $5, $6)",
    )
    .bind(&id)
    .bind(&tenant_id)
    .bind(name)
    .bind(hash_key(&secret))
    .bind(prefix_of(&secret))
    .bind(now)
    .execute(&mut *tx)
    .await?;
    tx.commit().await?;
    Ok(NewKey {
        id,
        tenant_id,
        secret,
    })
}

/// The printed, non-secret part of a key: its first 12 characters.
fn prefix_of(secret: &str) -> String {
    secret.chars().take(12).collect()
}

/// The tenant of a valid, unrevoked key. Candidates are found by the key's
/// public prefix; the stored SHA-256 is then compared in constant time, so
/// neither the database index nor the comparison leaks how much of a guess
/// matched. Every request reads the database: a revoked key fails at once.
pub async fn authenticate(db: &Db, secret: &str) -> Result<Option<Tenant>, sqlx::Error> {
    use subtle::ConstantTimeEq;
    if secret.is_empty() || secret.len() > 256 {
        return Ok(None);
    }
    let rows: Vec<(String, String, String)> = sqlx::query_as(
        "SELECT id, tenant_id, key_hash FROM api_keys WHERE prefix = $1 AND revoked_at IS NULL",
    )
    .bind(prefix_of(secret))
    .fetch_all(db)
    .await?;
    let presented = hash_key(secret);
    let mut found = None;
    for (key_id, tenant_id, stored) in rows {
        // Visit every candidate, so timing does not depend on which one matched.
        if bool::from(stored.as_bytes().ct_eq(presented.as_bytes())) {
            found = Some(Tenant { tenant_id, key_id });
        }
    }
    Ok(found)
}

/// The tenant and stored hash of an unrevoked key, by id (for signed URLs,
/// which are keyed with the hash: a revoked key's URLs stop working).
pub async fn signing_key(db: &Db, key_id: &str) -> Result<Option<(Tenant, String)>, sqlx::Error> {
    let row: Option<(String, String)> = sqlx::query_as(
        "SELECT tenant_id, key_hash FROM api_keys WHERE id = $1 AND revoked_at IS NULL",
    )
    .bind(key_id)
    .fetch_optional(db)
    .await?;
    Ok(row.map(|(tenant_id, hash)| {
        (
            Tenant {
                tenant_id,
                key_id: key_id.to_string(),
            },
            hash,
        )
    }))
}

pub async fn count(db: &Db) -> Result<i64, sqlx::Error> {
    sqlx::query_scalar("SELECT COUNT(*) FROM api_keys")
        .fetch_one(db)
        .await
}

/// Revoke a key by id or by its printed prefix; returns whether one was revoked.
pub async fn revoke(db: &Db, id_or_prefix: &str) -> Result<bool, sqlx::Error> {
    let r = sqlx::query(
        "UPDATE api_keys SET revoked_at = $1 WHERE (id = $2 OR prefix = $3) AND revoked_at IS NULL",
    )
    .bind(now_ms())
    .bind(id_or_prefix)
    .bind(id_or_prefix)
    .execute(db)
    .await?;
    Ok(r.rows_affected() > 0)
}

/// (id, tenant, name, prefix, revoked) for `vsynth keys list`.
pub async fn list(db: &Db) -> Result<Vec<(String, String, String, String, bool)>, sqlx::Error> {
    let rows: Vec<(String, String, String, String, Option<i64>)> = sqlx::query_as(
        "SELECT id, tenant_id, name, prefix, revoked_at FROM api_keys ORDER BY created_at",
    )
    .fetch_all(db)
    .await?;
    Ok(rows
        .into_iter()
        .map(|(a, b, c, d, e)| (a, b, c, d, e.is_some()))
        .collect())
}
