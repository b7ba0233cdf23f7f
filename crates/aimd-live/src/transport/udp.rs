//! Frames as UDP datagrams: one socket per endpoint, readiness over all of them from one
//! `epoll` (mio), so a host of thousands of agents waits on all their sockets at once.

use super::{Batch, Peer, Transport};
use crate::frame::MAX_FRAME;
use mio::{Events, Interest, Poll, Token};
use std::io::{self, ErrorKind};
use std::net::SocketAddr;
use std::time::{Duration, Instant};

/// Socket buffers asked for (the kernel caps them at `net.core.rmem_max`): a control unit
/// receives every agent's report in one burst.
const BUFFER_BYTES: usize = 4 << 20;

/// UDP sockets, one per endpoint.
pub struct Udp {
    sockets: Vec<mio::net::UdpSocket>,
    addrs: Vec<SocketAddr>,
    poll: Poll,
    events: Events,
    /// Sockets with datagrams to read (an edge was seen, not yet drained).
    ready: Vec<usize>,
    is_ready: Vec<bool>,
}

impl std::fmt::Debug for Udp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Udp")
            .field("endpoints", &self.sockets.len())
            .finish_non_exhaustive()
    }
}

fn socket(addr: SocketAddr) -> io::Result<std::net::UdpSocket> {
    let domain = if addr.is_ipv4() {
        socket2::Domain::IPV4
    } else {
        socket2::Domain::IPV6
    };
    let s = socket2::Socket::new(domain, socket2::Type::DGRAM, Some(socket2::Protocol::UDP))?;
    // Larger buffers where the kernel allows them; the defaults where it does not.
    let _ = s.set_recv_buffer_size(BUFFER_BYTES);
    let _ = s.set_send_buffer_size(BUFFER_BYTES);
    s.set_nonblocking(true)?;
    s.bind(&addr.into())?;
    Ok(s.into())
}

impl Udp {
    /// `count` sockets bound to `addr` (port 0: each its own free port).
    pub fn bind(addr: SocketAddr, count: usize) -> io::Result<Self> {
        let poll = Poll::new()?;
        let mut sockets = Vec::with_capacity(count);
        let mut addrs = Vec::with_capacity(count);
        for i in 0..count {
            let s = socket(addr).map_err(|e| {
                let hint = if e.raw_os_error() == Some(24) {
                    " (too many open files: raise the limit with `ulimit -n`)"
                } else {
                    ""
                };
                io::Error::new(
                    e.kind(),
                    format!("cannot open UDP socket {} of {count} on {addr}: {e}{hint}", i + 1),
                )
            })?;
            addrs.push(s.local_addr()?);
            let mut s = mio::net::UdpSocket::from_std(s);
            poll.registry().register(&mut s, Token(i), Interest::READABLE)?;
            sockets.push(s);
        }
        Ok(Self {
            sockets,
            addrs,
            poll,
            events: Events::with_capacity(1024),
            // Every socket is read once first: datagrams may be there before any edge.
            ready: (0..count).collect(),
            is_ready: vec![true; count],
        })
    }

    /// The address endpoint `i` is bound to.
    pub fn local_addr(&self, i: usize) -> SocketAddr {
        self.addrs[i]
    }

    /// Sends one datagram, waiting (briefly) for room in a full send buffer.
    fn send_one(&mut self, i: usize, to: SocketAddr, bytes: &[u8]) -> io::Result<()> {
        let mut waited = 0;
        loop {
            match self.sockets[i].send_to(bytes, to) {
                Ok(_) => return Ok(()),
                Err(e) if e.kind() == ErrorKind::WouldBlock && waited < 100 => {
                    waited += 1;
                    std::thread::sleep(Duration::from_micros(50));
                }
                // The network may drop a datagram: a full buffer past the wait, an
                // unreachable peer. The protocol resends what matters.
                Err(e) if is_transient(&e) || e.kind() == ErrorKind::WouldBlock => return Ok(()),
                Err(e) => return Err(e),
            }
        }
    }

    /// Reads every datagram waiting on socket `i` into `into`.
    fn drain(&mut self, i: usize, into: &mut Batch) -> io::Result<()> {
        loop {
            let buf = into.reserve(MAX_FRAME + 1);
            match self.sockets[i].recv_from(buf) {
                Ok((len, from)) => into.commit(i as u32, Peer::Udp(from), MAX_FRAME + 1, len),
                Err(e) => {
                    into.unreserve(MAX_FRAME + 1);
                    if e.kind() == ErrorKind::WouldBlock {
                        return Ok(());
                    }
                    if !is_transient(&e) {
                        return Err(e);
                    }
                }
            }
        }
    }
}

/// Errors a datagram socket reports for an earlier datagram (an ICMP "port unreachable"):
/// not a failure of this socket.
fn is_transient(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        ErrorKind::ConnectionRefused
            | ErrorKind::ConnectionReset
            | ErrorKind::HostUnreachable
            | ErrorKind::NetworkUnreachable
    ) || e.raw_os_error() == Some(105) // ENOBUFS
}

impl Transport for Udp {
    fn endpoints(&self) -> usize {
        self.sockets.len()
    }

    fn describe(&self) -> String {
        self.addrs
            .first()
            .map_or("udp (no socket)".into(), |a| format!("udp {a}"))
    }

    fn send(&mut self, out: &Batch) -> io::Result<()> {
        for item in out.items() {
            let Peer::Udp(to) = item.peer else {
                return Err(io::Error::new(
                    ErrorKind::InvalidInput,
                    format!("a UDP socket cannot send to {}", item.peer),
                ));
            };
            self.send_one(item.endpoint as usize, to, out.bytes(item))?;
        }
        Ok(())
    }

    fn recv(&mut self, into: &mut Batch, deadline: Instant) -> io::Result<()> {
        loop {
            while let Some(i) = self.ready.pop() {
                self.is_ready[i] = false;
                self.drain(i, into)?;
            }
            if !into.is_empty() {
                return Ok(());
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(());
            }
            match self.poll.poll(&mut self.events, Some(deadline - now)) {
                Ok(()) => {}
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
            for ev in &self.events {
                let i = ev.token().0;
                if !self.is_ready[i] {
                    self.is_ready[i] = true;
                    self.ready.push(i);
                }
            }
        }
    }
}
