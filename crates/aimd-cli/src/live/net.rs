//! How a live command's frames travel: UDP (the default), or MQTT through a broker
//! (`--transport mqtt --broker HOST:PORT`, built with the `mqtt` feature), with the broker's
//! credentials and TLS settings passed through to the client.

use super::parse_duration;
use crate::Failure;
use aimd_live::transport::{Peer, Transport, Udp};
use clap::{Args, ValueEnum};
use std::net::SocketAddr;
use std::ops::Range;
use std::path::PathBuf;
use std::time::Duration;

/// The ways frames travel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum Way {
    /// UDP datagrams, straight between the control unit and the agents.
    Udp,
    /// MQTT messages through a broker (docs/protocol.md, "Over MQTT").
    Mqtt,
}

/// The transport options both sides share.
#[derive(Args, Debug, Clone)]
pub(crate) struct Net {
    /// How frames travel: udp, or mqtt through a broker (--broker).
    #[arg(long, value_enum, default_value = "udp")]
    transport: Way,
    /// The MQTT broker, HOST:PORT (with --transport mqtt).
    #[arg(long, value_name = "HOST:PORT")]
    broker: Option<String>,
    /// The session's MQTT topic root: the control unit publishes on ROOT/bits and ROOT/to/ID,
    /// agent ID on ROOT/from/ID.
    #[arg(long, default_value = "aimd", value_name = "ROOT")]
    topic: String,
    /// The user name to log in to the broker with.
    #[arg(long, value_name = "NAME")]
    broker_user: Option<String>,
    /// A file (mode 0600) whose first line is the broker's password for --broker-user.
    #[arg(long, value_name = "FILE")]
    broker_password_file: Option<PathBuf>,
    /// TLS to the broker, its certificate checked against the CA certificates in FILE (PEM).
    #[arg(long, value_name = "FILE")]
    broker_ca: Option<PathBuf>,
    /// TLS to the broker, its certificate checked against the system's CA store.
    #[arg(long)]
    broker_tls: bool,
    /// A client certificate (PEM) for brokers that authenticate clients by TLS (with
    /// --broker-key).
    #[arg(long, value_name = "FILE")]
    broker_cert: Option<PathBuf>,
    /// The key (PEM, mode 0600) of --broker-cert.
    #[arg(long, value_name = "FILE")]
    broker_key: Option<PathBuf>,
    /// The prefix of the MQTT client ids (each connection adds -control or -agent-ID)
    /// [default: aimd-XXXXXXXX, random].
    #[arg(long, value_name = "PREFIX")]
    broker_client_id: Option<String>,
    /// How long the broker may be out of reach (at the start or after it went away) before
    /// the run stops with an error; until then the clients reconnect.
    #[arg(long, default_value = "30s", value_parser = parse_duration)]
    broker_timeout: Duration,
}

impl Net {
    /// The control unit's transport: a UDP socket on `listen`, or one broker connection.
    pub(crate) fn control(&self, listen: Option<SocketAddr>) -> Result<Box<dyn Transport>, Failure> {
        match self.transport {
            Way::Udp => {
                self.no_broker_options()?;
                let at =
                    listen.ok_or_else(|| Failure::Input("--listen HOST:PORT is needed with --transport udp".into()))?;
                let udp = Udp::bind(at, 1).map_err(|e| Failure::Input(format!("--listen {at}: {e}")))?;
                Ok(Box::new(udp))
            }
            Way::Mqtt => {
                if listen.is_some() {
                    return Err(Failure::Input(
                        "--listen is for --transport udp; through a broker the control unit listens on its topics"
                            .into(),
                    ));
                }
                mqtt::control(self)
            }
        }
    }

    /// The transport of agents `ids` and where their control unit is: a UDP socket each
    /// (on `bind`) talking to `connect`, or a broker connection each.
    pub(crate) fn agents(
        &self,
        connect: Option<SocketAddr>,
        bind: std::net::IpAddr,
        ids: Range<usize>,
    ) -> Result<(Box<dyn Transport>, Peer), Failure> {
        match self.transport {
            Way::Udp => {
                self.no_broker_options()?;
                let to = connect
                    .ok_or_else(|| Failure::Input("--connect HOST:PORT is needed with --transport udp".into()))?;
                let udp = Udp::bind(SocketAddr::new(bind, 0), ids.len()).map_err(|e| Failure::Input(e.to_string()))?;
                Ok((Box::new(udp), Peer::Udp(to)))
            }
            Way::Mqtt => {
                if connect.is_some() {
                    return Err(Failure::Input(
                        "--connect is for --transport udp; through a broker give --broker HOST:PORT".into(),
                    ));
                }
                Ok((mqtt::agents(self, ids)?, Peer::Control))
            }
        }
    }

