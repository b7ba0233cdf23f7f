//! A Mosquitto broker of one's own on a loopback port, for tests, benchmarks and trials: a
//! generated configuration in a fresh directory, `mosquitto` started on a free port, ready
//! once it accepts connections, stopped (and its directory removed) when dropped. Debian's
//! package `mosquitto` provides the binary (`scripts/mqtt-deps.sh` installs it).

use std::io::{self, Read};
use std::net::{Ipv4Addr, SocketAddr, TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A running broker.
#[derive(Debug)]
pub struct Mosquitto {
    child: Option<Child>,
    port: u16,
    dir: PathBuf,
    config: PathBuf,
}

/// Where `mosquitto` is: on the `PATH`, else where Debian puts it (`/usr/sbin`).
pub fn binary() -> Option<PathBuf> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path)
        .chain([PathBuf::from("/usr/sbin"), PathBuf::from("/usr/local/sbin")])
        .map(|d| d.join("mosquitto"))
        .find(|p| p.is_file())
}

fn free_port() -> io::Result<u16> {
    Ok(TcpListener::bind((Ipv4Addr::LOCALHOST, 0))?.local_addr()?.port())
}

impl Mosquitto {
    /// Starts a broker on a free loopback port; `extra` is appended to its configuration,
    /// after the listener (TLS files, `password_file`, `allow_anonymous false`, ...;
    /// anonymous clients are allowed unless it says otherwise).
    pub fn start(extra: &str) -> io::Result<Self> {
        let bin = binary().ok_or_else(|| {
            io::Error::new(
                io::ErrorKind::NotFound,
                "mosquitto is not installed: `bash scripts/mqtt-deps.sh` installs it (Debian: apt-get install mosquitto)",
            )
        })?;
        let unique = format!("aimd-mosquitto-{}-{:x}", std::process::id(), rand_tag());
        let dir = std::env::temp_dir().join(unique);
        std::fs::create_dir_all(&dir)?;
        let port = free_port()?;
        let config = dir.join("mosquitto.conf");
        let anonymous = if extra.contains("allow_anonymous") {
            ""
        } else {
            "allow_anonymous true\n"
        };
        std::fs::write(
            &config,
            format!(
                "# Written by aimd_live::mosquitto for one test or benchmark.\n\
                 per_listener_settings false\n\
                 persistence false\n\
                 user root\n\
                 max_packet_size 65536\n\
                 set_tcp_nodelay true\n\
                 log_dest file {}\n\
                 log_type error\nlog_type warning\nlog_type notice\n\
                 listener {port} 127.0.0.1\n{anonymous}{extra}\n",
                dir.join("mosquitto.log").display()
            ),
        )?;
        let mut me = Self {
            child: None,
            port,
            dir,
            config,
        };
        me.launch(&bin)?;
        Ok(me)
    }

    fn launch(&mut self, bin: &Path) -> io::Result<()> {
        let child = Command::new(bin)
            .arg("-c")
            .arg(&self.config)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()?;
        self.child = Some(child);
        self.wait_ready()
    }

    /// Waits until the port accepts connections (the broker's readiness), or fails with what
    /// it logged.
    fn wait_ready(&mut self) -> io::Result<()> {
        let deadline = Instant::now() + Duration::from_secs(20);
        let at = SocketAddr::from((Ipv4Addr::LOCALHOST, self.port));
        loop {
            if TcpStream::connect_timeout(&at, Duration::from_millis(200)).is_ok() {
                return Ok(());
            }
            let child = self.child.as_mut().expect("launched");
            if let Some(status) = child.try_wait()? {
                let mut err = String::new();
                if let Some(mut e) = child.stderr.take() {
                    let _ = e.read_to_string(&mut err);
                }
                return Err(io::Error::other(format!(
                    "mosquitto -c {} exited ({status}) before it listened on port {}: {}{}",
                    self.config.display(),
                    self.port,
                    err.trim(),
                    self.log()
                )));
            }
            if Instant::now() >= deadline {
                return Err(io::Error::other(format!(
                    "mosquitto did not listen on port {} within 20 s{}",
                    self.port,
                    self.log()
                )));
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    fn log(&self) -> String {
        std::fs::read_to_string(self.dir.join("mosquitto.log"))
            .map_or(String::new(), |l| format!("; its log: {}", l.trim()))
    }

    /// The port it listens on (127.0.0.1).
    pub fn port(&self) -> u16 {
        self.port
    }

    /// Its directory (the configuration and the log; files for `extra` may go there too).
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Stops it (the port is free again); [`restart`](Self::restart) starts it anew.
    pub fn stop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    /// Starts it again on the same port with the same configuration.
    pub fn restart(&mut self) -> io::Result<()> {
        self.stop();
        let bin = binary().ok_or_else(|| io::Error::new(io::ErrorKind::NotFound, "mosquitto is gone"))?;
        self.launch(&bin)
    }

    /// Whether it runs.
    pub fn running(&mut self) -> bool {
        self.child.as_mut().is_some_and(|c| matches!(c.try_wait(), Ok(None)))
    }
}

fn rand_tag() -> u128 {
    crate::auth::Secret::random().map_or(0, |s| {
        u128::from(u64::from_be_bytes(s.expose()[..8].try_into().expect("8")))
    })
}

impl Drop for Mosquitto {
    fn drop(&mut self) {
        self.stop();
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}
