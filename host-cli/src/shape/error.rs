//! Errors of the shape tools.

use std::fmt;

/// What went wrong in a shape computation or a mesh file.
#[derive(Debug)]
pub enum ShapeError {
    /// A point set that must not be empty was (`which`: "ground truth", "reconstruction").
    Empty(&'static str),
    /// A point with a NaN or infinite coordinate, by set and index.
    NonFinite {
        /// Which point set.
        which: &'static str,
        /// Index of the point in it.
        index: usize,
    },
    /// A parameter out of range (name and value).
    BadParameter(&'static str, f64),
    /// Reading or writing a mesh file failed.
    Io(std::io::Error),
    /// A mesh file did not parse: 1-based line and what was wrong.
    Parse {
        /// Line number (1-based).
        line: usize,
        /// What was expected.
        what: String,
    },
}

impl fmt::Display for ShapeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Empty(which) => write!(f, "the {which} point set is empty"),
            Self::NonFinite { which, index } => {
                write!(f, "{which} point {index} has a non-finite coordinate")
            }
            Self::BadParameter(name, v) => write!(f, "bad {name}: {v}"),
            Self::Io(e) => write!(f, "mesh file: {e}"),
            Self::Parse { line, what } => write!(f, "mesh file line {line}: {what}"),
        }
    }
}

impl std::error::Error for ShapeError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Io(e) => Some(e),
            _ => None,
        }
    }
}

impl From<std::io::Error> for ShapeError {
    fn from(e: std::io::Error) -> Self {
        Self::Io(e)
    }
}

/// Checks that every point of `points` is finite.
pub(crate) fn check_finite(points: &[[f32; 3]], which: &'static str) -> Result<(), ShapeError> {
    match points.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
        Some(index) => Err(ShapeError::NonFinite { which, index }),
        None => Ok(()),
    }
}
