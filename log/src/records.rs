//! The MCAP records the readers use (Schema, Channel, Message, Metadata, and the summary's
//! Chunk Index, Message Index, Statistics and Metadata Index), parsed here with every length
//! prefix checked against the record's own bytes, and a check of the chunk framing the `mcap`
//! crate's linear reader relies on.
//!
//! The `mcap` crate's record parser sizes a string or map by its claimed length before reading
//! it, so a 22-byte record claiming a 775 MB string made it allocate 775 MB; and its linear
//! reader subtracts each record's length from what is left of an uncompressed chunk without a
//! check, so a record running past its chunk's end wrapped the count around. Both come from
//! the bytes of a file, so both are checked here first and refused as a corrupted file.

use super::error::LogError;
use mcap::records::op;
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
    /// A cursor at the start of `b`, the body of a `what` record (for the messages).
    fn new(b: &'a [u8], what: &'static str) -> Body<'a> {
        Body { b, pos: 0, what }
    }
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
    /// A `Map<u16, u64>` (a byte length, then 10-byte entries).
    fn id_map(&mut self, field: &str) -> Result<BTreeMap<u16, u64>, LogError> {
        self.map_of(field, |e| Ok((e.u16(field)?, e.u64(field)?)))
    }
    /// A `Map<string, string>` (a byte length, then key and value strings).
    fn map(&mut self, field: &str) -> Result<BTreeMap<String, String>, LogError> {
        self.map_of(field, |e| Ok((e.string(field)?, e.string(field)?)))
    }
    /// A map: its byte length, then entries read by `entry` until those bytes are used up.
    fn map_of<K: Ord, V>(
        &mut self,
        field: &str,
        entry: impl Fn(&mut Body<'a>) -> Result<(K, V), LogError>,
    ) -> Result<BTreeMap<K, V>, LogError> {
        let n = self.u32(field)? as usize;
        let mut inner = Body::new(self.take(n, field)?, self.what);
        let mut m = BTreeMap::new();
        while inner.pos < inner.b.len() {
            let (k, v) = entry(&mut inner)?;
            m.insert(k, v);
        }
        Ok(m)
    }
}

/// One index record of the summary section (or a chunk's message index); every other opcode
/// is `Other`. Only the fields the streaming reader uses are kept.
#[derive(Debug, PartialEq, Eq)]
pub(crate) enum IndexRecord {
    /// Where a chunk record is, and where its message index records are, by channel.
    ChunkIndex {
        chunk_start_offset: u64,
        chunk_length: u64,
        message_index_offsets: BTreeMap<u16, u64>,
    },
    /// The log times and chunk offsets of one channel's messages in one chunk.
    MessageIndex {
        channel_id: u16,
        records: Vec<(u64, u64)>,
    },
    /// The file's counts.
    Statistics {
        channel_count: u32,
        metadata_count: u32,
        chunk_count: u32,
        channel_message_counts: BTreeMap<u16, u64>,
    },
    /// Where a metadata record is.
    MetadataIndex {
        offset: u64,
        length: u64,
    },
    Other,
}

/// Parses one index record body (the bytes after opcode and length).
pub(crate) fn parse_index(opcode: u8, data: &[u8]) -> Result<IndexRecord, LogError> {
    let what = match opcode {
        op::MESSAGE_INDEX => "message index",
        op::CHUNK_INDEX => "chunk index",
        op::STATISTICS => "statistics",
        op::METADATA_INDEX => "metadata index",
        _ => return Ok(IndexRecord::Other),
    };
    let mut r = Body::new(data, what);
    Ok(match opcode {
        op::MESSAGE_INDEX => {
            let channel_id = r.u16("channel id")?;
            let n = r.u32("records")? as usize;
            let b = r.take(n, "records")?;
            if !n.is_multiple_of(16) {
                return Err(LogError::Corrupted(format!(
                    "message index record: its records take {n} bytes, not a multiple of 16"
                )));
            }
            let records = b
                .chunks_exact(16)
                .map(|e| {
                    let mut t = [0u8; 8];
                    let mut o = [0u8; 8];
                    t.copy_from_slice(&e[..8]);
                    o.copy_from_slice(&e[8..]);
                    (u64::from_le_bytes(t), u64::from_le_bytes(o))
                })
                .collect();
            IndexRecord::MessageIndex {
                channel_id,
                records,
            }
        }
        op::CHUNK_INDEX => {
            let _start_time = r.u64("message start time")?;
            let _end_time = r.u64("message end time")?;
            let chunk_start_offset = r.u64("chunk start offset")?;
            let chunk_length = r.u64("chunk length")?;
            let message_index_offsets = r.id_map("message index offsets")?;
            let _index_length = r.u64("message index length")?;
            r.string("compression")?;
            let _compressed = r.u64("compressed size")?;
            let _uncompressed = r.u64("uncompressed size")?;
            IndexRecord::ChunkIndex {
                chunk_start_offset,
                chunk_length,
                message_index_offsets,
            }
        }
        op::STATISTICS => {
            let _messages = r.u64("message count")?;
            let _schemas = r.u16("schema count")?;
            let channel_count = r.u32("channel count")?;
            let _attachments = r.u32("attachment count")?;
            let metadata_count = r.u32("metadata count")?;
            let chunk_count = r.u32("chunk count")?;
            let _start_time = r.u64("message start time")?;
            let _end_time = r.u64("message end time")?;
            let channel_message_counts = r.id_map("channel message counts")?;
            IndexRecord::Statistics {
                channel_count,
                metadata_count,
                chunk_count,
                channel_message_counts,
            }
        }
        _ => {
            let offset = r.u64("offset")?;
            let length = r.u64("length")?;
            r.string("name")?;
            IndexRecord::MetadataIndex { offset, length }
        }
    })
}

