//! Output folders and files that never mix two runs, never replace what is not a file of ours and
//! never look complete when they are not. Every path is checked before any work: a trailing slash,
//! a folder, device, FIFO or symbolic link where a file goes, a folder that cannot be written, two
//! outputs at one path. Files are written under names unique to the process (its pid and a random
//! part) and renamed into place when complete; an output folder is locked while a run writes into
//! it; a refused or failed run leaves neither its partial files nor the folders it created; partial
//! files of processes that died are removed by the next run into that folder.
use std::fs::{File, Metadata};
use std::os::unix::fs::FileTypeExt;
use std::path::{Component, Path, PathBuf};

use anyhow::{Context, anyhow};

use crate::CliError;

fn bad(msg: String) -> CliError {
    CliError::BadInput(anyhow!(msg))
}

/// What is at a path, in words.
fn kind(m: &Metadata) -> &'static str {
    let t = m.file_type();
    if t.is_file() {
        "a file"
    } else if t.is_dir() {
        "a folder"
    } else if t.is_symlink() {
        "a symbolic link"
    } else if t.is_block_device() || t.is_char_device() {
        "a device"
    } else if t.is_fifo() {
        "a FIFO"
    } else if t.is_socket() {
        "a socket"
    } else {
        "neither a file nor a folder"
    }
}

/// That `path` is free for an output file or holds a regular file that may be replaced; else
/// what is there, after the path.
fn replaceable(path: &Path) -> Result<(), String> {
    match std::fs::symlink_metadata(path) {
        Ok(m) if !m.file_type().is_file() => Err(format!(
            "{}: there is {} at this path; expected a file name (tandem replaces only regular files)",
            path.display(),
            kind(&m)
        )),
        _ => Ok(()),
    }
}

/// A suffix no other process and no earlier call of this one uses: the pid and a random part.
fn unique_tag() -> String {
    use std::hash::BuildHasher;
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    let random = std::collections::hash_map::RandomState::new().hash_one(nanos);
    format!("{}-{:08x}", std::process::id(), random as u32)
}

/// The pid in a partial name's tag (`PID-RANDOM`), if that is what `tag` starts with.
fn tag_pid(tag: &str) -> Option<u32> {
    let (pid, rest) = tag.split_once('-')?;
    (rest.len() >= 8 && rest[..8].chars().all(|c| c.is_ascii_hexdigit()))
        .then(|| pid.parse().ok())
        .flatten()
}

fn alive(pid: u32) -> bool {
    Path::new("/proc").join(pid.to_string()).exists()
}

/// Removes from `dir` the staging folders (`.partial-TAG`) and partial files (`.NAME.TAG.partial`)
/// of processes that are no longer running.
fn remove_stale(dir: &Path) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let tag = name.strip_prefix(".partial-").or_else(|| {
            let stem = name.strip_prefix('.')?.strip_suffix(".partial")?;
            stem.rsplit_once('.').map(|(_, tag)| tag)
        });
        if tag.and_then(tag_pid).is_some_and(|pid| !alive(pid)) {
            let p = e.path();
            let _ = if p.is_dir() { std::fs::remove_dir_all(&p) } else { std::fs::remove_file(&p) };
        }
    }
}

/// Creates `dir` and the folders above it that are missing; returns those it created, outermost
/// first, so that a run that does not complete can remove them.
fn create_dirs(dir: &Path, flag: &str, shown: &Path) -> Result<Vec<PathBuf>, CliError> {
    let mut missing = Vec::new();
    let mut at = Some(dir);
    while let Some(d) = at.filter(|d| !d.as_os_str().is_empty()) {
        match std::fs::metadata(d) {
            Ok(m) if m.is_dir() => break,
            Ok(m) => {
                return Err(bad(format!(
                    "{flag} {}: {} is {}; expected a folder",
                    shown.display(),
                    d.display(),
                    kind(&m)
                )));
            }
            Err(_) => missing.push(d.to_path_buf()),
        }
        at = d.parent();
    }
    missing.reverse();
    for (i, d) in missing.iter().enumerate() {
        if let Err(e) = std::fs::create_dir(d) {
            remove_dirs(&missing[..i]);
            return Err(bad(format!(
                "{flag} {}: cannot create the folder {} ({e})",
                shown.display(),
                d.display()
            )));
        }
    }
    Ok(missing)
}

/// Removes the folders `create_dirs` made, innermost first, each only if it is empty.
fn remove_dirs(created: &[PathBuf]) {
    for d in created.iter().rev() {
        let _ = std::fs::remove_dir(d);
    }
}

