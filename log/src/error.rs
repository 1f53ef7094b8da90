//! The one error type of the log module: every variant renders as one line that says what is
//! wrong, and file-level wrappers prefix the path ("FILE: what").

use std::fmt;

/// What went wrong reading or writing an MCAP tracklet log.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LogError {
    /// The bytes do not start with the MCAP magic.
    NotMcap,
    /// The file ends before a record or the footer is complete.
    Truncated(String),
    /// The file is complete (it ends with the MCAP magic) but a record inside is malformed,
    /// e.g. a length that runs past the end.
    Corrupted(String),
    /// A chunk, data section or summary CRC does not match its content.
    CrcMismatch(String),
    /// No channel carries point clouds.
    NoPointCloud,
    /// `points_topic` (or `boxes_topic`) names a topic that is not in the file.
    TopicNotFound(String),
    /// Several channels could be the scans (or the boxes); the caller must pick one.
    SeveralCandidates {
        /// "point-cloud" or "box".
        what: &'static str,
        /// The candidate topics.
        topics: Vec<String>,
    },
    /// A point-cloud field needed for x, y or z has a type we cannot read.
    UnsupportedFieldType {
        /// Topic of the channel.
        topic: String,
        /// Field name (x, y or z).
        field: String,
        /// The type as the message states it.
        ty: String,
    },
    /// No scan has a box (of the requested track), so there is nothing to start tracking
    /// from.
    NoFirstBoxes {
        /// The box topic searched ("" when there is no box channel).
        topic: String,
        /// Log time of the first scan.
        log_time: u64,
    },
    /// A message could not be decoded.
    BadMessage {
        /// Topic of its channel.
        topic: String,
        /// Its log time (ns).
        log_time: u64,
        /// Why.
        why: String,
    },
    /// A point layout given to an encoder is inconsistent (a field outside the point).
    BadLayout(String),
    /// A chunk uses a compression this build cannot decode.
    UnsupportedCompression(String),
    /// Any other MCAP container error (from the `mcap` crate).
    Mcap(String),
    /// A file system error.
    Io(String),
    /// An error about one file: "PATH: inner".
    File {
        /// The path as given.
        path: String,
        /// What went wrong with it.
        inner: Box<LogError>,
    },
}

impl LogError {
    /// Wraps this error with the path of the file it is about.
    pub fn in_file(self, path: &std::path::Path) -> LogError {
        LogError::File {
            path: path.display().to_string(),
            inner: Box::new(self),
        }
    }

    /// The error without any file wrapper (handy for matching in tests and callers).
    pub fn root(&self) -> &LogError {
        match self {
            LogError::File { inner, .. } => inner.root(),
            other => other,
        }
    }
}

impl fmt::Display for LogError {
    /// Topics, entity ids and field names come from the file: a control character in one (a
    /// newline) is shown escaped, so every error stays one line.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use fmt::Write;
        let mut line = String::new();
        self.render(&mut line)?;
        for c in line.chars() {
            if c.is_control() {
                write!(f, "{}", c.escape_default())?;
            } else {
                f.write_char(c)?;
            }
        }
        Ok(())
    }
}

impl LogError {
    fn render(&self, f: &mut String) -> fmt::Result {
        use fmt::Write;
        match self {
            LogError::NotMcap => write!(f, "not an MCAP file (no MCAP magic at the start)"),
            LogError::Truncated(what) => write!(f, "truncated MCAP file: {what}"),
            LogError::Corrupted(what) => write!(f, "corrupted MCAP file: {what}"),
            LogError::CrcMismatch(what) => write!(f, "CRC mismatch: {what}"),
            LogError::NoPointCloud => write!(
                f,
                "no point-cloud channel (foxglove.PointCloud json or sensor_msgs/msg/PointCloud2 cdr)"
            ),
            LogError::TopicNotFound(t) => write!(f, "topic {t} is not in the file"),
            LogError::SeveralCandidates { what, topics } => write!(
                f,
                "several candidate {what} channels ({}); choose one with --{}-topic",
                topics.join(", "),
                if *what == "box" { "boxes" } else { "points" }
            ),
            LogError::UnsupportedFieldType { topic, field, ty } => write!(
                f,
                "{topic}: unsupported type {ty} for point field {field}"
            ),
            LogError::NoFirstBoxes { topic, log_time } => {
                if topic.is_empty() {
                    write!(
                        f,
                        "no boxes for the first scan (log time {log_time}): the file has no SceneUpdate channel with cubes"
                    )
                } else {
                    write!(
                        f,
                        "no boxes on {topic} for the first scan (log time {log_time}) or any later one"
                    )
                }
            }
            LogError::BadMessage {
                topic,
                log_time,
                why,
            } => write!(f, "bad message on {topic} at log time {log_time}: {why}"),
            LogError::BadLayout(why) => write!(f, "bad point layout: {why}"),
            LogError::UnsupportedCompression(c) => {
                write!(f, "unsupported chunk compression {c:?}")
            }
            LogError::Mcap(e) => write!(f, "MCAP error: {e}"),
            LogError::Io(e) => write!(f, "I/O error: {e}"),
            LogError::File { path, inner } => write!(f, "{path}: {inner}"),
        }
    }
}

impl std::error::Error for LogError {}

impl From<std::io::Error> for LogError {
    fn from(e: std::io::Error) -> Self {
        LogError::Io(e.to_string())
    }
}

/// The reader's error for a failure of the `mcap` crate's record parser.
pub(crate) fn map_mcap(e: mcap::McapError) -> LogError {
    match e {
        mcap::McapError::BadMagic => LogError::Truncated("no MCAP magic at the end".into()),
        mcap::McapError::UnexpectedEof => {
            LogError::Truncated("ends in the middle of a record".into())
        }
        mcap::McapError::UnexpectedEoc => {
            LogError::Truncated("a chunk ends in the middle of a record".into())
        }
        mcap::McapError::BadFooter => LogError::Truncated("no footer before the end magic".into()),
        mcap::McapError::BadChunkCrc { .. }
        | mcap::McapError::BadDataCrc { .. }
        | mcap::McapError::BadSummaryCrc { .. }
        | mcap::McapError::BadAttachmentCrc { .. } => LogError::CrcMismatch(e.to_string()),
        mcap::McapError::UnsupportedCompression(c) => LogError::UnsupportedCompression(c),
        // Beyond the file (or, inside a zstd chunk, beyond what it could unpack to): reported
        // like any record that runs past the end.
        mcap::McapError::RecordTooLarge { opcode, len } => LogError::Truncated(format!(
            "a record (opcode {opcode:#04x}) claims {len} bytes, more than the file can hold"
        )),
        mcap::McapError::ChunkTooLarge(len) => LogError::Truncated(format!(
            "a chunk claims {len} bytes, more than the file can hold"
        )),
        other => LogError::Mcap(other.to_string()),
    }
}
