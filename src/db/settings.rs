//! Deployment-wide settings kept in the database, so that every API and worker
//! process of one deployment agrees on them.

use super::Db;

/// The stored value of `name`, storing `init` first if there is none yet.
/// Concurrent first starts agree: the first insert wins, the others read it.
pub async fn get_or_init(db: &Db, name: &str, init: &str) -> Result<String, sqlx::Error> {
    sqlx::query(
        "INSERT INTO service_settings (name, value) VALUES ($1, $2) ON CONFLICT (name) DO NOTHING",
    )
    .bind(name)
    .bind(init)
    .execute(db)
    .await?;
    sqlx::query_scalar("SELECT value FROM service_settings WHERE name = $1")
        .bind(name)
        .fetch_one(db)
        .await
}
