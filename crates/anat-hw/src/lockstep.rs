//! Lockstep co-simulation: the host's clock is a simulator's.
//!
//! A simulator that runs the nodes' firmware instruction by instruction
//! (`firmware/build/anat_sim --lockstep FILE`) cannot keep pace with the wall
//! clock on every machine: on a loaded or virtualised one it falls behind by
//! tens of milliseconds, and a host paced by the wall clock then sees its
//! replies late, lost or colliding for reasons that are the machine's, not
//! the firmware's. In lockstep the two share one clock instead, the
//! simulator's, through a 64-byte file both map:
//!
//! | word | written by | meaning |
//! |---|---|---|
//! | 0 | simulator | magic `ANATLS01` (written last, once the rest is set) |
//! | 1 | simulator | simulated time reached \[ns\] |
//! | 2 | host | hold: the simulator may start a step only before this time \[ns\] |
//! | 3 | host | bytes the host has written to the port |
//! | 4 | host | acknowledged: the simulator pauses once it has sent more bytes than this |
//! | 5 | simulator | bytes the simulator has written to the port |
//! | 6 | simulator | bytes the simulator has read from the port |
//! | 7 | host | 1 while a host is attached, 2 once it has let go |
//!
//! The simulator runs a step (25 µs) only when it has read every byte the
//! host wrote, the host has acknowledged every byte it sent, and the step
//! starts before the hold. The host, waiting (a read with a timeout, or
//! [`Transport::sleep_until`]), sets the hold to the end of its wait; it
//! acknowledges the simulator's bytes only once it has read them all. So the
//! host sees each reply at the simulated time it was sent (to within a
//! step), and its own computing takes no simulated time: what the run shows
//! is the firmware's, the bus's and the law's, cycle-exact, whatever the
//! machine does. That the host also holds its rate in real time is shown
//! against `anat mcu-sim`.

use crate::transport::{Transport, TransportError};
use std::fs::OpenOptions;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// The magic word of a lockstep clock file, `ANATLS01` in ASCII.
pub const MAGIC: u64 = u64::from_le_bytes(*b"ANATLS01");

/// How long the host waits, on the wall clock, for a simulator that makes no
/// progress before it reports [`TransportError::SimulatorStalled`].
pub const STALL_TIMEOUT: Duration = Duration::from_secs(10);

const WORDS: usize = 8;
const SIM_NS: usize = 1;
const HOLD_NS: usize = 2;
const HOST_TX: usize = 3;
const HOST_ACK: usize = 4;
const SIM_TX: usize = 5;
const HOST_STATE: usize = 7;

/// The mapped clock file.
struct Shared {
    words: *mut AtomicU64,
}

// SAFETY: the mapping is only reached through atomics.
unsafe impl Send for Shared {}

impl Shared {
    fn open(path: &Path) -> std::io::Result<Shared> {
        let file = OpenOptions::new().read(true).write(true).open(path)?;
        let len = file.metadata()?.len();
        let size = WORDS * 8;
        if len < size as u64 {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!(
                    "{}: {len} bytes, a lockstep clock file has {size}",
                    path.display()
                ),
            ));
        }
        use std::os::fd::AsRawFd;
        // SAFETY: a shared read-write mapping of `size` bytes of an open file
        // at least that long; the pointer is checked below.
        let p = unsafe {
            libc::mmap(
                core::ptr::null_mut(),
                size,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_SHARED,
                file.as_raw_fd(),
                0,
            )
        };
        if p == libc::MAP_FAILED {
            return Err(std::io::Error::last_os_error());
        }
        let s = Shared {
            words: p.cast::<AtomicU64>(),
        };
        if s.get(0) != MAGIC {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!(
                    "{}: not a lockstep clock file (magic {:#018x}, expected {MAGIC:#018x}); \
                     start `anat_sim --lockstep {}` first",
                    path.display(),
                    s.get(0),
                    path.display()
                ),
            ));
        }
        Ok(s)
    }

    fn word(&self, i: usize) -> &AtomicU64 {
        debug_assert!(i < WORDS);
        // SAFETY: `i < WORDS` words of a live, aligned (page) mapping.
        unsafe { &*self.words.add(i) }
    }

    fn get(&self, i: usize) -> u64 {
        self.word(i).load(Ordering::Acquire)
    }

    fn set(&self, i: usize, v: u64) {
        self.word(i).store(v, Ordering::Release)
    }
}

