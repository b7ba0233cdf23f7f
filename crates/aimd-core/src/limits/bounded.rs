//! Reading input files with a bound on their size and on the length of a line, so that a
//! file that never ends (`/dev/zero`, a pipe) or a line without an end fails fast with a
//! clear error instead of being read into memory.

use crate::error::{AimdError, Result};
use std::io::{self, Read};
use std::path::Path;

/// Longest line accepted in an input CSV (a term line needs well under 100 bytes).
pub const MAX_CSV_LINE: usize = 4096;

/// Longest scenario file accepted, whatever the memory limit.
pub const MAX_SCENARIO_BYTES: u64 = 256 << 20;

/// The largest scenario text read under the [`MemoryLimit`](crate::MemoryLimit) in force:
/// parsing takes a small multiple of the text, so a sixteenth of the limit, and at most
/// [`MAX_SCENARIO_BYTES`].
pub fn max_scenario_bytes() -> u64 {
    (crate::MemoryLimit::current().get() / 16).min(MAX_SCENARIO_BYTES)
}

/// Which bound a read crossed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exceeded {
    /// The file is longer than the size bound (bytes).
    Size(u64),
    /// A line is longer than the line bound.
    Line {
        /// The line (1-based).
        line: u64,
        /// The bound in bytes.
        max: usize,
    },
}

impl std::fmt::Display for Exceeded {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            Exceeded::Size(max) => write!(f, "the file is longer than {max} bytes"),
            Exceeded::Line { line, max } => write!(f, "line {line} is longer than {max} bytes"),
        }
    }
}

impl std::error::Error for Exceeded {}

/// A reader that fails with an [`Exceeded`] inside an [`io::Error`] once more than
/// `max_size` bytes were read or a line grows past `max_line` bytes.
pub struct Bounded<R> {
    inner: R,
    max_size: u64,
    max_line: usize,
    read: u64,
    line: u64,
    line_len: usize,
}

impl<R: Read> Bounded<R> {
    /// Wraps `inner`.
    pub fn new(inner: R, max_size: u64, max_line: usize) -> Self {
        Self {
            inner,
            max_size,
            max_line,
            read: 0,
            line: 1,
            line_len: 0,
        }
    }
}

impl<R: Read> Read for Bounded<R> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let got = self.inner.read(buf)?;
        self.read += got as u64;
        if self.read > self.max_size {
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                Exceeded::Size(self.max_size),
            ));
        }
        for &b in &buf[..got] {
            if b == b'\n' {
                self.line += 1;
                self.line_len = 0;
            } else {
                self.line_len += 1;
                if self.line_len > self.max_line {
                    return Err(io::Error::new(
                        io::ErrorKind::InvalidData,
                        Exceeded::Line {
                            line: self.line,
                            max: self.max_line,
                        },
                    ));
                }
            }
        }
        Ok(got)
    }
}

/// The [`Exceeded`] inside an I/O error, if that is what it is.
pub fn exceeded(e: &io::Error) -> Option<Exceeded> {
    e.get_ref()?.downcast_ref::<Exceeded>().copied()
}

/// Reads a whole text file of at most `max_size` bytes (regular files are checked by their
/// length before anything is read).
pub fn read_text(path: &Path, max_size: u64) -> Result<String> {
    let io_err = |source: io::Error| AimdError::Io {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::open(path).map_err(io_err)?;
    let too_long = |max: u64| AimdError::input(path.display().to_string(), format!("{}", Exceeded::Size(max)));
    if let Ok(meta) = file.metadata()
        && meta.is_file()
        && meta.len() > max_size
    {
        return Err(too_long(max_size));
    }
    let mut text = String::new();
    match Bounded::new(file, max_size, usize::MAX).read_to_string(&mut text) {
        Ok(_) => Ok(text),
        Err(e) if exceeded(&e).is_some() => Err(too_long(max_size)),
        Err(e) => Err(io_err(e)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stops_at_the_size_and_line_bounds() {
        let mut s = String::new();
        let e = Bounded::new("ab\ncd\n".as_bytes(), 4, 100)
            .read_to_string(&mut s)
            .unwrap_err();
        assert_eq!(exceeded(&e), Some(Exceeded::Size(4)));
        let e = Bounded::new("ab\ncdefg\n".as_bytes(), 100, 3)
            .read_to_string(&mut s)
            .unwrap_err();
        assert_eq!(exceeded(&e), Some(Exceeded::Line { line: 2, max: 3 }));
        let mut ok = String::new();
        Bounded::new("abc\ndef\n".as_bytes(), 8, 3)
            .read_to_string(&mut ok)
            .unwrap();
        assert_eq!(ok, "abc\ndef\n");
    }

    #[cfg(unix)]
    #[test]
    fn an_endless_file_fails_fast() {
        let e = read_text(Path::new("/dev/zero"), 1 << 20).unwrap_err();
        assert!(e.is_input_error());
        assert!(e.to_string().contains("longer than 1048576 bytes"), "{e}");
    }
}
