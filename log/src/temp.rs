//! Temporary files and replacing files without losing them: the one place that names
//! temporary siblings, decides whether a path may be replaced, and writes a file atomically.
//! Every writer uses it: [`LogWriter`](crate::LogWriter), the model files, the CLI's staged
//! outputs (`sdftrack::output`) and the trainer's checkpoints.
//!
//! A process-wide registry lists the temporary files that outputs are written to before they
//! are renamed into place, so a signal handler (in the `sdftrack` binary) can remove them all
//! before the process exits: an interrupted command leaves no `.NAME.tmpN-M` files behind.
//!
//! The registry is a mutex: whoever renames temporary files into place does so while holding
//! [`TempFiles::lock`], so a signal arriving in the middle of a multi-file commit waits for the
//! commit to finish (every output committed) instead of cutting it in half.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Mutex, MutexGuard};

/// Distinguishes temporary files of one process.
static COUNTER: AtomicU64 = AtomicU64::new(0);

/// This process's id, where there is one (none on wasm32-unknown-unknown).
fn process_id() -> u32 {
    if cfg!(all(target_family = "wasm", target_os = "unknown")) {
        0
    } else {
        std::process::id()
    }
}

/// A sibling name of `target`, `.NAME.WHAT{pid}-{n}`, with an `n` new to this process (not
/// created). Names starting `.NAME.WHAT` are this module's temporaries or backups.
pub fn sibling_name(target: &Path, what: &str) -> PathBuf {
    let name = target
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let dir = target.parent().unwrap_or_else(|| Path::new(""));
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    dir.join(format!(".{name}.{what}{}-{n}", process_id()))
}

/// A sibling of `target` named as [`sibling_name`] says that did not exist, created empty and
/// registered in [`TempFiles`] (the caller renames it into place or removes and forgets it).
pub fn create_sibling(target: &Path, what: &str) -> std::io::Result<(PathBuf, File)> {
    loop {
        let p = sibling_name(target, what);
        match OpenOptions::new().write(true).create_new(true).open(&p) {
            Ok(f) => {
                TempFiles::register(&p);
                return Ok((p, f));
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e),
        }
    }
}

/// How many names the file has (1 where the platform cannot tell).
#[cfg(unix)]
fn link_count(m: &std::fs::Metadata) -> u64 {
    use std::os::unix::fs::MetadataExt;
    m.nlink()
}

#[cfg(not(unix))]
fn link_count(_: &std::fs::Metadata) -> u64 {
    1
}

/// Why a new regular file may not replace `path`, if it may not: renaming over a symbolic
/// link, directory, device node, FIFO or socket would replace that special file with ours,
/// and renaming over a hard-linked file would cut it off from its other names.
pub fn replace_problem(path: &Path) -> Option<String> {
    match std::fs::symlink_metadata(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
        Err(e) => Some(format!("cannot inspect it: {e}")),
        Ok(m) if m.file_type().is_symlink() => Some(
            "is a symbolic link; outputs are written only as regular files (name the file itself)"
                .into(),
        ),
        Ok(m) if m.is_dir() => Some("is a directory".into()),
        Ok(m) if !m.is_file() => Some(
            "is not a regular file (a device, FIFO or socket); outputs are written only as regular files"
                .into(),
        ),
        Ok(m) if link_count(&m) > 1 => Some(format!(
            "has {} hard links; replacing it would cut it off from the other names",
            link_count(&m)
        )),
        Ok(_) => None,
    }
}

/// Writes `bytes` to `path` whole or not at all: into a registered temporary sibling, synced,
/// then renamed into place (with the registry locked, so an interrupt cannot cut it in half).
/// Refuses a `path` that [`replace_problem`] refuses; on failure `path` is as it was.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    if let Some(why) = replace_problem(path) {
        return Err(std::io::Error::other(why));
    }
    // The file is closed at the end of the block, before the rename.
    let (tmp, written) = {
        let (tmp, mut f) = create_sibling(path, "tmp")?;
        let written = f.write_all(bytes).and_then(|()| f.sync_all());
        (tmp, written)
    };
    let mut temps = TempFiles::lock();
    let result = written.and_then(|()| std::fs::rename(&tmp, path));
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    temps.forget(&tmp);
    result
}

/// A list of temporary files to remove on interruption.
#[derive(Debug, Default)]
struct Registry(Vec<PathBuf>);

impl Registry {
    fn register(&mut self, path: &Path) {
        self.0.push(path.to_path_buf());
    }

    fn forget(&mut self, path: &Path) {
        self.0.retain(|p| p != path);
    }

    /// Removes every file and empties the list; returns how many files were removed.
    fn remove_all(&mut self) -> usize {
        self.0
            .drain(..)
            .filter(|p| std::fs::remove_file(p).is_ok())
            .count()
    }
}

/// The temporary files of this process that are not yet renamed into place or removed.
static TEMPS: Mutex<Registry> = Mutex::new(Registry(Vec::new()));

/// The registry of temporary output files (one per process: all functions are associated).
#[derive(Debug)]
pub struct TempFiles;

/// The registry, locked: temporary files can be renamed into place without a signal handler
/// removing them half-way.
#[derive(Debug)]
pub struct TempFilesGuard(MutexGuard<'static, Registry>);

impl TempFilesGuard {
    /// Forgets `path` (it was renamed into place or removed).
    pub fn forget(&mut self, path: &Path) {
        self.0.forget(path);
    }
}

impl TempFiles {
    /// Locks the registry (a poisoned lock is still usable: the list stays valid).
    pub fn lock() -> TempFilesGuard {
        TempFilesGuard(TEMPS.lock().unwrap_or_else(|e| e.into_inner()))
    }

    /// Records `path` as a temporary file to remove if the process is interrupted.
    pub fn register(path: &Path) {
        Self::lock().0.register(path);
    }

    /// Forgets `path` (it was renamed into place or removed).
    pub fn forget(path: &Path) {
        Self::lock().forget(path);
    }

    /// Removes every registered temporary file, empties the registry and keeps it locked for
    /// the rest of the process, so no commit can start after it: the signal handler calls this
    /// just before it exits. Returns how many files were removed.
    pub fn remove_all_and_hold() -> usize {
        let mut g = Self::lock();
        let removed = g.0.remove_all();
        // The caller exits the process next; the leaked guard blocks any later commit.
        std::mem::forget(g);
        removed
    }

    /// Whether `path` is registered (for tests and diagnostics).
    pub fn is_registered(path: &Path) -> bool {
        Self::lock().0 .0.iter().any(|p| p == path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn registered_files_are_removed_and_forgotten_ones_kept() {
        let dir = tempfile_dir("registry");
        let a = dir.join(".a.tmp0");
        let b = dir.join(".b.tmp0");
        std::fs::write(&a, b"a").unwrap();
        std::fs::write(&b, b"b").unwrap();
        // A local registry: the process-wide one is shared with tests writing logs in parallel.
        let mut r = Registry::default();
        r.register(&a);
        r.register(&b);
        r.forget(&b);
        assert_eq!(r.remove_all(), 1);
        assert!(!a.exists(), "registered temp removed");
        assert!(b.exists(), "forgotten temp kept");
        assert!(r.0.is_empty());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_process_registry_registers_and_forgets() {
        let p = PathBuf::from("/nonexistent/sdftrack-temp-registry-test");
        TempFiles::register(&p);
        assert!(TempFiles::is_registered(&p));
        TempFiles::forget(&p);
        assert!(!TempFiles::is_registered(&p));
    }

    fn tempfile_dir(what: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("sdftrack-{what}-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }
}
