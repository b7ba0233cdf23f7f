//! The clients' connections to the broker, driven on one tokio thread: each connection
//! (re)connects, (re)subscribes after every connection, hands the frames that arrive to the
//! transport, and records whether it is up, so that the transport can tell an outage from
//! silent agents and give up after the broker's timeout.

use super::super::Peer;
use super::broker::Topics;
use rumqttc::{AsyncClient, ConnectReturnCode, ConnectionError, Event, EventLoop, Outgoing, Packet, QoS};
use rumqttc::{SubscribeFilter, SubscribeReasonCode};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering::Relaxed};
use std::sync::mpsc::Sender;
use std::time::{Duration, Instant};

/// A frame that came through the broker.
pub(super) struct Arrival {
    pub endpoint: u32,
    pub peer: Peer,
    pub payload: Vec<u8>,
}

/// What every connection shares with the transport.
pub(super) struct Links {
    base: Instant,
    /// Per connection: microseconds after `base` (plus one) since it is up, or 0 while down.
    up: Vec<AtomicU64>,
    /// Per connection: microseconds after `base` (plus one) since it is down, or 0 while up.
    down: Vec<AtomicU64>,
    /// The last error of a connection, for messages.
    last_error: Mutex<String>,
    /// An error no reconnection mends (refused credentials, a certificate): the transport
    /// fails with it.
    fatal: Mutex<Option<String>>,
    /// Set when the transport is dropped: the connections end.
    pub closing: AtomicBool,
}

impl Links {
    pub fn new(connections: usize) -> Self {
        let base = Instant::now();
        Self {
            base,
            up: (0..connections).map(|_| AtomicU64::new(0)).collect(),
            // Down since the start, until the first connection.
            down: (0..connections).map(|_| AtomicU64::new(1)).collect(),
            last_error: Mutex::new(String::new()),
            fatal: Mutex::new(None),
            closing: AtomicBool::new(false),
        }
    }

    fn stamp(&self) -> u64 {
        self.base.elapsed().as_micros() as u64 + 1
    }

    fn at(&self, stamp: u64) -> Instant {
        self.base + Duration::from_micros(stamp - 1)
    }

    fn set_up(&self, c: usize) {
        self.up[c].store(self.stamp(), Relaxed);
        self.down[c].store(0, Relaxed);
    }

    fn set_down(&self, c: usize, why: &ConnectionError) {
        if self.down[c].load(Relaxed) == 0 {
            self.down[c].store(self.stamp(), Relaxed);
        }
        self.up[c].store(0, Relaxed);
        *self
            .last_error
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner) = describe(why);
    }

    fn set_fatal(&self, why: String) {
        let mut f = self.fatal.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        f.get_or_insert(why);
    }

    /// The error no reconnection mends, if one came.
    pub fn fatal(&self) -> Option<String> {
        self.fatal
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .clone()
    }

    /// The last connection error.
    pub fn last_error(&self) -> String {
        self.last_error
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .clone()
    }

    /// Since when the longest-down connection has been down (`None`: all are up).
    pub fn down_since(&self) -> Option<Instant> {
        self.down
            .iter()
            .map(|d| d.load(Relaxed))
            .filter(|&d| d > 0)
            .min()
            .map(|d| self.at(d))
    }

    /// Since when every connection has been up (`None`: one is down).
    pub fn up_since(&self) -> Option<Instant> {
        let mut latest = 0;
        for u in &self.up {
            match u.load(Relaxed) {
                0 => return None,
                t => latest = latest.max(t),
            }
        }
        Some(self.at(latest.max(1)))
    }
}

/// A connection error in words (the broker's refusal named).
fn describe(e: &ConnectionError) -> String {
    match e {
        ConnectionError::ConnectionRefused(code) => format!("the broker refused the connection: {}", refusal(*code)),
        ConnectionError::Io(e) => e.to_string(),
        other => other.to_string(),
    }
}

