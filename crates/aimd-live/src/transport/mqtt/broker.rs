//! Where the broker is and how to log in: address, topics, credentials and TLS.

use rumqttc::tokio_rustls::rustls;
use std::path::Path;
use std::sync::Arc;
use std::time::Duration;
use zeroize::Zeroizing;

/// Longest topic root accepted (MQTT allows 65535 bytes per topic; ours add at most 22).
pub const MAX_ROOT: usize = 1024;

/// A broker and how this side logs in to it.
#[derive(Clone)]
pub struct Broker {
    /// Its host name or address.
    pub host: String,
    /// Its port.
    pub port: u16,
    /// The topic root of the session (see [`Topics`]).
    pub topics: Topics,
    /// The prefix of this side's client ids (each connection adds its role and number).
    pub client_id: String,
    /// A user name and password, for brokers that require them.
    pub credentials: Option<(String, Zeroizing<String>)>,
    /// TLS, for brokers that require it.
    pub tls: Option<Arc<rustls::ClientConfig>>,
    /// How often the client pings an idle broker.
    pub keep_alive: Duration,
    /// How long the broker may be out of reach (at the start, or after it went away) before
    /// the transport fails; until then the clients reconnect, and frames lost meanwhile are
    /// sent again by the protocol.
    pub timeout: Duration,
}

impl std::fmt::Debug for Broker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Broker")
            .field("host", &self.host)
            .field("port", &self.port)
            .field("topics", &self.topics.root)
            .field("user", &self.credentials.as_ref().map(|c| &c.0))
            .field("tls", &self.tls.is_some())
            .finish_non_exhaustive()
    }
}

impl Broker {
    /// The broker at `host:port`, topic root `aimd`, no credentials, no TLS, client ids
    /// `aimd-XXXXXXXX` (random), keep-alive 5 s, timeout 30 s.
    pub fn new(host: impl Into<String>, port: u16) -> Self {
        let tag =
            crate::auth::Secret::random().map_or(0, |s| u32::from_be_bytes(s.expose()[..4].try_into().expect("4")));
        Self {
            host: host.into(),
            port,
            topics: Topics::new("aimd").expect("a valid root"),
            client_id: format!("aimd-{tag:08x}"),
            credentials: None,
            tls: None,
            keep_alive: Duration::from_secs(5),
            timeout: Duration::from_secs(30),
        }
    }

    /// `host:port`, for messages.
    pub fn address(&self) -> String {
        format!("{}:{}", self.host, self.port)
    }
}

/// The topic layout of a session under a root `R` (docs/protocol.md, "Over MQTT"):
///
/// | topic | who publishes | what |
/// |---|---|---|
/// | `R/bits` | the control unit | each step's signed bits (and the end), once for every agent |
/// | `R/to/<id>` | the control unit | frames for agent `id` alone: its welcome, bits sent again |
/// | `R/from/<id>` | agent `id` | its hello, reports and goodbye |
///
/// All at QoS 0, not retained; a payload is one frame of the protocol, byte for byte.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Topics {
    root: String,
}

impl Topics {
    /// The topics under `root`; refused when MQTT would not take it as a topic name (empty,
    /// a wildcard `+` or `#`, a NUL, a leading `$`, a trailing `/`, longer than
    /// [`MAX_ROOT`]).
    pub fn new(root: &str) -> Result<Self, String> {
        let bad = |why: &str| Err(format!("MQTT topic root {root:?}: {why}"));
        if root.is_empty() {
            return bad("empty");
        }
        if root.len() > MAX_ROOT {
            return bad(&format!("longer than {MAX_ROOT} bytes"));
        }
        if root.contains(['+', '#', '\0']) {
            return bad("holds a wildcard (+, #) or a NUL");
        }
        if root.starts_with('$') || root.ends_with('/') {
            return bad("starts with $ (the broker's own topics) or ends with /");
        }
        Ok(Self { root: root.into() })
    }

    /// The root.
    pub fn root(&self) -> &str {
        &self.root
    }

    /// The broadcast topic.
    pub fn bits(&self) -> String {
        format!("{}/bits", self.root)
    }

    /// Agent `id`'s topic from the control unit.
    pub fn to(&self, id: u32) -> String {
        format!("{}/to/{id}", self.root)
    }

