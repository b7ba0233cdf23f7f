"""The live control unit's Prometheus endpoint, read with prometheus-client's own parser:
every counter is there with its type, the rejected frames by reason, and a datagram of
garbage sent to the control unit shows up as one rejection of reason "garbage"."""

from __future__ import annotations

import socket
import subprocess
import time
import urllib.request

import pytest
from prometheus_client.parser import text_string_to_metric_families


def families(url: str) -> dict:
    with urllib.request.urlopen(url, timeout=5) as r:
        assert r.headers["Content-Type"].startswith("text/plain; version=0.0.4")
        text = r.read().decode()
    return {f.name: f for f in text_string_to_metric_families(text)}


def value(fams: dict, name: str, **labels) -> float:
    for s in fams[name].samples:
        if all(s.labels.get(k) == v for k, v in labels.items()):
            return s.value
    raise KeyError((name, labels))


@pytest.fixture
def server(cli, tmp_path, repo):
    keys = tmp_path / "keys"
    subprocess.run([cli, "keygen", "--out", str(keys)], check=True, capture_output=True)
    proc = subprocess.Popen(
        [cli, "serve", "scenarios/paper.toml", "--listen", "127.0.0.1:0", "--keys", str(keys),
         "--metrics", "127.0.0.1:0", "--start-timeout", "60s", "--out", str(tmp_path / "out")],
        stderr=subprocess.PIPE, text=True, cwd=str(repo),
    )
    udp = metrics = None
    try:
        assert proc.stderr is not None
        while udp is None:
            line = proc.stderr.readline()
            assert line, "serve ended before it said where it listens"
            if "metrics on http://" in line:
                metrics = line.split("metrics on ")[1].strip()
            if "listening on udp " in line:
                udp = line.split("listening on udp ")[1].split()[0]
        yield udp, metrics
    finally:
        proc.kill()
        proc.wait()
        if proc.stderr is not None:
            proc.stderr.close()


def test_the_metrics_parse_and_count_a_garbage_datagram(server):
    udp, url = server
    fams = families(url)
    # prometheus-client drops the _total suffix from a counter family's name.
    assert fams["aimd_frames_rejected"].type == "counter"
    assert fams["aimd_agents_alive"].type == "gauge"
    reasons = {s.labels["reason"] for s in fams["aimd_frames_rejected"].samples}
    assert reasons == {"truncated", "oversized", "unknown_version", "garbage", "bad_auth",
                       "other_session", "replay", "unexpected"}
    assert value(fams, "aimd_frames_rejected", reason="garbage") == 0
    assert value(fams, "aimd_agents_alive") == 0
    host, port = udp.rsplit(":", 1)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.sendto(b"GET / HTTP/1.1\r\n\r\n", (host, int(port)))
        s.sendto(b"AIMD\x02" + bytes(40), (host, int(port)))
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        fams = families(url)
        if value(fams, "aimd_frames_received") >= 2:
            break
        time.sleep(0.05)
    assert value(fams, "aimd_frames_rejected", reason="garbage") == 1
    assert value(fams, "aimd_frames_rejected", reason="unknown_version") == 1
    assert value(fams, "aimd_agents_alive") == 0  # no bad frame changes any state


def test_anything_but_get_metrics_is_not_found(server):
    _, url = server
    with pytest.raises(urllib.error.HTTPError) as e:
        urllib.request.urlopen(url.replace("/metrics", "/other"), timeout=5)
    assert e.value.code == 404
    e.value.close()
