//! The two clocks of a run: the run clock (UNIX epoch ns, for exposure and sample times) and
//! the monotonic clock (CLOCK_MONOTONIC ns, shared by every process on the host, for traces).

use rustix::time::{clock_gettime, ClockId};

fn ns(id: ClockId) -> i64 {
    let t = clock_gettime(id);
    t.tv_sec.saturating_mul(1_000_000_000).saturating_add(t.tv_nsec)
}

/// Monotonic nanoseconds, comparable across the processes of one host.
pub fn mono_ns() -> i64 {
    ns(ClockId::Monotonic)
}

/// Run-clock nanoseconds (UNIX epoch, UTC).
pub fn run_clock_ns() -> i64 {
    ns(ClockId::Realtime)
}

/// The environment variable that carries the run-clock instant at which a run's sources begin
/// (set by the launcher for the sources it starts).
pub const RUN_START_ENV: &str = crate::env::RUN_START;

/// The run-clock instant at which this run's sources begin, if the launcher set one: live
/// cameras take their first exposure on the first slot at or after it, so every camera starts
/// on the same slot however long its own start-up took.
pub fn run_start_ns() -> Option<i64> {
    std::env::var(RUN_START_ENV).ok()?.parse().ok()
}
