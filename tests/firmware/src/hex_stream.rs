//! Buffered output of u32 values as hex lines over semihosting.
//!
//! Every semihosting call traps into the debugger (here QEMU), so values are batched into
//! writes of about 1 KB instead of one call per value.

use cortex_m_semihosting::hio::{self, HostStream};

/// Bytes per semihosting write.
const CAPACITY: usize = 1024;

/// A write failed: the host closed the stream, or semihosting is not enabled.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HostWriteError;

/// Hex-line writer to the host's stdout (not `Debug`: the host stream is not).
pub struct HexStream {
    out: HostStream,
    buf: [u8; CAPACITY],
    len: usize,
    failed: bool,
}

const HEX: &[u8; 16] = b"0123456789abcdef";

impl HexStream {
    /// Opens the host's stdout.
    pub fn open() -> Result<Self, HostWriteError> {
        let out = hio::hstdout().map_err(|()| HostWriteError)?;
        Ok(Self {
            out,
            buf: [0; CAPACITY],
            len: 0,
            failed: false,
        })
    }

    /// Appends raw bytes (flushing first when they do not fit).
    pub fn bytes(&mut self, bytes: &[u8]) {
        if self.len + bytes.len() > CAPACITY {
            self.flush();
        }
        match self.buf.get_mut(self.len..self.len + bytes.len()) {
            Some(dst) => {
                dst.copy_from_slice(bytes);
                self.len += bytes.len();
            }
            // Longer than the whole buffer: write it through.
            None => {
                if self.out.write_all(bytes).is_err() {
                    self.failed = true;
                }
            }
        }
    }

    /// Appends one value as 8 lower-case hex digits and a newline.
    pub fn value(&mut self, v: u32) {
        let mut line = [b'\n'; 9];
        for (i, d) in line.iter_mut().take(8).enumerate() {
            let nibble = (v >> (28 - 4 * i)) & 0xf;
            *d = HEX.get(nibble as usize).copied().unwrap_or(b'?');
        }
        self.bytes(&line);
    }

    /// Appends a decimal number (for the end markers).
    pub fn decimal(&mut self, mut v: usize) {
        let mut digits = [0u8; 20];
        let mut start = digits.len();
        for slot in digits.iter_mut().rev() {
            *slot = b'0' + (v % 10) as u8;
            start -= 1;
            v /= 10;
            if v == 0 {
                break;
            }
        }
        let mut tmp = [0u8; 20];
        let n = digits.len() - start;
        if let (Some(t), Some(d)) = (tmp.get_mut(..n), digits.get(start..)) {
            t.copy_from_slice(d);
        }
        self.bytes(tmp.get(..n).unwrap_or(&[]));
    }

    /// Writes out what is buffered.
    pub fn flush(&mut self) {
        if let Some(pending) = self.buf.get(..self.len) {
            if self.out.write_all(pending).is_err() {
                self.failed = true;
            }
        }
        self.len = 0;
    }

    /// Flushes and reports whether every write succeeded.
    pub fn finish(mut self) -> Result<(), HostWriteError> {
        self.flush();
        if self.failed {
            Err(HostWriteError)
        } else {
            Ok(())
        }
    }
}
