//! Bad frames: the decoder never panics on any bytes (proptest from a fixed seed; more
//! cases with AIMD_EXPLORE=1), and every class of bad frame is dropped under its reason by
//! the layout check or the signature / tag check, with a flipped byte of a good frame
//! rejected in every position.

use aimd_live::auth::{Secret, Signing, Tagger};
use aimd_live::frame::{Frame, MAX_FRAME, Writer};
use aimd_live::{Counters, Reject};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};

fn cases() -> u32 {
    if std::env::var_os("AIMD_EXPLORE").is_some() {
        200_000
    } else {
        10_000
    }
}

fn runner() -> TestRunner {
    let seed = if std::env::var_os("AIMD_EXPLORE").is_some() {
        let mut b = [0u8; 32];
        getrandom_seed(&mut b);
        b
    } else {
        [7u8; 32]
    };
    TestRunner::new_with_rng(
        Config {
            cases: cases(),
            failure_persistence: None,
            ..Config::default()
        },
        TestRng::from_seed(RngAlgorithm::ChaCha, &seed),
    )
}

fn getrandom_seed(b: &mut [u8; 32]) {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos();
    b[..16].copy_from_slice(&t.to_le_bytes());
    eprintln!("AIMD_EXPLORE seed bytes {:?}", &b[..16]);
}

fn good_report(tagger: &Tagger) -> Vec<u8> {
    let mut w = Writer::new();
    let mut v = [1.5, 0.25, 3.0].into_iter();
    w.report(9, 4, 2, 3, Some(&mut v));
    tagger.append(w.buffer());
    w.as_slice().to_vec()
}

fn good_bits(signing: &Signing) -> Vec<u8> {
    let mut w = Writer::new();
    w.bits(9, 4, &[true, false, true]);
    signing.append(w.buffer());
    w.as_slice().to_vec()
}

#[test]
fn the_decoder_never_panics_and_bounds_every_size() {
    let mut r = runner();
    r.run(&proptest::collection::vec(any::<u8>(), 0..MAX_FRAME + 64), |bytes| {
        match Frame::decode(&bytes) {
            Ok(f) => {
                prop_assert!(bytes.len() <= MAX_FRAME);
                prop_assert_eq!(f.signed_part.len() + f.trailer.len(), bytes.len());
            }
            Err(why) => prop_assert!(Reject::ALL.contains(&why)),
        }
        Ok(())
    })
    .unwrap();
}

#[test]
fn mutated_good_frames_never_panic_and_never_pass_the_tag() {
    let tagger = Tagger::new(&Secret::from_bytes([3; 32]));
    let good = good_report(&tagger);
    let mut r = runner();
    let strategy = (0..good.len(), any::<u8>().prop_filter("a change", |b| *b != 0));
    r.run(&strategy, |(at, x)| {
        let mut bad = good.clone();
        bad[at] ^= x;
        if let Ok(f) = Frame::decode(&bad) {
            prop_assert!(
                !tagger.check(f.signed_part, f.trailer),
                "byte {at} ^ {x} passed the tag"
            );
        }
        Ok(())
    })
    .unwrap();
}

#[test]
fn every_flipped_byte_of_a_bits_frame_is_rejected_and_counted() {
    let signing = Signing::from_secret(&Secret::from_bytes([5; 32]));
    let public = signing.public();
    let good = good_bits(&signing);
    let f = Frame::decode(&good).unwrap();
    assert!(public.check(f.signed_part, f.trailer), "the good frame passes");
    let counters = Counters::default();
    for at in 0..good.len() {
        let mut bad = good.clone();
        bad[at] ^= 0x01;
        match Frame::decode(&bad) {
            Err(why) => counters.reject(why),
            Ok(f) if !public.check(f.signed_part, f.trailer) => counters.reject(Reject::BadAuth),
            Ok(_) => panic!("byte {at} flipped passed the signature"),
        }
    }
    let total: u64 = counters.rejections().iter().map(|(_, c)| c).sum();
    assert_eq!(total, good.len() as u64);
    assert!(counters.rejected(Reject::BadAuth) > 0);
}

#[test]
fn each_class_of_bad_frame_gets_its_reason() {
    let tagger = Tagger::new(&Secret::from_bytes([3; 32]));
    let good = good_report(&tagger);
    assert!(Frame::decode(&good).is_ok());
    let cases: Vec<(&str, Vec<u8>, Reject)> = vec![
        ("empty", vec![], Reject::Truncated),
        ("half a header", good[..12].to_vec(), Reject::Truncated),
        ("no trailer", good[..good.len() - 32].to_vec(), Reject::Truncated),
        ("one byte more", [good.clone(), vec![0]].concat(), Reject::Oversized),
        ("past the largest frame", vec![b'A'; MAX_FRAME + 1], Reject::Oversized),
        (
            "version 2",
            {
                let mut b = good.clone();
                b[4] = 2;
                b
            },
            Reject::UnknownVersion,
        ),
        ("not ours", b"GET / HTTP/1.1\r\n\r\n".to_vec(), Reject::Garbage),
        (
            "unknown kind",
            {
                let mut b = good.clone();
                b[5] = 77;
                b
            },
            Reject::Garbage,
        ),
        (
            "unknown flags",
            {
                let mut b = good.clone();
                b[28] = 3;
                b
            },
            Reject::Garbage,
        ),
        (
            "a NaN demand",
            {
                let mut b = good.clone();
                b[29..37].copy_from_slice(&f64::NAN.to_be_bytes());
                b
            },
            Reject::Garbage,
        ),
        (
            "a negative demand",
            {
                let mut b = good.clone();
                b[29..37].copy_from_slice(&(-1.0f64).to_be_bytes());
                b
            },
            Reject::Garbage,
        ),
        (
            "too many resources",
            {
                let mut b = good.clone();
                b[6..8].copy_from_slice(&1000u16.to_be_bytes());
                b
            },
            Reject::Garbage,
        ),
    ];
    for (what, bytes, want) in cases {
        assert_eq!(Frame::decode(&bytes).err(), Some(want), "{what}");
    }
    // A frame under another agent's key: its layout is good, its tag is not.
    let other = Tagger::new(&Secret::from_bytes([4; 32]));
    let forged = good_report(&other);
    let f = Frame::decode(&forged).unwrap();
    assert!(!tagger.check(f.signed_part, f.trailer));
}
