//! The repository itself: it stands alone (no tracked file refers to a file
//! outside it, every relative Markdown link resolves inside it), and the
//! declared minimum Rust version is what the locked dependencies need.

use serde_json::Value;
use std::collections::{BTreeSet, HashMap};
use std::path::{Component, Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Every file git tracks or would add (tracked plus untracked, not ignored),
/// relative to the root.
fn tracked() -> Vec<String> {
    let out = Command::new("git")
        .arg("-C")
        .arg(root())
        .args([
            "ls-files",
            "-z",
            "--cached",
            "--others",
            "--exclude-standard",
        ])
        .output()
        .expect("run git ls-files");
    assert!(
        out.status.success(),
        "git ls-files failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let list: Vec<String> = out
        .stdout
        .split(|&b| b == 0)
        .filter(|p| !p.is_empty())
        .map(|p| String::from_utf8_lossy(p).into_owned())
        .collect();
    assert!(list.len() > 50, "only {} tracked files", list.len());
    list
}

/// Byte offsets of `needle` in `hay`.
fn find_all(hay: &[u8], needle: &[u8]) -> Vec<usize> {
    hay.windows(needle.len())
        .enumerate()
        .filter(|(_, w)| *w == needle)
        .map(|(i, _)| i)
        .collect()
}

fn line_of(hay: &[u8], at: usize) -> (usize, String) {
    let start = hay[..at]
        .iter()
        .rposition(|&b| b == b'\n')
        .map_or(0, |i| i + 1);
    let end = hay[at..]
        .iter()
        .position(|&b| b == b'\n')
        .map_or(hay.len(), |i| at + i);
    let n = hay[..at].iter().filter(|&&b| b == b'\n').count() + 1;
    (n, String::from_utf8_lossy(&hay[start..end]).into_owned())
}

#[test]
fn no_tracked_file_refers_outside_the_repository() {
    // Spelled in pieces so this file does not match itself. These are the
    // design notes and the paper file the project was written from, which are
    // not shipped: docs/design.md, docs/control-law.md and docs/paper.md are.
    let needles = [
        concat!("DESIGN", ".md"),
        concat!("../", "shared"),
        concat!("shared/", "reference"),
        concat!("/", "work/"),
    ];
    let mut hits = Vec::new();
    for path in tracked() {
        let Ok(bytes) = std::fs::read(root().join(&path)) else {
            continue; // deleted in the work tree, not yet committed
        };
        for needle in needles {
            for at in find_all(&bytes, needle.as_bytes()) {
                let (n, line) = line_of(&bytes, at);
                hits.push(format!("{path}:{n}: `{needle}` in: {}", line.trim()));
            }
        }
    }
    assert!(
        hits.is_empty(),
        "references to files outside the repository:\n{}",
        hits.join("\n")
    );
}

/// `](target)` link targets of a Markdown text (inline links only).
fn markdown_links(text: &str) -> Vec<(usize, String)> {
    let mut links = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let mut rest = line;
        while let Some(i) = rest.find("](") {
            rest = &rest[i + 2..];
            let Some(end) = rest.find(')') else { break };
            links.push((n + 1, rest[..end].to_string()));
            rest = &rest[end..];
        }
    }
    links
}

/// `base/rel` with `.` and `..` resolved; None when it climbs above the root.
fn normalise(base: &Path, rel: &str) -> Option<PathBuf> {
    let mut out = PathBuf::new();
    for c in base.join(rel).components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => {
                if !out.pop() {
                    return None;
                }
            }
            Component::Normal(s) => out.push(s),
            _ => return None, // absolute path
        }
    }
    Some(out)
}

#[test]
fn markdown_links_resolve_inside_the_repository() {
    let files = tracked();
    let mut known: BTreeSet<PathBuf> = BTreeSet::new();
    for f in &files {
        let p = PathBuf::from(f);
        for a in p.ancestors() {
            known.insert(a.to_path_buf());
        }
    }
    let mut bad = Vec::new();
    let mut checked = 0;
    for f in files.iter().filter(|f| f.ends_with(".md")) {
        let Ok(text) = std::fs::read_to_string(root().join(f)) else {
            continue;
        };
        let dir = Path::new(f).parent().unwrap_or(Path::new(""));
        for (n, target) in markdown_links(&text) {
            let target = target.split_whitespace().next().unwrap_or("");
            let path = target.split('#').next().unwrap_or("");
            if path.is_empty() || path.contains("://") || path.starts_with("mailto:") {
                continue;
            }
            checked += 1;
            match normalise(dir, path) {
                Some(p) if known.contains(&p) => {}
                Some(p) => bad.push(format!(
                    "{f}:{n}: ({target}) → {} is not tracked",
                    p.display()
                )),
                None => bad.push(format!("{f}:{n}: ({target}) leaves the repository")),
            }
        }
    }
    assert!(checked > 5, "only {checked} relative links found");
    assert!(bad.is_empty(), "broken links:\n{}", bad.join("\n"));
}

