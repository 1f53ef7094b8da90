//! Outputs that never destroy the user's data.
//!
//! Every file a command (or the Python bindings) writes goes through [`Staged`]: before any work starts, each output
//! path is checked (not `-`, its folder exists, not a symbolic link, device, FIFO, socket,
//! directory or hard-linked file, not the same file as an input or another output) and a
//! temporary sibling is created for it (which also proves the folder is writable). The command
//! writes the temporaries; [`Staged::commit`] renames them all into place, or, if any rename
//! fails, puts back what was there and commits none. Temporary files are listed in
//! [`TempFiles`], which the SIGINT/SIGTERM handler of [`install_signal_cleanup`] empties before
//! the process exits.

use crate::log::{create_sibling, replace_problem, sibling_name, TempFiles};
use anyhow::{bail, Context};
use std::fs::File;
use std::path::{Path, PathBuf};

/// Makes SIGINT and SIGTERM remove every registered temporary file, print one line and exit
/// with 128 + the signal number (130 for SIGINT, 143 for SIGTERM), as shells report it.
pub fn install_signal_cleanup() -> anyhow::Result<()> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let mut signals = signal_hook::iterator::Signals::new([SIGINT, SIGTERM])
        .context("cannot install the SIGINT/SIGTERM handler")?;
    std::thread::Builder::new()
        .name("sdftrack-signals".into())
        .spawn(move || {
            if let Some(sig) = signals.forever().next() {
                // Waits for a commit in progress (it holds the registry), so outputs are
                // committed all or none even when the signal comes in the middle.
                let removed = TempFiles::remove_all_and_hold();
                let name = if sig == SIGINT { "SIGINT" } else { "SIGTERM" };
                eprintln!("sdftrack: interrupted by {name}; removed {removed} temporary file(s), nothing written");
                std::process::exit(128 + sig);
            }
        })
        .context("cannot start the signal thread")?;
    Ok(())
}

/// Refuses an input that is not a regular file (a device such as /dev/zero, a FIFO or a
/// folder would be read without end or not at all). A missing file is left to the reader,
/// whose error names it.
pub fn check_input(flag: &str, path: &Path) -> anyhow::Result<()> {
    match std::fs::metadata(path) {
        Ok(m) if !m.is_file() => bail!(
            "{}{}: is not a regular file (a directory, device, FIFO or socket)",
            if flag.is_empty() {
                String::new()
            } else {
                format!("{flag} ")
            },
            path.display()
        ),
        _ => Ok(()),
    }
}

/// Which file a path is: (device, inode) where the platform has them.
#[cfg(unix)]
fn file_id(m: &std::fs::Metadata) -> Option<(u64, u64)> {
    use std::os::unix::fs::MetadataExt;
    Some((m.dev(), m.ino()))
}

#[cfg(not(unix))]
fn file_id(_: &std::fs::Metadata) -> Option<(u64, u64)> {
    None
}

/// A path resolved for comparison: its canonical form and, when it exists, its file identity.
#[derive(Debug)]
struct Resolved {
    canonical: PathBuf,
    id: Option<(u64, u64)>,
}

impl Resolved {
    fn same_file(&self, other: &Resolved) -> bool {
        self.canonical == other.canonical || (self.id.is_some() && self.id == other.id)
    }
}

/// One output: its flag (for messages), its final path and its temporary sibling.
#[derive(Debug)]
struct Entry {
    flag: String,
    target: PathBuf,
    temp: PathBuf,
    /// Not produced after all (see [`Staged::discard`]): not committed.
    discarded: bool,
}

/// A free sibling name for a backup (not created: `rename` creates it).
fn backup_name(target: &Path) -> PathBuf {
    loop {
        let p = sibling_name(target, "bak");
        if std::fs::symlink_metadata(&p).is_err() {
            return p;
        }
    }
}

