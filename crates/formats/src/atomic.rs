//! Writing files so that a killed run never leaves a half-written one: every
//! writer of the crate writes into a temporary file beside its target, syncs
//! it, and renames it into place ([`tempfile::NamedTempFile::persist`]).

use std::io;
use std::path::Path;

use tempfile::NamedTempFile;

/// A temporary file in `path`'s directory, so that the final rename stays on
/// one file system. Its mode is 0644, as for any output file: tempfile's
/// own 0600 would make shards unreadable to the rest of a lab.
pub fn temp_beside(path: &Path) -> io::Result<NamedTempFile> {
    temp_beside_with_suffix(path, "")
}

/// [`temp_beside`] with a name ending in `suffix`, for encoders that pick
/// the format from the extension (plotters' PNG encoder does).
pub fn temp_beside_with_suffix(path: &Path, suffix: &str) -> io::Result<NamedTempFile> {
    let dir = match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => dir,
        _ => Path::new("."),
    };
    let mut builder = tempfile::Builder::new();
    builder.prefix(".gestadapt-partial-").suffix(suffix);
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(0o644));
    }
    builder.tempfile_in(dir)
}

/// Writes `bytes` to `path` through a temporary file beside it.
pub fn write(path: &Path, bytes: &[u8]) -> io::Result<()> {
    use std::io::Write;
    let mut temp = temp_beside(path)?;
    temp.write_all(bytes)?;
    temp.as_file().sync_all()?;
    temp.persist(path).map_err(|e| e.error)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn persisted_files_are_world_readable_and_nothing_is_left_over() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("out.bin");
        let temp = temp_beside(&target).unwrap();
        std::fs::write(temp.path(), b"data").unwrap();
        temp.persist(&target).unwrap();
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(&target).unwrap().permissions().mode();
            assert_eq!(mode & 0o777, 0o644);
        }
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}
