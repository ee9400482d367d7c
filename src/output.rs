//! Ownership of the output folder. Each command (`simulate`, `sweep`) lists the
//! files it wrote in `<out>/.anat-manifest`; its next run into the same folder
//! removes exactly those files before writing its own, so the folder never
//! holds a mix of two runs of one command. Files anat did not write are never
//! deleted nor overwritten: a run that would overwrite one is refused, other
//! unlisted files are left in place with a warning.
//!
//! Crash safety: before anything is removed or written, the manifest is
//! rewritten to list the old files *and* the ones about to be written, so at
//! any moment every file anat may have left in the folder is listed.

use crate::error::{AppError, AppResult};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// Name of the manifest inside the output folder.
pub const MANIFEST: &str = ".anat-manifest";

const HEADER: &str = "\
# anat output manifest: `<command> <file>` per line, the files each command's
# last run wrote into this folder. The next run of a command removes its listed
# files before writing; anat never removes or overwrites files not listed here.
";

/// One manifest line: a command and a file name inside the folder.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord)]
struct Entry {
    command: String,
    file: String,
}

/// A plain file name: no folder part, not `.`/`..`, not the manifest.
fn is_plain_name(name: &str) -> bool {
    !name.is_empty()
        && name != "."
        && name != ".."
        && name != MANIFEST
        && !name.contains(['/', '\\', '\0', '\n'])
}

fn read_manifest(dir: &Path) -> AppResult<Vec<Entry>> {
    let path = dir.join(MANIFEST);
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => {
            return Err(AppError::runtime(format!(
                "cannot read `{}`: {e}",
                path.display()
            )))
        }
    };
    let mut v = Vec::new();
    for (k, line) in text.lines().enumerate() {
        if line.trim().is_empty() || line.starts_with('#') {
            continue;
        }
        let entry = line.split_once(' ').and_then(|(c, f)| {
            (!c.is_empty() && is_plain_name(f)).then(|| Entry {
                command: c.to_string(),
                file: f.to_string(),
            })
        });
        match entry {
            Some(e) => v.push(e),
            None => {
                return Err(AppError::input(format!(
                    "`{}` line {}: `{line}` is not `<command> <file name>`; anat will not \
                     guess which files it owns: fix or remove the manifest",
                    path.display(),
                    k + 1
                )))
            }
        }
    }
    Ok(v)
}

fn write_manifest(dir: &Path, entries: &BTreeSet<Entry>) -> AppResult<()> {
    let mut text = String::from(HEADER);
    for e in entries {
        text.push_str(&e.command);
        text.push(' ');
        text.push_str(&e.file);
        text.push('\n');
    }
    let path = dir.join(MANIFEST);
    let tmp = dir.join(format!("{MANIFEST}.tmp"));
    std::fs::write(&tmp, text)
        .and_then(|()| std::fs::rename(&tmp, &path))
        .map_err(|e| AppError::runtime(format!("cannot write `{}`: {e}", path.display())))
}

/// The output folder, claimed by one command for one run: the previous run's
/// files are gone, the new ones may be written. Call [`Claim::finish`] with
/// the files actually written.
#[derive(Debug)]
pub struct Claim {
    dir: PathBuf,
    command: String,
    /// Other commands' entries, kept as they are.
    others: BTreeSet<Entry>,
}

/// What the folder holds: the manifest's entries and the unlisted names.
struct Survey {
    old: Vec<Entry>,
    foreign: Vec<String>,
}

