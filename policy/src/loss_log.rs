//! A CSV log of training losses, one row per optimizer step.

use std::fs::File;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};

use crate::error::{PolicyError, Result};
use crate::train::StepStats;

/// The header row.
pub const HEADER: &str = "step,loss_total,loss_fm,loss_weighted,loss_anchor,alpha,lambda_anchor,lr,grad_norm,weight_min,weight_max,val_loss";

/// Appends [`StepStats`] rows to a CSV file (flushed after every row).
#[derive(Debug)]
pub struct LossCsv {
    file: File,
    path: PathBuf,
}

impl LossCsv {
    /// Creates (or truncates) `path` and writes the header.
    pub fn create(path: &Path) -> Result<Self> {
        let mut file = File::create(path).map_err(|e| PolicyError::io(path, e))?;
        writeln!(file, "{HEADER}").map_err(|e| PolicyError::io(path, e))?;
        Ok(Self {
            file,
            path: path.to_path_buf(),
        })
    }

    /// Re-opens the log of a resumed run: keeps the header and the rows up to and
    /// including `step` (rows a crashed run wrote after its last checkpoint go), and
    /// appends after them. A missing file is created.
    pub fn resume(path: &Path, step: u64) -> Result<Self> {
        if !path.exists() {
            return Self::create(path);
        }
        let f = File::open(path).map_err(|e| PolicyError::io(path, e))?;
        let mut kept = vec![HEADER.to_string()];
        for (i, line) in BufReader::new(f).lines().enumerate() {
            let line = line.map_err(|e| PolicyError::io(path, e))?;
            if i == 0 || line.trim().is_empty() {
                continue;
            }
            let s: u64 = line
                .split(',')
                .next()
                .and_then(|v| v.parse().ok())
                .ok_or_else(|| {
                    PolicyError::bad_input(
                        format!("{}:{}", path.display(), i + 1),
                        "no step number",
                    )
                })?;
            if s <= step {
                kept.push(line);
            }
        }
        let mut text = kept.join("\n");
        text.push('\n');
        std::fs::write(path, text).map_err(|e| PolicyError::io(path, e))?;
        let file = std::fs::OpenOptions::new()
            .append(true)
            .open(path)
            .map_err(|e| PolicyError::io(path, e))?;
        Ok(Self {
            file,
            path: path.to_path_buf(),
        })
    }

    /// Writes one row; `val_loss` is left empty when `None`.
    pub fn write(&mut self, s: &StepStats, val_loss: Option<f32>) -> Result<()> {
        let opt = |v: Option<f32>| v.map(|x| x.to_string()).unwrap_or_default();
        writeln!(
            self.file,
            "{},{},{},{},{},{},{},{},{},{},{},{}",
            s.step,
            s.loss_total,
            s.loss_fm,
            s.loss_weighted,
            opt(s.loss_anchor),
            s.alpha,
            s.lambda_anchor,
            s.lr,
            s.grad_norm,
            s.weight_min,
            s.weight_max,
            opt(val_loss)
        )
        .and_then(|_| self.file.flush())
        .map_err(|e| PolicyError::io(&self.path, e))
    }
}
