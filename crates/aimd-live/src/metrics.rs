//! The counters as a Prometheus text endpoint (`GET /metrics`, text format 0.0.4): what a
//! service operator scrapes. A small HTTP/1.1 responder on its own thread: one request per
//! connection, bounded in size and time, anything but `GET /metrics` answered 404.

use crate::counters::Counters;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::Arc;
use std::sync::atomic::AtomicU64;
use std::time::Duration;

/// Largest request read.
const MAX_REQUEST: usize = 8 << 10;

/// The counters in the Prometheus text format.
///
/// ```
/// # use aimd_live::{Counters, Reject};
/// let c = Counters::default();
/// c.reject(Reject::BadAuth);
/// let text = aimd_live::metrics::render(&c);
/// assert!(text.contains("aimd_frames_rejected_total{reason=\"bad_auth\"} 1\n"));
/// ```
pub fn render(c: &Counters) -> String {
    let mut s = String::new();
    s.push_str("# HELP aimd_frames_rejected_total Frames dropped, by reason (none changed any state).\n");
    s.push_str("# TYPE aimd_frames_rejected_total counter\n");
    for (name, v) in c.rejections() {
        s.push_str(&format!("aimd_frames_rejected_total{{reason=\"{name}\"}} {v}\n"));
    }
    let all: [(&str, &str, &str, &AtomicU64); 13] = [
        (
            "aimd_frames_received_total",
            "counter",
            "Frames received.",
            &c.frames_in,
        ),
        ("aimd_frames_sent_total", "counter", "Frames sent.", &c.frames_out),
        ("aimd_bytes_received_total", "counter", "Bytes received.", &c.bytes_in),
        ("aimd_bytes_sent_total", "counter", "Bytes sent.", &c.bytes_out),
        ("aimd_agents_alive", "gauge", "Agents in the run now.", &c.agents_alive),
        ("aimd_agent_joins_total", "counter", "Agents that joined.", &c.joins),
        (
            "aimd_agent_leaves_total",
            "counter",
            "Agents that left (goodbye or timeout).",
            &c.leaves,
        ),
        (
            "aimd_agent_timeouts_total",
            "counter",
            "Agents that timed out.",
            &c.timeouts,
        ),
        (
            "aimd_reports_late_total",
            "counter",
            "Reports that came late.",
            &c.reports_late,
        ),
        (
            "aimd_reports_missing_total",
            "counter",
            "Agent-steps without a report in time.",
            &c.reports_missing,
        ),
        (
            "aimd_bits_resent_total",
            "counter",
            "Bits frames sent again.",
            &c.resends,
        ),
        ("aimd_step", "gauge", "The step the run is at.", &c.step),
        (
            "aimd_bits_missed_total",
            "counter",
            "Steps whose bits came too late (agents).",
            &c.bits_missed,
        ),
    ];
    for (name, kind, help, v) in all {
        s.push_str(&format!(
            "# HELP {name} {help}\n# TYPE {name} {kind}\n{name} {}\n",
            Counters::get(v)
        ));
    }
    s
}

/// Serves `/metrics` on `addr` from a thread of its own; returns the bound address (port 0:
/// a free one).
pub fn serve(addr: SocketAddr, counters: Arc<Counters>) -> std::io::Result<SocketAddr> {
    let listener = TcpListener::bind(addr)?;
    let local = listener.local_addr()?;
    std::thread::Builder::new().name("aimd-metrics".into()).spawn(move || {
        for stream in listener.incoming().flatten() {
            let _ = answer(stream, &counters);
        }
    })?;
    Ok(local)
}

fn answer(mut stream: TcpStream, counters: &Counters) -> std::io::Result<()> {
    stream.set_read_timeout(Some(Duration::from_secs(2)))?;
    stream.set_write_timeout(Some(Duration::from_secs(2)))?;
    let mut buf = vec![0u8; MAX_REQUEST];
    let mut len = 0;
    while len < buf.len() && !buf[..len].windows(4).any(|w| w == b"\r\n\r\n") {
        let got = stream.read(&mut buf[len..])?;
        if got == 0 {
            break;
        }
        len += got;
    }
    let line = buf[..len].split(|&b| b == b'\r').next().unwrap_or_default();
    let (status, body) = if line.starts_with(b"GET /metrics ") || line == b"GET /metrics" {
        ("200 OK", render(counters))
    } else {
        ("404 Not Found", "only GET /metrics is served here\n".to_string())
    };
    let head = format!(
        "HTTP/1.1 {status}\r\nContent-Type: text/plain; version=0.0.4; charset=utf-8\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
        body.len()
    );
    stream.write_all(head.as_bytes())?;
    stream.write_all(body.as_bytes())
}
