//! The MCAP records the reader uses (Schema, Channel, Message, Metadata), parsed here with
//! every length prefix checked against the record's own bytes, and a check of the chunk
//! framing the `mcap` crate's linear reader relies on.
//!
//! The `mcap` crate's record parser sizes a string or map by its claimed length before reading
//! it, so a 22-byte record claiming a 775 MB string made it allocate 775 MB; and its linear
//! reader subtracts each record's length from what is left of an uncompressed chunk without a
//! check, so a record running past its chunk's end wrapped the count around. Both come from
//! the bytes of a file, so both are checked here first and refused as a corrupted file.

use super::error::LogError;
use std::collections::BTreeMap;

/// One record the reader uses; every other opcode is `Other`.
#[derive(Debug)]
pub(crate) enum Record<'a> {
    Schema {
        id: u16,
        name: String,
    },
    Channel {
        id: u16,
        schema_id: u16,
        topic: String,
        message_encoding: String,
    },
    Message {
        channel_id: u16,
        log_time: u64,
        data: &'a [u8],
    },
    Metadata {
        name: String,
        metadata: BTreeMap<String, String>,
    },
    Other,
}

/// A cursor over one record's body; every read is bounded by the body.
struct Body<'a> {
    b: &'a [u8],
    pos: usize,
    what: &'static str,
}

impl<'a> Body<'a> {
    fn take(&mut self, n: usize, field: &str) -> Result<&'a [u8], LogError> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.b.len());
        let Some(end) = end else {
            return Err(LogError::Corrupted(format!(
                "{} record: {field} needs {n} bytes at byte {}, but the record has {}",
                self.what,
                self.pos,
                self.b.len()
            )));
        };
        let s = &self.b[self.pos..end];
        self.pos = end;
        Ok(s)
    }
    fn array<const N: usize>(&mut self, field: &str) -> Result<[u8; N], LogError> {
        let s = self.take(N, field)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        Ok(a)
    }
    fn u16(&mut self, field: &str) -> Result<u16, LogError> {
        Ok(u16::from_le_bytes(self.array(field)?))
    }
    fn u32(&mut self, field: &str) -> Result<u32, LogError> {
        Ok(u32::from_le_bytes(self.array(field)?))
    }
    fn u64(&mut self, field: &str) -> Result<u64, LogError> {
        Ok(u64::from_le_bytes(self.array(field)?))
    }
    fn string(&mut self, field: &str) -> Result<String, LogError> {
        let n = self.u32(field)? as usize;
        let s = self.take(n, field)?;
        String::from_utf8(s.to_vec())
            .map_err(|_| LogError::Corrupted(format!("{} record: {field} is not UTF-8", self.what)))
    }
    fn map(&mut self, field: &str) -> Result<BTreeMap<String, String>, LogError> {
        let n = self.u32(field)? as usize;
        let mut inner = Body {
            b: self.take(n, field)?,
            pos: 0,
            what: self.what,
        };
        let mut m = BTreeMap::new();
        while inner.pos < inner.b.len() {
            let k = inner.string(field)?;
            let v = inner.string(field)?;
            m.insert(k, v);
        }
        Ok(m)
    }
}

const OP_SCHEMA: u8 = 0x03;
const OP_CHANNEL: u8 = 0x04;
const OP_MESSAGE: u8 = 0x05;
const OP_CHUNK: u8 = 0x06;
const OP_FOOTER: u8 = 0x02;
const OP_METADATA: u8 = 0x0C;

/// Parses one record body (the bytes after opcode and length).
pub(crate) fn parse(opcode: u8, data: &[u8]) -> Result<Record<'_>, LogError> {
    let what = match opcode {
        OP_SCHEMA => "schema",
        OP_CHANNEL => "channel",
        OP_MESSAGE => "message",
        OP_METADATA => "metadata",
        _ => return Ok(Record::Other),
    };
    let mut r = Body {
        b: data,
        pos: 0,
        what,
    };
    Ok(match opcode {
        OP_SCHEMA => {
            let id = r.u16("id")?;
            let name = r.string("name")?;
            r.string("encoding")?;
            let n = r.u32("data")? as usize;
            r.take(n, "data")?;
            Record::Schema { id, name }
        }
        OP_CHANNEL => {
            let id = r.u16("id")?;
            let schema_id = r.u16("schema id")?;
            let topic = r.string("topic")?;
            let message_encoding = r.string("message encoding")?;
            r.map("metadata")?;
            Record::Channel {
                id,
                schema_id,
                topic,
                message_encoding,
            }
        }
        OP_MESSAGE => {
            let channel_id = r.u16("channel id")?;
            let _sequence = r.u32("sequence")?;
            let log_time = r.u64("log time")?;
            let _publish_time = r.u64("publish time")?;
            Record::Message {
                channel_id,
                log_time,
                data: &data[r.pos..],
            }
        }
        _ => Record::Metadata {
            name: r.string("name")?,
            metadata: r.map("metadata")?,
        },
    })
}

