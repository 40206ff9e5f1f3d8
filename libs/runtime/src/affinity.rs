//! Which CPUs a node's stage runs on (`[[node]] cpus = [0]`).
//!
//! Why: on a host with few cores, a camera and its extractor on one core hand each frame over
//! in that core's cache, and the extractor is woken on a core that is running (the camera's),
//! not on an idle one. On a virtual machine an idle core is halted, and waking it took up to
//! 3 ms (BENCHMARKS.md, "camera rate"). Only the stage's own thread is pinned: a built-in
//! node's logging and status threads start before it and may run anywhere.
//!
//! Pinning is a placement, not a contract: CPUs that this host does not have (a pipeline
//! written for a larger machine) are warned about and left out, and when none is left the
//! stage runs on any CPU.

use rustix::process::Pid;
use rustix::thread::{sched_getaffinity, sched_setaffinity, CpuSet};

/// CPUs are numbered below this (the kernel's `CPU_SETSIZE`).
pub const MAX_CPUS: usize = CpuSet::MAX_CPU;

/// What pinning did.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Pinned {
    /// The CPUs the thread now runs on; empty when it was left to run anywhere.
    pub on: Vec<usize>,
    /// The CPUs asked for that this process may not run on (not on this host, or outside the
    /// set it was started with).
    pub missing: Vec<usize>,
}

impl Pinned {
    /// A line for the node's log when some CPUs were left out, else `None`.
    pub fn warning(&self) -> Option<String> {
        match (self.missing.is_empty(), self.on.is_empty()) {
            (true, _) => None,
            (false, false) => Some(format!("cpus {:?} are not available here; pinned to {:?}", self.missing, self.on)),
            (false, true) => Some(format!("cpus {:?} are not available here; the stage runs on any CPU", self.missing)),
        }
    }
}

/// Pins the calling thread (and the threads it starts from now on) to those of `cpus` that it
/// may run on. Nothing happens when `cpus` is empty.
pub fn pin_current_thread(cpus: &[usize]) -> Result<Pinned, String> {
    pin(None, cpus)
}

/// Pins process `pid`'s main thread, and so every thread it starts afterwards (an `exec`
/// node, from the launcher).
pub fn pin_process(pid: Pid, cpus: &[usize]) -> Result<Pinned, String> {
    pin(Some(pid), cpus)
}

fn pin(pid: Option<Pid>, cpus: &[usize]) -> Result<Pinned, String> {
    if cpus.is_empty() {
        return Ok(Pinned::default());
    }
    let allowed = sched_getaffinity(pid).map_err(|e| format!("reading the CPU affinity: {e}"))?;
    let (on, missing): (Vec<usize>, Vec<usize>) = cpus.iter().partition(|&&c| c < MAX_CPUS && allowed.is_set(c));
    if on.is_empty() {
        return Ok(Pinned { on, missing });
    }
    let mut set = CpuSet::new();
    on.iter().for_each(|&c| set.set(c));
    sched_setaffinity(pid, &set).map_err(|e| format!("setting the CPU affinity to {on:?}: {e}"))?;
    Ok(Pinned { on, missing })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The CPUs this thread may run on.
    fn allowed() -> Vec<usize> {
        let set = sched_getaffinity(None).expect("affinity");
        (0..MAX_CPUS).filter(|c| set.is_set(*c)).collect()
    }

    #[test]
    fn a_stage_is_pinned_to_the_cpus_that_are_here_and_told_of_the_others() {
        // A thread of its own: affinity is per thread, and the test harness's are shared.
        std::thread::spawn(|| {
            let first = allowed()[0];
            let pinned = pin_current_thread(&[first, MAX_CPUS - 1]).expect("pin");
            assert_eq!(pinned.on, vec![first]);
            assert_eq!(pinned.missing, vec![MAX_CPUS - 1]);
            assert_eq!(allowed(), vec![first]);
            assert!(pinned.warning().is_some_and(|w| w.contains(&format!("{}", MAX_CPUS - 1))), "{pinned:?}");
        })
        .join()
        .expect("pinning thread");
    }

    #[test]
    fn cpus_that_are_not_here_leave_the_stage_free() {
        std::thread::spawn(|| {
            let before = allowed();
            let pinned = pin_current_thread(&[MAX_CPUS - 1]).expect("pin");
            assert!(pinned.on.is_empty());
            assert_eq!(allowed(), before);
            assert!(pinned.warning().is_some_and(|w| w.contains("any CPU")));
            // And none asked for: nothing changes, nothing to say.
            assert_eq!(pin_current_thread(&[]).expect("pin"), Pinned::default());
            assert_eq!(allowed(), before);
        })
        .join()
        .expect("pinning thread");
    }
}