/// The checks of [`Staged::prepare`] alone, creating nothing: for outputs a command writes as
/// it goes (a training checkpoint). Errors name the flag and the path.
pub fn check_outputs(inputs: &[(&str, &Path)], outputs: &[(&str, &Path)]) -> anyhow::Result<()> {
    let mut ins = Vec::new();
    for &(flag, path) in inputs {
        // A missing input is reported by its reader; it cannot be an output's file anyway
        // unless the output names the same path, which the canonical path catches.
        if let Ok(canonical) = std::fs::canonicalize(path) {
            let id = std::fs::metadata(path).ok().as_ref().and_then(file_id);
            ins.push((flag, path, Resolved { canonical, id }));
        }
    }
    let mut outs: Vec<(&str, &Path, Resolved)> = Vec::new();
    for &(flag, path) in outputs {
        let shown = path.display();
        if path.as_os_str() == "-" {
            bail!("{flag} -: this output must be a file (only --json can go to stdout as \"-\")");
        }
        let Some(name) = path.file_name() else {
            bail!("{flag} {shown}: not a file name");
        };
        let parent = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        let dir = std::fs::canonicalize(parent)
            .with_context(|| format!("{flag} {shown}: folder {} is not there", parent.display()))?;
        if !dir.is_dir() {
            bail!("{flag} {shown}: {} is not a folder", parent.display());
        }
        if let Some(why) = replace_problem(path) {
            bail!("{flag} {shown}: {why}");
        }
        let id = std::fs::symlink_metadata(path)
            .ok()
            .as_ref()
            .and_then(file_id);
        let r = Resolved {
            canonical: dir.join(name),
            id,
        };
        if let Some((iflag, ipath, _)) = ins.iter().find(|(_, _, i)| i.same_file(&r)) {
            let which = if iflag.is_empty() {
                String::new()
            } else {
                format!("{iflag} ")
            };
            bail!(
                "{flag} {shown}: is the same file as the input {which}{}; writing it would destroy the input",
                ipath.display()
            );
        }
        if let Some((oflag, _, _)) = outs.iter().find(|(_, _, o)| o.same_file(&r)) {
            bail!("{oflag} and {flag} both name {shown}; give each output its own file");
        }
        outs.push((flag, path, r));
    }
    Ok(())
}

/// The outputs of one command, staged in temporary files until [`commit`](Self::commit).
#[derive(Debug)]
pub struct Staged {
    entries: Vec<Entry>,
}

impl Staged {
    /// Checks `outputs` (flag, path) against `inputs` (flag, path) and against each other, then
    /// creates one registered temporary file per output. Errors name the flag and the path.
    pub fn prepare(inputs: &[(&str, &Path)], outputs: &[(&str, &Path)]) -> anyhow::Result<Staged> {
        check_outputs(inputs, outputs)?;
        let mut staged = Staged {
            entries: Vec::new(),
        };
        for &(flag, path) in outputs {
            let (temp, file) = create_sibling(path, "tmp").with_context(|| {
                format!("{flag} {}: cannot create a file next to it", path.display())
            })?;
            drop(file);
            // Pushed at once: Drop removes it if a later output fails.
            staged.entries.push(Entry {
                flag: flag.to_string(),
                target: path.to_path_buf(),
                temp,
                discarded: false,
            });
        }
        Ok(staged)
    }

    /// The temporary file output `i` is written to (opened afresh, truncated).
    pub fn file(&self, i: usize) -> anyhow::Result<File> {
        let e = &self.entries[i];
        File::create(&e.temp).with_context(|| format!("{}: cannot write", e.temp.display()))
    }

    /// The temporary path of output `i` (for writers that take a path).
    pub fn temp_path(&self, i: usize) -> &Path {
        &self.entries[i].temp
    }

    /// A scratch file next to output `i`, for parts of an output assembled at the end (e.g.
    /// one track's JSON lines); registered as temporary, removed when dropped.
    pub fn scratch(&self, i: usize) -> anyhow::Result<Scratch> {
        let e = &self.entries[i];
        let (path, file) = create_sibling(&e.target, "part").with_context(|| {
            format!(
                "{} {}: cannot create a file next to it",
                e.flag,
                e.target.display()
            )
        })?;
        Ok(Scratch {
            path,
            file: std::io::BufWriter::new(file),
        })
    }

    /// Drops output `i`: its temporary file is removed and the commit leaves its path as it
    /// is (an output the command turned out to have nothing for).
    pub fn discard(&mut self, i: usize) {
        if let Some(e) = self.entries.get_mut(i) {
            let _ = std::fs::remove_file(&e.temp);
            TempFiles::forget(&e.temp);
            e.discarded = true;
        }
    }

    /// How many outputs are staged.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether no output is staged.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// The final path of output `i`.
    pub fn target(&self, i: usize) -> &Path {
        &self.entries[i].target
    }

