//! The memory limit: every allocation whose size comes from input is estimated and checked
//! here before it is made, so that an absurd size fails fast with an error naming the key,
//! the bytes needed and the limit, instead of aborting the process on allocation failure.
//!
//! The limit defaults to the memory the machine has available ([`MemoryLimit::available`]).
//! A front end sets another one for the work it starts with [`MemoryLimit::scope`]
//! (`aimd-cli --max-memory`, Python's `max_memory=`): the limit is a property of the caller's
//! context, like a resource limit, so the constructors keep their signatures. Each
//! input-sized structure (the agents' costs, a run's state with what it keeps) must fit on
//! its own; the estimates are of the peak a construction reaches, rounded up.

pub use crate::error::human;
use crate::error::{AimdError, Result};
use std::cell::Cell;
use std::fmt;

/// Used when the machine's available memory cannot be read (no `/proc/meminfo`).
pub const FALLBACK_LIMIT: u64 = 4 << 30;

thread_local! {
    /// The limit set by [`MemoryLimit::scope`] on this thread, if any.
    static SCOPED: Cell<Option<MemoryLimit>> = const { Cell::new(None) };
}

/// How many bytes input-sized allocations may take.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MemoryLimit {
    bytes: u64,
    origin: Origin,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Origin {
    /// `MemAvailable` (or a cgroup's remaining memory, when smaller).
    Machine,
    /// Neither could be read.
    Fallback,
    /// Given by the user.
    Given,
}

impl MemoryLimit {
    /// A limit of `bytes` (at least 1).
    pub fn bytes(bytes: u64) -> Self {
        Self {
            bytes: bytes.max(1),
            origin: Origin::Given,
        }
    }

    /// The memory the machine has available now: `MemAvailable` of `/proc/meminfo`, or what
    /// the process's cgroup (v2) still allows when that is less; [`FALLBACK_LIMIT`] when
    /// neither can be read.
    pub fn available() -> Self {
        let meminfo = std::fs::read_to_string("/proc/meminfo")
            .ok()
            .and_then(|t| parse_meminfo(&t));
        let cgroup = cgroup_remaining();
        match (meminfo, cgroup) {
            (None, None) => Self {
                bytes: FALLBACK_LIMIT,
                origin: Origin::Fallback,
            },
            (a, b) => Self {
                bytes: a.unwrap_or(u64::MAX).min(b.unwrap_or(u64::MAX)).max(1),
                origin: Origin::Machine,
            },
        }
    }

    /// The limit in force on this thread: the one set by [`MemoryLimit::scope`], else
    /// [`MemoryLimit::available`].
    pub fn current() -> Self {
        SCOPED.with(Cell::get).unwrap_or_else(Self::available)
    }

    /// Runs `f` with this limit in force on the calling thread (restored afterwards, also
    /// when `f` panics).
    ///
    /// ```
    /// # use aimd_core::{Agents, MemoryLimit};
    /// let err = MemoryLimit::bytes(1 << 20).scope(|| Agents::tourist(1_000_000, 1)).unwrap_err();
    /// assert!(err.to_string().starts_with("agents.count = 1000000 needs"), "{err}");
    /// assert!(Agents::tourist(1_000, 1).is_ok());
    /// ```
    pub fn scope<R>(self, f: impl FnOnce() -> R) -> R {
        struct Restore(Option<MemoryLimit>);
        impl Drop for Restore {
            fn drop(&mut self) {
                SCOPED.with(|s| s.set(self.0));
            }
        }
        let _restore = Restore(SCOPED.with(|s| s.replace(Some(self))));
        f()
    }

    /// Parses a size: bytes (`1073741824`) or a number with a binary unit `K`, `M`, `G`,
    /// `T` (`512M`, `8G`, `1.5G`; `KB`/`KiB`, any case, mean the same). `name` is the
    /// argument named in the error.
    ///
    /// ```
    /// # use aimd_core::MemoryLimit;
    /// assert_eq!(MemoryLimit::parse("--max-memory", "512M")?.get(), 512 << 20);
    /// assert_eq!(MemoryLimit::parse("--max-memory", "1.5g")?.get(), 3 << 29);
    /// assert_eq!(MemoryLimit::parse("--max-memory", "4096")?.get(), 4096);
    /// assert!(MemoryLimit::parse("--max-memory", "lots").is_err());
    /// # Ok::<(), aimd_core::AimdError>(())
    /// ```
    pub fn parse(name: &str, text: &str) -> Result<Self> {
        let expected = "a size in bytes, or a number with a unit K, M, G or T (powers of 1024), e.g. 512M or 8G";
        let bad = || AimdError::parameter(name, format!("{:?}", short(text)), expected);
        let t = text.trim();
        let digits = t.find(|c: char| !(c.is_ascii_digit() || c == '.')).unwrap_or(t.len());
        let (number, unit) = t.split_at(digits);
        let scale: u64 = match unit.trim().to_ascii_lowercase().as_str() {
            "" | "b" => 1,
            "k" | "kb" | "kib" => 1 << 10,
            "m" | "mb" | "mib" => 1 << 20,
            "g" | "gb" | "gib" => 1 << 30,
            "t" | "tb" | "tib" => 1 << 40,
            _ => return Err(bad()),
        };
        let value: f64 = number.parse().map_err(|_| bad())?;
        let bytes = value * scale as f64;
        if !(bytes.is_finite() && bytes >= 1.0 && bytes < u64::MAX as f64) {
            return Err(bad());
        }
        Ok(Self::bytes(bytes as u64))
    }

