//! The corrector service and CLI: the scene cache, the solve pool and the Zenoh side. The JSON
//! boundary (`ikinqp::json`: requests in, replies out, every field validated) is re-exported.
//!
//! Request: `{"scene": {"obstacles": [...]}, "q0_rad": [7], "qd0_rad_s": [7], "q1_rad": [7],
//! "q_last_safe_rad": [7] (optional), "params": {...} (optional)}`. See docs/corrector.md for the
//! reply schema and a worked example.

pub mod cache;
pub mod pool;
pub mod serve;

pub use ikinqp::json::{
    MAX_WORK_UNITS, SolveReply, SolveRequest, check_work, fk_document, params_document,
    parse_joint_list, parse_request, to_request,
};

/// Lock a mutex, also if a panicking thread poisoned it (the data are plain values).
pub fn lock<T>(m: &std::sync::Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}
