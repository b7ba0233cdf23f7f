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

/// Seeds of random scenarios for the test recorded in `proptest-regressions/<name>.seeds`:
/// first the seeds listed in that committed file (one per line, `#` starts a comment: past
/// failures, replayed on every run), then `0..count` in CI; with `AIMD_EXPLORE=1`, twenty
/// times as many fresh ones instead of `0..count`. Tests name the seed in their messages; a
/// seed that fails goes into the file with its fix.
#[allow(dead_code)]
pub fn seeds(name: &str, count: u64) -> Vec<u64> {
    let path = format!("{}/proptest-regressions/{name}.seeds", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e} (the file is committed)"));
    let mut seeds: Vec<u64> = text
        .lines()
        .map(|l| l.split('#').next().unwrap_or("").trim())
        .filter(|l| !l.is_empty())
        .map(|l| l.parse().unwrap_or_else(|e| panic!("{path}: {l:?}: {e}")))
        .collect();
    if explore() {
        use std::hash::BuildHasher;
        let fresh = std::collections::hash_map::RandomState::new();
        seeds.extend((0..count * u64::from(EXPLORE_FACTOR)).map(|i| fresh.hash_one(i)));
    } else {
        seeds.extend(0..count);
    }
    seeds
}

/// `count` 31-bit hold-out seeds drawn by SplitMix64 from `key`: the same draws as
/// `hold_out_seeds` of `scripts/holdout.py`. A documented number is chosen (settings, margins)
/// on one set of draws and checked again on such a set, which played no part in the choice;
/// the docs name the key of each set.
#[allow(dead_code)]
pub fn hold_out_seeds(key: u64, count: usize) -> Vec<u64> {
    let mut state = key;
    (0..count)
        .map(|_| {
            state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            (z ^ (z >> 31)) >> 33
        })
        .collect()
}

/// `f` on a pool of its own with `threads` worker threads: the thread-count independence
/// tests compare answers computed this way on 1 and 2 threads.
#[allow(dead_code)]
pub fn on_threads<R: Send>(threads: usize, f: impl FnOnce() -> R + Send) -> R {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("a thread pool")
        .install(f)
}

/// `f(p, shard)` for each shard `p` of `n` agents split `parts` ways ([`shard_ranges`]), each
/// on a thread of its own, the shards combining through one [`ThreadGroup`]: what each
/// returned, in shard order.
///
/// [`shard_ranges`]: aimd_core::shard_ranges
/// [`ThreadGroup`]: aimd_core::ThreadGroup
#[allow(dead_code)]
pub fn in_shards<R: Send>(n: usize, parts: usize, f: impl Fn(usize, aimd_core::Shard) -> R + Sync) -> Vec<R> {
    let group = aimd_core::ThreadGroup::new(parts);
    let f = &f;
    std::thread::scope(|scope| {
        let handles: Vec<_> = aimd_core::shard_ranges(n, parts)
            .into_iter()
            .enumerate()
            .map(|(p, agents)| {
                let shard = aimd_core::Shard {
                    agents,
                    group: group.clone(),
                };
                scope.spawn(move || f(p, shard))
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    })
}