    /// Renames every temporary file into place, or none: when a rename fails, the outputs
    /// already renamed are taken back and the files they replaced restored. Holds the
    /// temporary-file registry throughout, so an interrupt waits for the commit.
    pub fn commit(mut self) -> anyhow::Result<()> {
        let mut temps = TempFiles::lock();
        self.entries.retain(|e| !e.discarded);
        // A path may have changed while the command worked.
        for e in &self.entries {
            if let Some(why) = replace_problem(&e.target) {
                bail!(
                    "{} {}: {why}; no output was written",
                    e.flag,
                    e.target.display()
                );
            }
        }
        // (entry, backup of what it replaced) for each output renamed so far.
        let mut done: Vec<(usize, Option<PathBuf>)> = Vec::new();
        let mut failure = None;
        for (i, e) in self.entries.iter().enumerate() {
            let backup = if e.target.exists() {
                let b = backup_name(&e.target);
                if let Err(err) = std::fs::rename(&e.target, &b) {
                    failure = Some((i, err));
                    break;
                }
                Some(b)
            } else {
                None
            };
            if let Err(err) = std::fs::rename(&e.temp, &e.target) {
                if let Some(b) = &backup {
                    let _ = std::fs::rename(b, &e.target);
                }
                failure = Some((i, err));
                break;
            }
            done.push((i, backup));
        }
        match failure {
            None => {
                for (i, backup) in done {
                    temps.forget(&self.entries[i].temp);
                    if let Some(b) = backup {
                        let _ = std::fs::remove_file(b);
                    }
                }
                // Nothing left for Drop to remove.
                self.entries.clear();
                Ok(())
            }
            Some((bad, err)) => {
                // Undo in reverse: each committed output goes back to its temporary name
                // (removed by Drop) and the replaced file returns.
                for (i, backup) in done.into_iter().rev() {
                    let e = &self.entries[i];
                    let _ = std::fs::rename(&e.target, &e.temp);
                    if let Some(b) = backup {
                        let _ = std::fs::rename(b, &e.target);
                    }
                }
                let e = &self.entries[bad];
                drop(temps);
                Err(anyhow::anyhow!(
                    "{} {}: cannot write it: {err}; no output was written",
                    e.flag,
                    e.target.display()
                ))
            }
        }
    }
}

/// A temporary file written first and read back at the end (see [`Staged::scratch`]).
#[derive(Debug)]
pub struct Scratch {
    path: PathBuf,
    file: std::io::BufWriter<File>,
}

impl Scratch {
    /// Where to write (buffered).
    pub fn writer(&mut self) -> &mut std::io::BufWriter<File> {
        &mut self.file
    }

    /// Copies everything written so far to `out`.
    pub fn copy_to(&mut self, out: &mut dyn std::io::Write) -> std::io::Result<u64> {
        std::io::Write::flush(&mut self.file)?;
        let mut f = File::open(&self.path)?;
        std::io::copy(&mut f, out)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
        TempFiles::forget(&self.path);
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        for e in &self.entries {
            let _ = std::fs::remove_file(&e.temp);
            TempFiles::forget(&e.temp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn leftovers(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .filter_map(|e| e.ok())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with('.'))
            .collect();
        v.sort();
        v
    }

    /// Fails when `dir` holds temporaries or backups (names that start with a dot).
    fn assert_no_leftovers(dir: &Path) {
        let left = leftovers(dir);
        assert!(left.is_empty(), "{left:?}");
    }

    /// A temporary folder and two output paths in it, `x.mcap` and `y.json`.
    fn two_outputs() -> (tempfile::TempDir, PathBuf, PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let x = dir.path().join("x.mcap");
        let y = dir.path().join("y.json");
        (dir, x, y)
    }

    #[test]
    fn an_output_that_is_an_input_or_another_output_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let a = dir.path().join("a.mcap");
        std::fs::write(&a, b"input").unwrap();
        let err = Staged::prepare(&[("", &a)], &[("-o", &a)]).unwrap_err();
        assert!(err.to_string().contains("same file as the input"), "{err}");
        // The same file by another spelling.
        let other = dir.path().join(".").join("a.mcap");
        let err = Staged::prepare(&[("", &a)], &[("--json", &other)]).unwrap_err();
        assert!(err.to_string().contains("same file as the input"), "{err}");
        let out = dir.path().join("out.mcap");
        let err = Staged::prepare(&[("", &a)], &[("-o", &out), ("--json", &out)]).unwrap_err();
        assert!(err.to_string().contains("both name"), "{err}");
        assert_eq!(std::fs::read(&a).unwrap(), b"input");
        assert_no_leftovers(dir.path());
    }

    #[cfg(unix)]
    #[test]
    fn links_and_special_files_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let a = dir.path().join("a.mcap");
        std::fs::write(&a, b"input").unwrap();
        let sym = dir.path().join("sym.mcap");
        std::os::unix::fs::symlink(&a, &sym).unwrap();
        let err = Staged::prepare(&[], &[("-o", &sym)]).unwrap_err();
        assert!(err.to_string().contains("symbolic link"), "{err}");
        let hard = dir.path().join("hard.mcap");
        std::fs::hard_link(&a, &hard).unwrap();
        let err = Staged::prepare(&[], &[("-o", &hard)]).unwrap_err();
        assert!(err.to_string().contains("hard links"), "{err}");
        // Only inspected, never written: the check comes before any file is created.
        let err = Staged::prepare(&[], &[("-o", Path::new("/dev/null"))]).unwrap_err();
        assert!(err.to_string().contains("not a regular file"), "{err}");
        let err = Staged::prepare(&[], &[("-o", dir.path())]).unwrap_err();
        assert!(err.to_string().contains("directory"), "{err}");
        let err = Staged::prepare(&[], &[("-o", Path::new("-"))]).unwrap_err();
        assert!(err.to_string().contains("must be a file"), "{err}");
        let err = Staged::prepare(&[], &[("-o", &dir.path().join("nowhere/x.mcap"))]).unwrap_err();
        assert!(err.to_string().contains("is not there"), "{err}");
        assert_eq!(std::fs::read(&a).unwrap(), b"input");
    }