/// Checks that the records inside every uncompressed chunk end within the chunk, also in a
/// chunk cut short by the end of the file (the linear reader streams such a chunk's records
/// before it notices the file ends). Chunks with a malformed header, and records that run
/// past the end of the file inside their chunk, are left to the linear reader (it reports
/// them as corruption or truncation).
pub(crate) fn check_chunks(bytes: &[u8]) -> Result<(), LogError> {
    let mut pos = mcap::MAGIC.len();
    while let (Some(&opcode), Some(len)) = (bytes.get(pos), u64_at(bytes, pos + 1)) {
        if opcode == OP_FOOTER {
            return Ok(());
        }
        let body = pos + 9;
        let end = usize::try_from(len).ok().and_then(|l| body.checked_add(l));
        if opcode == OP_CHUNK {
            let avail = end.map_or(bytes.len(), |e| e.min(bytes.len()));
            check_chunk(bytes.get(body..avail).unwrap_or(&[]), pos)?;
        }
        match end {
            Some(e) if e <= bytes.len() => pos = e,
            _ => return Ok(()),
        }
    }
    Ok(())
}

fn u64_at(b: &[u8], at: usize) -> Option<u64> {
    Some(u64::from_le_bytes(
        b.get(at..at.checked_add(8)?)?.try_into().ok()?,
    ))
}

/// One chunk's body (as far as the file has it): start, end, uncompressed size, CRC,
/// compression, records length, records.
fn check_chunk(b: &[u8], at: usize) -> Result<(), LogError> {
    let mut r = Body {
        b,
        pos: 0,
        what: "chunk",
    };
    let head = (|| -> Result<(String, u64), LogError> {
        r.take(28, "header")?;
        let compression = r.string("compression")?;
        Ok((compression, r.u64("records length")?))
    })();
    let Ok((compression, claimed)) = head else {
        return Ok(());
    };
    if !compression.is_empty() {
        return Ok(());
    }
    let records = &b[r.pos..];
    let mut pos = 0u64;
    while pos < claimed {
        let start = usize::try_from(pos).unwrap_or(usize::MAX);
        // Where the record ends by its own length field (None: the file ends first).
        let end = match records.get(start..).and_then(|rest| u64_at(rest, 1)) {
            Some(len) => pos.checked_add(9).and_then(|p| p.checked_add(len)),
            None if claimed - pos < 9 => None,
            None => return Ok(()),
        };
        match end {
            Some(e) if e <= claimed => pos = e,
            _ => {
                return Err(LogError::Corrupted(format!(
                    "the chunk at byte {at}: the record at byte {pos} of its {claimed} record bytes runs past the chunk's end"
                )))
            }
        }
        if usize::try_from(pos).map_or(true, |p| p > records.len()) {
            return Ok(());
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_string_longer_than_its_record_is_refused_before_any_allocation() {
        // A schema record claiming a 0x2E312E30-byte (775 MB) name in 10 bytes.
        let body = [1, 0, 0x30, 0x2E, 0x31, 0x2E, b'a', b'b', b'c', b'd'];
        let e = parse(OP_SCHEMA, &body).unwrap_err();
        assert!(
            e.to_string().contains(
                "schema record: name needs 774975024 bytes at byte 6, but the record has 10"
            ),
            "{e}"
        );
    }

    #[test]
    fn records_parse_as_the_writer_writes_them() {
        let mut m = vec![
            7, 0, 2, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
        ];
        m[6] = 42;
        m.extend_from_slice(b"xyz");
        match parse(OP_MESSAGE, &m).unwrap() {
            Record::Message {
                channel_id,
                log_time,
                data,
            } => {
                assert_eq!((channel_id, log_time, data), (7, 42, &b"xyz"[..]));
            }
            other => panic!("{other:?}"),
        }
        let mut meta = Vec::new();
        meta.extend_from_slice(&4u32.to_le_bytes());
        meta.extend_from_slice(b"name");
        let mut entries = Vec::new();
        for s in ["k", "v"] {
            entries.extend_from_slice(&(s.len() as u32).to_le_bytes());
            entries.extend_from_slice(s.as_bytes());
        }
        meta.extend_from_slice(&(entries.len() as u32).to_le_bytes());
        meta.extend_from_slice(&entries);
        match parse(OP_METADATA, &meta).unwrap() {
            Record::Metadata { name, metadata } => {
                assert_eq!(name, "name");
                assert_eq!(metadata.get("k").map(String::as_str), Some("v"));
            }
            other => panic!("{other:?}"),
        }
        assert!(matches!(parse(0x01, &[0xFF; 3]).unwrap(), Record::Other));
    }
}
