//! How frames travel: one small trait, one file per way (UDP datagrams; MQTT messages
//! through a broker, with the `mqtt` feature), and a shim that loses frames on purpose for
//! the tests.
//!
//! A transport has `endpoints()` local endpoints (the control unit: one socket or broker
//! connection; a host of agents: one per agent, as separate devices would have) and moves
//! whole frames in [`Batch`]es, so a step costs one call however many agents it concerns.

mod lossy;
#[cfg(feature = "mqtt")]
pub mod mqtt;
mod udp;

pub use lossy::Lossy;
#[cfg(feature = "mqtt")]
pub use mqtt::Mqtt;
pub use udp::Udp;

use std::io;
use std::net::SocketAddr;
use std::ops::Range;
use std::time::Instant;

/// The other side of an endpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Peer {
    /// A UDP address.
    Udp(SocketAddr),
    /// Agent `id` through a broker: its own topic (a frame that arrived on it, or one sent
    /// to that agent alone). A frame on agent `id`'s topic must name agent `id`.
    Agent(u32),
    /// The control unit through a broker.
    Control,
    /// Every agent at once through a broker's broadcast topic (see
    /// [`Transport::broadcasts`]).
    Everyone,
}

impl From<SocketAddr> for Peer {
    fn from(a: SocketAddr) -> Self {
        Peer::Udp(a)
    }
}

impl std::fmt::Display for Peer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Peer::Udp(a) => write!(f, "{a}"),
            Peer::Agent(id) => write!(f, "agent {id}'s topic"),
            Peer::Control => f.write_str("the control unit's topic"),
            Peer::Everyone => f.write_str("every agent"),
        }
    }
}

/// One frame of a batch: which local endpoint, which peer, where its bytes are.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Item {
    /// The local endpoint it leaves from or arrived at.
    pub endpoint: u32,
    /// Where it goes or came from.
    pub peer: Peer,
    /// Its bytes in the batch's buffer.
    pub bytes: Range<usize>,
}

/// Frames to send or just received, their bytes in one buffer (several items may share the
/// same bytes: one bits frame to every agent).
#[derive(Debug, Default)]
pub struct Batch {
    buf: Vec<u8>,
    items: Vec<Item>,
}

impl Batch {
    /// An empty batch.
    pub fn new() -> Self {
        Self::default()
    }

    /// Empties the batch, keeping its memory.
    pub fn clear(&mut self) {
        self.buf.clear();
        self.items.clear();
    }

    /// Adds a frame; returns where its bytes are, for [`push_again`](Self::push_again).
    pub fn push(&mut self, endpoint: u32, peer: Peer, bytes: &[u8]) -> Range<usize> {
        let at = self.buf.len()..self.buf.len() + bytes.len();
        self.buf.extend_from_slice(bytes);
        self.items.push(Item {
            endpoint,
            peer,
            bytes: at.clone(),
        });
        at
    }

    /// Adds a frame whose bytes are already in the batch.
    pub fn push_again(&mut self, endpoint: u32, peer: Peer, bytes: Range<usize>) {
        self.items.push(Item { endpoint, peer, bytes });
    }

    /// Room for `len` bytes of a frame that will arrive at `endpoint` from `peer` (a
    /// transport's receive path): write them into the returned slice, then
    /// [`commit`](Self::commit) how many came.
    pub fn reserve(&mut self, len: usize) -> &mut [u8] {
        let at = self.buf.len();
        self.buf.resize(at + len, 0);
        &mut self.buf[at..]
    }

    /// Keeps `len` bytes of the last [`reserve`](Self::reserve) as a frame.
    pub fn commit(&mut self, endpoint: u32, peer: Peer, reserved: usize, len: usize) {
        let at = self.buf.len() - reserved;
        self.buf.truncate(at + len);
        self.items.push(Item {
            endpoint,
            peer,
            bytes: at..at + len,
        });
    }

    /// Gives back the last [`reserve`](Self::reserve) unused (nothing arrived).
    pub fn unreserve(&mut self, reserved: usize) {
        let at = self.buf.len() - reserved;
        self.buf.truncate(at);
    }

    /// The frames, in order.
    pub fn items(&self) -> &[Item] {
        &self.items
    }

    /// The bytes of one item.
    pub fn bytes(&self, item: &Item) -> &[u8] {
        &self.buf[item.bytes.clone()]
    }

    /// Whether the batch holds no frame.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// Keeps only the items `keep` says yes to.
    pub fn retain(&mut self, keep: impl FnMut(&Item) -> bool) {
        self.items.retain(keep);
    }
}

/// A way of moving frames between the control unit and the agents.
///
/// ```
/// use aimd_live::transport::{Batch, Peer, Transport, Udp};
/// use std::time::{Duration, Instant};
///
/// let mut a = Udp::bind("127.0.0.1:0".parse().unwrap(), 1)?;
/// let mut b = Udp::bind("127.0.0.1:0".parse().unwrap(), 1)?;
/// let mut out = Batch::new();
/// out.push(0, Peer::Udp(b.local_addr(0)), b"hello");
/// a.send(&out)?;
/// let mut got = Batch::new();
/// b.recv(&mut got, Instant::now() + Duration::from_secs(5))?;
/// assert_eq!(got.bytes(&got.items()[0]), b"hello");
/// assert_eq!(got.items()[0].peer, Peer::Udp(a.local_addr(0)));
/// # Ok::<(), std::io::Error>(())
/// ```
pub trait Transport: Send {
    /// Local endpoints (`0..endpoints()` in items).
    fn endpoints(&self) -> usize;
    /// Sends every frame of `out`; a frame the network drops is not an error.
    fn send(&mut self, out: &Batch) -> io::Result<()>;
    /// Appends the frames that arrive into `into`, waiting until at least one has or
    /// `deadline` passes.
    fn recv(&mut self, into: &mut Batch, deadline: Instant) -> io::Result<()>;
    /// Where endpoint 0 is, for messages (`udp 127.0.0.1:4000`).
    fn describe(&self) -> String;
    /// Whether one frame sent to [`Peer::Everyone`] reaches every agent (a broker's
    /// broadcast topic). Otherwise the control unit sends a copy to each agent.
    fn broadcasts(&self) -> bool {
        false
    }
    /// Since when the link to the other side has been up without a break (now, while it is
    /// down): the control unit counts an agent's silence from no earlier than this, so that
    /// an outage of a broker is not taken for agents leaving. `None`: a transport with no
    /// link to lose (UDP).
    fn link_up_since(&self) -> Option<Instant> {
        None
    }
}
