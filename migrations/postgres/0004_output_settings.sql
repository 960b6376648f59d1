-- Per-job settings of encoded video outputs (format, crf), JSON; NULL = defaults.
ALTER TABLE jobs ADD COLUMN output TEXT;