    /// Agent `id`'s topic to the control unit.
    pub fn from(&self, id: u32) -> String {
        format!("{}/from/{id}", self.root)
    }

    /// The filter of every agent's topic to the control unit.
    pub fn from_every_agent(&self) -> String {
        format!("{}/from/+", self.root)
    }

    /// The agent a topic to the control unit names (`None`: not such a topic, or not a
    /// plain decimal id).
    pub fn sender(&self, topic: &str) -> Option<u32> {
        let id = topic.strip_prefix(&self.root)?.strip_prefix("/from/")?;
        if id.is_empty() || id.len() > 10 || !id.bytes().all(|b| b.is_ascii_digit()) {
            return None;
        }
        id.parse().ok()
    }
}

/// A TLS client configuration with the ring provider: the broker's certificate checked
/// against the CA certificates in `ca` (PEM), or against the system's store when `None`;
/// with `client`, a certificate and key (PEM files) that authenticate this side.
pub fn tls_config(ca: Option<&Path>, client: Option<(&Path, &Path)>) -> Result<Arc<rustls::ClientConfig>, String> {
    use rustls::pki_types::pem::PemObject;
    use rustls::pki_types::{CertificateDer, PrivateKeyDer};
    let mut roots = rustls::RootCertStore::empty();
    match ca {
        Some(path) => {
            let certs: Vec<CertificateDer<'static>> = CertificateDer::pem_file_iter(path)
                .and_then(|i| i.collect())
                .map_err(|e| format!("{}: cannot read CA certificates (PEM): {e}", path.display()))?;
            let (added, _) = roots.add_parsable_certificates(certs);
            if added == 0 {
                return Err(format!("{}: no CA certificate (PEM) in it", path.display()));
            }
        }
        None => {
            let found = rustls_native_certs::load_native_certs();
            roots.add_parsable_certificates(found.certs);
            if roots.is_empty() {
                return Err("no CA certificate in the system's store: give the broker's CA with --broker-ca".into());
            }
        }
    }
    // ring rather than aws-lc-rs: the latter's C build would dominate the feature's build
    // time. ring has no post-quantum key exchange (hence rustls's deprecation note); a
    // broker's TLS here protects credentials, the frames carry their own signatures.
    #[allow(deprecated)]
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    let builder = rustls::ClientConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .map_err(|e| format!("TLS: {e}"))?
        .with_root_certificates(roots);
    let config = match client {
        None => builder.with_no_client_auth(),
        Some((cert, key)) => {
            let certs: Vec<CertificateDer<'static>> = CertificateDer::pem_file_iter(cert)
                .and_then(|i| i.collect())
                .map_err(|e| format!("{}: cannot read the client certificate (PEM): {e}", cert.display()))?;
            crate::keyfiles::check_private(key).map_err(|e| e.to_string())?;
            let k = PrivateKeyDer::from_pem_file(key)
                .map_err(|e| format!("{}: cannot read the client key (PEM): {e}", key.display()))?;
            builder
                .with_client_auth_cert(certs, k)
                .map_err(|e| format!("{}: {e}", cert.display()))?
        }
    };
    Ok(Arc::new(config))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topics_name_their_sender_and_refuse_what_mqtt_would() {
        let t = Topics::new("plant/7").unwrap();
        assert_eq!(
            (t.bits(), t.to(3), t.from(3)),
            ("plant/7/bits".into(), "plant/7/to/3".into(), "plant/7/from/3".into())
        );
        assert_eq!(t.from_every_agent(), "plant/7/from/+");
        assert_eq!(t.sender("plant/7/from/42"), Some(42));
        for not in [
            "plant/7/from/",
            "plant/7/from/-1",
            "plant/7/from/4x",
            "plant/7/from/99999999999",
            "plant/7/to/3",
            "other/from/3",
        ] {
            assert_eq!(t.sender(not), None, "{not}");
        }
        for bad in ["", "a/+", "a/#", "$SYS", "a/", "a\0b"] {
            assert!(Topics::new(bad).is_err(), "{bad:?}");
        }
        assert!(
            Topics::new(&"x".repeat(MAX_ROOT + 1))
                .unwrap_err()
                .contains("longer than")
        );
    }
}
