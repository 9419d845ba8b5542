//! The checkpoint file: named byte sections (network record, optimizer record, environment
//! state, runner state, config) in one file, written atomically so a killed run leaves
//! either the previous checkpoint or the new one.

use std::io::Write;
use std::path::{Path, PathBuf};

/// Why a checkpoint could not be written or read; each names the file, and keeps the
/// underlying error as its source.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("writing checkpoint {}", file.display())]
    Write { file: PathBuf, source: std::io::Error },
    #[error("reading checkpoint {}", file.display())]
    Read { file: PathBuf, source: std::io::Error },
    #[error("{}: not a valid checkpoint", file.display())]
    Invalid { file: PathBuf, source: FormatError },
    #[error("{file}: checkpoint has no '{section}' section")]
    MissingSection { file: String, section: String },
}

/// What is wrong with the bytes of a checkpoint file.
#[derive(Debug, thiserror::Error)]
pub enum FormatError {
    #[error("file is truncated")]
    Truncated,
    #[error("wrong magic number")]
    WrongMagic,
    #[error("section name is not UTF-8")]
    SectionName(#[source] std::string::FromUtf8Error),
}

type Result<T, E = CheckpointError> = std::result::Result<T, E>;

const MAGIC: &[u8; 8] = b"BHCKPT01";

/// Writes `sections` to `path` through a temporary file and a rename.
pub fn write(path: &Path, sections: &[(&str, &[u8])]) -> Result<()> {
    bodyhand_fileio::write_atomic_with(path, |f| {
        let mut w = std::io::BufWriter::new(f);
        w.write_all(MAGIC)?;
        w.write_all(&(sections.len() as u32).to_le_bytes())?;
        for (name, data) in sections {
            w.write_all(&(name.len() as u32).to_le_bytes())?;
            w.write_all(name.as_bytes())?;
            w.write_all(&(data.len() as u64).to_le_bytes())?;
            w.write_all(data)?;
        }
        w.flush()
    })
    .map_err(|source| CheckpointError::Write { file: path.to_path_buf(), source })
}

pub struct Sections {
    path: String,
    items: Vec<(String, Vec<u8>)>,
}

impl Sections {
    pub fn read(path: &Path) -> Result<Self> {
        let p = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|source| CheckpointError::Read { file: path.to_path_buf(), source })?;
        let items = parse(&bytes).map_err(|source| CheckpointError::Invalid { file: path.to_path_buf(), source })?;
        Ok(Self { path: p, items })
    }

    pub fn get(&self, name: &str) -> Result<&[u8]> {
        self.items
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, d)| d.as_slice())
            .ok_or_else(|| CheckpointError::MissingSection { file: self.path.clone(), section: name.to_string() })
    }

    pub fn path(&self) -> &str {
        &self.path
    }
}

fn parse(bytes: &[u8]) -> Result<Vec<(String, Vec<u8>)>, FormatError> {
    let mut r = bytes;
    let mut take = |n: usize| -> Result<&[u8], FormatError> {
        if r.len() < n {
            return Err(FormatError::Truncated);
        }
        let (h, t) = r.split_at(n);
        r = t;
        Ok(h)
    };
    let u32_le = |b: &[u8]| u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
    if take(8)? != MAGIC {
        return Err(FormatError::WrongMagic);
    }
    let count = u32_le(take(4)?) as usize;
    let mut items = Vec::with_capacity(count.min(64));
    for _ in 0..count {
        let name_len = u32_le(take(4)?) as usize;
        let name = String::from_utf8(take(name_len)?.to_vec()).map_err(FormatError::SectionName)?;
        let b = take(8)?;
        let len = u64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]) as usize;
        items.push((name, take(len)?.to_vec()));
    }
    Ok(items)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sections_round_trip_and_truncation_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.ckpt");
        write(&p, &[("a", b"hello"), ("b", &[0u8, 1, 2])]).unwrap();
        let s = Sections::read(&p).unwrap();
        assert_eq!(s.get("a").unwrap(), b"hello");
        assert_eq!(s.get("b").unwrap(), &[0, 1, 2]);
        assert!(s.get("c").is_err());
        let bytes = std::fs::read(&p).unwrap();
        std::fs::write(&p, &bytes[..bytes.len() - 1]).unwrap();
        let err = Sections::read(&p).err().unwrap();
        assert!(err.to_string().ends_with("not a valid checkpoint"), "{err}");
        let cause = std::error::Error::source(&err).map(|c| c.to_string());
        assert_eq!(cause.as_deref(), Some("file is truncated"));
    }
}

/// Why a run's configuration could not be read back from its checkpoint.
#[derive(Debug, thiserror::Error)]
pub enum RunConfigError {
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error("{file}: the checkpoint's config section is not UTF-8")]
    Utf8 { file: String, source: std::str::Utf8Error },
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
}

/// The file name of a run's checkpoint inside its folder.
pub const CHECKPOINT_FILE: &str = "checkpoint.ckpt";

/// The training configuration a run folder's checkpoint was written with.
pub fn run_config(dir: &Path) -> std::result::Result<crate::config::TrainConfig, RunConfigError> {
    let s = Sections::read(&dir.join(CHECKPOINT_FILE))?;
    let p = s.path().to_string();
    let text = std::str::from_utf8(s.get("config.toml")?).map_err(|source| RunConfigError::Utf8 { file: p.clone(), source })?;
    Ok(crate::config::TrainConfig::parse(text, &format!("{p} (config section)"))?)
}
