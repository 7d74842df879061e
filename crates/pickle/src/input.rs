//! A buffered reader that knows its stream position.
//!
//! `std::io::BufReader` does not report how far it has read, and every error of the
//! pickle reader must name a byte offset, so this keeps its own buffer. Large payloads
//! (numpy array bytes) bypass the buffer and go straight into their destination: the
//! bytes of an array are copied exactly once from the reader.

use std::io::{self, Read};

/// Why a text line could not be read.
pub(crate) enum LineError {
    /// The input ended before the newline.
    Eof,
    /// The line is longer than allowed.
    TooLong,
}

pub(crate) struct Input<R> {
    inner: R,
    buf: Box<[u8]>,
    /// Next unread byte in `buf`.
    pos: usize,
    /// Bytes of `buf` holding data.
    filled: usize,
    /// Stream offset of `buf[0]`.
    base: u64,
}

impl<R: Read> Input<R> {
    pub(crate) fn new(inner: R, capacity: usize) -> Self {
        Input {
            inner,
            buf: vec![0u8; capacity.max(64)].into_boxed_slice(),
            pos: 0,
            filled: 0,
            base: 0,
        }
    }

    /// Offset of the next byte to be read.
    pub(crate) fn offset(&self) -> u64 {
        self.base + self.pos as u64
    }

    /// Discards the (fully consumed) buffer and reads more; false at end of input.
    fn refill(&mut self) -> io::Result<bool> {
        self.base += self.filled as u64;
        self.pos = 0;
        self.filled = 0;
        loop {
            match self.inner.read(&mut self.buf) {
                Ok(0) => return Ok(false),
                Ok(n) => {
                    self.filled = n;
                    return Ok(true);
                }
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(e) => return Err(e),
            }
        }
    }

    /// The next byte, or `None` at end of input.
    #[inline]
    pub(crate) fn byte(&mut self) -> io::Result<Option<u8>> {
        if self.pos >= self.filled && !self.refill()? {
            return Ok(None);
        }
        let b = self.buf.get(self.pos).copied();
        self.pos += 1;
        Ok(b)
    }

    /// Exactly `N` bytes, or `None` if the input ends first.
    #[inline]
    pub(crate) fn array<const N: usize>(&mut self) -> io::Result<Option<[u8; N]>> {
        let mut a = [0u8; N];
        if let Some(src) = self.buf.get(self.pos..self.pos + N) {
            if self.pos + N <= self.filled {
                a.copy_from_slice(src);
                self.pos += N;
                return Ok(Some(a));
            }
        }
        let got = self.read_into(&mut a)?;
        Ok((got == N).then_some(a))
    }

    /// Fills `dst`; returns how many bytes were read (less than `dst.len()` only at end
    /// of input).
    pub(crate) fn read_into(&mut self, dst: &mut [u8]) -> io::Result<usize> {
        let mut done = 0;
        while done < dst.len() {
            let rest = &mut dst[done..];
            if self.pos < self.filled {
                let n = rest.len().min(self.filled - self.pos);
                rest[..n].copy_from_slice(&self.buf[self.pos..self.pos + n]);
                self.pos += n;
                done += n;
            } else if rest.len() >= self.buf.len() {
                // Big remainder: read straight into the destination, skipping our buffer.
                self.base += self.filled as u64;
                self.pos = 0;
                self.filled = 0;
                match self.inner.read(rest) {
                    Ok(0) => break,
                    Ok(n) => {
                        self.base += n as u64;
                        done += n;
                    }
                    Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                    Err(e) => return Err(e),
                }
            } else if !self.refill()? {
                break;
            }
        }
        Ok(done)
    }

    /// Reads up to and including `\n` and returns the line without it. At most `max`
    /// bytes before the newline are accepted.
    pub(crate) fn line(&mut self, max: usize) -> io::Result<Result<Vec<u8>, LineError>> {
        let mut line = Vec::new();
        loop {
            if self.pos >= self.filled && !self.refill()? {
                return Ok(Err(LineError::Eof));
            }
            let avail = &self.buf[self.pos..self.filled];
            match avail.iter().position(|&b| b == b'\n') {
                Some(i) => {
                    if line.len() + i > max {
                        return Ok(Err(LineError::TooLong));
                    }
                    line.extend_from_slice(&avail[..i]);
                    self.pos += i + 1;
                    return Ok(Ok(line));
                }
                None => {
                    if line.len() + avail.len() > max {
                        return Ok(Err(LineError::TooLong));
                    }
                    line.extend_from_slice(avail);
                    self.pos = self.filled;
                }
            }
        }
    }
}
