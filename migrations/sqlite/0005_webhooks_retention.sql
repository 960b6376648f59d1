-- Webhooks users can rely on (issue 17): per-tenant Standard Webhooks secrets
-- (the previous one stays valid for a day after a rotation), an event filter
-- per job, one outbox row per event (its id is the `webhook-id` header), and
-- the delivery outcome stored on the job. Retention: when a job's outputs expired.
ALTER TABLE tenants ADD COLUMN webhook_secret TEXT;
ALTER TABLE tenants ADD COLUMN webhook_secret_previous TEXT;
ALTER TABLE tenants ADD COLUMN webhook_secret_rotated_at INTEGER;
ALTER TABLE jobs ADD COLUMN webhook_events TEXT;
ALTER TABLE jobs ADD COLUMN webhook_state TEXT;
ALTER TABLE jobs ADD COLUMN outputs_expired_at INTEGER;
ALTER TABLE webhook_deliveries ADD COLUMN event_id TEXT;
ALTER TABLE webhook_deliveries ADD COLUMN event_type TEXT;
ALTER TABLE webhook_deliveries ADD COLUMN tenant_id TEXT;
CREATE UNIQUE INDEX webhook_deliveries_by_event ON webhook_deliveries(event_id);
CREATE INDEX jobs_finished ON jobs(finished_at);