    /// The limit in bytes.
    pub fn get(&self) -> u64 {
        self.bytes
    }

    /// Fails unless `needed` bytes fit the limit; `key` and `value` name the input that
    /// asks for them (e.g. `agents.tourist.count`, `1000000000000`).
    pub fn check(&self, key: &str, value: impl fmt::Display, needed: u128) -> Result<()> {
        if needed <= u128::from(self.bytes) {
            return Ok(());
        }
        Err(AimdError::Memory {
            name: key.to_string(),
            value: value.to_string(),
            needed,
            limit: self.bytes,
            origin: match self.origin {
                Origin::Machine => "the memory available on this machine",
                Origin::Fallback => "a default: the available memory could not be read",
                Origin::Given => "the limit given",
            },
        })
    }
}

/// [`MemoryLimit::current`]`.check(...)`: the one call every input-sized allocation goes through.
pub fn check(key: &str, value: impl fmt::Display, needed: u128) -> Result<()> {
    MemoryLimit::current().check(key, value, needed)
}

/// `a * b * c ...` in bytes without overflow (saturating at `u128::MAX`).
pub fn product(factors: &[u128]) -> u128 {
    factors.iter().fold(1u128, |acc, &f| acc.saturating_mul(f))
}

/// At most the first 40 characters of `text`: an error quotes a value, never all of it.
fn short(text: &str) -> String {
    match text.char_indices().nth(40) {
        Some((at, _)) => format!("{}...", &text[..at]),
        None => text.to_string(),
    }
}

fn parse_meminfo(text: &str) -> Option<u64> {
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    kb.checked_mul(1024)
}

/// `memory.max - memory.current` of the process's cgroup v2, when it has a limit.
fn cgroup_remaining() -> Option<u64> {
    let own = std::fs::read_to_string("/proc/self/cgroup").ok()?;
    let path = own.lines().find_map(|l| l.strip_prefix("0::"))?.trim();
    let dir = std::path::Path::new("/sys/fs/cgroup").join(path.trim_start_matches('/'));
    let read = |f: &str| -> Option<u64> { std::fs::read_to_string(dir.join(f)).ok()?.trim().parse().ok() };
    let max = read("memory.max")?; // "max" (no limit) does not parse
    Some(max.saturating_sub(read("memory.current").unwrap_or(0)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_sizes_and_rejects_nonsense_naming_the_argument() {
        let p = |s: &str| MemoryLimit::parse("--max-memory", s).map(|l| l.get());
        assert_eq!(p("1").unwrap(), 1);
        assert_eq!(p("64K").unwrap(), 64 << 10);
        assert_eq!(p("512MiB").unwrap(), 512 << 20);
        assert_eq!(p(" 8G ").unwrap(), 8 << 30);
        assert_eq!(p("2t").unwrap(), 2 << 40);
        for bad in ["", "0", "-5G", "G", "1e3", "12X", "nan", "99999999999T"] {
            let e = p(bad).unwrap_err().to_string();
            assert!(e.starts_with("--max-memory = "), "{bad}: {e}");
            assert!(e.contains("512M"), "{bad}: {e}");
        }
    }

    #[test]
    fn check_names_key_value_bytes_and_limit() {
        let l = MemoryLimit::bytes(1000);
        assert!(l.check("x", 1, 1000).is_ok());
        let e = l.check("agents.count", 7, 1001).unwrap_err();
        assert!(e.is_input_error());
        let s = e.to_string();
        assert!(s.starts_with("agents.count = 7 needs"), "{s}");
        assert!(s.contains("1001 bytes") && s.contains("1000 bytes"), "{s}");
        let huge = l.check("n", "big", u128::MAX).unwrap_err().to_string();
        assert!(huge.contains(&u128::MAX.to_string()), "{huge}");
    }

    #[test]
    fn scope_sets_and_restores_the_limit() {
        let outer = MemoryLimit::current();
        let inner = MemoryLimit::bytes(12345).scope(|| {
            let nested = MemoryLimit::bytes(7).scope(MemoryLimit::current);
            assert_eq!(nested.get(), 7);
            MemoryLimit::current()
        });
        assert_eq!(inner.get(), 12345);
        assert_eq!(MemoryLimit::current().origin, outer.origin);
        let r = std::panic::catch_unwind(|| MemoryLimit::bytes(9).scope(|| panic!("inside")));
        assert!(r.is_err());
        assert_ne!(MemoryLimit::current().get(), 9);
    }

    #[test]
    fn the_machine_limit_is_read_and_positive() {
        assert_eq!(
            parse_meminfo("MemTotal: 10 kB\nMemAvailable:   2048 kB\n"),
            Some(2 << 20)
        );
        assert_eq!(parse_meminfo("MemTotal: 10 kB\n"), None);
        let l = MemoryLimit::available();
        assert!(l.get() >= 1);
        if std::path::Path::new("/proc/meminfo").exists() {
            assert_eq!(l.origin, Origin::Machine);
        }
    }

    #[test]
    fn human_sizes() {
        assert_eq!(human(512), "512 bytes");
        assert_eq!(human(3 << 29), "1.5 GiB");
        assert_eq!(product(&[u128::MAX, 2]), u128::MAX);
    }
}
