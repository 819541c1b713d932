//! File input and output with the project's guarantees: bounded reads, atomic writes, and
//! one rule for what an output path may be.
//!
//! # Files vlamotor writes
//!
//! Every output goes through [`write_atomic`] or [`write_atomic_with`], which look at what
//! is at the path first ([`output_target`]):
//!
//! - a regular file, or nothing yet: a temporary file beside it is written, synced and
//!   renamed over it, then the folder is synced, so a reader sees the old file or the whole
//!   new one, never a half-written one;
//! - a symbolic link: followed, link by link, to the path it names (a dangling link to a
//!   new file there), and that path is replaced as above; the link stays and shows the
//!   new contents;
//! - a FIFO or a character or block device (`/dev/null`, `/dev/stdout`, a pipe a reader
//!   waits on): written through in place, never replaced; a write error such as a full
//!   device (`/dev/full`) is reported;
//! - `-`: standard output (a reader that leaves early is not an error, as for the
//!   commands' printed output);
//! - a folder, a link to one, or a socket: refused.
//!
//! Output made piece by piece ([`write_atomic_with`]) for a FIFO, a device or `-` is made
//! in an unnamed temporary file first and copied once complete, so the encoder may seek and
//! a failure writes nothing. [`check_output_file`] and [`check_output_dir`] apply the same
//! rules before any work. Reading, `-` is standard input ([`read_text`]).

use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// How many symbolic links an output path may go through (Linux's own limit).
const MAX_LINKS: usize = 40;

/// The path that means standard input when read and standard output when written.
pub const STDIO: &str = "-";

/// Whether `path` is `-`, standard input or output.
pub fn is_stdio(path: &Path) -> bool {
    path == Path::new(STDIO)
}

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
    let bytes = read_bytes(path, max)?;
    String::from_utf8(bytes).map_err(|_| FileError::NotText {
        path: path.to_path_buf(),
    })
}

/// Read a file of at most `max` bytes (`-` reads standard input).
pub fn read_bytes(path: &Path, max: u64) -> Result<Vec<u8>, FileError> {
    let io = |action, source| FileError::Io {
        action,
        path: path.to_path_buf(),
        source,
    };
    let mut bytes = Vec::new();
    if is_stdio(path) {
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
    Ok(bytes)
}

/// Where an output path leads once `-` and symbolic links are resolved: how it is written.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum OutputTarget {
    /// `-`: the process's standard output.
    Stdout,
    /// A FIFO or a character or block device at this path: written through, in place.
    Stream(PathBuf),
    /// A regular file or nothing yet at this path: replaced atomically.
    File(PathBuf),
}

/// What writing to `path` means ([`OutputTarget`]): symbolic links are followed to the path
/// they name; a folder, a link to one, a socket or a loop of links is refused.
pub fn output_target(path: &Path) -> Result<OutputTarget, FileError> {
    let refuse = |message: String| FileError::Io {
        action: "write",
        path: path.to_path_buf(),
        source: std::io::Error::new(std::io::ErrorKind::InvalidInput, message),
    };
    if is_stdio(path) {
        return Ok(OutputTarget::Stdout);
    }
    let resolved = follow_links(path)?;
    let via = if resolved == path {
        String::new()
    } else {
        format!("its link leads to `{}`, which ", resolved.display())
    };
    let meta = match std::fs::metadata(&resolved) {
        Ok(meta) => meta,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Ok(OutputTarget::File(resolved));
        }
        Err(source) => {
            return Err(FileError::Io {
                action: "inspect",
                path: path.to_path_buf(),
                source,
            });
        }
    };
    use std::os::unix::fs::FileTypeExt;
    let kind = meta.file_type();
    if kind.is_file() {
        Ok(OutputTarget::File(resolved))
    } else if kind.is_dir() {
        Err(refuse(format!("{via}is a folder; name a file")))
    } else if kind.is_fifo() || kind.is_char_device() || kind.is_block_device() {
        Ok(OutputTarget::Stream(resolved))
    } else {
        Err(refuse(format!(
            "{via}is a socket or another special file; name a file"
        )))
    }
}

