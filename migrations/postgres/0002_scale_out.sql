-- Settings every process of one deployment must share (the webhook signing
-- secret); for the fair claim, when each tenant last had a job claimed and an
-- index to count running jobs per tenant.
CREATE TABLE service_settings (
    name TEXT PRIMARY KEY,
    value TEXT NOT NULL
);
CREATE INDEX jobs_by_status_tenant ON jobs(status, tenant_id);
ALTER TABLE tenants ADD COLUMN last_claimed_at BIGINT;
