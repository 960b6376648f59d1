//! vsynth: an HTTP job service for video-based animation.
//!
//! Clients upload videos and annotations, queue synthesis jobs that run on a
//! rayon worker pool, watch progress and fetch outputs. The algorithms live in
//! the `vsynth-*` crates; this crate is the service around them: REST API
//! (`routes`), durable queue (`db`, `jobs`), blob storage, media glue and CLI.

pub mod bench;
pub mod cli;
pub mod config;
pub mod db;
pub mod demo;
pub mod error;
pub mod extract;
pub mod gc;
pub mod jobs;
pub mod json_path;
pub mod local;
pub mod media;
pub mod metrics;
pub mod notify;
pub mod quota;
pub mod retention;
pub mod routes;
pub mod serve_file;
pub mod signed_url;
pub mod source_pool;
pub mod spawn;
pub mod ssrf;
pub mod startup;
pub mod state;
pub mod storage;