/// Follow `path` through symbolic links to the path that is not one (or does not exist).
fn follow_links(path: &Path) -> Result<PathBuf, FileError> {
    let mut at = path.to_path_buf();
    for _ in 0..MAX_LINKS {
        match std::fs::symlink_metadata(&at) {
            Ok(meta) if meta.file_type().is_symlink() => {
                // A link that ends at a FIFO or a device is written through as it is: the
                // kernel's own links (`/dev/stdout` → `/proc/self/fd/1` → `pipe:[…]`) name
                // no path that could be followed by hand.
                if std::fs::metadata(&at).is_ok_and(|m| !m.is_file() && !m.is_dir()) {
                    return Ok(at);
                }
                let target = std::fs::read_link(&at).map_err(|source| FileError::Io {
                    action: "follow the link",
                    path: at.clone(),
                    source,
                })?;
                // A relative target is relative to the link's folder, as the kernel reads it.
                at = match at.parent() {
                    Some(dir) if target.is_relative() => dir.join(target),
                    _ => target,
                };
            }
            Ok(_) => return Ok(at),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(at),
            Err(source) => {
                return Err(FileError::Io {
                    action: "inspect",
                    path: at,
                    source,
                });
            }
        }
    }
    Err(FileError::Io {
        action: "write",
        path: path.to_path_buf(),
        source: std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!("more than {MAX_LINKS} symbolic links in a row (a loop?)"),
        ),
    })
}

/// Write `contents` to `path` by the rules of [`output_target`]: a regular file is replaced
/// atomically (a temporary file in the same folder, synced, renamed over it), a FIFO or a
/// device is written through, `-` is standard output.
pub fn write_atomic(path: &Path, contents: &[u8]) -> Result<(), FileError> {
    let io = |action, source| FileError::Io {
        action,
        path: path.to_path_buf(),
        source,
    };
    match output_target(path)? {
        OutputTarget::Stdout => write_stdout(path, |out| out.write_all(contents)),
        OutputTarget::Stream(at) => {
            let mut file = open_stream(path, &at)?;
            file.write_all(contents).map_err(|e| io("write", e))?;
            finish_stream(path, file)
        }
        OutputTarget::File(at) => replace_file(path, &at, |file| {
            file.write_all(contents).map_err(|e| io("write", e))
        }),
    }
}

/// [`write_atomic`] for output produced piece by piece: `fill` writes into a (buffered)
/// temporary file; only if it succeeds does the output reach `path` (renamed over a regular
/// file, copied into a FIFO, a device or standard output). On any error the temporary file
/// is removed and `path` is untouched.
pub fn write_atomic_with<E: From<FileError>>(
    path: &Path,
    fill: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> Result<(), E>,
) -> Result<(), E> {
    let io = |action, source| FileError::Io {
        action,
        path: path.to_path_buf(),
        source,
    };
    let target = output_target(path)?;
    let at = match target {
        OutputTarget::File(at) => return replace_file(path, &at, fill),
        OutputTarget::Stdout => None,
        OutputTarget::Stream(at) => Some(at),
    };
    // Encoders may seek (MCAP does), which a pipe cannot: make the whole output in an
    // unnamed file, then copy it once it is complete.
    let spool = spool_file().map_err(|e| io("create a temporary file for", e))?;
    let mut spool = std::io::BufWriter::new(spool);
    fill(&mut spool)?;
    let mut file = spool
        .into_inner()
        .map_err(|e| io("write a temporary file for", e.into_error()))?;
    file.rewind()
        .map_err(|e| io("read back the temporary file for", e))?;
    match at {
        None => write_stdout(path, |out| std::io::copy(&mut file, out).map(|_| ()))?,
        Some(at) => {
            let mut stream = open_stream(path, &at)?;
            std::io::copy(&mut file, &mut stream).map_err(|e| io("write", e))?;
            finish_stream(path, stream)?;
        }
    }
    Ok(())
}

type BufWriterFile = std::io::BufWriter<std::fs::File>;

/// A fresh temporary file open for reading and writing, already unlinked, so nothing is
/// left behind whatever happens.
fn spool_file() -> std::io::Result<std::fs::File> {
    let path = std::env::temp_dir().join(unique_name("vlamotor-spool"));
    let file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create_new(true)
        .open(&path)?;
    std::fs::remove_file(&path)?;
    Ok(file)
}

