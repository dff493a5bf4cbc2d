//! # overtop-api
//!
//! The HTTP API of overtop ([`server`]: axum over the SQLite queue of `overtop-runner`), its
//! configuration ([`config`]) and the long-running commands `serve` and `worker` ([`serve`]). The
//! `overtop` binary (`src/main.rs`) wires these to the command line.

pub mod bench_queue;
pub mod config;
pub mod plot;
pub mod reproduce;
pub mod serve;
pub mod server;