impl Drop for Shared {
    fn drop(&mut self) {
        // SAFETY: the mapping made in `open`, unmapped once.
        unsafe {
            libc::munmap(self.words.cast(), WORDS * 8);
        }
    }
}

/// A transport on a simulator's clock (module docs), or, made by
/// [`Lockstep::wall`], on the wall clock with every call passed through.
pub struct Lockstep<T> {
    inner: T,
    clock: Option<Shared>,
    /// The wall-clock instant that stands for simulated time 0.
    base: Instant,
    /// Bytes read from and written to the port.
    read: u64,
    written: u64,
}

impl<T> Lockstep<T> {
    /// `inner` on the wall clock: every call passed through.
    pub fn wall(inner: T) -> Lockstep<T> {
        Lockstep {
            inner,
            clock: None,
            base: Instant::now(),
            read: 0,
            written: 0,
        }
    }

    /// `inner` on the clock of the simulator that made `path` (`anat_sim
    /// --lockstep PATH`). Fails when the file is missing, short, or not a
    /// lockstep clock file.
    pub fn open(inner: T, path: &Path) -> std::io::Result<Lockstep<T>> {
        let clock = Shared::open(path)?;
        // Counted from the simulator's present counts: a fresh simulator's
        // are 0; the pty carries nothing before the host opens it.
        clock.set(HOST_ACK, clock.get(SIM_TX));
        clock.set(HOST_STATE, 1);
        Ok(Lockstep {
            read: clock.get(SIM_TX),
            written: clock.get(HOST_TX),
            inner,
            clock: Some(clock),
            base: Instant::now(),
        })
    }

    /// Whether the clock is a simulator's.
    pub fn is_lockstep(&self) -> bool {
        self.clock.is_some()
    }

    /// The transport inside.
    pub fn inner_mut(&mut self) -> &mut T {
        &mut self.inner
    }

    fn ns_of(&self, t: Instant) -> u64 {
        u64::try_from(t.saturating_duration_since(self.base).as_nanos()).unwrap_or(u64::MAX)
    }
}

/// Spins, then yields, until `done` or [`STALL_TIMEOUT`] of the wall clock
/// without `progress` changing; `false` on the timeout.
fn wait(mut done: impl FnMut() -> bool, progress: impl Fn() -> (u64, u64)) -> bool {
    let mut seen = progress();
    let mut since = Instant::now();
    let mut spins = 0u32;
    loop {
        if done() {
            return true;
        }
        if spins < 2000 {
            spins += 1;
            core::hint::spin_loop();
            continue;
        }
        std::thread::yield_now();
        let p = progress();
        if p != seen {
            seen = p;
            since = Instant::now();
        } else if since.elapsed() > STALL_TIMEOUT {
            return false;
        }
    }
}

impl<T: Transport<Error = TransportError>> Transport for Lockstep<T> {
    type Error = TransportError;

    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, TransportError> {
        let Some(clock) = &self.clock else {
            return self.inner.read(buf, timeout);
        };
        let until = self
            .ns_of(self.now())
            .saturating_add(u64::try_from(timeout.as_nanos()).unwrap_or(u64::MAX));
        let wall_start = Instant::now();
        loop {
            // Time first: the simulator publishes its bytes before its time,
            // so bytes sent by the time seen are seen too.
            let now = clock.get(SIM_NS);
            if self.read < clock.get(SIM_TX) {
                // Sent, not yet through the pty: read it before time moves on.
                let n = self.inner.read(buf, Duration::from_millis(50))?;
                if n > 0 {
                    self.read += n as u64;
                    return Ok(n);
                }
                if wall_start.elapsed() > STALL_TIMEOUT {
                    return Err(TransportError::SimulatorStalled {
                        simulated_s: clock.get(SIM_NS) as f64 * 1e-9,
                    });
                }
                continue;
            }
            if now >= until {
                return Ok(0);
            }
            // Hold first, then the acknowledgement: a simulator that sees the
            // new acknowledgement sees the new hold.
            clock.set(HOLD_NS, until);
            clock.set(HOST_ACK, self.read);
            let read = self.read;
            let ok = wait(
                || clock.get(SIM_NS) >= until || clock.get(SIM_TX) > read,
                || (clock.get(SIM_NS), clock.get(SIM_TX)),
            );
            if !ok {
                return Err(TransportError::SimulatorStalled {
                    simulated_s: clock.get(SIM_NS) as f64 * 1e-9,
                });
            }
        }
    }

