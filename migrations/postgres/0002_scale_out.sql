-- Settings every process of one deployment must share (the webhook signing
-- secret), and an index for the per-tenant fair claim.
CREATE TABLE service_settings (
    name TEXT PRIMARY KEY,
    value TEXT NOT NULL
);
CREATE INDEX jobs_by_status_tenant ON jobs(status, tenant_id);