    #[test]
    fn commit_renames_every_output_and_leaves_no_temporaries() {
        let (dir, x, y) = two_outputs();
        std::fs::write(&y, b"old").unwrap();
        let s = Staged::prepare(&[], &[("-o", &x), ("--json", &y)]).unwrap();
        assert!(TempFiles::is_registered(s.temp_path(0)));
        std::fs::write(s.temp_path(0), b"X").unwrap();
        std::fs::write(s.temp_path(1), b"Y").unwrap();
        let t0 = s.temp_path(0).to_path_buf();
        s.commit().unwrap();
        assert_eq!(std::fs::read(&x).unwrap(), b"X");
        assert_eq!(std::fs::read(&y).unwrap(), b"Y");
        assert!(!TempFiles::is_registered(&t0));
        assert_no_leftovers(dir.path());
    }

    #[test]
    fn a_failed_commit_commits_nothing_and_restores_the_old_files() {
        let (dir, x, y) = two_outputs();
        std::fs::write(&x, b"old x").unwrap();
        let s = Staged::prepare(&[], &[("-o", &x), ("--json", &y)]).unwrap();
        std::fs::write(s.temp_path(0), b"new x").unwrap();
        std::fs::write(s.temp_path(1), b"new y").unwrap();
        // The second rename fails after the first succeeded: its temporary file is gone.
        std::fs::remove_file(s.temp_path(1)).unwrap();
        let err = s.commit().unwrap_err();
        assert!(err.to_string().contains("y.json"), "{err}");
        assert_eq!(
            std::fs::read(&x).unwrap(),
            b"old x",
            "first output taken back"
        );
        assert!(!y.exists());
        assert_no_leftovers(dir.path());
    }

    #[test]
    fn an_output_that_became_a_folder_meanwhile_stops_the_commit() {
        let (dir, x, y) = two_outputs();
        let s = Staged::prepare(&[], &[("-o", &x), ("--json", &y)]).unwrap();
        std::fs::create_dir(&y).unwrap();
        let err = s.commit().unwrap_err();
        assert!(err.to_string().contains("is a directory"), "{err}");
        assert!(!x.exists(), "nothing committed");
        assert_no_leftovers(dir.path());
    }

    #[test]
    fn dropping_unfinished_outputs_removes_their_temporaries() {
        let dir = tempfile::tempdir().unwrap();
        let x = dir.path().join("x.mcap");
        let s = Staged::prepare(&[], &[("-o", &x)]).unwrap();
        let t = s.temp_path(0).to_path_buf();
        assert!(t.exists());
        drop(s);
        assert!(!t.exists() && !x.exists());
        assert!(!TempFiles::is_registered(&t));
    }

    #[test]
    fn non_regular_inputs_are_refused() {
        let err = check_input("--model", Path::new("/dev/zero")).unwrap_err();
        assert!(err.to_string().contains("not a regular file"), "{err}");
        assert!(check_input("--model", Path::new("missing-file")).is_ok());
    }
}
