//! Byte transports: the [`Transport`] trait, a serial port, an in-memory
//! duplex link with fault injection, and a frame-level [`Link`] on top.

use crate::decoder::Decoder;
use crate::error::{EncodeError, FrameError};
use crate::frame::{Frame, MAX_WIRE};
use std::collections::VecDeque;
use std::fmt;
use std::io::{self, Read, Write};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// A byte pipe to a node (or to the host, seen from an emulated node).
///
/// The caller supplies the buffers; nothing here allocates per call.
pub trait Transport {
    /// Error type of the transport.
    type Error: std::error::Error + Send + Sync + 'static;

    /// Reads the bytes that are available into `buf`, waiting at most
    /// `timeout` for the first one. Returns the number of bytes read; `0`
    /// means the timeout passed without data.
    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, Self::Error>;

    /// Writes all of `bytes`.
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), Self::Error>;

    /// The time on the transport's clock: the wall clock, or a lockstep
    /// co-simulation's simulated time ([`crate::lockstep::Lockstep`]). The
    /// host loop takes every instant it paces, times out or ages states by
    /// from here, and [`Transport::read`]'s timeout is on this clock.
    fn now(&self) -> Instant {
        Instant::now()
    }

    /// Waits until `t` on the transport's clock.
    fn sleep_until(&mut self, t: Instant) {
        let now = Instant::now();
        if t > now {
            std::thread::sleep(t - now);
        }
    }
}

impl<T: Transport + ?Sized> Transport for &mut T {
    type Error = T::Error;

    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, Self::Error> {
        (**self).read(buf, timeout)
    }

    fn write_all(&mut self, bytes: &[u8]) -> Result<(), Self::Error> {
        (**self).write_all(bytes)
    }

    fn now(&self) -> Instant {
        (**self).now()
    }

    fn sleep_until(&mut self, t: Instant) {
        (**self).sleep_until(t)
    }
}

/// Errors of the std transports.
#[derive(Debug)]
#[non_exhaustive]
pub enum TransportError {
    /// Opening or configuring the serial port failed.
    Serial(serialport::Error),
    /// A read or write failed.
    Io(io::Error),
    /// The other end of an in-memory link was dropped.
    Disconnected,
    /// A lockstep simulator ([`crate::lockstep`]) made no progress for
    /// [`crate::lockstep::STALL_TIMEOUT`] of the wall clock.
    SimulatorStalled {
        /// The simulated time it had reached \[s\].
        simulated_s: f64,
    },
}

impl fmt::Display for TransportError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TransportError::Serial(e) => write!(f, "serial port: {e}"),
            TransportError::Io(e) => write!(f, "serial I/O: {e}"),
            TransportError::Disconnected => write!(f, "link disconnected"),
            TransportError::SimulatorStalled { simulated_s } => write!(
                f,
                "the lockstep simulator made no progress for {} s of the wall clock \
                 (simulated time {simulated_s:.6} s)",
                crate::lockstep::STALL_TIMEOUT.as_secs()
            ),
        }
    }
}

impl std::error::Error for TransportError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            TransportError::Serial(e) => Some(e),
            TransportError::Io(e) => Some(e),
            TransportError::Disconnected | TransportError::SimulatorStalled { .. } => None,
        }
    }
}

impl From<serialport::Error> for TransportError {
    fn from(e: serialport::Error) -> Self {
        TransportError::Serial(e)
    }
}

impl From<io::Error> for TransportError {
    fn from(e: io::Error) -> Self {
        TransportError::Io(e)
    }
}

/// The protocol's baud rate, 2 Mbaud in version 2 (exact on a 16 MHz
/// ATmega16 with U2X, UBRR = 0).
pub const BAUD: u32 = crate::protocol::line::BAUD;

/// How long [`SerialTransport::write_all`] may wait for room in the OS
/// buffer (the port has a single timeout, shared by reads and writes, so it
/// is set before every write whose timeout differs from the last read's).
pub const WRITE_TIMEOUT: Duration = Duration::from_millis(100);

