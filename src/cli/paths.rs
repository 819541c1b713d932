//! A command's path arguments, checked together before any work: every output can be
//! written (`fsio::check_output_file` / `check_output_dir`), `-` is standard input or
//! output only where one file is read or written, and no two flags share either stream.

use std::path::{Path, PathBuf};

use miette::{Result, miette};

use vlamotor::fsio::{self, is_stdio};

/// What a command does with one path argument.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Role {
    /// Reads one file; `-` is standard input.
    Read,
    /// Reads a folder, or a file it needs by name; `-` is refused, for the reason given.
    ReadNamed(&'static str),
    /// Writes one file; `-` is standard output.
    Write,
    /// Writes a file it needs by name; `-` is refused, for the reason given.
    WriteNamed(&'static str),
    /// Writes a folder of files; `-` is refused.
    WriteDir,
}

/// The path arguments of one command, each with its flag, for [`Paths::check`].
#[derive(Debug, Default)]
pub struct Paths<'a> {
    args: Vec<(&'static str, &'a Path, Role)>,
}

impl<'a> Paths<'a> {
    /// No paths yet.
    pub fn new() -> Self {
        Self::default()
    }

    fn add(
        mut self,
        flag: &'static str,
        paths: impl IntoIterator<Item = &'a Path>,
        role: Role,
    ) -> Self {
        self.args.extend(paths.into_iter().map(|p| (flag, p, role)));
        self
    }

    /// A file read (`-`: standard input).
    pub fn read(self, flag: &'static str, path: Option<&'a Path>) -> Self {
        self.add(flag, path, Role::Read)
    }

    /// Files read, one flag given several times (`-`: standard input, once).
    pub fn read_all(self, flag: &'static str, paths: &'a [PathBuf]) -> Self {
        self.add(flag, paths.iter().map(PathBuf::as_path), Role::Read)
    }

    /// A folder read: `-` is refused.
    pub fn read_dir(self, flag: &'static str, path: Option<&'a Path>) -> Self {
        self.add(flag, path, Role::ReadNamed("it names a folder"))
    }

    /// Folders read, one flag given several times: `-` is refused.
    pub fn read_dirs(self, flag: &'static str, paths: &'a [PathBuf]) -> Self {
        let role = Role::ReadNamed("it names a folder");
        self.add(flag, paths.iter().map(PathBuf::as_path), role)
    }

    /// A file read by name (files beside it are read too, or it is mapped): `-` is
    /// refused with `why`.
    pub fn read_named(self, flag: &'static str, path: Option<&'a Path>, why: &'static str) -> Self {
        self.add(flag, path, Role::ReadNamed(why))
    }

    /// A file written (`-`: standard output).
    pub fn write(self, flag: &'static str, path: Option<&'a Path>) -> Self {
        self.add(flag, path, Role::Write)
    }

    /// A file written by name (other files go beside it): `-` is refused with `why`.
    pub fn write_named(
        self,
        flag: &'static str,
        path: Option<&'a Path>,
        why: &'static str,
    ) -> Self {
        self.add(flag, path, Role::WriteNamed(why))
    }

    /// A folder written: `-` is refused.
    pub fn write_dir(self, flag: &'static str, path: Option<&'a Path>) -> Self {
        self.add(flag, path, Role::WriteDir)
    }

    /// Check them all, before the command does any work; an output on standard output
    /// sends what the command prints to stderr ([`super::output::give_stdout_to_data`]).
    pub fn check(self) -> Result<()> {
        let mut stdin: Option<&str> = None;
        let mut stdout: Option<&str> = None;
        for &(flag, path, role) in &self.args {
            let dash = is_stdio(path);
            let stream = match role {
                Role::Read if dash => Some((&mut stdin, "standard input")),
                Role::Write if dash => Some((&mut stdout, "standard output")),
                Role::ReadNamed(why) | Role::WriteNamed(why) if dash => {
                    return Err(miette!(
                        help = "name a file or folder",
                        "{flag} cannot be `-`: {why}"
                    ));
                }
                Role::WriteDir if dash => {
                    return Err(miette!(
                        help = "name a folder (created if missing)",
                        "{flag} cannot be `-`: it writes a folder of files, standard output holds one"
                    ));
                }
                _ => None,
            };
            if let Some((taken, name)) = stream {
                if let Some(first) = taken {
                    return Err(miette!(
                        help = "give all but one of them a file",
                        "{first} and {flag} are both `-`: only one of them can have {name}"
                    ));
                }
                *taken = Some(flag);
                continue;
            }
            let checked = match role {
                Role::Write | Role::WriteNamed(_) => fsio::check_output_file(path),
                Role::WriteDir => fsio::check_output_dir(path),
                Role::Read | Role::ReadNamed(_) => Ok(()),
            };
            // The flag, then the error, which names the path: one line says which argument.
            checked.map_err(|e| miette!("{flag}: {e}"))?;
        }
        if stdout.is_some() {
            super::output::give_stdout_to_data();
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_flag_per_standard_stream_and_none_for_folders() {
        let dash = Path::new("-");
        assert!(
            Paths::new()
                .read("--scene", Some(dash))
                .write("-o", Some(dash))
                .check()
                .is_ok()
        );
        let both = Paths::new()
            .read("PROGRAM", Some(dash))
            .read("--scene", Some(dash))
            .check()
            .unwrap_err()
            .to_string();
        assert!(both.contains("PROGRAM and --scene"), "{both}");
        let both = Paths::new()
            .write("-o", Some(dash))
            .write("--depth", Some(dash))
            .check()
            .unwrap_err()
            .to_string();
        assert!(both.contains("-o and --depth"), "{both}");
        let dir = Paths::new()
            .write_dir("--output", Some(dash))
            .check()
            .unwrap_err();
        assert!(dir.to_string().contains("--output cannot be `-`"), "{dir}");
        let named = Paths::new()
            .read_named(
                "RECORD",
                Some(dash),
                "its episode trace is read from beside it",
            )
            .check()
            .unwrap_err();
        assert!(named.to_string().contains("beside it"), "{named}");
    }

    #[test]
    fn a_missing_folder_is_named_with_its_flag() {
        let err = Paths::new()
            .write("--record", Some(Path::new("no-such-folder/x.mcap")))
            .check()
            .unwrap_err();
        let text = format!("{err:?}");
        assert!(
            text.contains("--record") && text.contains("no-such-folder"),
            "{text}"
        );
    }
}