/// Parses one record body (the bytes after opcode and length).
pub(crate) fn parse(opcode: u8, data: &[u8]) -> Result<Record<'_>, LogError> {
    let what = match opcode {
        op::SCHEMA => "schema",
        op::CHANNEL => "channel",
        op::MESSAGE => "message",
        op::METADATA => "metadata",
        _ => return Ok(Record::Other),
    };
    let mut r = Body::new(data, what);
    Ok(match opcode {
        op::SCHEMA => {
            let id = r.u16("id")?;
            let name = r.string("name")?;
            r.string("encoding")?;
            let n = r.u32("data")? as usize;
            r.take(n, "data")?;
            Record::Schema { id, name }
        }
        op::CHANNEL => {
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
        op::MESSAGE => {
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

fn u64_at(b: &[u8], at: usize) -> Option<u64> {
    Some(u64::from_le_bytes(
        b.get(at..at.checked_add(8)?)?.try_into().ok()?,
    ))
}

/// Checks that the records inside an uncompressed chunk end within the chunk (the `mcap`
/// crate's walk of a chunk subtracts each record's length from what is left without a
/// check). `b` is the chunk record's body, `at` its file offset (for the message). A chunk
/// with a malformed header is left to the chunk reader, which reports it.
///
/// The body's fields: start, end, uncompressed size, CRC, compression, records length,
/// records.
pub(crate) fn check_chunk(b: &[u8], at: usize) -> Result<(), LogError> {
    let mut r = Body::new(b, "chunk");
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
        let e = parse(op::SCHEMA, &body).unwrap_err();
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
        match parse(op::MESSAGE, &m).unwrap() {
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
        match parse(op::METADATA, &meta).unwrap() {
            Record::Metadata { name, metadata } => {
                assert_eq!(name, "name");
                assert_eq!(metadata.get("k").map(String::as_str), Some("v"));
            }
            other => panic!("{other:?}"),
        }
        assert!(matches!(parse(0x01, &[0xFF; 3]).unwrap(), Record::Other));
    }

    /// The summary section's records of a log our writer wrote: (opcode, body).
    fn summary_records(bytes: &[u8]) -> Vec<(u8, Vec<u8>)> {
        let footer = bytes.len() - 8 - 29;
        assert_eq!(bytes[footer], 0x02, "the footer");
        let start = u64_at(bytes, footer + 9).unwrap() as usize;
        let mut out = Vec::new();
        let mut pos = start;
        while pos < footer {
            let len = u64_at(bytes, pos + 1).unwrap() as usize;
            out.push((bytes[pos], bytes[pos + 9..pos + 9 + len].to_vec()));
            pos += 9 + len;
        }
        out
    }

    #[test]
    fn index_records_parse_as_the_mcap_crate_parses_them() {
        use crate::{write_tracklet_to_vec, Scan, Tracklet};
        let t = Tracklet {
            scans: (0..5u64)
                .map(|k| Scan {
                    time_ns: 100 + k,
                    frame_id: "lidar".into(),
                    points: vec![[k as f32, 1.0, 2.0]],
                })
                .collect(),
            boxes: vec![Vec::new(); 5],
            metadata: [("sdftrack".to_string(), [("k".into(), "v".into())].into())].into(),
            ..Tracklet::default()
        };
        let bytes = write_tracklet_to_vec(&t).unwrap();
        let mut seen = BTreeMap::new();
        for (opcode, body) in summary_records(&bytes) {
            let ours = parse_index(opcode, &body).unwrap();
            let theirs = mcap::parse_record(opcode, &body).unwrap();
            use mcap::records::Record as M;
            match (&ours, theirs) {
                (
                    IndexRecord::ChunkIndex {
                        chunk_start_offset,
                        chunk_length,
                        message_index_offsets,
                    },
                    M::ChunkIndex(ci),
                ) => {
                    assert_eq!(*chunk_start_offset, ci.chunk_start_offset);
                    assert_eq!(*chunk_length, ci.chunk_length);
                    assert_eq!(*message_index_offsets, ci.message_index_offsets);
                    assert!(!message_index_offsets.is_empty());
                    // Each message index record it points at parses alike too.
                    for &at in message_index_offsets.values() {
                        let at = at as usize;
                        let len = u64_at(&bytes, at + 1).unwrap() as usize;
                        let body = &bytes[at + 9..at + 9 + len];
                        let M::MessageIndex(mi) = mcap::parse_record(bytes[at], body).unwrap()
                        else {
                            panic!("no message index at {at}")
                        };
                        let want: Vec<(u64, u64)> =
                            mi.records.iter().map(|r| (r.log_time, r.offset)).collect();
                        assert_eq!(
                            parse_index(bytes[at], body).unwrap(),
                            IndexRecord::MessageIndex {
                                channel_id: mi.channel_id,
                                records: want
                            }
                        );
                        *seen.entry("message index".to_string()).or_insert(0) += 1;
                    }
                }
                (
                    IndexRecord::Statistics {
                        channel_count,
                        metadata_count,
                        chunk_count,
                        channel_message_counts,
                    },
                    M::Statistics(st),
                ) => {
                    assert_eq!(
                        (*channel_count, *metadata_count, *chunk_count),
                        (st.channel_count, st.metadata_count, st.chunk_count)
                    );
                    assert_eq!(*channel_message_counts, st.channel_message_counts);
                }
                (IndexRecord::MetadataIndex { offset, length }, M::MetadataIndex(mi)) => {
                    assert_eq!((*offset, *length), (mi.offset, mi.length));
                }
                (IndexRecord::Other, _) => {}
                (o, t) => panic!("opcode {opcode:#04x}: ours {o:?}, the crate's {t:?}"),
            }
            if ours != IndexRecord::Other {
                *seen.entry(format!("{opcode:#04x}")).or_insert(0) += 1;
            }
        }
        // Chunk index, statistics and metadata index all met, and message indexes.
        for k in ["0x08", "0x0b", "0x0d", "message index"] {
            assert!(seen.contains_key(k), "{k} not in the summary: {seen:?}");
        }
    }

    #[test]
    fn an_index_string_or_map_longer_than_its_record_is_refused() {
        // A chunk index whose compression string claims 0x7FFF_FFFF bytes in a 70-byte record.
        let mut ci = vec![0u8; 32];
        ci.extend_from_slice(&0u32.to_le_bytes()); // no message index offsets
        ci.extend_from_slice(&0u64.to_le_bytes());
        ci.extend_from_slice(&0x7FFF_FFFFu32.to_le_bytes());
        ci.extend_from_slice(&[0u8; 22]);
        let e = parse_index(op::CHUNK_INDEX, &ci).unwrap_err();
        assert!(
            e.to_string().contains(
                "chunk index record: compression needs 2147483647 bytes at byte 48, but the record has 70"
            ),
            "{e}"
        );
        // Statistics whose channel message counts claim more bytes than follow.
        let mut st = vec![0u8; 42];
        st.extend_from_slice(&1000u32.to_le_bytes());
        st.extend_from_slice(&[0u8; 10]);
        let e = parse_index(op::STATISTICS, &st).unwrap_err();
        assert!(
            e.to_string()
                .contains("statistics record: channel message counts needs 1000 bytes"),
            "{e}"
        );
        // A message index whose records are not whole (log time, offset) pairs.
        let mut mi = vec![1u8, 0];
        mi.extend_from_slice(&8u32.to_le_bytes());
        mi.extend_from_slice(&[0u8; 8]);
        let e = parse_index(op::MESSAGE_INDEX, &mi).unwrap_err();
        assert!(e.to_string().contains("not a multiple of 16"), "{e}");
        assert_eq!(
            parse_index(op::MESSAGE, &[0xFF; 3]).unwrap(),
            IndexRecord::Other
        );
    }
}
