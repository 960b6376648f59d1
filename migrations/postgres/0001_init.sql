-- vsynth schema (PostgreSQL; the same tables as migrations/sqlite). Times are integer milliseconds since the Unix epoch.
CREATE TABLE tenants (
    id TEXT PRIMARY KEY,
    name TEXT NOT NULL,
    created_at BIGINT NOT NULL
);

CREATE TABLE api_keys (
    id TEXT PRIMARY KEY,
    tenant_id TEXT NOT NULL REFERENCES tenants(id),
    name TEXT NOT NULL,
    key_hash TEXT NOT NULL UNIQUE,
    prefix TEXT NOT NULL,
    created_at BIGINT NOT NULL,
    revoked_at BIGINT
);

CREATE TABLE assets (
    id TEXT PRIMARY KEY,
    tenant_id TEXT NOT NULL REFERENCES tenants(id),
    sha256 TEXT NOT NULL,
    bytes BIGINT NOT NULL,
    media_type TEXT NOT NULL,
    filename TEXT,
    kind TEXT NOT NULL,
    video TEXT,
    created_at BIGINT NOT NULL
);
CREATE INDEX assets_by_tenant ON assets(tenant_id, id);
CREATE INDEX assets_by_sha ON assets(sha256);

CREATE TABLE uploads (
    id TEXT PRIMARY KEY,
    tenant_id TEXT NOT NULL REFERENCES tenants(id),
    length BIGINT NOT NULL,
    upload_offset BIGINT NOT NULL DEFAULT 0,
    media_type TEXT,
    filename TEXT,
    metadata TEXT,
    asset_id TEXT,
    created_at BIGINT NOT NULL,
    updated_at BIGINT NOT NULL
);

CREATE TABLE jobs (
    id TEXT PRIMARY KEY,
    tenant_id TEXT NOT NULL REFERENCES tenants(id),
    kind TEXT NOT NULL,
    status TEXT NOT NULL,
    priority BIGINT NOT NULL DEFAULT 0,
    inputs TEXT NOT NULL,
    params TEXT NOT NULL,
    metadata TEXT,
    webhook TEXT,
    progress_stage TEXT,
    progress_fraction DOUBLE PRECISION NOT NULL DEFAULT 0,
    progress_message TEXT,
    warnings TEXT NOT NULL DEFAULT '[]',
    error TEXT,
    attempts BIGINT NOT NULL DEFAULT 0,
    max_attempts BIGINT NOT NULL DEFAULT 3,
    lease_owner TEXT,
    lease_expires_at BIGINT,
    cancel_requested BIGINT NOT NULL DEFAULT 0,
    version BIGINT NOT NULL DEFAULT 1,
    created_at BIGINT NOT NULL,
    started_at BIGINT,
    finished_at BIGINT,
    updated_at BIGINT NOT NULL
);
CREATE INDEX jobs_queue ON jobs(status, priority DESC, id);
CREATE INDEX jobs_by_tenant ON jobs(tenant_id, id);

CREATE TABLE job_outputs (
    job_id TEXT NOT NULL REFERENCES jobs(id),
    name TEXT NOT NULL,
    media_type TEXT NOT NULL,
    sha256 TEXT NOT NULL,
    bytes BIGINT NOT NULL,
    video TEXT,
    PRIMARY KEY (job_id, name)
);
CREATE INDEX job_outputs_by_sha ON job_outputs(sha256);

CREATE TABLE idempotency_keys (
    tenant_id TEXT NOT NULL,
    key TEXT NOT NULL,
    request_hash TEXT NOT NULL,
    job_id TEXT,
    created_at BIGINT NOT NULL,
    PRIMARY KEY (tenant_id, key)
);

CREATE TABLE webhook_deliveries (
    id BIGSERIAL PRIMARY KEY,
    job_id TEXT NOT NULL,
    url TEXT NOT NULL,
    payload TEXT NOT NULL,
    attempts BIGINT NOT NULL DEFAULT 0,
    next_attempt_at BIGINT NOT NULL,
    status TEXT NOT NULL DEFAULT 'pending',
    last_error TEXT,
    created_at BIGINT NOT NULL
);
CREATE INDEX webhook_due ON webhook_deliveries(status, next_attempt_at);
