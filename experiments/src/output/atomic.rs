//! Atomic files: a crash, a kill or a full disk never leaves a truncated file under a final name
//! (CONTRACT.md "Output dataset").

use std::fs::{self, File};
use std::io::Write;
use std::path::Path;

use super::{OutputError, io_err};

/// Writes a file atomically: `write` fills a hidden temporary file in the same directory
/// (`.tmp-<name>-<pid>`), which is fsync'd and renamed over `path`, then the directory is
/// fsync'd so the rename survives a crash. On any error the temporary file is removed and
/// nothing appears under `path`.
pub fn write_atomic<E>(
    path: &Path,
    write: impl FnOnce(File) -> Result<File, E>,
    wrap: impl FnOnce(E) -> OutputError,
) -> Result<(), OutputError> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".tmp-{name}-{}", std::process::id()));
    let result = (|| {
        let file = File::create(&tmp).map_err(io_err(&tmp))?;
        let file = write(file).map_err(wrap)?;
        file.sync_all().map_err(io_err(&tmp))?;
        drop(file);
        fs::rename(&tmp, path).map_err(io_err(path))?;
        sync_dir(dir)
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result
}

/// Writes bytes atomically (manifests, `_SUCCESS`).
pub fn write_bytes_atomic(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    let p = path.to_owned();
    write_atomic(
        path,
        |mut f| f.write_all(bytes).map(|_| f),
        |source| OutputError::Io { path: p, source },
    )
}

/// Makes a directory's entries (a rename, a removal) durable.
pub fn sync_dir(dir: &Path) -> Result<(), OutputError> {
    // Directories can be opened and fsync'd on Unix; elsewhere this is best effort.
    #[cfg(unix)]
    {
        File::open(dir)
            .and_then(|d| d.sync_all())
            .map_err(io_err(dir))?;
    }
    #[cfg(not(unix))]
    let _ = dir;
    Ok(())
}
