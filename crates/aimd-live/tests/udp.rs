//! The UDP transport moves whole frames between many endpoints, round after round.

use aimd_live::transport::{Batch, Peer, Transport, Udp};
use std::time::{Duration, Instant};

#[test]
fn many_endpoints_receive_every_round() {
    let mut hub = Udp::bind("127.0.0.1:0".parse().unwrap(), 1).unwrap();
    let mut many = Udp::bind("127.0.0.1:0".parse().unwrap(), 60).unwrap();
    for round in 0..50u8 {
        let mut out = Batch::new();
        for e in 0..60 {
            out.push(0, Peer::Udp(many.local_addr(e)), &[round, e as u8]);
        }
        hub.send(&out).unwrap();
        let mut got = vec![false; 60];
        let deadline = Instant::now() + Duration::from_secs(5);
        while !got.iter().all(|&g| g) && Instant::now() < deadline {
            let mut inbox = Batch::new();
            many.recv(&mut inbox, deadline).unwrap();
            for it in inbox.items() {
                assert_eq!(inbox.bytes(it), &[round, it.endpoint as u8]);
                got[it.endpoint as usize] = true;
            }
        }
        assert!(got.iter().all(|&g| g), "round {round}: {got:?}");
        // And back: every endpoint to the hub.
        let mut out = Batch::new();
        for e in 0..60 {
            out.push(e, Peer::Udp(hub.local_addr(0)), &[round, e as u8]);
        }
        many.send(&out).unwrap();
        let mut n = 0;
        while n < 60 && Instant::now() < deadline {
            let mut inbox = Batch::new();
            hub.recv(&mut inbox, deadline).unwrap();
            n += inbox.items().len();
        }
        assert_eq!(n, 60, "round {round}");
    }
}