/// A serial port (USB adapter, on-board UART, or a pseudo-terminal).
///
/// [`Transport::write_all`] hands the bytes to the OS and returns; it does
/// not wait until they are transmitted unless [`SerialTransport::set_drain`]
/// asks for it (`tcdrain`: on a pseudo-terminal that blocks until the other
/// end has *read* the bytes, which would stall an emulator whose host sleeps
/// between cycles).
pub struct SerialTransport {
    port: Box<dyn serialport::SerialPort>,
    /// The timeout currently set on the port.
    timeout: Duration,
    /// Wait for the bytes to leave after each write.
    drain: bool,
}

impl fmt::Debug for SerialTransport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("SerialTransport")
            .field("name", &self.port.name())
            .field("timeout", &self.timeout)
            .field("drain", &self.drain)
            .finish()
    }
}

impl SerialTransport {
    /// Opens `path` at `baud`, 8N1, no flow control, and asks for DTR to be
    /// left low (`dtr_on_open(false)`): an Arduino-style node resets on a DTR
    /// edge. Linux itself raises DTR briefly while opening a tty whatever the
    /// application asks; boards with the DTR auto-reset capacitor need it
    /// removed (or `stty -F <path> -hupcl` set once) to be immune.
    pub fn open(path: &str, baud: u32) -> Result<SerialTransport, TransportError> {
        let timeout = Duration::from_millis(10);
        let port = serialport::new(path, baud)
            .data_bits(serialport::DataBits::Eight)
            .parity(serialport::Parity::None)
            .stop_bits(serialport::StopBits::One)
            .flow_control(serialport::FlowControl::None)
            .dtr_on_open(false)
            .timeout(timeout)
            .open()?;
        Ok(SerialTransport {
            port,
            timeout,
            drain: false,
        })
    }

    /// Wraps an already opened port.
    pub fn from_port(port: Box<dyn serialport::SerialPort>) -> SerialTransport {
        let timeout = port.timeout();
        SerialTransport {
            port,
            timeout,
            drain: false,
        }
    }

    /// Whether [`Transport::write_all`] waits until the bytes are
    /// transmitted (`tcdrain`); off by default.
    pub fn set_drain(&mut self, drain: bool) {
        self.drain = drain;
    }

    /// The underlying port.
    pub fn port(&self) -> &dyn serialport::SerialPort {
        self.port.as_ref()
    }
}

impl Transport for SerialTransport {
    type Error = TransportError;

    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, TransportError> {
        if timeout != self.timeout {
            self.port.set_timeout(timeout)?;
            self.timeout = timeout;
        }
        match self.port.read(buf) {
            Ok(n) => Ok(n),
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::TimedOut | io::ErrorKind::WouldBlock
                ) =>
            {
                Ok(0)
            }
            Err(e) if e.kind() == io::ErrorKind::Interrupted => Ok(0),
            Err(e) => Err(e.into()),
        }
    }

    fn write_all(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        // A read may have left a tiny (even zero) timeout on the port.
        if self.timeout != WRITE_TIMEOUT {
            self.port.set_timeout(WRITE_TIMEOUT)?;
            self.timeout = WRITE_TIMEOUT;
        }
        self.port.write_all(bytes)?;
        if self.drain {
            self.port.flush()?;
        }
        Ok(())
    }
}

/// Faults a [`MemoryPort`] injects into the bytes it sends.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaultConfig {
    /// Probability that a byte is replaced by a different random byte.
    pub corrupt: f64,
    /// Probability that a byte is dropped.
    pub drop_byte: f64,
    /// Probability that a whole `write_all` is dropped.
    pub drop_write: f64,
    /// RNG seed (runs are reproducible).
    pub seed: u64,
}

impl FaultConfig {
    /// No faults.
    pub const NONE: FaultConfig = FaultConfig {
        corrupt: 0.0,
        drop_byte: 0.0,
        drop_write: 0.0,
        seed: 0,
    };
}

/// Counters of injected faults.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FaultStats {
    /// Bytes handed to `write_all`.
    pub bytes: u64,
    /// Bytes replaced.
    pub corrupted: u64,
    /// Bytes dropped (single bytes and whole writes).
    pub dropped: u64,
    /// Whole writes dropped.
    pub writes_dropped: u64,
}

/// SplitMix64: a small, seeded, reproducible generator for fault injection.
#[derive(Debug, Clone)]
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    fn chance(&mut self, p: f64) -> bool {
        p > 0.0 && self.unit() < p
    }
}

