//! What a dataset's files were when they were written: `meta/haptic_twin_files.json`
//! holds the SHA-256 and length of every file our writer, `generate`, `dataset merge`
//! and `reward` wrote, and [`verify`] checks a folder against it (`haptic-twin dataset
//! verify`). The record is our own file beside our plan: LeRobot reads `meta/info.json`
//! and the parquet files it names and ignores the rest of `meta/`, so the folder stays
//! a plain LeRobot v3 dataset.
//!
//! The record is written before `info.json` with `info.json`'s own digest taken from
//! the bytes about to be written; a run killed between the two leaves a record that
//! names the commit in progress, and `verify` reports `meta/info.json` changed until
//! the run is resumed.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use haptic_common::digest::{sha256, sha256_file};
use serde::{Deserialize, Serialize};

use super::{DatasetError, write_atomic};

/// The record, relative to a dataset's root.
pub const DIGESTS_FILE: &str = "meta/haptic_twin_files.json";

/// One file as written.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FileDigest {
    /// SHA-256 of the contents, 64 lowercase hex digits.
    pub sha256: String,
    /// Length in bytes.
    pub bytes: u64,
}

impl FileDigest {
    /// The digest of bytes about to be written.
    pub fn of(bytes: &[u8]) -> Self {
        FileDigest {
            sha256: sha256(bytes),
            bytes: bytes.len() as u64,
        }
    }

    /// The digest of a file on disk.
    pub fn of_file(path: &Path) -> Result<Self, DatasetError> {
        let (sha256, bytes) = sha256_file(path).map_err(|e| DatasetError::io(path, e))?;
        Ok(FileDigest { sha256, bytes })
    }
}

/// The contents of [`DIGESTS_FILE`].
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Digests {
    /// Always `sha256`.
    pub algorithm: String,
    /// Path relative to the root (`/`-separated) → digest.
    pub files: BTreeMap<String, FileDigest>,
}

impl Digests {
    /// An empty record.
    pub fn new() -> Self {
        Digests {
            algorithm: "sha256".into(),
            files: BTreeMap::new(),
        }
    }

    /// Reads the record of the dataset at `root`: `None` if it has none.
    pub fn read(root: &Path) -> Result<Option<Self>, DatasetError> {
        let path = root.join(DIGESTS_FILE);
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(DatasetError::io(&path, e)),
        };
        let d: Digests = serde_json::from_str(&text).map_err(|e| DatasetError::json(&path, e))?;
        if d.algorithm != "sha256" {
            return Err(DatasetError::format(
                &path,
                format!(
                    "`algorithm` is `{}`; this build reads `sha256`",
                    d.algorithm
                ),
            ));
        }
        if let Some((name, f)) = d
            .files
            .iter()
            .find(|(_, f)| f.sha256.len() != 64 || !f.sha256.bytes().all(|b| b.is_ascii_hexdigit()))
        {
            return Err(DatasetError::format(
                &path,
                format!("`files.{name}.sha256` is `{}`, not 64 hex digits", f.sha256),
            ));
        }
        if let Some(name) = d.files.keys().find(|n| !safe_relative(n)) {
            return Err(DatasetError::format(
                &path,
                format!("`files` names `{name}`, which is not a path inside the dataset"),
            ));
        }
        Ok(Some(d))
    }

    /// Writes the record into the dataset at `root` (atomically).
    pub fn write(&self, root: &Path) -> Result<(), DatasetError> {
        let path = root.join(DIGESTS_FILE);
        let json = serde_json::to_vec_pretty(self).map_err(|e| DatasetError::json(&path, e))?;
        Ok(write_atomic(&path, &json)?)
    }
}

/// A relative path with no `..`, no root and no empty part.
fn safe_relative(p: &str) -> bool {
    !p.is_empty()
        && !p.starts_with('/')
        && p.split('/')
            .all(|c| !c.is_empty() && c != "." && c != ".." && !c.contains('\\'))
}

/// Adds files just written (paths relative to `root`) to the dataset's record, read
/// from disk. A dataset without a record (made elsewhere, or before records were
/// kept) is left without one: a partial record would vouch for files it never saw.
pub fn record_written(root: &Path, rel: &[&str]) -> Result<(), DatasetError> {
    let Some(mut d) = Digests::read(root)? else {
        return Ok(());
    };
    for r in rel {
        d.files
            .insert((*r).to_string(), FileDigest::of_file(&root.join(r))?);
    }
    d.write(root)
}