/// `.{stem}.{pid}.{serial}.tmp`: unique per process and per call, so two threads (or two
/// writes of one thread) to one name never share a temporary file.
fn unique_name(stem: &str) -> String {
    static NEXT: AtomicU64 = AtomicU64::new(0);
    let serial = NEXT.fetch_add(1, Ordering::Relaxed);
    format!(".{stem}.{}.{serial}.tmp", std::process::id())
}

/// Write to standard output, after whatever the process printed there before; a reader
/// that has gone is not an error (as for the commands' printed output).
fn write_stdout(
    path: &Path,
    write: impl FnOnce(&mut std::io::StdoutLock<'static>) -> std::io::Result<()>,
) -> Result<(), FileError> {
    let mut out = std::io::stdout().lock();
    match write(&mut out).and_then(|()| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(FileError::Io {
            action: "write",
            path: path.to_path_buf(),
            source: e,
        }),
        _ => Ok(()),
    }
}

/// Open a FIFO or a device for writing in place (a FIFO waits here for its reader).
fn open_stream(path: &Path, at: &Path) -> Result<std::fs::File, FileError> {
    std::fs::OpenOptions::new()
        .write(true)
        .open(at)
        .map_err(|source| FileError::Io {
            action: "open",
            path: path.to_path_buf(),
            source,
        })
}

/// Flush a FIFO or a device; a block device is synced too (FIFOs and character devices
/// have nothing to sync).
fn finish_stream(path: &Path, mut file: std::fs::File) -> Result<(), FileError> {
    use std::os::unix::fs::FileTypeExt;
    let io = |source| FileError::Io {
        action: "write",
        path: path.to_path_buf(),
        source,
    };
    file.flush().map_err(io)?;
    if file
        .metadata()
        .is_ok_and(|m| m.file_type().is_block_device())
    {
        file.sync_all().map_err(io)?;
    }
    Ok(())
}

/// The atomic replacement of the regular file (or new path) `at`, which `path` names.
fn replace_file<E: From<FileError>>(
    path: &Path,
    at: &Path,
    fill: impl FnOnce(&mut BufWriterFile) -> Result<(), E>,
) -> Result<(), E> {
    let io = |action, source| FileError::Io {
        action,
        path: path.to_path_buf(),
        source,
    };
    let dir = folder_of(at);
    let name = at
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    let tmp = dir.join(unique_name(&name));
    let result = (|| {
        let file =
            std::fs::File::create(&tmp).map_err(|e| io("create a temporary file beside", e))?;
        let mut out = std::io::BufWriter::new(file);
        fill(&mut out)?;
        let file = out.into_inner().map_err(|e| io("write", e.into_error()))?;
        file.sync_all().map_err(|e| io("sync", e))?;
        std::fs::rename(&tmp, at).map_err(|e| io("replace", e))?;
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

/// The folder a path's last component lives in (`.` for a bare name).
fn folder_of(path: &Path) -> &Path {
    path.parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

/// Check, before any work, that an output file can be written at `path` by the rules of
/// [`output_target`]: `-`, a FIFO or a device will do; otherwise the folder the path (or
/// the link's target) lives in must exist and take a new file. A long run should not end
/// by failing to save what it made.
pub fn check_output_file(path: &Path) -> Result<(), FileError> {
    match output_target(path)? {
        OutputTarget::Stdout | OutputTarget::Stream(_) => Ok(()),
        OutputTarget::File(at) => check_folder_takes_files(path, &at, folder_of(&at)),
    }
}

/// Check, before any work, that a folder of outputs can be made at `path`: it is a folder
/// (or a link to one) that takes new files, or its parent is. `-` is refused: standard
/// output holds one file, not a folder of them.
pub fn check_output_dir(path: &Path) -> Result<(), FileError> {
    let refuse = |source| FileError::Io {
        action: "create the folder",
        path: path.to_path_buf(),
        source,
    };
    if is_stdio(path) {
        return Err(refuse(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "standard output cannot hold a folder of files; name a folder",
        )));
    }
    let at = follow_links(path)?;
    match std::fs::metadata(&at) {
        Ok(meta) if meta.is_dir() => check_folder_takes_files(path, &at, &at),
        Ok(_) => Err(refuse(std::io::Error::new(
            std::io::ErrorKind::AlreadyExists,
            "a file is in the way; name a folder",
        ))),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            check_folder_takes_files(path, &at, folder_of(&at))
        }
        Err(source) => Err(FileError::Io {
            action: "inspect",
            path: path.to_path_buf(),
            source,
        }),
    }
}

/// `dir` (where `path`, resolved to `at`, will be written) exists, is a folder, and a new
/// file can be made in it: a probe file is created and removed at once, the one test
/// that also sees read-only file systems and permissions the way the write will.
fn check_folder_takes_files(path: &Path, at: &Path, dir: &Path) -> Result<(), FileError> {
    let io = |source| FileError::Io {
        action: "write",
        path: path.to_path_buf(),
        source,
    };
    let via = if at == path {
        String::new()
    } else {
        format!(" (its link leads to `{}`)", at.display())
    };
    if !dir.is_dir() {
        return Err(io(std::io::Error::new(
            std::io::ErrorKind::NotFound,
            format!(
                "its folder `{}` does not exist{via}; create it first",
                dir.display()
            ),
        )));
    }
    let probe = dir.join(unique_name("vlamotor-probe"));
    match std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
    {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            Ok(())
        }
        Err(e) => Err(io(std::io::Error::new(
            e.kind(),
            format!("its folder `{}` takes no new file{via}: {e}", dir.display()),
        ))),
    }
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
    // Only a regular file is compared: opening a FIFO to read it would wait for a writer.
    let regular = std::fs::metadata(path).is_ok_and(|m| m.is_file());
    let same = regular
        && std::fs::File::open(path).is_ok_and(|file| {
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

    /// A FIFO at `path`, made with `mkfifo` (the test suite runs where coreutils are).
    fn mkfifo(path: &Path) {
        let status = std::process::Command::new("mkfifo")
            .arg(path)
            .status()
            .unwrap();
        assert!(status.success(), "mkfifo {}", path.display());
    }

    /// A character device node (major, minor) at `path`, or `None` where `mknod` is not
    /// permitted (not root, or a container without the capability).
    fn mknod(path: &Path, major: u32, minor: u32) -> Option<()> {
        let ok = std::process::Command::new("mknod")
            .arg(path)
            .arg("c")
            .arg(major.to_string())
            .arg(minor.to_string())
            .stderr(std::process::Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        ok.then_some(())
    }

    #[test]
    fn a_fifo_is_written_through_not_replaced() {
        use std::os::unix::fs::FileTypeExt;
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("pipe");
        mkfifo(&fifo);
        assert!(check_output_file(&fifo).is_ok());
        assert_eq!(
            output_target(&fifo).unwrap(),
            OutputTarget::Stream(fifo.clone())
        );
        for piecewise in [false, true] {
            let reader = {
                let fifo = fifo.clone();
                std::thread::spawn(move || std::fs::read(&fifo).unwrap())
            };
            let bytes = vec![7u8; 200_000];
            if piecewise {
                write_atomic_with::<FileError>(&fifo, |out| {
                    out.write_all(&bytes[..1000]).unwrap();
                    // The encoder may seek: the spool file allows it even for a pipe.
                    out.seek(std::io::SeekFrom::Start(0)).unwrap();
                    out.write_all(&bytes).unwrap();
                    Ok(())
                })
                .unwrap();
            } else {
                write_atomic(&fifo, &bytes).unwrap();
            }
            assert_eq!(reader.join().unwrap(), bytes);
            assert!(
                std::fs::symlink_metadata(&fifo)
                    .unwrap()
                    .file_type()
                    .is_fifo()
            );
        }
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn a_device_is_written_through_and_its_errors_reported() {
        use std::os::unix::fs::FileTypeExt;
        let dir = tempfile::tempdir().unwrap();
        let null = dir.path().join("null");
        let full = dir.path().join("full");
        if mknod(&null, 1, 3).is_none() || mknod(&full, 1, 7).is_none() {
            // No device nodes of our own here: /dev/null is safe to write through; a bug that
            // replaced it would need root, and the nodes above are what root runs test.
            eprintln!("mknod not permitted: testing /dev/null only");
            write_atomic(Path::new("/dev/null"), b"gone").unwrap();
            return;
        }
        assert!(check_output_file(&null).is_ok() && check_output_file(&full).is_ok());
        write_atomic(&null, b"gone").unwrap();
        write_atomic_with::<FileError>(&null, |out| {
            out.write_all(b"gone too").map_err(|e| FileError::Io {
                action: "write",
                path: null.clone(),
                source: e,
            })
        })
        .unwrap();
        let err = write_atomic(&full, &[1u8; 100_000]).unwrap_err();
        assert!(
            err.to_string().contains("No space left on device") && err.to_string().contains("full"),
            "{err}"
        );
        for node in [&null, &full] {
            let kind = std::fs::symlink_metadata(node).unwrap().file_type();
            assert!(kind.is_char_device(), "{} was replaced", node.display());
        }
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2);
    }

    #[test]
    fn a_symlink_is_followed_and_survives() {
        let dir = tempfile::tempdir().unwrap();
        let real = dir.path().join("real.json");
        std::fs::write(&real, b"old").unwrap();
        let link = dir.path().join("link.json");
        std::os::unix::fs::symlink("real.json", &link).unwrap();
        assert!(check_output_file(&link).is_ok());
        write_atomic(&link, b"new").unwrap();
        assert!(
            std::fs::symlink_metadata(&link)
                .unwrap()
                .file_type()
                .is_symlink()
        );
        assert_eq!(std::fs::read(&real).unwrap(), b"new");
        // A chain of links, the last one dangling: the new file appears where it points.
        let sub = dir.path().join("sub");
        std::fs::create_dir(&sub).unwrap();
        let dangling = sub.join("dangling");
        std::os::unix::fs::symlink("../made.json", &dangling).unwrap();
        let chain = dir.path().join("chain");
        std::os::unix::fs::symlink(&dangling, &chain).unwrap();
        assert!(check_output_file(&chain).is_ok());
        write_atomic(&chain, b"made").unwrap();
        assert_eq!(
            std::fs::read(dir.path().join("made.json")).unwrap(),
            b"made"
        );
        assert!(
            std::fs::symlink_metadata(&chain)
                .unwrap()
                .file_type()
                .is_symlink()
        );
        // A dangling link into a missing folder is refused before the work, naming both.
        let lost = dir.path().join("lost");
        std::os::unix::fs::symlink("nodir/x.json", &lost).unwrap();
        let err = check_output_file(&lost).unwrap_err().to_string();
        assert!(err.contains("nodir") && err.contains("lost"), "{err}");
        // A link to a folder is no output file, but a fine output folder.
        let to_dir = dir.path().join("to_dir");
        std::os::unix::fs::symlink(&sub, &to_dir).unwrap();
        let err = check_output_file(&to_dir).unwrap_err().to_string();
        assert!(err.contains("is a folder"), "{err}");
        assert!(write_atomic(&to_dir, b"x").is_err());
        assert!(check_output_dir(&to_dir).is_ok());
        // A loop of links is refused, not followed forever.
        std::os::unix::fs::symlink("loop_b", dir.path().join("loop_a")).unwrap();
        std::os::unix::fs::symlink("loop_a", dir.path().join("loop_b")).unwrap();
        let err = check_output_file(&dir.path().join("loop_a")).unwrap_err();
        assert!(err.to_string().contains("symbolic links"), "{err}");
    }

    #[test]
    fn standard_output_is_a_file_output_but_no_folder() {
        assert_eq!(output_target(Path::new("-")).unwrap(), OutputTarget::Stdout);
        assert!(check_output_file(Path::new("-")).is_ok());
        let err = check_output_dir(Path::new("-")).unwrap_err().to_string();
        assert!(err.contains("standard output"), "{err}");
    }

    #[test]
    fn a_folder_that_takes_no_file_is_refused_before_the_work() {
        let dir = tempfile::tempdir().unwrap();
        let ro = dir.path().join("ro");
        std::fs::create_dir(&ro).unwrap();
        let mut perms = std::fs::metadata(&ro).unwrap().permissions();
        std::os::unix::fs::PermissionsExt::set_mode(&mut perms, 0o555);
        std::fs::set_permissions(&ro, perms).unwrap();
        let probe_refused = std::fs::File::create(ro.join("p")).is_err();
        let result = check_output_file(&ro.join("a.json"));
        // Root writes anywhere: the check must agree with what a write would do.
        assert_eq!(result.is_err(), probe_refused, "{result:?}");
        assert_eq!(check_output_dir(&ro.join("new")).is_err(), probe_refused);
        let left = std::fs::read_dir(&ro).unwrap().count();
        assert_eq!(
            left,
            usize::from(!probe_refused),
            "only our own probe file `p`"
        );
    }
}
