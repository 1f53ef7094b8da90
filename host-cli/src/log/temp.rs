//! A process-wide registry of the temporary files that outputs are written to before they are
//! renamed into place, so a signal handler (in the `sdftrack` binary) can remove them all
//! before the process exits: an interrupted command leaves no `.NAME.tmpN` files behind.
//!
//! The registry is a mutex: whoever renames temporary files into place does so while holding
//! [`TempFiles::lock`], so a signal arriving in the middle of a multi-file commit waits for the
//! commit to finish (every output committed) instead of cutting it in half.

use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard};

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
