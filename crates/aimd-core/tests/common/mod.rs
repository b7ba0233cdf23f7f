//! Shared by the randomized test files: one proptest configuration and one list of
//! scenario seeds for the whole crate. Each test file uses part of it (hence the
//! `dead_code` allowances).

use proptest::test_runner::{Config, FileFailurePersistence, RngAlgorithm, RngSeed};

/// Fixed seed of the CI runs: the same cases on every machine and every run.
const CI_SEED: u64 = 0x00A1_4D5E_ED11;

/// How many times more cases the exploratory mode draws.
const EXPLORE_FACTOR: u32 = 20;

/// Whether `AIMD_EXPLORE=1` asks for the long exploratory mode (more cases, fresh seeds).
#[allow(dead_code)]
pub fn explore() -> bool {
    std::env::var("AIMD_EXPLORE").is_ok_and(|v| v == "1")
}

/// The proptest configuration of the randomized tests in `file` (a name under
/// `proptest-regressions/`): `cases` cases from a fixed seed, the committed regressions file
/// replayed first; with `AIMD_EXPLORE=1`, twenty times more cases from a fresh seed (new
/// failures are appended to the same file, to be committed with their fix).
#[allow(dead_code)]
pub fn proptest_config(file: &'static str, cases: u32) -> Config {
    let explore = explore();
    Config {
        cases: if explore { cases * EXPLORE_FACTOR } else { cases },
        rng_algorithm: RngAlgorithm::ChaCha,
        rng_seed: if explore {
            RngSeed::Random
        } else {
            RngSeed::Fixed(CI_SEED)
        },
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct(file))),
        ..Config::default()
    }
}

/// Seeds of random scenarios: `0..count` in CI; with `AIMD_EXPLORE=1`, twenty times as
/// many fresh ones (tests name the seed in their messages, so a failure can be replayed).
#[allow(dead_code)]
pub fn seeds(count: u64) -> Vec<u64> {
    if explore() {
        use std::hash::BuildHasher;
        let fresh = std::collections::hash_map::RandomState::new();
        (0..count * u64::from(EXPLORE_FACTOR))
            .map(|i| fresh.hash_one(i))
            .collect()
    } else {
        (0..count).collect()
    }
}
