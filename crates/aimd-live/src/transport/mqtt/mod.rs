//! Frames as MQTT messages through a broker (rumqttc): the control unit publishes each
//! step's signed bits once to the session's broadcast topic and every agent subscribes to
//! it; each agent publishes to a topic of its own. The payloads are the protocol's frames
//! byte for byte, with the same signatures and per-agent tags as over UDP: the broker is
//! trusted with nothing but delivery. Topic layout: [`Topics`].
//!
//! Each endpoint is a connection of its own (a host of agents: one per agent, as separate
//! devices would have), all driven by one tokio thread; a lost connection is retried until
//! [`Broker::timeout`] passes, then `send` and `recv` fail naming the broker and the error.

mod broker;
mod link;

pub use broker::{Broker, MAX_ROOT, Topics, tls_config};

use super::{Batch, Peer, Transport};
use crate::frame::MAX_FRAME;
use link::{Arrival, Connection, Links, Route};
use rumqttc::{AsyncClient, MqttOptions, QoS};
use std::io;
use std::ops::Range;
use std::sync::Arc;
use std::sync::atomic::Ordering::Relaxed;
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};

/// Largest MQTT packet a client takes: a frame is at most [`MAX_FRAME`] bytes, and a larger
/// message (counted as `oversized`) must not make a client drop its connection.
pub const MAX_PACKET: usize = 16 << 10;

/// Which side of the session a transport is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Role {
    /// The control unit: one connection, subscribed to every agent's topic.
    Control,
    /// The agents of these ids, one connection each, subscribed to the broadcast topic and
    /// to their own.
    Agents(Range<u32>),
}

/// MQTT connections to a broker, one per endpoint.
pub struct Mqtt {
    clients: Vec<AsyncClient>,
    role: Role,
    broker: Broker,
    /// Agents: each endpoint's topic to the control unit; the control unit: the broadcast
    /// topic.
    topics_out: Vec<String>,
    arrivals: Receiver<Arrival>,
    links: Arc<Links>,
    done: Option<Receiver<()>>,
}

impl std::fmt::Debug for Mqtt {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Mqtt")
            .field("broker", &self.broker.address())
            .field("role", &self.role)
            .finish_non_exhaustive()
    }
}

impl Mqtt {
    /// Connects to `broker` as `role` and waits until every connection is up and
    /// subscribed; fails when the broker refuses (credentials, TLS) or is out of reach for
    /// its timeout, naming it.
    pub fn connect(broker: Broker, role: Role) -> io::Result<Self> {
        let plans = plan(&broker, &role);
        let topics_out = plans.iter().map(|p| p.publishes_to.clone()).collect();
        let connections = plans.into_iter().map(|p| (p.client_id, p.subscriptions, p.route));
        // The control unit may send a welcome to every agent at once.
        let capacity = if role == Role::Control { 1 << 16 } else { 64 };
        let count = connections.len();
        let links = Arc::new(Links::new(count));
        let (tx, arrivals) = std::sync::mpsc::channel();
        let mut clients = Vec::with_capacity(count);
        let mut drivers = Vec::with_capacity(count);
        for (index, (id, subscriptions, route)) in connections.enumerate() {
            let (client, mut events) = AsyncClient::new(options(&broker, id), capacity);
            let mut net = events.network_options();
            net.set_tcp_nodelay(true);
            net.set_connection_timeout(broker.timeout.as_secs().clamp(1, 10));
            events.set_network_options(net);
            clients.push(client.clone());
            drivers.push(Connection {
                index,
                client,
                events,
                subscriptions,
                route,
            });
        }
        let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
        let (done_tx, done) = std::sync::mpsc::channel();
        let shared = links.clone();
        std::thread::Builder::new().name("aimd-mqtt".into()).spawn(move || {
            runtime.block_on(async move {
                let tasks: Vec<_> = drivers
                    .into_iter()
                    .map(|c| tokio::task::spawn(link::drive(c, tx.clone(), shared.clone())))
                    .collect();
                for t in tasks {
                    let _ = t.await;
                }
            });
            let _ = done_tx.send(());
        })?;
        let me = Self {
            clients,
            role,
            broker,
            topics_out,
            arrivals,
            links,
            done: Some(done),
        };
        me.wait_until_up()?;
        Ok(me)
    }

