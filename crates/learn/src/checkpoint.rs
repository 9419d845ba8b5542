//! The checkpoint file: named byte sections (network record, optimizer record, environment
//! state, runner state, config) in one file, written atomically so a killed run leaves
//! either the previous checkpoint or the new one.

use anyhow::{bail, Context, Result};
use std::io::Write;
use std::path::Path;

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
    .with_context(|| format!("writing checkpoint {}", path.display()))
}

pub struct Sections {
    path: String,
    items: Vec<(String, Vec<u8>)>,
}

impl Sections {
    pub fn read(path: &Path) -> Result<Self> {
        let p = path.display().to_string();
        let bytes = std::fs::read(path).with_context(|| format!("reading checkpoint {p}"))?;
        let items = parse(&bytes).with_context(|| format!("{p}: not a valid checkpoint"))?;
        Ok(Self { path: p, items })
    }

    pub fn get(&self, name: &str) -> Result<&[u8]> {
        self.items
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, d)| d.as_slice())
            .with_context(|| format!("{}: checkpoint has no '{name}' section", self.path))
    }

    pub fn path(&self) -> &str {
        &self.path
    }
}

fn parse(bytes: &[u8]) -> Result<Vec<(String, Vec<u8>)>> {
    let mut r = bytes;
    let mut take = |n: usize| -> Result<&[u8]> {
        if r.len() < n {
            bail!("file is truncated");
        }
        let (h, t) = r.split_at(n);
        r = t;
        Ok(h)
    };
    if take(8)? != MAGIC {
        bail!("wrong magic number");
    }
    let count = u32::from_le_bytes(take(4)?.try_into()?) as usize;
    let mut items = Vec::with_capacity(count.min(64));
    for _ in 0..count {
        let name_len = u32::from_le_bytes(take(4)?.try_into()?) as usize;
        let name = String::from_utf8(take(name_len)?.to_vec()).context("section name is not UTF-8")?;
        let len = u64::from_le_bytes(take(8)?.try_into()?) as usize;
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
        assert!(format!("{err:#}").contains("truncated"), "{err:#}");
    }
}