/// `"1.89"` or `"1.89.0"` as (major, minor, patch).
fn version(s: &str) -> (u64, u64, u64) {
    let mut it = s
        .split('.')
        .map(|p| p.parse::<u64>().expect("numeric rust-version"));
    (
        it.next().unwrap_or(0),
        it.next().unwrap_or(0),
        it.next().unwrap_or(0),
    )
}

fn host_triple() -> String {
    let out = Command::new("rustc")
        .arg("-vV")
        .output()
        .expect("run rustc -vV");
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    text.lines()
        .find_map(|l| l.strip_prefix("host: "))
        .expect("rustc -vV prints the host")
        .to_string()
}

#[test]
fn rust_version_is_what_the_locked_dependencies_need() {
    // The packages this platform builds for the workspace (normal, build and dev
    // dependencies: `cargo test` builds them all), from Cargo.lock: offline
    // where the registry cache has them all, else fetched (a fresh machine
    // has not downloaded the Python bindings' crates when this runs).
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let metadata = |offline: bool| {
        let mut c = Command::new(&cargo);
        c.current_dir(root())
            .args(["metadata", "--format-version", "1", "--locked"])
            .args(["--filter-platform", &host_triple()]);
        if offline {
            c.arg("--offline");
        }
        c.output().expect("run cargo metadata")
    };
    let mut out = metadata(true);
    if !out.status.success() {
        out = metadata(false);
    }
    assert!(
        out.status.success(),
        "cargo metadata failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let meta: Value = serde_json::from_slice(&out.stdout).expect("cargo metadata JSON");
    let packages: HashMap<&str, &Value> = meta["packages"]
        .as_array()
        .expect("packages")
        .iter()
        .map(|p| (p["id"].as_str().expect("id"), p))
        .collect();
    let deps: HashMap<&str, Vec<&str>> = meta["resolve"]["nodes"]
        .as_array()
        .expect("resolve")
        .iter()
        .map(|n| {
            let d = n["deps"].as_array().expect("deps");
            let d = d.iter().map(|d| d["pkg"].as_str().expect("pkg")).collect();
            (n["id"].as_str().expect("id"), d)
        })
        .collect();
    let members: Vec<&str> = meta["workspace_members"]
        .as_array()
        .expect("members")
        .iter()
        .map(|m| m.as_str().expect("member id"))
        .collect();
    let mut seen = BTreeSet::new();
    let mut stack: Vec<&str> = members.clone();
    while let Some(id) = stack.pop() {
        if seen.insert(id) {
            stack.extend(deps.get(id).into_iter().flatten());
        }
    }
    let declared: Vec<((u64, u64, u64), String)> = seen
        .iter()
        .filter(|id| !members.contains(id))
        .filter_map(|id| {
            let p = packages[*id];
            let v = p["rust_version"].as_str()?;
            let name = p["name"].as_str().unwrap_or("?");
            let ver = p["version"].as_str().unwrap_or("?");
            Some((version(v), format!("{name} {ver}")))
        })
        .collect();
    assert!(seen.len() > 50, "only {} packages resolved", seen.len());
    let top = declared
        .iter()
        .map(|d| d.0)
        .max()
        .expect("some dependency declares a rust-version");
    let mut by: Vec<&str> = declared
        .iter()
        .filter(|d| d.0 == top)
        .map(|d| d.1.as_str())
        .collect();
    by.sort();
    let needed = (top, by.join(", "));

    let (major, minor, patch) = needed.0;
    let shown = if patch == 0 {
        format!("{major}.{minor}")
    } else {
        format!("{major}.{minor}.{patch}")
    };
    for id in &members {
        let p = packages[*id];
        let declared = p["rust_version"].as_str();
        assert_eq!(
            declared.map(version),
            Some(needed.0),
            "{} declares rust-version {declared:?}; the locked dependencies need {shown} ({})",
            p["name"].as_str().unwrap_or("?"),
            needed.1
        );
        let manifest = std::fs::read_to_string(p["manifest_path"].as_str().expect("manifest"))
            .expect("read member manifest");
        assert!(
            manifest.contains("rust-version.workspace = true"),
            "{} does not inherit the workspace's rust-version",
            p["name"].as_str().unwrap_or("?")
        );
    }
    let readme = std::fs::read_to_string(root().join("README.md")).expect("README.md");
    let line = format!("Requirements: Rust {shown} or newer");
    assert!(
        readme.contains(&line),
        "README.md must say `{line}` ({} needs it)",
        needed.1
    );
}
