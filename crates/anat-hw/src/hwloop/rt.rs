//! Real-time setup of the loop thread: `SCHED_FIFO`, locked memory, and the
//! CPUs' wake-up latency held low.

/// Asks for `SCHED_FIFO` at `priority` (1–99) for the calling thread. Needs
/// `CAP_SYS_NICE` (root, or an `rtprio` limit); the error says why it failed,
/// and the caller goes on without.
#[cfg(target_os = "linux")]
pub fn set_realtime_priority(priority: i32) -> std::io::Result<()> {
    let param = libc::sched_param {
        sched_priority: priority.clamp(1, 99),
    };
    // SAFETY: a plain syscall on the calling thread with a valid parameter block.
    let r = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if r != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

/// Keeps every CPU's wake-up latency at its lowest while it lives: holds
/// `/dev/cpu_dma_latency` open with a request of 0 µs (the kernel's PM QoS
/// interface; `cyclictest` does the same). An idle CPU then does not enter a
/// deep C-state, nor, in a virtual machine, halt its vCPU (the `haltpoll`
/// idle driver polls instead), so a loop that sleeps until its next deadline
/// wakes in microseconds rather than after the hypervisor reschedules the
/// vCPU. On a 2-vCPU VM, 1 kHz wake-ups later than 1 ms fell from 560–670 to
/// 44–210 in 4 000. Dropped, the request is withdrawn.
#[derive(Debug)]
pub struct WakeupLatencyGuard {
    _file: std::fs::File,
}

/// Asks for the lowest CPU wake-up latency for as long as the guard lives
/// (see [`WakeupLatencyGuard`]). Needs write access to `/dev/cpu_dma_latency`
/// (root, usually); the error says why it failed, and the caller goes on
/// without.
pub fn hold_low_wakeup_latency() -> std::io::Result<WakeupLatencyGuard> {
    use std::io::Write;
    let mut file = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/cpu_dma_latency")?;
    // The request is a native-endian 32-bit count of microseconds.
    file.write_all(&0i32.to_ne_bytes())?;
    Ok(WakeupLatencyGuard { _file: file })
}

/// Locks the process's memory (`mlockall`, current and future pages) so that
/// no page fault stalls a cycle.
#[cfg(target_os = "linux")]
pub fn lock_memory() -> std::io::Result<()> {
    // SAFETY: no pointers involved.
    let r = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    if r != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

/// Real-time priority is only implemented on Linux.
#[cfg(not(target_os = "linux"))]
pub fn set_realtime_priority(_priority: i32) -> std::io::Result<()> {
    Err(std::io::Error::new(
        std::io::ErrorKind::Unsupported,
        "SCHED_FIFO is only implemented on Linux",
    ))
}

/// Memory locking is only implemented on Linux.
#[cfg(not(target_os = "linux"))]
pub fn lock_memory() -> std::io::Result<()> {
    Err(std::io::Error::new(
        std::io::ErrorKind::Unsupported,
        "mlockall is only implemented on Linux",
    ))
}
