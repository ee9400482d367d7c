//! Exchanges on the line: requests with retries, reading and matching
//! replies, the shared-bus polling, the read phase of a cycle.

use super::error::{BusError, RequestError, TransportFailure};
use super::report::StopReason;
use super::run::{HwLoop, Sent};
use super::MAX_NODES;
use crate::frame::{Address, Frame, MAX_WIRE};
use crate::message::{Message, MsgType, NackCode, State, Status};
use crate::transport::{LinkError, Transport};
use std::time::{Duration, Instant};

pub(super) enum Read {
    Frame(Frame),
    /// A dropped candidate of this many encoded bytes.
    Bad(u64),
    Timeout,
}

/// Encoded length (without the delimiter) of a State reply: a candidate of
/// this length that fails to decode is taken as a corrupted reply.
pub(super) const STATE_ENCODED: u64 = MsgType::State.wire_len() as u64 - 1;

/// A reply of the wrong type to `request`.
pub(super) fn unexpected(node: Address, request: MsgType, reply: &Message) -> RequestError {
    RequestError::WrongReply {
        node: node.get(),
        request,
        reply: reply.msg_type(),
    }
}

impl<'m, T: Transport, const N: usize> HwLoop<'m, T, N> {
    pub(super) fn next_seq(&mut self) -> u8 {
        self.seq = self.seq.wrapping_add(1);
        self.seq
    }

    /// The next seq of a cycle's request to node `k`: counted per node, so
    /// that its 256 values span at least 256 / 5 cycles (a SetDuty, 3 retry
    /// rounds and a re-ask a cycle) — longer than any reply worth matching.
    pub(super) fn node_seq(&mut self, k: usize) -> u8 {
        let Some(s) = self.node_seqs.get_mut(k) else {
            return self.next_seq();
        };
        *s = s.wrapping_add(1);
        *s
    }

    /// The seq of a cycle's SyncDuty: one value for every node, one past the
    /// largest node counter, taken by every node's counter (so each node's
    /// seqs still advance by at most 5 a cycle and span ≥ 51 cycles).
    pub(super) fn group_seq(&mut self) -> u8 {
        let base = self.node_seqs.first().copied().unwrap_or(self.seq);
        // The counter furthest ahead of node 1's (mod 256, all within a few steps).
        let ahead = self
            .node_seqs
            .iter()
            .map(|&s| s.wrapping_sub(base))
            .filter(|&d| d < 128)
            .max()
            .unwrap_or(0);
        let seq = base.wrapping_add(ahead).wrapping_add(1);
        self.node_seqs.iter_mut().for_each(|s| *s = seq);
        seq
    }

    pub(super) fn read(&mut self, timeout: Duration) -> Result<Read, BusError> {
        let before = *self.link.decoder().stats();
        match self.link.recv_any(timeout) {
            Ok(Some(Ok(f))) => Ok(Read::Frame(f)),
            Ok(Some(Err(_))) => {
                // Bytes since the last candidate: idle zeros, this one, its delimiter.
                let after = self.link.decoder().stats();
                let len = (after.bytes - before.bytes)
                    .saturating_sub(after.empty - before.empty)
                    .saturating_sub(1);
                Ok(Read::Bad(len))
            }
            Ok(None) => Ok(Read::Timeout),
            Err(LinkError::Transport(e)) => Err(BusError::Transport(TransportFailure::new(e))),
            Err(LinkError::Encode(e)) => Err(BusError::Encode(e)),
        }
    }

    pub(super) fn write(&mut self, bytes: &[u8]) -> Result<(), BusError> {
        self.link
            .transport_mut()
            .write_all(bytes)
            .map_err(|e| BusError::Transport(TransportFailure::new(e)))
    }

