//! The key files `aimd-cli keygen` writes and `serve` / `agents` read (docs/live.md):
//!
//! | file | who holds it | what |
//! |---|---|---|
//! | `control.key` | the control unit | its Ed25519 signing key (secret) |
//! | `master.key` | the control unit | the master key the agents' report keys derive from (secret) |
//! | `control.pub` | everyone | the control unit's public key |
//! | `agents.keys` | a host of agents | one line `ID KEY` per agent it runs (secret) |
//!
//! Each holds hexadecimal text, lines starting with `#` are comments. Secret files are written
//! with mode 0600 and refused when their mode lets the group or others read them.

use crate::auth::{Public, Secret, Signing, report_key};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::{Read, Write};
use std::ops::Range;
use std::path::{Path, PathBuf};

/// The control unit's signing key file.
pub const CONTROL_KEY: &str = "control.key";
/// The master key file.
pub const MASTER_KEY: &str = "master.key";
/// The public key file.
pub const CONTROL_PUB: &str = "control.pub";
/// The agents' report keys file.
pub const AGENT_KEYS: &str = "agents.keys";
/// Largest key file read (an `agents.keys` of about a million agents).
pub const MAX_KEY_FILE: u64 = 100 << 20;

/// A key file that cannot be used: the message names the file and what is wrong.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct KeyError(pub String);

fn err(path: &Path, what: impl std::fmt::Display) -> KeyError {
    KeyError(format!("{}: {what}", path.display()))
}

/// What the control unit holds.
#[derive(Debug)]
pub struct ControlKeys {
    /// Signs welcomes, bits and ends.
    pub signing: Signing,
    /// Derives the agents' report keys.
    pub master: Secret,
}

/// What a host of agents holds: the public key and its agents' report keys.
#[derive(Debug)]
pub struct AgentKeys {
    /// The control unit's public key.
    pub public: Public,
    /// Report keys by agent id.
    pub keys: BTreeMap<u32, Secret>,
}

fn hex(b: &[u8]) -> String {
    b.iter().fold(String::with_capacity(2 * b.len()), |mut s, x| {
        let _ = write!(s, "{x:02x}");
        s
    })
}

fn unhex32(s: &str) -> Option<[u8; 32]> {
    let s = s.as_bytes();
    if s.len() != 64 {
        return None;
    }
    let mut out = [0u8; 32];
    for (i, pair) in s.chunks(2).enumerate() {
        let d = |c: u8| (c as char).to_digit(16);
        out[i] = (d(pair[0])? * 16 + d(pair[1])?) as u8;
    }
    Some(out)
}

/// Refuses a secret file (a key, a broker's password or TLS key) whose mode lets the group
/// or others read it, naming the file and its mode.
pub fn check_private(path: &Path) -> Result<(), KeyError> {
    let meta = std::fs::metadata(path).map_err(|e| err(path, format!("cannot open: {e}")))?;
    private(path, &meta)
}

fn private(path: &Path, meta: &std::fs::Metadata) -> Result<(), KeyError> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = meta.permissions().mode() & 0o777;
        if mode & 0o077 != 0 {
            return Err(err(
                path,
                format!(
                    "holds a secret key but its mode {mode:04o} lets the group or others read it; \
                     make it private with `chmod 600 {}`",
                    path.display()
                ),
            ));
        }
    }
    let _ = (path, meta);
    Ok(())
}

/// The password in a secret file (its first line, without the end of line): refused when
/// others may read the file, when it is empty or longer than 4 KiB.
pub fn read_password(path: &Path) -> Result<zeroize::Zeroizing<String>, KeyError> {
    const MAX: u64 = 4 << 10;
    let file = std::fs::File::open(path).map_err(|e| err(path, format!("cannot open: {e}")))?;
    let meta = file.metadata().map_err(|e| err(path, e))?;
    private(path, &meta)?;
    if meta.len() > MAX {
        return Err(err(
            path,
            format!("{} bytes, more than a password file holds ({MAX})", meta.len()),
        ));
    }
    let mut text = zeroize::Zeroizing::new(String::new());
    file.take(MAX)
        .read_to_string(&mut text)
        .map_err(|e| err(path, format!("cannot read: {e}")))?;
    let line = text.lines().next().unwrap_or("");
    if line.is_empty() {
        return Err(err(path, "holds no password (its first line is empty)"));
    }
    Ok(zeroize::Zeroizing::new(line.to_string()))
}

