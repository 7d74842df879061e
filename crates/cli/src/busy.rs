//! The warning for a busy machine: more than one libtorch thread (`--threads N` or
//! `OMP_NUM_THREADS`; the default is 1) on a machine where other CPU-bound work already
//! holds cores trains several times slower, because the threads spin on cores the other
//! work holds (BENCHMARKS.md, "Training under a competing load"). The count is not changed
//! from the load: it changes results in their last digits, and "same seed, same build, same
//! numbers" must not depend on what else runs. So `train`, `eval` and `demo` say it once,
//! when their work starts (after every argument check, so that a refusal stays one line),
//! and the user chooses.

use std::sync::Once;

/// Prints the warning of [`busy_machine_warning`] once per process, if the machine is
/// busy now.
pub fn warn_once() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let Ok(text) = std::fs::read_to_string("/proc/loadavg") else {
            return;
        };
        let Some(load) = text.split_whitespace().next().and_then(|v| v.parse().ok()) else {
            return;
        };
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let threads = usize::try_from(tch::get_num_threads()).unwrap_or(1);
        if let Some(w) = busy_machine_warning(load, cores, threads) {
            eprintln!("{w}");
        }
    });
}

/// The warning for a 1-minute load average `load` (of other processes: this one is just
/// starting its work), or `None` when `threads` fit in the idle cores (with half a core
/// to spare).
pub fn busy_machine_warning(load: f64, cores: usize, threads: usize) -> Option<String> {
    let idle = cores as f64 - load;
    (threads > 1 && threads as f64 > idle + 0.5).then(|| {
        format!(
            "warning: this machine is busy (load average {load:.2} on {cores} cores) and libtorch \
             uses {threads} threads; under a competing load they train several times slower \
             (BENCHMARKS.md). Pass --threads 1 (the default when OMP_NUM_THREADS is unset) or \
             as many as there are idle cores; the thread count changes results in their last \
             digits, so keep it when comparing runs"
        )
    })
}

#[cfg(test)]
mod tests {
    use super::busy_machine_warning;

    #[test]
    fn warns_only_when_the_threads_do_not_fit_in_the_idle_cores() {
        // Idle 2-core machine, 2 threads: fine.
        assert!(busy_machine_warning(0.2, 2, 2).is_none());
        // One CPU-bound process elsewhere (the case BENCHMARKS.md measures).
        let w = busy_machine_warning(1.1, 2, 2).unwrap();
        assert!(w.contains("--threads 1") && w.contains("load average 1.10 on 2 cores"));
        // One thread never spins on another's core.
        assert!(busy_machine_warning(5.0, 2, 1).is_none());
        // 16 cores, 4 busy, 16 threads: warn; 8 threads fit.
        assert!(busy_machine_warning(4.0, 16, 16).is_some());
        assert!(busy_machine_warning(4.0, 16, 8).is_none());
    }
}
