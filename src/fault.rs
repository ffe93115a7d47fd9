//! Faults injected on purpose, for the tests of the checks that must catch
//! them: `PMSIM_INJECT_FAULT` names one. Not a setting: nothing a user
//! configures can produce these. Also a test's probe,
//! `PMSIM_REPORT_PEAK_MEMORY` ([`report_peak_memory`]).
//!
//! * `pixel`: `pmsim run` writes pixel 0 of the image twice, which the
//!   `pixels_written_once` invariant must catch (exit code 8).
//! * `nan-pixel`: `pmsim run` makes pixel 1 (x 1, y 0) of the image NaN,
//!   which the `image_finite` invariant must catch (exit code 8).
//! * `stalling-controller`: the controller stops reading its inputs while a
//!   send is blocked, which deadlocks the chip through the loop controller
//!   -> ray caster -> photon gatherer -> controller; the deadlock detector
//!   must catch it (exit code 5).

/// The fault named by `PMSIM_INJECT_FAULT`, if it is `name`.
pub fn injected(name: &str) -> bool {
    std::env::var("PMSIM_INJECT_FAULT").is_ok_and(|v| v == name)
}

/// With `PMSIM_REPORT_PEAK_MEMORY` set, print the process's peak resident
/// memory (`VmHWM` of `/proc/self/status`, in KiB) to stderr as
/// `pmsim: peak resident memory: N KiB`. The memory-estimate test reads
/// it: a parent's `wait4` or `RUSAGE_CHILDREN` reports the larger of the
/// child's peak and the parent's resident memory when it spawned the
/// child (Linux keeps the peak of the address space `exec` replaced), and
/// the test process is large.
pub fn report_peak_memory() {
    if std::env::var_os("PMSIM_REPORT_PEAK_MEMORY").is_none() {
        return;
    }
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    if let Some(kib) = status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
    {
        eprintln!("pmsim: peak resident memory: {kib} KiB");
    }
}
