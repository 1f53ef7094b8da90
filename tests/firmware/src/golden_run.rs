//! The golden images' main loop: runs the cases it is given (entries of
//! [`crate::cases::CASES`]) and streams their values to the host over semihosting, then
//! exits through semihosting. Only the cases passed in are linked into an image.
//!
//! Output: for each case, `case NAME`, one 8-hex-digit line per value, `end NAME COUNT`.
//! Exit status 0 when every case ran and every write succeeded.

use crate::cases::Case;
use crate::exit::exit;
use crate::hex_stream::HexStream;

/// Runs `cases` in order and exits.
pub fn golden_main(cases: &[Case]) -> ! {
    exit(run(cases))
}

fn run(cases: &[Case]) -> bool {
    let Ok(mut out) = HexStream::open() else {
        return false;
    };
    let mut ok = true;
    for (name, case) in cases {
        out.bytes(b"case ");
        out.bytes(name.as_bytes());
        out.bytes(b"\n");
        let mut count = 0usize;
        let result = case(&mut |v| {
            out.value(v);
            count += 1;
        });
        if result.is_err() {
            out.bytes(b"error ");
            out.bytes(name.as_bytes());
            out.bytes(b"\n");
            ok = false;
        }
        out.bytes(b"end ");
        out.bytes(name.as_bytes());
        out.bytes(b" ");
        out.decimal(count);
        out.bytes(b"\n");
    }
    out.finish().is_ok() && ok
}
