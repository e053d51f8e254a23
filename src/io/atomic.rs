//! Write-then-rename, so that a product appears complete or not at all.

use super::{IoError, Result};
use std::path::{Path, PathBuf};

/// Writes the product at `path` through `write`, which is handed a temporary path
/// in the same folder (hidden, ending in `.partial`) and must write the whole file
/// there. When `write` succeeds the file is flushed to disk and renamed onto `path`
/// in one step; when it fails the temporary file is removed and `path` is left as
/// it was (an existing product is not touched). Parent folders are created.
pub fn write_atomic<T>(path: &Path, write: impl FnOnce(&Path) -> Result<T>) -> Result<T> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    std::fs::create_dir_all(&dir).map_err(|e| IoError::os(&dir, e))?;
    let name = path
        .file_name()
        .ok_or_else(|| IoError::content(path, "an output needs a file name"))?
        .to_string_lossy()
        .into_owned();
    let tmp = tempfile::Builder::new()
        .prefix(&format!(".{name}."))
        .suffix(".partial")
        .tempfile_in(&dir)
        .map_err(|e| IoError::os(path, e))?
        .into_temp_path();
    // an error names the product, not the hidden file it was being written to
    let value = write(&tmp).map_err(|e| e.naming(&tmp, path))?;
    // a product is an ordinary file (the temporary one is created private)
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&tmp, std::fs::Permissions::from_mode(0o644)).map_err(|e| IoError::os(path, e))?;
    }
    std::fs::File::open(&tmp).and_then(|f| f.sync_all()).map_err(|e| IoError::os(path, e))?;
    tmp.persist(path).map_err(|e| IoError::os(path, e.error))?;
    Ok(value)
}

/// Removes a product that is no longer valid, if it is there.
pub fn remove_if_present(path: &Path) -> Result<()> {
    match std::fs::remove_file(path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(IoError::os(path, e)),
        _ => Ok(()),
    }
}

/// Writes `bytes` (a text, a JSON document) at `path` through [`write_atomic`].
pub fn write_bytes(path: &Path, bytes: impl AsRef<[u8]>) -> Result<()> {
    write_atomic(path, |tmp| std::fs::write(tmp, bytes.as_ref()).map_err(|e| IoError::os(tmp, e)))
}

/// Creates (truncating) a buffered file for a writer running inside [`write_atomic`].
pub(crate) fn create(path: &Path) -> Result<std::io::BufWriter<std::fs::File>> {
    std::fs::File::create(path).map(|f| std::io::BufWriter::with_capacity(1 << 20, f)).map_err(|e| IoError::os(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn leftovers(dir: &Path) -> Vec<String> {
        std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect()
    }

    #[test]
    fn a_failed_write_leaves_nothing_under_the_name() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("dem.tif");
        let err = write_atomic(&path, |tmp| {
            let mut f = create(tmp)?;
            f.write_all(&[1u8; 4096]).unwrap();
            f.flush().unwrap();
            Err::<(), _>(IoError::content(tmp, "simulated failure half-way"))
        })
        .unwrap_err();
        assert!(err.to_string().contains("simulated failure"));
        assert!(!path.exists());
        assert!(leftovers(dir.path()).is_empty(), "{:?}", leftovers(dir.path()));
    }

    #[test]
    fn a_failed_rewrite_keeps_the_old_product() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.csv");
        write_atomic(&path, |tmp| std::fs::write(tmp, "old").map_err(|e| IoError::os(tmp, e))).unwrap();
        let _ = write_atomic(&path, |tmp| {
            std::fs::write(tmp, "new but broken").unwrap();
            Err::<(), _>(IoError::content(tmp, "boom"))
        });
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "old");
        assert_eq!(leftovers(dir.path()), vec!["a.csv".to_string()]);
    }

    #[test]
    fn a_successful_write_appears_whole() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sub/b.txt");
        write_atomic(&path, |tmp| std::fs::write(tmp, "hello").map_err(|e| IoError::os(tmp, e))).unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "hello");
        assert_eq!(leftovers(&dir.path().join("sub")), vec!["b.txt".to_string()]);
    }
}
