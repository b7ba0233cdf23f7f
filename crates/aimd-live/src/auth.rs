//! Who may say what: the control unit signs its frames with Ed25519 (agents hold only its
//! public key, so none can forge bits for the others), and each agent tags its frames with
//! HMAC-SHA256 under its own key, derived by the control unit from one master key (so no
//! agent can report for another). docs/protocol.md, "Keys".

use crate::frame::{MAC, SIGNATURE};
use ed25519_dalek::{Signer, SigningKey, VerifyingKey};
use hmac::{KeyInit, Mac};
use sha2::Sha256;

type HmacSha256 = hmac::Hmac<Sha256>;

/// What the per-agent keys are derived with: `key_i = HMAC-SHA256(master, LABEL || i)`,
/// `i` as 4 big-endian bytes.
pub const REPORT_KEY_LABEL: &[u8] = b"aimd-live report key v1";

/// A 32-byte secret (a master key or an agent's report key), wiped when dropped.
#[derive(Clone, PartialEq, Eq)]
pub struct Secret(pub(crate) [u8; 32]);

impl std::fmt::Debug for Secret {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Secret(..)") // never printed
    }
}

impl Drop for Secret {
    fn drop(&mut self) {
        zeroize::Zeroize::zeroize(&mut self.0);
    }
}

impl Secret {
    /// 32 bytes from the operating system's random source.
    pub fn random() -> std::io::Result<Self> {
        let mut b = [0u8; 32];
        getrandom::fill(&mut b).map_err(|e| std::io::Error::other(format!("no random bytes: {e}")))?;
        Ok(Self(b))
    }

    /// The secret from its bytes.
    pub fn from_bytes(b: [u8; 32]) -> Self {
        Self(b)
    }

    /// The bytes, for writing a key file.
    pub fn expose(&self) -> &[u8; 32] {
        &self.0
    }
}

/// Agent `agent`'s report key, derived from the master key.
///
/// ```
/// # use aimd_live::auth::{report_key, Secret};
/// let master = Secret::from_bytes([7; 32]);
/// assert_ne!(report_key(&master, 0), report_key(&master, 1));
/// assert_eq!(report_key(&master, 5), report_key(&master, 5));
/// ```
pub fn report_key(master: &Secret, agent: u32) -> Secret {
    let mut mac = HmacSha256::new_from_slice(&master.0).expect("HMAC takes any key length");
    mac.update(REPORT_KEY_LABEL);
    mac.update(&agent.to_be_bytes());
    Secret(mac.finalize().into_bytes().into())
}

/// An agent's key, ready to tag and check its frames.
#[derive(Clone)]
pub struct Tagger {
    mac: HmacSha256,
}

impl std::fmt::Debug for Tagger {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Tagger(..)")
    }
}

impl Tagger {
    /// The tagger of `key`.
    pub fn new(key: &Secret) -> Self {
        Self {
            mac: HmacSha256::new_from_slice(&key.0).expect("HMAC takes any key length"),
        }
    }

    /// Appends the tag of `buf`'s bytes to `buf`.
    pub fn append(&self, buf: &mut Vec<u8>) {
        let mut mac = self.mac.clone();
        mac.update(buf);
        buf.extend_from_slice(&mac.finalize().into_bytes());
    }

    /// Whether `tag` is the tag of `bytes` (in constant time).
    pub fn check(&self, bytes: &[u8], tag: &[u8]) -> bool {
        let mut mac = self.mac.clone();
        mac.update(bytes);
        tag.len() == MAC && mac.verify_slice(tag).is_ok()
    }
}

/// The control unit's signing key.
pub struct Signing(SigningKey);

impl std::fmt::Debug for Signing {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Signing(..)")
    }
}

impl Signing {
    /// The signing key of a 32-byte secret seed.
    pub fn from_secret(seed: &Secret) -> Self {
        Self(SigningKey::from_bytes(&seed.0))
    }

    /// Appends the signature of `buf`'s bytes to `buf`.
    pub fn append(&self, buf: &mut Vec<u8>) {
        let sig = self.0.sign(buf);
        buf.extend_from_slice(&sig.to_bytes());
    }

    /// The public key agents check the signatures with.
    pub fn public(&self) -> Public {
        Public(self.0.verifying_key())
    }
}

/// The control unit's public key: what agents check its frames with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Public(VerifyingKey);

impl Public {
    /// The key from its 32 bytes (`None`: not a valid Ed25519 point).
    pub fn from_bytes(b: &[u8; 32]) -> Option<Self> {
        VerifyingKey::from_bytes(b).ok().map(Self)
    }

    /// Its 32 bytes.
    pub fn to_bytes(&self) -> [u8; 32] {
        self.0.to_bytes()
    }

    /// Whether `sig` is the control unit's signature of `bytes` (strict verification: no
    /// malleable or weak-key signature passes).
    pub fn check(&self, bytes: &[u8], sig: &[u8]) -> bool {
        let Ok(sig) = <[u8; SIGNATURE]>::try_from(sig) else {
            return false;
        };
        self.0
            .verify_strict(bytes, &ed25519_dalek::Signature::from_bytes(&sig))
            .is_ok()
    }
}

impl Signing {
    /// The 32-byte seed, for writing the key file.
    pub(crate) fn seed(&self) -> [u8; 32] {
        self.0.to_bytes()
    }
}