    fn no_broker_options(&self) -> Result<(), Failure> {
        let given = [
            ("--broker", self.broker.is_some()),
            ("--broker-user", self.broker_user.is_some()),
            ("--broker-password-file", self.broker_password_file.is_some()),
            ("--broker-ca", self.broker_ca.is_some()),
            ("--broker-tls", self.broker_tls),
            ("--broker-cert", self.broker_cert.is_some()),
            ("--broker-key", self.broker_key.is_some()),
            ("--broker-client-id", self.broker_client_id.is_some()),
        ];
        match given.iter().find(|(_, g)| *g) {
            Some((flag, _)) => Err(Failure::Input(format!("{flag} is for --transport mqtt"))),
            None => Ok(()),
        }
    }
}

#[cfg(not(feature = "mqtt"))]
mod mqtt {
    use super::{Failure, Net, Range, Transport};

    fn missing() -> Failure {
        Failure::Input(
            "--transport mqtt: this aimd-cli is built without MQTT; build it with \
             `cargo build --release -p aimd-cli --features live,mqtt`"
                .into(),
        )
    }

    pub(super) fn control(_: &Net) -> Result<Box<dyn Transport>, Failure> {
        Err(missing())
    }

    pub(super) fn agents(_: &Net, _: Range<usize>) -> Result<Box<dyn Transport>, Failure> {
        Err(missing())
    }
}

#[cfg(feature = "mqtt")]
mod mqtt {
    use super::{Failure, Net, Range, Transport};
    use aimd_live::transport::mqtt::{Broker, Mqtt, Role, Topics, tls_config};

    pub(super) fn control(net: &Net) -> Result<Box<dyn Transport>, Failure> {
        let b = broker(net)?;
        Ok(Box::new(
            Mqtt::connect(b, Role::Control).map_err(|e| Failure::Run(e.to_string()))?,
        ))
    }

    pub(super) fn agents(net: &Net, ids: Range<usize>) -> Result<Box<dyn Transport>, Failure> {
        let b = broker(net)?;
        let ids = ids.start as u32..ids.end as u32;
        Ok(Box::new(
            Mqtt::connect(b, Role::Agents(ids)).map_err(|e| Failure::Run(e.to_string()))?,
        ))
    }

    /// `HOST:PORT` (`[v6]:PORT` too).
    fn host_port(s: &str) -> Result<(String, u16), Failure> {
        let bad = || Failure::Input(format!("--broker {s:?}: expected HOST:PORT, e.g. 127.0.0.1:1883"));
        let (host, port) = s.rsplit_once(':').ok_or_else(bad)?;
        let host = host.strip_prefix('[').and_then(|h| h.strip_suffix(']')).unwrap_or(host);
        let port: u16 = port.parse().map_err(|_| bad())?;
        if host.is_empty() || port == 0 {
            return Err(bad());
        }
        Ok((host.to_string(), port))
    }

    fn broker(net: &Net) -> Result<Broker, Failure> {
        let at = net
            .broker
            .as_deref()
            .ok_or_else(|| Failure::Input("--transport mqtt needs --broker HOST:PORT".into()))?;
        let (host, port) = host_port(at)?;
        let mut b = Broker::new(host, port);
        b.topics = Topics::new(&net.topic).map_err(|e| Failure::Input(format!("--topic: {e}")))?;
        if let Some(id) = &net.broker_client_id {
            b.client_id = id.clone();
        }
        b.timeout = net.broker_timeout;
        b.credentials = match (&net.broker_user, &net.broker_password_file) {
            (Some(user), Some(file)) => {
                let password = aimd_live::keyfiles::read_password(file).map_err(|e| Failure::Input(e.to_string()))?;
                Some((user.clone(), password))
            }
            (Some(user), None) => Some((user.clone(), Default::default())),
            (None, Some(_)) => {
                return Err(Failure::Input("--broker-password-file needs --broker-user".into()));
            }
            (None, None) => None,
        };
        let client = match (&net.broker_cert, &net.broker_key) {
            (Some(c), Some(k)) => Some((c.as_path(), k.as_path())),
            (None, None) => None,
            _ => return Err(Failure::Input("--broker-cert and --broker-key go together".into())),
        };
        if net.broker_ca.is_some() || net.broker_tls || client.is_some() {
            b.tls = Some(tls_config(net.broker_ca.as_deref(), client).map_err(Failure::Input)?);
        }
        Ok(b)
    }
}
