-- Keys are looked up by their public prefix, then compared in constant time.
CREATE INDEX IF NOT EXISTS api_keys_by_prefix ON api_keys(prefix);