/// Read the folder (if it exists) and refuse when a planned file exists that
/// no run of anat listed.
fn survey(dir: &Path, planned: &[String]) -> AppResult<Survey> {
    let list_err = |e: std::io::Error| {
        AppError::runtime(format!(
            "cannot list output folder `{}`: {e}",
            dir.display()
        ))
    };
    let entries = match std::fs::read_dir(dir) {
        Ok(it) => it,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Ok(Survey {
                old: Vec::new(),
                foreign: Vec::new(),
            })
        }
        Err(e) => return Err(list_err(e)),
    };
    let old = read_manifest(dir)?;
    let listed: BTreeSet<&str> = old.iter().map(|e| e.file.as_str()).collect();
    let tmp_name = format!("{MANIFEST}.tmp");
    let mut foreign = Vec::new();
    for ent in entries {
        let name = ent
            .map_err(list_err)?
            .file_name()
            .to_string_lossy()
            .into_owned();
        if name != MANIFEST && name != tmp_name && !listed.contains(name.as_str()) {
            foreign.push(name);
        }
    }
    foreign.sort();
    let clash: Vec<&str> = foreign
        .iter()
        .filter(|f| planned.contains(f))
        .map(|s| s.as_str())
        .collect();
    if !clash.is_empty() {
        return Err(AppError::input(format!(
            "output folder `{}` holds {} that anat would overwrite but did not write \
             (not listed in its `{MANIFEST}`; an older anat writes no manifest): {}; \
             remove them or choose another --out",
            dir.display(),
            if clash.len() == 1 { "a file" } else { "files" },
            clash.join(", ")
        )));
    }
    Ok(Survey { old, foreign })
}

/// Check, without changing anything, that a run writing `planned` (file
/// names) into `dir` would be accepted by [`claim`]; run it before long work.
pub fn check(dir: &Path, planned: &[String]) -> AppResult<()> {
    survey(dir, planned).map(|_| ())
}

/// Claim `dir` for `command`, which will write (some of) `planned` (file
/// names). Creates the folder if missing, refuses (an input error, exit code 2)
/// when a planned file exists that no run of anat listed, removes the files of
/// the command's previous run, and prints a warning naming unlisted files it
/// leaves in place.
pub fn claim(dir: &Path, command: &str, planned: &[String]) -> AppResult<Claim> {
    std::fs::create_dir_all(dir).map_err(|e| {
        AppError::runtime(format!(
            "cannot create output folder `{}`: {e}",
            dir.display()
        ))
    })?;
    let Survey { old, foreign } = survey(dir, planned)?;
    if !foreign.is_empty() {
        const SHOW: usize = 8;
        let mut names = foreign[..foreign.len().min(SHOW)].join(", ");
        if foreign.len() > SHOW {
            names.push_str(&format!(", … ({} more)", foreign.len() - SHOW));
        }
        eprintln!(
            "warning: output folder `{}` also holds {} anat did not write, left untouched: {names}",
            dir.display(),
            if foreign.len() == 1 {
                "an entry".to_string()
            } else {
                format!("{} entries", foreign.len())
            }
        );
    }

    let (mine, others): (Vec<Entry>, Vec<Entry>) =
        old.into_iter().partition(|e| e.command == command);
    let others: BTreeSet<Entry> = others.into_iter().collect();
    // First list everything that may be in the folder from now on ...
    let mut all = others.clone();
    all.extend(mine.iter().cloned());
    all.extend(planned.iter().map(|f| Entry {
        command: command.to_string(),
        file: f.clone(),
    }));
    write_manifest(dir, &all)?;
    // ... then remove the previous run's files.
    for e in &mine {
        // Another command's file of the same name stays (it is that one's now).
        if others.iter().any(|o| o.file == e.file) {
            continue;
        }
        let p = dir.join(&e.file);
        match std::fs::symlink_metadata(&p) {
            Ok(m) if m.is_file() || m.file_type().is_symlink() => {
                std::fs::remove_file(&p).map_err(|err| {
                    AppError::runtime(format!(
                        "cannot remove `{}` of the previous run: {err}",
                        p.display()
                    ))
                })?;
            }
            // Gone already, or a folder someone put there: not ours to delete.
            _ => {}
        }
    }
    Ok(Claim {
        dir: dir.to_path_buf(),
        command: command.to_string(),
        others,
    })
}