#[derive(Debug, Default)]
struct Pipe {
    bytes: VecDeque<u8>,
    closed: bool,
}

#[derive(Debug, Default)]
struct Channel {
    pipe: Mutex<Pipe>,
    ready: Condvar,
}

impl Channel {
    fn lock(&self) -> MutexGuard<'_, Pipe> {
        // A poisoned lock only means another thread panicked while holding
        // it; the byte queue is still consistent.
        self.pipe.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// One end of an in-memory full-duplex link (see [`memory_link`]); it can
/// be moved to another thread. Dropping it disconnects the link.
#[derive(Debug)]
pub struct MemoryPort {
    tx: Arc<Channel>,
    rx: Arc<Channel>,
    faults: FaultConfig,
    rng: SplitMix64,
    fault_stats: FaultStats,
}

/// A connected pair of [`MemoryPort`]s: what one writes, the other reads.
///
/// ```
/// use anat_hw::transport::{memory_link, Transport};
/// use std::time::Duration;
/// let (mut host, mut node) = memory_link();
/// host.write_all(b"\x01\x02")?;
/// let mut buf = [0u8; 8];
/// assert_eq!(node.read(&mut buf, Duration::from_millis(10))?, 2);
/// assert_eq!(node.read(&mut buf, Duration::from_millis(1))?, 0); // timeout
/// # Ok::<(), anat_hw::transport::TransportError>(())
/// ```
pub fn memory_link() -> (MemoryPort, MemoryPort) {
    let a = Arc::new(Channel::default());
    let b = Arc::new(Channel::default());
    let port = |tx: &Arc<Channel>, rx: &Arc<Channel>| MemoryPort {
        tx: Arc::clone(tx),
        rx: Arc::clone(rx),
        faults: FaultConfig::NONE,
        rng: SplitMix64(0),
        fault_stats: FaultStats::default(),
    };
    (port(&a, &b), port(&b, &a))
}

impl MemoryPort {
    /// Sets the faults injected into the bytes this end sends.
    pub fn set_faults(&mut self, faults: FaultConfig) {
        self.faults = faults;
        self.rng = SplitMix64(faults.seed);
    }

    /// Counters of the faults injected so far.
    pub const fn fault_stats(&self) -> &FaultStats {
        &self.fault_stats
    }

    /// Bytes waiting to be read at this end.
    pub fn available(&self) -> usize {
        self.rx.lock().bytes.len()
    }
}

impl Drop for MemoryPort {
    fn drop(&mut self) {
        for ch in [&self.tx, &self.rx] {
            ch.lock().closed = true;
            ch.ready.notify_all();
        }
    }
}

impl Transport for MemoryPort {
    type Error = TransportError;

    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, TransportError> {
        let deadline = Instant::now().checked_add(timeout);
        let mut pipe = self.rx.lock();
        loop {
            if !pipe.bytes.is_empty() || buf.is_empty() {
                let n = buf.len().min(pipe.bytes.len());
                for (slot, b) in buf.iter_mut().zip(pipe.bytes.drain(..n)) {
                    *slot = b;
                }
                return Ok(n);
            }
            if pipe.closed {
                return Err(TransportError::Disconnected);
            }
            let now = Instant::now();
            let left = match deadline {
                Some(d) if d > now => d - now,
                Some(_) => return Ok(0),
                None => Duration::from_secs(3600),
            };
            pipe = self
                .rx
                .ready
                .wait_timeout(pipe, left)
                .map(|(g, _)| g)
                .unwrap_or_else(|p| p.into_inner().0);
        }
    }