/// Reads a key file: refuses a secret one readable by group or others, and any file past
/// [`MAX_KEY_FILE`]; returns its lines that are not comments.
fn read_lines(path: &Path, secret: bool) -> Result<Vec<String>, KeyError> {
    let file = std::fs::File::open(path).map_err(|e| err(path, format!("cannot open: {e}")))?;
    let meta = file.metadata().map_err(|e| err(path, e))?;
    if secret {
        private(path, &meta)?;
    }
    if meta.len() > MAX_KEY_FILE {
        return Err(err(
            path,
            format!("{} bytes, more than a key file holds ({MAX_KEY_FILE})", meta.len()),
        ));
    }
    let mut text = String::new();
    file.take(MAX_KEY_FILE)
        .read_to_string(&mut text)
        .map_err(|e| err(path, format!("cannot read: {e}")))?;
    Ok(text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .map(String::from)
        .collect())
}

fn read_one(path: &Path, secret: bool) -> Result<[u8; 32], KeyError> {
    let lines = read_lines(path, secret)?;
    match lines.as_slice() {
        [one] => unhex32(one).ok_or_else(|| err(path, "expected one key of 64 hexadecimal digits")),
        _ => Err(err(path, format!("expected one key line, found {}", lines.len()))),
    }
}

impl ControlKeys {
    /// Reads `DIR/control.key` and `DIR/master.key`.
    pub fn read(dir: &Path) -> Result<Self, KeyError> {
        let signing = Signing::from_secret(&Secret::from_bytes(read_one(&dir.join(CONTROL_KEY), true)?));
        let master = Secret::from_bytes(read_one(&dir.join(MASTER_KEY), true)?);
        Ok(Self { signing, master })
    }

    /// New random keys.
    pub fn generate() -> std::io::Result<Self> {
        Ok(Self {
            signing: Signing::from_secret(&Secret::random()?),
            master: Secret::random()?,
        })
    }
}

impl AgentKeys {
    /// Reads `DIR/control.pub` and `DIR/agents.keys`. A directory that also holds the
    /// control unit's secrets is refused: a host of agents gets only its own keys.
    pub fn read(dir: &Path) -> Result<Self, KeyError> {
        for secret in [MASTER_KEY, CONTROL_KEY] {
            if dir.join(secret).exists() {
                return Err(err(
                    dir,
                    format!(
                        "holds the control unit's secret {secret}: give agents only the directory \
                         `aimd-cli keygen --agents` writes for them (control.pub and agents.keys)"
                    ),
                ));
            }
        }
        let pub_path = dir.join(CONTROL_PUB);
        let public = Public::from_bytes(&read_one(&pub_path, false)?)
            .ok_or_else(|| err(&pub_path, "not an Ed25519 public key"))?;
        let path = dir.join(AGENT_KEYS);
        let mut keys = BTreeMap::new();
        for (i, line) in read_lines(&path, true)?.iter().enumerate() {
            let bad = || {
                err(
                    &path,
                    format!(
                        "line {}: expected `AGENT_ID KEY` (a number, 64 hexadecimal digits)",
                        i + 1
                    ),
                )
            };
            let (id, key) = line.split_once(char::is_whitespace).ok_or_else(bad)?;
            let id: u32 = id.parse().map_err(|_| bad())?;
            let key = unhex32(key.trim()).ok_or_else(bad)?;
            if keys.insert(id, Secret::from_bytes(key)).is_some() {
                return Err(err(&path, format!("line {}: agent {id} listed twice", i + 1)));
            }
        }
        Ok(Self { public, keys })
    }

