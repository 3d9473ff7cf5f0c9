//! One writer per output directory: the commands that write a directory
//! (`build`, `merge`, `train`, `train-fgd`, `sample`, `demo`) hold an
//! exclusive lock on `DIR/.gestadapt.lock` while they run, and a second run
//! into the same directory is refused (exit code 2) instead of deleting the
//! first one's files.
//!
//! The lock is the operating system's advisory file lock (`flock` on Unix,
//! `LockFileEx` on Windows), so it ends with the process however that ends:
//! the file a killed run leaves behind is a stale lock that the next run
//! takes over without a word. The file keeps the holder's process id and
//! command, for the message a refused run prints.

use std::fs::{self, File, OpenOptions};
use std::io::{Seek, SeekFrom, Write};
use std::path::Path;

use super::UsageError;

/// The lock file's name inside the directory.
pub const FILE_NAME: &str = ".gestadapt.lock";

/// An exclusive lock on an output directory, released when dropped.
#[derive(Debug)]
pub struct OutputLock {
    _file: File,
}

impl OutputLock {
    /// Creates `dir` if needed and locks it for `command`, or refuses with a
    /// usage error naming the run that holds it.
    pub fn acquire(dir: &Path, command: &str) -> anyhow::Result<OutputLock> {
        fs::create_dir_all(dir)
            .map_err(|e| anyhow::anyhow!("{}: cannot create the directory: {e}", dir.display()))?;
        let path = dir.join(FILE_NAME);
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(|e| anyhow::anyhow!("{}: cannot open the lock: {e}", path.display()))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(fs::TryLockError::WouldBlock) => {
                let holder = fs::read_to_string(&path).unwrap_or_default();
                let holder = holder.trim();
                let holder = if holder.is_empty() {
                    "another gestadapt run".to_string()
                } else {
                    format!("another gestadapt run ({holder})")
                };
                return Err(UsageError(format!(
                    "{}: {holder} is writing to this directory; wait for it to end, or give \
                     another --out",
                    dir.display()
                ))
                .into());
            }
            Err(fs::TryLockError::Error(e)) => {
                anyhow::bail!("{}: cannot lock: {e}", path.display())
            }
        }
        // Only the holder writes the file, so a refused run reads a whole line.
        file.set_len(0)?;
        file.seek(SeekFrom::Start(0))?;
        writeln!(file, "process {} `gestadapt {command}`", std::process::id())?;
        file.flush()?;
        Ok(OutputLock { _file: file })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_on_one_directory_is_refused_until_the_first_ends() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out");
        let first = OutputLock::acquire(&out, "build").unwrap();
        let second = OutputLock::acquire(&out, "merge").unwrap_err();
        let message = second.to_string();
        assert!(second.is::<UsageError>(), "{message}");
        assert!(
            message.contains(&format!("process {} `gestadapt build`", std::process::id())),
            "{message}"
        );
        drop(first);
        let _third = OutputLock::acquire(&out, "merge").unwrap();
        let text = fs::read_to_string(out.join(FILE_NAME)).unwrap();
        assert_eq!(
            text,
            format!("process {} `gestadapt merge`\n", std::process::id())
        );
    }

    #[test]
    fn a_lock_file_left_by_a_dead_run_is_taken_over() {
        let dir = tempfile::tempdir().unwrap();
        fs::write(
            dir.path().join(FILE_NAME),
            "process 999999 `gestadapt build`\n",
        )
        .unwrap();
        OutputLock::acquire(dir.path(), "build").unwrap();
    }
}
