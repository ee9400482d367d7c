//! Real-time setup of the loop thread: `SCHED_FIFO` and locked memory.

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