    /// The report key of `agent`, or an error naming the file that lacks it.
    pub fn key(&self, dir: &Path, agent: u32) -> Result<&Secret, KeyError> {
        self.keys
            .get(&agent)
            .ok_or_else(|| err(&dir.join(AGENT_KEYS), format!("has no key for agent {agent}")))
    }
}

/// Writes `text` to `path` atomically with `mode` (a temporary file beside it, renamed).
fn write_file(path: &Path, text: &str, mode: u32) -> std::io::Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let tmp: PathBuf = dir.join(format!(
        ".{}.tmp",
        path.file_name().map_or("key".into(), |n| n.to_string_lossy())
    ));
    let mut opts = std::fs::OpenOptions::new();
    opts.write(true).create(true).truncate(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        opts.mode(mode);
    }
    let _ = std::fs::remove_file(&tmp);
    let mut f = opts.open(&tmp)?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        f.set_permissions(std::fs::Permissions::from_mode(mode))?; // whatever the umask
    }
    f.write_all(text.as_bytes())?;
    f.sync_all()?;
    std::fs::rename(&tmp, path)
}

/// Writes new control-unit keys into `dir` (created if needed): `control.key`, `master.key`
/// (mode 0600) and `control.pub`. Refuses to replace existing keys unless `force`.
pub fn write_control(dir: &Path, keys: &ControlKeys, force: bool) -> Result<(), KeyError> {
    std::fs::create_dir_all(dir).map_err(|e| err(dir, format!("cannot create: {e}")))?;
    for name in [CONTROL_KEY, MASTER_KEY] {
        if dir.join(name).exists() && !force {
            return Err(err(&dir.join(name), "exists (pass --force to replace the keys)"));
        }
    }
    let w = |name: &str, what: &str, bytes: &[u8], mode: u32| {
        let path = dir.join(name);
        let text = format!("# aimd-live: {what}\n{}\n", hex(bytes));
        write_file(&path, &text, mode).map_err(|e| err(&path, format!("cannot write: {e}")))
    };
    // The signing key's seed: what `Signing::from_secret` takes back.
    w(
        CONTROL_KEY,
        "the control unit's Ed25519 signing key (secret)",
        &keys.signing.seed(),
        0o600,
    )?;
    w(
        MASTER_KEY,
        "the master key of the agents' report keys (secret)",
        keys.master.expose(),
        0o600,
    )?;
    w(
        CONTROL_PUB,
        "the control unit's Ed25519 public key",
        &keys.signing.public().to_bytes(),
        0o644,
    )
}

/// Writes the key directory of a host of `agents` into `dir`: `control.pub` and
/// `agents.keys` (mode 0600), each agent's key derived from the master key.
pub fn write_agents(dir: &Path, keys: &ControlKeys, agents: Range<u32>) -> Result<(), KeyError> {
    std::fs::create_dir_all(dir).map_err(|e| err(dir, format!("cannot create: {e}")))?;
    let mut text = format!(
        "# aimd-live: report keys of agents {}..{} (secret)\n",
        agents.start, agents.end
    );
    for a in agents {
        let _ = writeln!(text, "{a} {}", hex(report_key(&keys.master, a).expose()));
    }
    let path = dir.join(AGENT_KEYS);
    write_file(&path, &text, 0o600).map_err(|e| err(&path, format!("cannot write: {e}")))?;
    let path = dir.join(CONTROL_PUB);
    let text = format!(
        "# aimd-live: the control unit's Ed25519 public key\n{}\n",
        hex(&keys.signing.public().to_bytes())
    );
    write_file(&path, &text, 0o644).map_err(|e| err(&path, format!("cannot write: {e}")))
}

impl ControlKeys {
    /// A second copy of these keys (a control unit and a test's agents from one keygen).
    pub fn read_from(other: &ControlKeys) -> ControlKeys {
        ControlKeys {
            signing: Signing::from_secret(&Secret::from_bytes(other.signing.seed())),
            master: other.master.clone(),
        }
    }
}
