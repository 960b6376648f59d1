-- Studio drafts: small JSON documents per tenant and key (annotations,
-- joints, timelines, camera keyframes), kept until deleted.
CREATE TABLE drafts (
    tenant_id TEXT NOT NULL REFERENCES tenants(id),
    draft_key TEXT NOT NULL,
    body TEXT NOT NULL,
    bytes INTEGER NOT NULL,
    updated_at INTEGER NOT NULL,
    PRIMARY KEY (tenant_id, draft_key)
);