/// A path made absolute and free of `.` and `..`, for comparing outputs with each other.
fn normal(path: &Path) -> PathBuf {
    let abs = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
    // A folder that exists is compared by what it is, so that two spellings through a link match.
    let (dir, name) = (abs.parent(), abs.file_name());
    let abs = match (dir.and_then(|d| d.canonicalize().ok()), name) {
        (Some(d), Some(n)) => d.join(n),
        _ => abs,
    };
    let mut out = PathBuf::new();
    for c in abs.components() {
        match c {
            Component::ParentDir => {
                out.pop();
            }
            Component::CurDir => {}
            c => out.push(c),
        }
    }
    out
}

/// One thing a command writes (or reads) and the flag that names it, for [`distinct`].
pub struct Named<'a> {
    pub flag: &'a str,
    pub path: PathBuf,
}

impl<'a> Named<'a> {
    pub fn new(flag: &'a str, path: impl Into<PathBuf>) -> Named<'a> {
        Named { flag, path: path.into() }
    }

    /// The folder `dir` a command writes into and the files `names` it writes there, named by
    /// `flag`.
    pub fn folder(flag: &'a str, dir: &Path, names: &[&str]) -> Vec<Named<'a>> {
        std::iter::once(Named::new(flag, dir))
            .chain(names.iter().map(|n| Named::new(flag, dir.join(n))))
            .collect()
    }

    /// The scenario file and the overlays (`--config`) laid over it, as inputs.
    pub fn scenario(file: &Path, overlays: &[PathBuf]) -> Vec<Named<'a>> {
        std::iter::once(Named::new("the scenario", file))
            .chain(overlays.iter().map(|o| Named::new("--config", o)))
            .collect()
    }
}

/// That no output is at the path of another output or of an input (`inputs`), nor inside a path
/// that must be a file: two outputs at one path would leave one of them lost.
pub fn distinct(outputs: &[Named], inputs: &[Named]) -> Result<(), CliError> {
    let outs: Vec<(PathBuf, &Named)> = outputs.iter().map(|o| (normal(&o.path), o)).collect();
    for (i, (p, o)) in outs.iter().enumerate() {
        for (q, other) in &outs[..i] {
            if p == q {
                return Err(bad(format!(
                    "{} {}: {} writes to the same path ({}); give each output its own",
                    o.flag,
                    o.path.display(),
                    other.flag,
                    other.path.display()
                )));
            }
        }
        for input in inputs {
            if *p == normal(&input.path) {
                return Err(bad(format!(
                    "{} {}: that is the {} this command reads; writing it would replace it",
                    o.flag,
                    o.path.display(),
                    input.flag
                )));
            }
        }
    }
    Ok(())
}

/// An output folder, locked while this process writes into it.
pub struct OutDir {
    dir: PathBuf,
    staging: PathBuf,
    created: Vec<PathBuf>,
    committed: bool,
    /// Held open for its lock (released when the folder is dropped).
    _lock: File,
}

impl OutDir {
    /// Checks `dir` and the files `names` a run writes into it (each free or a regular file),
    /// creates it, locks it against a second process, removes the partial files of dead ones and
    /// makes this run's staging folder.
    pub fn prepare(dir: &Path, flag: &str, names: &[&str]) -> Result<OutDir, CliError> {
        let created = create_dirs(dir, flag, dir)?;
        let refuse = |e: CliError| {
            remove_dirs(&created);
            e
        };
        for n in names {
            replaceable(&dir.join(n)).map_err(|e| refuse(bad(format!("{flag} {e}"))))?;
        }
        let lock = File::open(dir)
            .map_err(|e| bad(format!("{flag} {}: cannot open the folder ({e})", dir.display())))
            .map_err(refuse)?;
        if let Err(e) = lock.try_lock() {
            let others: Vec<String> = std::fs::read_dir(dir)
                .into_iter()
                .flatten()
                .flatten()
                .filter_map(|e| {
                    tag_pid(e.file_name().to_str()?.strip_prefix(".partial-")?)
                        .filter(|p| alive(*p))
                })
                .map(|p| p.to_string())
                .collect();
            let who = match others.as_slice() {
                [] => "another tandem process".to_string(),
                pids => format!("another tandem process (pid {})", pids.join(", ")),
            };
            let why = match e {
                std::fs::TryLockError::WouldBlock => format!(
                    "{who} is writing into this folder; wait for it to end or choose another {flag}"
                ),
                std::fs::TryLockError::Error(e) => format!("cannot lock the folder ({e})"),
            };
            return Err(refuse(bad(format!("{flag} {}: {why}", dir.display()))));
        }
        remove_stale(dir);
        let staging = dir.join(format!(".partial-{}", unique_tag()));
        std::fs::create_dir(&staging)
            .map_err(|e| bad(format!("{flag} {}: cannot write into it ({e})", dir.display())))
            .map_err(refuse)?;
        Ok(OutDir { dir: dir.to_path_buf(), staging, created, committed: false, _lock: lock })
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Where to write a file that `commit` will move into the folder.
    pub fn staging(&self) -> &Path {
        &self.staging
    }

    /// Moves the written files into the folder and removes the other `known` names there (an
    /// earlier run's plots, say), so the folder holds this run's files only.
    pub fn commit(mut self, written: &[&str], known: &[&str]) -> anyhow::Result<()> {
        for name in written.iter().chain(known) {
            replaceable(&self.dir.join(name)).map_err(anyhow::Error::msg)?;
        }
        for name in known.iter().filter(|n| !written.contains(n)) {
            let stale = self.dir.join(name);
            if stale.is_file() {
                std::fs::remove_file(&stale)
                    .with_context(|| format!("removing the earlier run's {}", stale.display()))?;
            }
        }
        for name in written {
            std::fs::rename(self.staging.join(name), self.dir.join(name))
                .with_context(|| format!("moving {name} into {}", self.dir.display()))?;
        }
        self.committed = true;
        std::fs::remove_dir(&self.staging)
            .with_context(|| format!("removing {}", self.staging.display()))
    }
}

/// A run that fails between `prepare` and `commit` leaves neither its staging folder, nor its
/// files, nor the folders it created.
impl Drop for OutDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.staging);
        if !self.committed {
            remove_dirs(&self.created);
        }
    }
}