    fn wait_until_up(&self) -> io::Result<()> {
        let deadline = Instant::now() + self.broker.timeout;
        while self.links.up_since().is_none() {
            if let Some(f) = self.links.fatal() {
                return Err(self.error(&f));
            }
            if Instant::now() >= deadline {
                return Err(self.error(&format!(
                    "not connected within {} s: {}",
                    self.broker.timeout.as_secs_f64(),
                    self.links.last_error()
                )));
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        Ok(())
    }

    fn error(&self, what: &str) -> io::Error {
        io::Error::other(format!("MQTT broker {}: {what}", self.broker.address()))
    }

    /// Fails when the broker refused this side for good, or has been out of reach for
    /// longer than its timeout.
    fn check(&self) -> io::Result<()> {
        if let Some(f) = self.links.fatal() {
            return Err(self.error(&f));
        }
        match self.links.down_since() {
            Some(t) if t.elapsed() > self.broker.timeout => Err(self.error(&format!(
                "out of reach for {:.1} s (--broker-timeout {} s): {}",
                t.elapsed().as_secs_f64(),
                self.broker.timeout.as_secs_f64(),
                self.links.last_error()
            ))),
            _ => Ok(()),
        }
    }

    fn take(&self, a: Arrival, into: &mut Batch) {
        // A payload past the largest frame is kept just long enough to count as oversized.
        let keep = a.payload.len().min(MAX_FRAME + 1);
        into.push(a.endpoint, a.peer, &a.payload[..keep]);
    }
}

/// One connection to make: its client id, what it subscribes to, where its frames come
/// from, and the topic it publishes on (agents: their own; the control unit: the broadcast).
struct Plan {
    client_id: String,
    subscriptions: Vec<String>,
    route: Route,
    publishes_to: String,
}

fn plan(broker: &Broker, role: &Role) -> Vec<Plan> {
    let topics = &broker.topics;
    match role {
        Role::Control => vec![Plan {
            client_id: format!("{}-control", broker.client_id),
            subscriptions: vec![topics.from_every_agent()],
            route: Route::Control(topics.clone()),
            publishes_to: topics.bits(),
        }],
        Role::Agents(ids) => ids
            .clone()
            .enumerate()
            .map(|(e, id)| Plan {
                client_id: format!("{}-agent-{id}", broker.client_id),
                subscriptions: vec![topics.bits(), topics.to(id)],
                route: Route::Agent { endpoint: e as u32 },
                publishes_to: topics.from(id),
            })
            .collect(),
    }
}

fn options(b: &Broker, id: String) -> MqttOptions {
    let mut o = MqttOptions::new(id, b.host.clone(), b.port);
    o.set_keep_alive(b.keep_alive.max(Duration::from_secs(1)));
    o.set_clean_session(true);
    o.set_max_packet_size(MAX_PACKET, MAX_PACKET);
    if let Some((user, password)) = &b.credentials {
        o.set_credentials(user.clone(), password.to_string());
    }
    if let Some(tls) = &b.tls {
        o.set_transport(rumqttc::Transport::tls_with_config(rumqttc::TlsConfiguration::Rustls(
            tls.clone(),
        )));
    }
    o
}

impl Transport for Mqtt {
    fn endpoints(&self) -> usize {
        self.clients.len()
    }

    fn describe(&self) -> String {
        format!("mqtt {} topic {}", self.broker.address(), self.broker.topics.root())
    }

    fn broadcasts(&self) -> bool {
        self.role == Role::Control
    }

    fn link_up_since(&self) -> Option<Instant> {
        Some(self.links.up_since().unwrap_or_else(Instant::now))
    }

    fn send(&mut self, out: &Batch) -> io::Result<()> {
        self.check()?;
        for item in out.items() {
            let e = item.endpoint as usize;
            let topic = match (&self.role, item.peer) {
                (Role::Control, Peer::Everyone) => self.topics_out[0].clone(),
                (Role::Control, Peer::Agent(id)) => self.broker.topics.to(id),
                (Role::Agents(_), Peer::Control) if e < self.clients.len() => self.topics_out[e].clone(),
                (_, peer) => {
                    return Err(io::Error::new(
                        io::ErrorKind::InvalidInput,
                        format!("an MQTT endpoint {e} of {:?} cannot send to {peer}", self.role),
                    ));
                }
            };
            let client = &self.clients[if self.role == Role::Control { 0 } else { e }];
            // A full queue (a broker out of reach) drops the frame, as a network may: the
            // protocol sends what matters again.
            let _ = client.try_publish(topic, QoS::AtMostOnce, false, out.bytes(item).to_vec());
        }
        Ok(())
    }

    fn recv(&mut self, into: &mut Batch, deadline: Instant) -> io::Result<()> {
        loop {
            self.check()?;
            let mut got = 0usize;
            while let Ok(a) = self.arrivals.try_recv() {
                self.take(a, into);
                got += 1;
                if got >= 1 << 16 {
                    break;
                }
            }
            if got > 0 {
                return Ok(());
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(());
            }
            // In slices, so that an outage is noticed while waiting.
            match self
                .arrivals
                .recv_timeout((deadline - now).min(Duration::from_millis(100)))
            {
                Ok(a) => self.take(a, into),
                Err(RecvTimeoutError::Timeout) => continue,
                Err(RecvTimeoutError::Disconnected) => {
                    return Err(self.error(&self.links.fatal().unwrap_or_else(|| "its client stopped".into())));
                }
            }
            while let Ok(a) = self.arrivals.try_recv() {
                self.take(a, into);
            }
            return Ok(());
        }
    }
}

impl Drop for Mqtt {
    fn drop(&mut self) {
        self.links.closing.store(true, Relaxed);
        for c in &self.clients {
            let _ = c.try_disconnect();
        }
        // The queued frames (an end, the goodbyes) go out before the disconnect; a broker out
        // of reach is not waited for long.
        if let Some(done) = self.done.take() {
            let _ = done.recv_timeout(Duration::from_secs(2));
        }
    }
}
