//! Where the chunks of a pass run: on the calling thread for small runs, else on the run's
//! own thread pool (`threads` set) or rayon's global one. The chunking is the same either
//! way, so are the results.

use crate::engine::kernel::CHUNK;
use crate::error::{AimdError, Result};
use std::sync::Arc;

/// Below this many agents a column is processed on the calling thread: rayon's fork/join
/// costs more than the work.
pub(crate) const PARALLEL_MIN_AGENTS: usize = 16 * CHUNK;

/// The threads a run's passes use.
#[derive(Debug, Clone, Default)]
pub(crate) struct Workers {
    pool: Option<Arc<rayon::ThreadPool>>,
}

impl Workers {
    /// A pool of `threads` workers, or rayon's global pool (`None`).
    pub fn new(threads: Option<usize>) -> Result<Self> {
        let pool = match threads {
            Some(t) => Some(Arc::new(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(t)
                    .build()
                    .map_err(|e| AimdError::input("threads", format!("cannot start {t} worker threads: {e}")))?,
            )),
            None => None,
        };
        Ok(Self { pool })
    }

    /// Whether a pass over `n` agents is worth splitting over threads.
    #[inline]
    pub fn parallel(n: usize) -> bool {
        n >= PARALLEL_MIN_AGENTS
    }

    /// Runs `f` in the run's own pool when it has one, else in rayon's global pool.
    pub fn install<R: Send>(&self, f: impl FnOnce() -> R + Send) -> R {
        match self.pool.as_deref() {
            Some(p) => p.install(f),
            None => f(),
        }
    }
}