/// An output file written under a name unique to the process beside it and renamed when complete.
pub struct OutFile {
    path: PathBuf,
    partial: PathBuf,
    created: Vec<PathBuf>,
}

impl OutFile {
    /// Checks `path` before the run (a trailing slash, or anything but a regular file there, is
    /// bad input), creates its folder and the partial file, so an unwritable folder is found now.
    pub fn prepare(path: &Path, flag: &str) -> Result<OutFile, CliError> {
        let text = path.as_os_str().to_string_lossy();
        let name = match path.file_name() {
            Some(n) if !text.ends_with('/') && !text.ends_with("/.") => n.to_string_lossy(),
            _ => {
                return Err(bad(format!(
                    "{flag} {text}: expected a file name, not a folder (drop the trailing `/` or name the file)"
                )));
            }
        };
        replaceable(path).map_err(|e| bad(format!("{flag} {e}")))?;
        let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
        let created = create_dirs(dir, flag, path)?;
        remove_stale(dir);
        let partial = dir.join(format!(".{name}.{}.partial", unique_tag()));
        if let Err(e) = File::create_new(&partial) {
            remove_dirs(&created);
            return Err(bad(format!(
                "{flag} {}: cannot write into {} ({e})",
                path.display(),
                dir.display()
            )));
        }
        Ok(OutFile { path: path.to_path_buf(), partial, created })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Where to write; `commit` renames it to the final path.
    pub fn partial(&self) -> &Path {
        &self.partial
    }

    pub fn commit(self) -> anyhow::Result<()> {
        replaceable(&self.path).map_err(anyhow::Error::msg)?;
        std::fs::rename(&self.partial, &self.path).with_context(|| {
            format!("moving {} to {}", self.partial.display(), self.path.display())
        })
    }

    /// Writes `contents` whole and moves it into place.
    pub fn write(self, contents: impl AsRef<[u8]>) -> anyhow::Result<()> {
        std::fs::write(&self.partial, contents)
            .with_context(|| format!("writing {}", self.partial.display()))?;
        self.commit()
    }
}

/// A run that fails before `commit` leaves no partial file, nor the folders it created (after a
/// commit there is no partial file, and the folders hold the output: both stay).
impl Drop for OutFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.partial);
        remove_dirs(&self.created);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tag_names_its_process() {
        let tag = unique_tag();
        assert_eq!(tag_pid(&tag), Some(std::process::id()));
        assert_ne!(unique_tag(), tag);
        assert_eq!(tag_pid("score.json"), None);
    }

    #[test]
    fn partial_files_of_dead_processes_are_removed_and_others_kept() {
        let dir = tempfile::tempdir().unwrap();
        // pid 0x7fffffff is above Linux's pid limit: never a running process.
        let dead = dir.path().join(".score.json.2147483647-0123abcd.partial");
        let dead_dir = dir.path().join(".partial-2147483647-0123abcd");
        let live = dir.path().join(format!(".score.json.{}.partial", unique_tag()));
        let mine = dir.path().join(".notes.partial");
        for f in [&dead, &live, &mine] {
            std::fs::write(f, "x").unwrap();
        }
        std::fs::create_dir(&dead_dir).unwrap();
        remove_stale(dir.path());
        assert!(!dead.exists() && !dead_dir.exists());
        assert!(live.exists() && mine.exists());
    }
}
