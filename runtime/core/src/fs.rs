//! Writing files so that a crash leaves the old file or the new one, never half of one.

use std::io::Write;
use std::path::Path;

use crate::Error;

/// Writes `bytes` to `path` atomically: a temporary file in the same folder, synced, then
/// renamed over the target. Creates the folder if needed.
pub fn atomic_write(path: &Path, bytes: &[u8]) -> Result<(), Error> {
    let dir = path.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, "cannot create folder", e))?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let mut file = std::fs::File::create(&tmp).map_err(|e| Error::io(&tmp, "cannot create", e))?;
    file.write_all(bytes)
        .map_err(|e| Error::io(&tmp, "cannot write", e))?;
    file.sync_all()
        .map_err(|e| Error::io(&tmp, "cannot sync", e))?;
    drop(file);
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, "cannot rename into place", e))
}