    fn write_all(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        self.inner.write_all(bytes)?;
        if let Some(clock) = &self.clock {
            self.written += bytes.len() as u64;
            clock.set(HOST_TX, self.written);
        }
        Ok(())
    }

    fn now(&self) -> Instant {
        match &self.clock {
            Some(clock) => self.base + Duration::from_nanos(clock.get(SIM_NS)),
            None => Instant::now(),
        }
    }

    fn sleep_until(&mut self, t: Instant) {
        let Some(clock) = &self.clock else {
            return self.inner.sleep_until(t);
        };
        let until = self.ns_of(t);
        if clock.get(SIM_NS) >= until {
            return;
        }
        // Not reading while asleep: the simulator's bytes wait in the port,
        // as on a line; it must not pause on them.
        clock.set(HOLD_NS, until);
        clock.set(HOST_ACK, u64::MAX);
        // A stalled simulator shows at the next read.
        let _ = wait(
            || clock.get(SIM_NS) >= until,
            || (clock.get(SIM_NS), clock.get(SIM_TX)),
        );
        clock.set(HOST_ACK, self.read);
    }
}

impl<T> Drop for Lockstep<T> {
    fn drop(&mut self) {
        if let Some(clock) = &self.clock {
            // Let go: the simulator runs on unpaced until it is stopped.
            clock.set(HOLD_NS, u64::MAX);
            clock.set(HOST_ACK, u64::MAX);
            clock.set(HOST_STATE, 2);
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use crate::transport::{memory_link, MemoryPort};

    const STEP_NS: u64 = 25_000;

    fn clock_file(tag: &str) -> std::path::PathBuf {
        let p = std::env::temp_dir().join(format!("anat-lockstep-{}-{tag}", std::process::id()));
        let mut bytes = vec![0u8; WORDS * 8];
        bytes[..8].copy_from_slice(&MAGIC.to_le_bytes());
        std::fs::write(&p, bytes).unwrap();
        p
    }

    /// A simulator that keeps the file's rules in 25 µs steps and, at the
    /// end of the step that reaches `send_at_ns`, sends one byte, then
    /// answers every byte the host writes with its value + 1, one step later.
    /// Returns, per byte it got, the simulated time it got it at.
    fn fake_simulator(path: std::path::PathBuf, mut port: MemoryPort, send_at_ns: u64) -> Vec<u64> {
        let c = Shared::open(&path).unwrap();
        let (mut t, mut got, mut sent) = (0u64, 0u64, 0u64);
        let mut received = Vec::new();
        let mut pending: Option<u8> = None;
        let mut buf = [0u8; 16];
        loop {
            if c.get(HOST_STATE) == 2 {
                return received;
            }
            let n = port.read(&mut buf, Duration::ZERO).unwrap_or(0);
            for &b in &buf[..n] {
                received.push(t);
                pending = Some(b.wrapping_add(1));
            }
            got += n as u64;
            let ack = c.get(HOST_ACK);
            let hold = c.get(HOLD_NS);
            if got < c.get(HOST_TX) || ack < sent || t >= hold {
                std::thread::yield_now();
                continue;
            }
            t += STEP_NS;
            let mut out = Vec::new();
            if t == send_at_ns {
                out.push(0x55);
            }
            if let Some(b) = pending.take() {
                out.push(b);
            }
            if !out.is_empty() {
                port.write_all(&out).unwrap();
                sent += out.len() as u64;
            }
            c.set(SIM_TX, sent);
            c.set(SIM_NS, t);
        }
    }

    #[test]
    fn host_time_is_the_simulators_and_replies_come_at_their_simulated_time() {
        let path = clock_file("replies");
        let (host_end, sim_end) = memory_link();
        let p = path.clone();
        let sim = std::thread::spawn(move || fake_simulator(p, sim_end, 1_000_000));
        let mut host = Lockstep::open(host_end, &path).unwrap();
        assert!(host.is_lockstep());
        let t0 = host.now();
        // Nothing moves while the host does not wait: the wall clock runs on.
        std::thread::sleep(Duration::from_millis(20));
        assert_eq!(host.now(), t0, "simulated time stood still");
        // A read that times out returns once the simulator reached its end,
        // not earlier: 400 µs of simulated time, whatever the wall clock.
        let mut b = [0u8; 8];
        assert_eq!(host.read(&mut b, Duration::from_micros(400)).unwrap(), 0);
        let at = host.now().duration_since(t0);
        assert!(
            at >= Duration::from_micros(400) && at < Duration::from_micros(425),
            "timed out at {at:?}"
        );
        // The simulator's byte, sent at the end of the step reaching 1 ms,
        // is seen at 1 ms, with a 5 ms timeout.
        assert_eq!(host.read(&mut b, Duration::from_millis(5)).unwrap(), 1);
        assert_eq!(b[0], 0x55);
        assert_eq!(host.now().duration_since(t0), Duration::from_millis(1));
        // A byte written now reaches the simulator before it steps on, and
        // the answer comes one step later.
        host.write_all(&[7]).unwrap();
        assert_eq!(host.read(&mut b, Duration::from_millis(5)).unwrap(), 1);
        assert_eq!(b[0], 8);
        assert_eq!(host.now().duration_since(t0), Duration::from_micros(1_025));
        // Sleeping lets time run to the instant asked for (to within a step).
        let wake = host.now() + Duration::from_micros(2_000);
        host.sleep_until(wake);
        let late = host.now().duration_since(wake);
        assert!(late < Duration::from_nanos(STEP_NS), "woke {late:?} late");
        drop(host);
        let received = sim.join().unwrap();
        assert_eq!(received, vec![1_000_000], "the host's byte got at 1 ms");
        let _ = std::fs::remove_file(path);
    }

    #[test]
    fn a_file_that_is_not_a_clock_is_refused_with_its_name() {
        let path = std::env::temp_dir().join(format!("anat-lockstep-{}-bad", std::process::id()));
        std::fs::write(&path, [0u8; WORDS * 8]).unwrap();
        let (host_end, _sim_end) = memory_link();
        let e = Lockstep::open(host_end, &path).err().expect("refused");
        let msg = e.to_string();
        assert!(msg.contains("not a lockstep clock file"), "{msg}");
        assert!(msg.contains(&path.display().to_string()), "{msg}");
        std::fs::write(&path, [0u8; 8]).unwrap();
        let (host_end, _sim_end) = memory_link();
        let e = Lockstep::open(host_end, &path).err().expect("refused");
        assert!(e.to_string().contains("8 bytes"), "{e}");
        let _ = std::fs::remove_file(path);
    }

    #[test]
    fn on_the_wall_clock_every_call_passes_through() {
        let (host_end, mut sim_end) = memory_link();
        let mut host = Lockstep::wall(host_end);
        assert!(!host.is_lockstep());
        let before = Instant::now();
        assert!(host.now() >= before);
        host.write_all(&[1, 2]).unwrap();
        let mut b = [0u8; 4];
        assert_eq!(sim_end.read(&mut b, Duration::from_millis(100)).unwrap(), 2);
        let t = Instant::now();
        assert_eq!(host.read(&mut b, Duration::from_millis(5)).unwrap(), 0);
        assert!(t.elapsed() >= Duration::from_millis(5));
    }
}
