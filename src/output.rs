//! Output folders and files that never mix two runs or look complete when they are not: a run's
//! files are written into a hidden staging folder and moved into place when all are written,
//! files an earlier run left there under this command's names are removed, and a path that
//! cannot be written is bad input found before the run, not after it.
use std::path::{Path, PathBuf};

use anyhow::{Context, anyhow};

use crate::CliError;

pub struct OutDir {
    dir: PathBuf,
    staging: PathBuf,
}

impl OutDir {
    /// Checks `dir` (a file in the way is bad input) and creates it and its staging folder.
    pub fn prepare(dir: &Path, flag: &str) -> Result<OutDir, CliError> {
        if dir.exists() && !dir.is_dir() {
            return Err(CliError::BadInput(anyhow!(
                "{flag} {}: expected a folder, found a file",
                dir.display()
            )));
        }
        let staging = dir.join(format!(".partial-{}", std::process::id()));
        std::fs::create_dir_all(&staging).map_err(|e| {
            CliError::BadInput(anyhow!("{flag} {}: cannot create the folder ({e})", dir.display()))
        })?;
        Ok(OutDir { dir: dir.to_path_buf(), staging })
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
    pub fn commit(self, written: &[&str], known: &[&str]) -> anyhow::Result<()> {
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
        std::fs::remove_dir(&self.staging)
            .with_context(|| format!("removing {}", self.staging.display()))
    }
}

/// A run that fails between `prepare` and `commit` leaves neither its staging folder nor its files.
impl Drop for OutDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.staging);
    }
}

/// An output file written under a temporary name beside it and renamed when complete.
pub struct OutFile {
    path: PathBuf,
    partial: PathBuf,
}

impl OutFile {
    /// Checks `path` before the run (a folder in the way is bad input) and creates its folder.
    pub fn prepare(path: &Path, flag: &str) -> Result<OutFile, CliError> {
        if path.is_dir() {
            return Err(CliError::BadInput(anyhow!(
                "{flag} {}: expected a file name, found a folder",
                path.display()
            )));
        }
        let Some(name) = path.file_name() else {
            return Err(CliError::BadInput(anyhow!(
                "{flag} {}: expected a file name",
                path.display()
            )));
        };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| {
                CliError::BadInput(anyhow!(
                    "{flag} {}: cannot create the folder {} ({e})",
                    path.display(),
                    dir.display()
                ))
            })?;
        }
        let partial = path.with_file_name(format!(".{}.partial", name.to_string_lossy()));
        Ok(OutFile { path: path.to_path_buf(), partial })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Where to write; `commit` renames it to the final path.
    pub fn partial(&self) -> &Path {
        &self.partial
    }

    pub fn commit(self) -> anyhow::Result<()> {
        std::fs::rename(&self.partial, &self.path).with_context(|| {
            format!("moving {} to {}", self.partial.display(), self.path.display())
        })
    }
}

/// A run that fails before `commit` leaves no partial file behind.
impl Drop for OutFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.partial);
    }
}