    pub(super) fn send_frames(&mut self, frames: &[Frame]) -> Result<(), BusError> {
        let mut buf = [0u8; 1 + MAX_NODES * 2 * MAX_WIRE];
        let mut n = 1;
        for f in frames {
            let out = buf.get_mut(n..).unwrap_or(&mut []);
            n += f.encode(out)?;
        }
        self.write(buf.get(..n).unwrap_or(&[]))
    }

    /// Shared line: sends `frame` to node `k` (making it outstanding with
    /// the frame's seq) and, with `wait`, collects until its reply is in or
    /// `until`.
    pub(super) fn exchange(
        &mut self,
        k: usize,
        frame: &Frame,
        wait: bool,
        until: Instant,
        cycle: u64,
    ) -> Result<Option<StopReason>, BusError> {
        if let Some(r) = self.settle(Some(k), cycle)? {
            return Ok(Some(r));
        }
        self.outstanding[k] = Some(frame.seq);
        self.recent[k].note(Sent {
            seq: frame.seq,
            at: self.link.now(),
            cycle,
        });
        self.send_frames(core::slice::from_ref(frame))?;
        self.pending = Some((k, frame.seq, self.link.now() + self.wall.exchange_timeout));
        if wait {
            return self.collect(until, cycle, Some(k));
        }
        Ok(None)
    }

    /// Shared line: before a request to node `next` (`None`: any node), waits
    /// until the reply to the last unanswered request is in or surely over
    /// (a node's own replies never overlap, so none for the same node). A
    /// reply that comes meanwhile is taken as the node's state.
    pub(super) fn settle(
        &mut self,
        next: Option<usize>,
        cycle: u64,
    ) -> Result<Option<StopReason>, BusError> {
        let Some((k, seq, quiet)) = self.pending else {
            return Ok(None);
        };
        if next == Some(k) {
            return Ok(None);
        }
        if self.link.now() < quiet {
            let was = self.outstanding[k];
            self.outstanding[k] = Some(seq);
            let r = self.collect(quiet, cycle, Some(k))?;
            if self.outstanding[k].is_some() {
                self.outstanding[k] = was;
            }
            if r.is_some() {
                return Ok(r);
            }
        }
        self.pending = None;
        Ok(None)
    }

    /// One request with its retries; returns the matching reply (`None`
    /// after every try timed out).
    pub(super) fn request(
        &mut self,
        node: Address,
        msg: Message,
    ) -> Result<Option<Message>, BusError> {
        for attempt in 0..=self.cfg.retries {
            if attempt > 0 {
                self.stats.retries += 1;
            }
            // The node's own counter: a late reply to a cycle's request
            // never carries this request's seq.
            let seq = match self.nodes.iter().position(|m| m.address == node) {
                Some(k) => self.node_seq(k),
                None => self.next_seq(),
            };
            self.send_frames(&[Frame::new(node, seq, msg)])?;
            let until = self.link.now() + self.wall.request_timeout;
            loop {
                let left = until.saturating_duration_since(self.link.now());
                match self.read(left)? {
                    Read::Frame(f) if f.address == node && f.seq == seq => {
                        return Ok(Some(f.message))
                    }
                    Read::Frame(_) => self.stats.unexpected += 1,
                    Read::Bad(_) => {}
                    Read::Timeout => break,
                }
                if left.is_zero() {
                    break;
                }
            }
        }
        Ok(None)
    }

    pub(super) fn expect_ack(&mut self, k: usize, msg: Message) -> Result<(), RequestError> {
        let node = self.nodes[k].address;
        let t = msg.msg_type();
        match self.request(node, msg)? {
            Some(Message::Ack { request }) if request == t => Ok(()),
            Some(Message::Nack(nack)) => Err(RequestError::Refused {
                node: node.get(),
                request: t,
                nack,
            }),
            Some(other) => Err(unexpected(node, t, &other)),
            None => Err(self.no_answer(node, t)),
        }
    }

    pub(super) fn no_answer(&self, node: Address, request: MsgType) -> RequestError {
        RequestError::NoAnswer {
            node: node.get(),
            request,
            tries: self.cfg.retries + 1,
            timeout_ms: u64::try_from(self.cfg.request_timeout.as_millis()).unwrap_or(u64::MAX),
        }
    }

