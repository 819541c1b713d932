//! File input and output with the project's guarantees: bounded reads, atomic writes.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};

/// Reading or writing a file failed; the message names the path.
#[derive(Debug, thiserror::Error, miette::Diagnostic)]
pub enum FileError {
    /// The OS refused.
    #[error("cannot {action} `{path}`: {source}")]
    #[diagnostic(code(io))]
    Io {
        /// "read", "write"…
        action: &'static str,
        /// The path.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// The file is larger than the caller accepts.
    #[error("`{path}` is larger than {max} bytes")]
    #[diagnostic(code(io::too_large), help("is this the right file?"))]
    TooLarge {
        /// The path.
        path: PathBuf,
        /// The limit.
        max: u64,
    },
    /// The file is not UTF-8 text.
    #[error("`{path}` is not UTF-8 text")]
    #[diagnostic(code(io::encoding))]
    NotText {
        /// The path.
        path: PathBuf,
    },
}

/// Read a UTF-8 text file of at most `max` bytes (`-` reads standard input).
pub fn read_text(path: &Path, max: u64) -> Result<String, FileError> {
    let io = |action, source| FileError::Io {
        action,
        path: path.to_path_buf(),
        source,
    };
    let mut bytes = Vec::new();
    if path == Path::new("-") {
        std::io::stdin()
            .take(max + 1)
            .read_to_end(&mut bytes)
            .map_err(|e| io("read", e))?;
    } else {
        std::fs::File::open(path)
            .map_err(|e| io("open", e))?
            .take(max + 1)
            .read_to_end(&mut bytes)
            .map_err(|e| io("read", e))?;
    }
    if bytes.len() as u64 > max {
        return Err(FileError::TooLarge {
            path: path.to_path_buf(),
            max,
        });
    }
    String::from_utf8(bytes).map_err(|_| FileError::NotText {
        path: path.to_path_buf(),
    })
}

/// Write `contents` to `path` atomically: a temporary file in the same directory, synced,
/// then renamed over the target, so readers never see a half-written file.
pub fn write_atomic(path: &Path, contents: &[u8]) -> Result<(), FileError> {
    write_atomic_with(path, |file| {
        file.write_all(contents).map_err(|source| FileError::Io {
            action: "write",
            path: path.to_path_buf(),
            source,
        })
    })
}

/// [`write_atomic`] for output produced piece by piece: `fill` writes into the (buffered)
/// temporary file; only if it succeeds is the file synced and renamed over `path`. On any
/// error the temporary file is removed and `path` is untouched.
pub fn write_atomic_with<E: From<FileError>>(
    path: &Path,
    fill: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> Result<(), E>,
) -> Result<(), E> {
    let io = |action, source| FileError::Io {
        action,
        path: path.to_path_buf(),
        source,
    };
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    // Unique per process and per call: two threads (or two writes of one thread) to one
    // name never share a temporary file.
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let serial = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let tmp = dir.join(format!(".{name}.{}.{serial}.tmp", std::process::id()));
    let result = (|| {
        let file =
            std::fs::File::create(&tmp).map_err(|e| io("create a temporary file beside", e))?;
        let mut out = std::io::BufWriter::new(file);
        fill(&mut out)?;
        let file = out.into_inner().map_err(|e| io("write", e.into_error()))?;
        file.sync_all().map_err(|e| io("sync", e))?;
        std::fs::rename(&tmp, path).map_err(|e| io("replace", e))?;
        // The rename is durable only once the folder's entry is on disk too.
        if let Ok(folder) = std::fs::File::open(dir) {
            let _ = folder.sync_all();
        }
        Ok(())
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Check, before any work, that a file can be written at `path`: its folder exists and the
/// path is not a folder. A long run should not end by failing to save what it made.
pub fn check_output_file(path: &Path) -> Result<(), FileError> {
    let io = |source| FileError::Io {
        action: "write",
        path: path.to_path_buf(),
        source,
    };
    if path == Path::new("-") {
        return Ok(());
    }
    if path.is_dir() {
        return Err(io(std::io::Error::new(
            std::io::ErrorKind::IsADirectory,
            "it is a folder; name a file",
        )));
    }
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if !dir.is_dir() {
        return Err(io(std::io::Error::new(
            std::io::ErrorKind::NotFound,
            format!(
                "its folder `{}` does not exist; create it first",
                dir.display()
            ),
        )));
    }
    Ok(())
}

/// Check, before any work, that a folder can be made at `path`: it is a folder already, or
/// its parent exists.
pub fn check_output_dir(path: &Path) -> Result<(), FileError> {
    if path.is_dir() {
        return Ok(());
    }
    if path.exists() {
        return Err(FileError::Io {
            action: "create the folder",
            path: path.to_path_buf(),
            source: std::io::Error::new(
                std::io::ErrorKind::AlreadyExists,
                "a file is in the way; name a folder",
            ),
        });
    }
    check_output_file(path)
}

/// Create `dir` and its missing parents.
pub fn create_dir_all(dir: &Path) -> Result<(), FileError> {
    std::fs::create_dir_all(dir).map_err(|source| FileError::Io {
        action: "create the directory",
        path: dir.to_path_buf(),
        source,
    })
}

/// Remove the file `path`; whether it was there.
pub fn remove_file(path: &Path) -> Result<bool, FileError> {
    match std::fs::remove_file(path) {
        Ok(()) => Ok(true),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(false),
        Err(source) => Err(FileError::Io {
            action: "remove",
            path: path.to_path_buf(),
            source,
        }),
    }
}

/// Write `bytes` to `path` ([`write_atomic`]) unless it already holds exactly them; whether
/// it wrote. A rerun that produces the same output touches nothing.
pub fn write_if_changed(path: &Path, bytes: &[u8]) -> Result<bool, FileError> {
    // Read at most one byte more than the new contents: whatever sits at the name (a huge
    // file, a device) cannot make this read unbounded.
    let same = std::fs::File::open(path).is_ok_and(|file| {
        let mut old = Vec::with_capacity(bytes.len() + 1);
        file.take(bytes.len() as u64 + 1)
            .read_to_end(&mut old)
            .is_ok_and(|_| old == bytes)
    });
    if same {
        return Ok(false);
    }
    write_atomic(path, bytes)?;
    Ok(true)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn concurrent_writes_to_one_name_never_share_a_temporary_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.json");
        std::thread::scope(|s| {
            for t in 0..8u8 {
                let path = &path;
                s.spawn(move || {
                    for _ in 0..20 {
                        write_atomic(path, &[t; 4096]).unwrap();
                    }
                });
            }
        });
        // One writer's whole contents, never a mixture, and no temporary file left over.
        let bytes = std::fs::read(&path).unwrap();
        assert!(bytes.len() == 4096 && bytes.iter().all(|b| *b == bytes[0]));
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn outputs_are_checked_before_the_work() {
        let dir = tempfile::tempdir().unwrap();
        assert!(check_output_file(&dir.path().join("a.json")).is_ok());
        assert!(check_output_file(dir.path()).is_err());
        let err = check_output_file(&dir.path().join("nodir/a.json")).unwrap_err();
        assert!(err.to_string().contains("does not exist"), "{err}");
        assert!(check_output_dir(&dir.path().join("new")).is_ok());
        std::fs::write(dir.path().join("f"), b"x").unwrap();
        assert!(check_output_dir(&dir.path().join("f")).is_err());
        assert!(check_output_dir(&dir.path().join("nodir/new")).is_err());
    }

    #[test]
    fn a_failed_fill_leaves_the_old_file_and_no_temporary() {
        let dir = std::env::temp_dir().join(format!("vlamotor-fsio-fill-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("rec.bin");
        write_atomic(&path, b"old").unwrap();
        let failed: Result<(), FileError> = write_atomic_with(&path, |out| {
            out.write_all(b"half of a new").unwrap();
            Err(FileError::Io {
                action: "encode",
                path: path.clone(),
                source: std::io::Error::other("the encoder gave up"),
            })
        });
        assert!(failed.is_err());
        assert_eq!(std::fs::read(&path).unwrap(), b"old");
        let left: Vec<_> = std::fs::read_dir(&dir).unwrap().flatten().collect();
        assert_eq!(left.len(), 1, "{left:?}");
        write_atomic_with::<FileError>(&path, |out| {
            out.write_all(b"new").map_err(|e| FileError::Io {
                action: "write",
                path: path.clone(),
                source: e,
            })
        })
        .unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"new");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn atomic_write_then_bounded_read() {
        let dir = std::env::temp_dir().join(format!("vlamotor-fsio-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("x.txt");
        write_atomic(&path, b"hello").unwrap();
        write_atomic(&path, b"hello again").unwrap();
        assert_eq!(read_text(&path, 100).unwrap(), "hello again");
        assert!(matches!(
            read_text(&path, 5),
            Err(FileError::TooLarge { .. })
        ));
        std::fs::write(&path, [0xff, 0xfe]).unwrap();
        assert!(matches!(
            read_text(&path, 5),
            Err(FileError::NotText { .. })
        ));
        assert!(
            std::fs::read_dir(&dir).unwrap().count() == 1,
            "no temporary file is left"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