fn refusal(code: ConnectReturnCode) -> &'static str {
    match code {
        ConnectReturnCode::BadUserNamePassword => "bad user name or password (--broker-user, --broker-password-file)",
        ConnectReturnCode::NotAuthorized => "not authorized (--broker-user, --broker-password-file)",
        ConnectReturnCode::BadClientId => "client id rejected (--broker-client-id)",
        ConnectReturnCode::RefusedProtocolVersion => "it does not speak MQTT 3.1.1",
        ConnectReturnCode::ServiceUnavailable => "service unavailable",
        ConnectReturnCode::Success => "success",
    }
}

/// An error that a reconnection does not mend.
fn is_fatal(e: &ConnectionError) -> bool {
    match e {
        ConnectionError::ConnectionRefused(code) => *code != ConnectReturnCode::ServiceUnavailable,
        ConnectionError::Tls(rumqttc::TlsError::Io(_)) => false,
        ConnectionError::Tls(_) => true,
        _ => false,
    }
}

/// Where the frames of a connection come from.
pub(super) enum Route {
    /// The control unit: agents' topics, the sender named by the topic.
    Control(Topics),
    /// Agent endpoint `endpoint`: everything it subscribed to is the control unit's.
    Agent { endpoint: u32 },
}

/// One connection of the transport.
pub(super) struct Connection {
    pub index: usize,
    pub client: AsyncClient,
    pub events: EventLoop,
    pub subscriptions: Vec<String>,
    pub route: Route,
}

/// Drives a connection until the transport closes: frames to `arrivals`, state to `links`.
pub(super) async fn drive(mut c: Connection, arrivals: Sender<Arrival>, links: std::sync::Arc<Links>) {
    let mut backoff = Duration::from_millis(20);
    loop {
        if links.closing.load(Relaxed) && c.events.network.is_none() {
            return;
        }
        match c.events.poll().await {
            Ok(Event::Incoming(Packet::ConnAck(_))) => {
                backoff = Duration::from_millis(20);
                if c.subscriptions.is_empty() {
                    links.set_up(c.index);
                } else {
                    let filters = c
                        .subscriptions
                        .iter()
                        .map(|t| SubscribeFilter::new(t.clone(), QoS::AtMostOnce));
                    let _ = c.client.try_subscribe_many(filters);
                }
            }
            Ok(Event::Incoming(Packet::SubAck(ack))) => {
                if ack.return_codes.contains(&SubscribeReasonCode::Failure) {
                    links.set_fatal(format!(
                        "the broker refused the subscription to {} (not authorized?)",
                        c.subscriptions.join(", ")
                    ));
                    return;
                }
                links.set_up(c.index);
            }
            Ok(Event::Incoming(Packet::Publish(p))) => {
                let peer = match &c.route {
                    Route::Agent { .. } => Peer::Control,
                    // A topic that names no agent: the frame must still be counted, as
                    // coming from no agent it could be of.
                    Route::Control(t) => Peer::Agent(t.sender(&p.topic).unwrap_or(u32::MAX)),
                };
                let endpoint = match c.route {
                    Route::Agent { endpoint } => endpoint,
                    Route::Control(_) => 0,
                };
                let _ = arrivals.send(Arrival {
                    endpoint,
                    peer,
                    payload: p.payload.to_vec(),
                });
            }
            Ok(Event::Outgoing(Outgoing::Disconnect)) if links.closing.load(Relaxed) => return,
            Ok(_) => {}
            Err(e) => {
                if links.closing.load(Relaxed) {
                    return;
                }
                links.set_down(c.index, &e);
                if is_fatal(&e) {
                    links.set_fatal(describe(&e));
                    return;
                }
                // Frames queued while down are stale: the protocol sends what matters again.
                c.events.pending.clear();
                tokio::time::sleep(backoff).await;
                backoff = (backoff * 2).min(Duration::from_millis(500));
            }
        }
    }
}