    fn write_all(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        let f = self.faults;
        let s = &mut self.fault_stats;
        s.bytes = s.bytes.saturating_add(bytes.len() as u64);
        if self.rng.chance(f.drop_write) {
            s.writes_dropped += 1;
            s.dropped = s.dropped.saturating_add(bytes.len() as u64);
            return Ok(());
        }
        let mut pipe = self.tx.lock();
        if pipe.closed {
            return Err(TransportError::Disconnected);
        }
        for &b in bytes {
            if self.rng.chance(f.drop_byte) {
                s.dropped += 1;
                continue;
            }
            let out = if self.rng.chance(f.corrupt) {
                s.corrupted += 1;
                // XOR with a non-zero value: the byte always changes.
                b ^ ((self.rng.next_u64() % 255) as u8 + 1)
            } else {
                b
            };
            pipe.bytes.push_back(out);
        }
        drop(pipe);
        self.tx.ready.notify_all();
        Ok(())
    }
}

/// Errors of a [`Link`].
#[derive(Debug)]
#[non_exhaustive]
pub enum LinkError<E> {
    /// The frame could not be encoded.
    Encode(EncodeError),
    /// The transport failed.
    Transport(E),
}

impl<E: fmt::Display> fmt::Display for LinkError<E> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LinkError::Encode(e) => write!(f, "encode: {e}"),
            LinkError::Transport(e) => write!(f, "transport: {e}"),
        }
    }
}

impl<E: fmt::Debug + fmt::Display> std::error::Error for LinkError<E> {}

/// Frames over a [`Transport`]: encodes into a stack buffer, and receives
/// through a [`Decoder`] (bad frames are counted in its stats and skipped).
#[derive(Debug)]
pub struct Link<T> {
    transport: T,
    decoder: Decoder,
    rx: [u8; 64],
    rx_len: usize,
    rx_pos: usize,
}

impl<T: Transport> Link<T> {
    /// A link over `transport`.
    pub fn new(transport: T) -> Link<T> {
        Link {
            transport,
            decoder: Decoder::new(),
            rx: [0; 64],
            rx_len: 0,
            rx_pos: 0,
        }
    }

    /// The transport.
    pub fn transport_mut(&mut self) -> &mut T {
        &mut self.transport
    }

    /// The time on the transport's clock ([`Transport::now`]).
    pub fn now(&self) -> Instant {
        self.transport.now()
    }

    /// Waits until `t` on the transport's clock ([`Transport::sleep_until`]).
    pub fn sleep_until(&mut self, t: Instant) {
        self.transport.sleep_until(t)
    }

    /// The decoder (for its error counters).
    pub fn decoder(&self) -> &Decoder {
        &self.decoder
    }

    /// Encodes and sends one frame.
    pub fn send(&mut self, frame: &Frame) -> Result<(), LinkError<T::Error>> {
        let mut buf = [0u8; MAX_WIRE];
        let n = frame.encode(&mut buf).map_err(LinkError::Encode)?;
        self.transport
            .write_all(buf.get(..n).unwrap_or(&[]))
            .map_err(LinkError::Transport)
    }

    /// Receives the next good frame, waiting at most `timeout` in total;
    /// `Ok(None)` on timeout. Frames that fail decoding are dropped (and
    /// counted by the decoder); [`Link::recv_any`] returns them too.
    pub fn recv(&mut self, timeout: Duration) -> Result<Option<Frame>, LinkError<T::Error>> {
        let deadline = self.transport.now().checked_add(timeout);
        loop {
            let left = match deadline {
                Some(d) => d.saturating_duration_since(self.transport.now()),
                None => timeout,
            };
            match self.recv_any(left)? {
                Some(Ok(f)) => return Ok(Some(f)),
                Some(Err(_)) => continue,
                None => return Ok(None),
            }
        }
    }

    /// Receives the next frame candidate, good or bad, waiting at most
    /// `timeout`; `Ok(None)` on timeout.
    pub fn recv_any(
        &mut self,
        timeout: Duration,
    ) -> Result<Option<Result<Frame, FrameError>>, LinkError<T::Error>> {
        let deadline = self.transport.now().checked_add(timeout);
        loop {
            while self.rx_pos < self.rx_len {
                let b = self.rx.get(self.rx_pos).copied().unwrap_or(0);
                self.rx_pos += 1;
                if let Some(r) = self.decoder.push_byte(b) {
                    return Ok(Some(r));
                }
            }
            let left = match deadline {
                Some(d) => d.saturating_duration_since(self.transport.now()),
                None => timeout,
            };
            let n = self
                .transport
                .read(&mut self.rx, left)
                .map_err(LinkError::Transport)?;
            self.rx_len = n.min(self.rx.len());
            self.rx_pos = 0;
            if n == 0 && left.is_zero() {
                return Ok(None);
            }
            if n == 0 && deadline.is_some_and(|d| self.transport.now() >= d) {
                return Ok(None);
            }
        }
    }
}