impl Claim {
    /// Record `written` (paths inside the folder) as this run's files.
    pub fn finish(self, written: &[PathBuf]) -> AppResult<()> {
        let mut all = self.others;
        for p in written {
            if let Some(name) = p.file_name().map(|n| n.to_string_lossy().into_owned()) {
                all.insert(Entry {
                    command: self.command.clone(),
                    file: name,
                });
            }
        }
        write_manifest(&self.dir, &all)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("anat-output-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    fn write(dir: &Path, files: &[&str]) -> Vec<PathBuf> {
        files
            .iter()
            .map(|f| {
                let p = dir.join(f);
                std::fs::write(&p, "x").unwrap();
                p
            })
            .collect()
    }

    fn s(v: &[&str]) -> Vec<String> {
        v.iter().map(|x| x.to_string()).collect()
    }

    #[test]
    fn a_second_run_replaces_the_first_and_keeps_other_commands_and_user_files() {
        let d = tmp("replace");
        let c = claim(&d, "simulate", &s(&["a.csv", "b.csv"])).unwrap();
        c.finish(&write(&d, &["a.csv", "b.csv"])).unwrap();
        let c = claim(&d, "sweep", &s(&["sweep.csv"])).unwrap();
        c.finish(&write(&d, &["sweep.csv"])).unwrap();
        std::fs::write(d.join("notes.txt"), "mine").unwrap();
        // Fewer files this time: b.csv must go, notes.txt and sweep.csv stay.
        let c = claim(&d, "simulate", &s(&["a.csv"])).unwrap();
        assert_eq!(names(&d), [MANIFEST, "notes.txt", "sweep.csv"]);
        c.finish(&write(&d, &["a.csv"])).unwrap();
        assert_eq!(names(&d), [MANIFEST, "a.csv", "notes.txt", "sweep.csv"]);
        let m = std::fs::read_to_string(d.join(MANIFEST)).unwrap();
        let lines: Vec<&str> = m.lines().filter(|l| !l.starts_with('#')).collect();
        assert_eq!(lines, ["simulate a.csv", "sweep sweep.csv"]);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_file_anat_did_not_write_is_never_overwritten() {
        let d = tmp("clash");
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join("summary.csv"), "the user's").unwrap();
        let e = claim(&d, "simulate", &s(&["summary.csv", "a.csv"])).unwrap_err();
        assert_eq!(e.exit_code(), 2);
        assert!(e.to_string().contains("summary.csv"), "{e}");
        assert_eq!(
            std::fs::read_to_string(d.join("summary.csv")).unwrap(),
            "the user's"
        );
        assert!(!d.join(MANIFEST).exists());
        assert!(check(&d, &s(&["summary.csv"])).is_err());
        assert!(check(&d, &s(&["a.csv"])).is_ok());
        assert!(check(&d.join("missing"), &s(&["a.csv"])).is_ok());
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn an_interrupted_run_leaves_every_file_listed() {
        let d = tmp("crash");
        let c = claim(&d, "simulate", &s(&["a.csv"])).unwrap();
        c.finish(&write(&d, &["a.csv"])).unwrap();
        // Claimed, wrote one planned file, then died before finish().
        let _c = claim(&d, "simulate", &s(&["b.csv", "c.csv"])).unwrap();
        write(&d, &["b.csv"]);
        drop(_c);
        // The next run owns b.csv (listed) and removes it.
        let c = claim(&d, "simulate", &s(&["c.csv"])).unwrap();
        assert_eq!(names(&d), [MANIFEST]);
        c.finish(&write(&d, &["c.csv"])).unwrap();
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_manifest_naming_files_elsewhere_is_refused() {
        let d = tmp("evil");
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join(MANIFEST), "simulate ../outside.txt\n").unwrap();
        let e = claim(&d, "simulate", &s(&["a.csv"])).unwrap_err();
        assert!(e.to_string().contains("line 1"), "{e}");
        std::fs::remove_dir_all(&d).unwrap();
    }
}
