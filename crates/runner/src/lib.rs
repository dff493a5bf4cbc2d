//! # overtop-runner
//!
//! Jobs of overtop: the [`spec::RunSpec`] users submit, [`execute::execute`] that runs one, the files
//! it writes ([`artifacts`]), the SQLite queue with leases ([`store`]), the worker protocol
//! ([`protocol`]) and the worker that leases jobs over HTTP ([`worker`]).

pub mod artifacts;
pub mod execute;
pub mod http;
pub mod protocol;
pub mod raster;
pub mod spec;
pub mod store;
pub mod sweep;
pub mod worker;

pub use execute::{Progress, RunError, RunOutcome, execute};
pub use spec::{CheckedSpec, RunSpec, SpecError};