    /// Reads replies until every outstanding one is in (with `only`: node
    /// `only`'s), or as many candidates as there were outstanding replies
    /// arrived (a bad candidate of a State reply's length is a corrupted
    /// reply: waiting longer for it is pointless), or `until` passes.
    pub(super) fn collect(
        &mut self,
        until: Instant,
        cycle: u64,
        only: Option<usize>,
    ) -> Result<Option<StopReason>, BusError> {
        let missing = |o: &[Option<u8>]| match only {
            Some(k) => usize::from(o.get(k).is_some_and(Option::is_some)),
            None => o.iter().filter(|o| o.is_some()).count(),
        };
        let expected = missing(&self.outstanding);
        let mut bad = 0;
        while missing(&self.outstanding) > 0 {
            let left_replies = missing(&self.outstanding);
            if bad > 0 && bad + (expected - left_replies) >= expected {
                break;
            }
            let left = until.saturating_duration_since(self.link.now());
            match self.read(left)? {
                Read::Frame(f) => {
                    // Any recent request of the node: a late reply is still a state.
                    let k = self.nodes.iter().position(|m| m.address == f.address);
                    let oldest = self.link.now().checked_sub(self.wall.max_state_age);
                    let matched = k.and_then(|k| Some((k, self.recent[k].find(f.seq, oldest)?)));
                    let Some((k, sent)) = matched else {
                        self.stats.unexpected += 1;
                        continue;
                    };
                    if self.outstanding[k] == Some(f.seq) {
                        self.outstanding[k] = None;
                    }
                    if self
                        .pending
                        .is_some_and(|(p, seq, _)| p == k && seq == f.seq)
                    {
                        self.pending = None;
                    }
                    match f.message {
                        Message::State(s) => self.take_state(k, s, sent),
                        Message::Nack(nack) if nack.code == NackCode::FaultLatched => {
                            return Ok(Some(StopReason::NodeFault {
                                node: f.address.get(),
                                status: Status(u16::from(nack.arg)),
                                cycle,
                            }))
                        }
                        Message::Nack(nack) => {
                            return Ok(Some(StopReason::NodeRefused {
                                node: f.address.get(),
                                nack,
                                cycle,
                            }))
                        }
                        _ => self.stats.unexpected += 1,
                    }
                }
                // A corrupted reply (not garbage of another length).
                Read::Bad(len) if len == STATE_ENCODED => bad += 1,
                Read::Bad(_) => {}
                Read::Timeout => break,
            }
            if left.is_zero() {
                break;
            }
        }
        Ok(None)
    }

    /// Keeps `s` as node `k`'s newest state unless a state of a later
    /// request is already in (replies can come late and out of order).
    fn take_state(&mut self, k: usize, s: State, sent: Sent) {
        let newer = |o: Option<Sent>| o.is_none_or(|o| sent.at > o.at);
        if newer(self.fresh[k].map(|f| f.1)) && newer(self.good[k]) {
            self.fresh[k] = Some((s, sent));
        } else {
            self.stats.unexpected += 1;
        }
    }

    /// Age of node `k`'s newest state (in use or received), from its request.
    pub(super) fn newest_age(&self, k: usize, now: Instant) -> Duration {
        let f = self.fresh[k].map(|f| f.1.at);
        let g = self.good[k].map(|g| g.at);
        f.max(g)
            .map_or(Duration::MAX, |at| now.saturating_duration_since(at))
    }