/// One file that does not match the record.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Mismatch {
    /// Path relative to the root.
    pub file: String,
    /// `missing`, `truncated`, `grown` or `changed`.
    pub problem: String,
    /// What was found against what was recorded.
    pub detail: String,
}

/// What [`verify`] found.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct VerifyReport {
    /// The dataset's root.
    pub root: PathBuf,
    /// Files recorded and checked.
    pub checked: usize,
    /// Their bytes, as recorded.
    pub bytes: u64,
    /// Recorded files that are missing or differ.
    pub mismatches: Vec<Mismatch>,
    /// Files under `meta/` and `data/` that the record does not name (the record
    /// itself and temporary files of a write in progress aside).
    pub unrecorded: Vec<String>,
}

impl VerifyReport {
    /// Every recorded file is there as written.
    pub fn ok(&self) -> bool {
        self.mismatches.is_empty()
    }
}

/// Checks the dataset at `root` against its record. A dataset without one is an
/// error that says so.
pub fn verify(root: &Path) -> Result<VerifyReport, DatasetError> {
    if !root.join("meta/info.json").exists() {
        return Err(DatasetError::Invalid(format!(
            "{}: not a dataset (no meta/info.json)",
            root.display()
        )));
    }
    let Some(d) = Digests::read(root)? else {
        return Err(DatasetError::Invalid(format!(
            "{}: no digests recorded ({DIGESTS_FILE} is missing): the dataset was made \
             before haptic-twin kept them, or by another tool; regenerate it to have them",
            root.display()
        )));
    };
    let mut report = VerifyReport {
        root: root.to_path_buf(),
        checked: d.files.len(),
        bytes: d.files.values().map(|f| f.bytes).sum(),
        mismatches: vec![],
        unrecorded: vec![],
    };
    for (name, want) in &d.files {
        let path = root.join(name);
        let mismatch = |problem: &str, detail: String| Mismatch {
            file: name.clone(),
            problem: problem.into(),
            detail,
        };
        let got = match std::fs::metadata(&path) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                report.mismatches.push(mismatch(
                    "missing",
                    format!("recorded {} bytes, not found", want.bytes),
                ));
                continue;
            }
            Err(e) => return Err(DatasetError::io(&path, e)),
            Ok(_) => FileDigest::of_file(&path)?,
        };
        if got.bytes != want.bytes {
            let problem = if got.bytes < want.bytes {
                "truncated"
            } else {
                "grown"
            };
            report.mismatches.push(mismatch(
                problem,
                format!("{} bytes, recorded {}", got.bytes, want.bytes),
            ));
        } else if got.sha256 != want.sha256 {
            report.mismatches.push(mismatch(
                "changed",
                format!("SHA-256 {}, recorded {}", got.sha256, want.sha256),
            ));
        }
    }
    for dir in ["meta", "data"] {
        let mut found = vec![];
        list_files(&root.join(dir), dir, &mut found)?;
        for f in found {
            let temp = Path::new(&f)
                .file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with('.') && n.ends_with(".partial"));
            if f != DIGESTS_FILE && !temp && !d.files.contains_key(&f) {
                report.unrecorded.push(f);
            }
        }
    }
    Ok(report)
}

/// Every file under `dir`, as `prefix/…` paths, sorted.
fn list_files(dir: &Path, prefix: &str, out: &mut Vec<String>) -> Result<(), DatasetError> {
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(DatasetError::io(dir, e)),
    };
    let mut items: Vec<(String, PathBuf, bool)> = vec![];
    for e in entries {
        let e = e.map_err(|e| DatasetError::io(dir, e))?;
        let t = e
            .file_type()
            .map_err(|err| DatasetError::io(&e.path(), err))?;
        items.push((
            e.file_name().to_string_lossy().into_owned(),
            e.path(),
            t.is_dir(),
        ));
    }
    items.sort();
    for (name, path, is_dir) in items {
        let rel = format!("{prefix}/{name}");
        if is_dir {
            list_files(&path, &rel, out)?;
        } else {
            out.push(rel);
        }
    }
    Ok(())
}
