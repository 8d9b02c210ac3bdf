//! The host's clocks, for the timing files (never a deterministic trace).

/// The host's monotonic clock (`CLOCK_MONOTONIC`), µs: one clock for every
/// process of the host, so that the timing files of target-sim and the
/// agents can be laid side by side (`colro bench step`'s hops). Not part of
/// any deterministic trace.
pub fn host_clock_us() -> u64 {
    clock_us(libc::CLOCK_MONOTONIC, "CLOCK_MONOTONIC")
}

/// This process's CPU time so far (user + system, all threads), µs: the
/// timing files' `cpu_us`. Not part of any deterministic trace.
pub fn process_cpu_us() -> u64 {
    clock_us(libc::CLOCK_PROCESS_CPUTIME_ID, "CLOCK_PROCESS_CPUTIME_ID")
}

fn clock_us(clock: libc::clockid_t, name: &str) -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec through a valid pointer;
    // both clocks exist on every Linux.
    let rc = unsafe { libc::clock_gettime(clock, &mut ts) };
    assert_eq!(rc, 0, "clock_gettime({name})");
    ts.tv_sec as u64 * 1_000_000 + ts.tv_nsec as u64 / 1_000
}