    /// Asks every node whose newest state is older than the bound once more
    /// (GetState, awaited up to [`HostConfig::retry_timeout`](super::HostConfig::retry_timeout)):
    /// after the host itself stalled, the replies in hand answer requests
    /// sent before the stall; a node that is there answers now.
    pub(super) fn repoll_stale(&mut self, cycle: u64) -> Result<Option<StopReason>, BusError> {
        let now = self.link.now();
        let mut frames = [Frame::new(Address::BROADCAST, 0, Message::Ping); MAX_NODES];
        let mut n = 0;
        for k in 0..self.nodes.len() {
            if self.newest_age(k, now) <= self.wall.max_state_age {
                continue;
            }
            let seq = self.node_seq(k);
            let f = Frame::new(self.nodes[k].address, seq, Message::GetState);
            self.stats.retries += 1;
            if self.cfg.shared_bus {
                let end = self.link.now() + self.wall.retry_timeout;
                if let Some(r) = self.exchange(k, &f, true, end, cycle)? {
                    return Ok(Some(r));
                }
                continue;
            }
            self.outstanding[k] = Some(seq);
            self.recent[k].note(Sent {
                seq,
                at: now,
                cycle,
            });
            frames[n] = f;
            n += 1;
        }
        if n == 0 {
            return Ok(None);
        }
        self.send_frames(frames.get(..n).unwrap_or(&[]))?;
        self.collect(self.link.now() + self.wall.retry_timeout, cycle, None)
    }

    /// The read phase of cycle `k` (module docs, step 1).
    pub(super) fn read_states(
        &mut self,
        deadline: Instant,
        cycle: u64,
    ) -> Result<Option<StopReason>, BusError> {
        let mut grace_end = deadline + self.wall.reply_grace;
        if let Some((k, seq, quiet)) = self.pending {
            // Shared line: the last request of the previous cycle went out
            // late in it; its reply is not overdue before `quiet`.
            if self.outstanding.get(k) == Some(&Some(seq)) {
                grace_end = grace_end.max(quiet);
            }
        }
        if let Some(r) = self.collect(grace_end, cycle, None)? {
            return Ok(Some(r));
        }
        let budget_end = grace_end + self.wall.retry_budget.saturating_sub(self.wall.reply_grace);
        let missing = self.outstanding.iter().filter(|o| o.is_some()).count() as u64;
        self.stats.timeouts += missing;
        // The group exchange on a shared line: a GetState now could overlap a
        // slot still running; the missing state comes late or is bridged.
        let rounds = if self.cfg.group && self.cfg.shared_bus {
            0
        } else {
            self.cfg.retries
        };
        // Rounds of GetState to every node still missing, in one write each.
        for _ in 0..rounds {
            let now = self.link.now();
            if now >= budget_end || self.outstanding.iter().all(Option::is_none) {
                break;
            }
            let until = (now + self.wall.retry_timeout).min(budget_end);
            if self.cfg.shared_bus {
                // One at a time, each reply awaited (module docs).
                for k in 0..self.nodes.len() {
                    if self.outstanding[k].is_none() {
                        continue;
                    }
                    let seq = self.node_seq(k);
                    let f = Frame::new(self.nodes[k].address, seq, Message::GetState);
                    self.stats.retries += 1;
                    let end = (self.link.now() + self.wall.retry_timeout).min(budget_end);
                    if let Some(r) = self.exchange(k, &f, true, end, cycle)? {
                        return Ok(Some(r));
                    }
                }
                continue;
            }
            let mut frames = [Frame::new(Address::BROADCAST, 0, Message::Ping); MAX_NODES];
            let mut n = 0;
            let at = self.link.now();
            for k in 0..self.nodes.len() {
                if self.outstanding[k].is_some() {
                    let seq = self.node_seq(k);
                    self.outstanding[k] = Some(seq);
                    self.recent[k].note(Sent { seq, at, cycle });
                    frames[n] = Frame::new(self.nodes[k].address, seq, Message::GetState);
                    n += 1;
                }
            }
            self.stats.retries += n as u64;
            self.send_frames(frames.get(..n).unwrap_or(&[]))?;
            if let Some(r) = self.collect(until, cycle, None)? {
                return Ok(Some(r));
            }
        }
        Ok(None)
    }
}
