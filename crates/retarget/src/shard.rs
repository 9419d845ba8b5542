//! Corpus jobs split across processes or machines. In: `--shard I/N` and the input
//! files; out: the files shard I owns (by clip name, so the split does not depend on
//! listing order or on which machine lists the folder), each shard's manifest under its
//! own name in the shared output folder, and the merge of those manifests into the
//! `manifest.json` a single process would have written.

use crate::batch::Manifest;
use crate::error::{MergeError, ParseError};
use std::path::{Path, PathBuf};

/// Shard `index` of `count` (0-based), written `I/N`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl std::str::FromStr for Shard {
    type Err = ParseError;
    fn from_str(s: &str) -> Result<Shard, ParseError> {
        let bad = || ParseError::Shard(s.to_string());
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count) = (i.trim().parse::<usize>().map_err(|_| bad())?, n.trim().parse::<usize>().map_err(|_| bad())?);
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// The clip name an input is known by: its file name up to the first '.', which also
/// names its outputs (`<name>.retarget.npz`).
pub fn clip_name(input: &Path) -> &str {
    let file = input.file_name().and_then(|s| s.to_str()).unwrap_or("");
    file.split('.').next().unwrap_or(file)
}

/// 64-bit FNV-1a: a fixed, documented hash, so every machine assigns a clip alike.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3))
}

impl Shard {
    /// The shard of `count` that owns the clip named `name`.
    pub fn of_name(name: &str, count: usize) -> Shard {
        Shard { index: (fnv1a(name.as_bytes()) % count.max(1) as u64) as usize, count: count.max(1) }
    }

    /// Whether this shard owns the clip named `name`.
    pub fn owns_name(&self, name: &str) -> bool {
        Shard::of_name(name, self.count).index == self.index
    }

    /// The inputs this shard owns, in their given order.
    pub fn select(&self, inputs: &[PathBuf]) -> Vec<PathBuf> {
        inputs.iter().filter(|p| self.owns_name(clip_name(p))).cloned().collect()
    }

    /// This shard's manifest file name in the output folder.
    pub fn manifest_file(&self) -> String {
        self.file_named("manifest")
    }

    /// `<stem>.shard-I-of-N.json`: the name a stage gives what shard I of N wrote.
    pub fn file_named(&self, stem: &str) -> String {
        format!("{stem}.shard-{}-of-{}.json", self.index, self.count)
    }
}

/// Joins the `count` shard manifests in `out_dir` into the manifest one process would have
/// written over the same `inputs` (clips and failures in the inputs' order) and writes it
/// as `manifest.json`. Refuses, writing nothing, when a shard's manifest is missing, the
/// shards disagree on robot or calibration, or an entry is not one of `inputs`. `resumed`
/// is cleared: the merged manifest lists the corpus, not which run made each clip.
pub fn merge_manifests(out_dir: &Path, count: usize, inputs: &[PathBuf]) -> Result<Manifest, MergeError> {
    if count == 0 {
        return Err(MergeError::NoShards { out: out_dir.to_path_buf() });
    }
    let mut merged: Option<Manifest> = None;
    for index in 0..count {
        let shard = Shard { index, count };
        let path = out_dir.join(shard.manifest_file());
        let text = std::fs::read_to_string(&path).map_err(|source| MergeError::Unfinished {
            out: out_dir.to_path_buf(),
            shard: shard.to_string(),
            manifest: path.clone(),
            source,
        })?;
        let m: Manifest = serde_json::from_str(&text).map_err(|source| MergeError::NotAManifest { file: path.clone(), source })?;
        match &mut merged {
            None => merged = Some(m),
            Some(all) => {
                if all.robot != m.robot || all.calibration_mode != m.calibration_mode {
                    return Err(MergeError::Disagree {
                        file: path,
                        shard: shard.to_string(),
                        this: format!("robot '{}' ({:?})", m.robot, m.calibration_mode),
                        count,
                        first: format!("'{}' ({:?})", all.robot, all.calibration_mode),
                    });
                }
                all.clips.extend(m.clips);
                all.failed.extend(m.failed);
            }
        }
    }
    let mut m = merged.expect("count > 0");
    // A single run lists entries in input order: clips by their output file, failures by
    // the input path they name.
    let by_file: std::collections::HashMap<String, usize> =
        inputs.iter().enumerate().map(|(i, p)| (crate::batch::out_name(p), i)).collect();
    let by_source: std::collections::HashMap<String, usize> =
        inputs.iter().enumerate().map(|(i, p)| (p.display().to_string(), i)).collect();
    let mut clips = Vec::with_capacity(m.clips.len());
    for c in m.clips.drain(..) {
        let i = *by_file.get(&c.file).ok_or_else(|| MergeError::NotAnInput {
            out: out_dir.to_path_buf(),
            what: "clip",
            name: c.file.clone(),
        })?;
        clips.push((i, c));
    }
    clips.sort_by_key(|(i, _)| *i);
    m.clips = clips
        .into_iter()
        .map(|(_, mut c)| {
            c.resumed = false;
            c
        })
        .collect();
    let mut failed = Vec::with_capacity(m.failed.len());
    for f in m.failed.drain(..) {
        let i = *by_source.get(&f.0).ok_or_else(|| MergeError::NotAnInput {
            out: out_dir.to_path_buf(),
            what: "failed input",
            name: f.0.clone(),
        })?;
        failed.push((i, f));
    }
    failed.sort_by_key(|(i, _)| *i);
    m.failed = failed.into_iter().map(|(_, f)| f).collect();
    // Every shard has finished: what a killed one left half-written can go.
    bodyhand_fileio::remove_stale_temporaries(out_dir).map_err(|source| MergeError::Write { file: out_dir.to_path_buf(), source })?;
    let file = out_dir.join("manifest.json");
    bodyhand_fileio::write_json_atomic(&file, &m).map_err(|source| MergeError::Write { file, source })?;
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_and_partition() {
        assert_eq!("1/4".parse::<Shard>(), Ok(Shard { index: 1, count: 4 }));
        for bad in ["4/4", "1", "a/2", "0/0", "-1/3"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
        let inputs: Vec<PathBuf> = (0..200).map(|i| PathBuf::from(format!("corpus/clip_{i:03}.bvh"))).collect();
        let mut seen = vec![0usize; inputs.len()];
        let mut sizes = Vec::new();
        for index in 0..4 {
            let mine = Shard { index, count: 4 }.select(&inputs);
            sizes.push(mine.len());
            for p in mine {
                seen[inputs.iter().position(|q| *q == p).unwrap()] += 1;
            }
        }
        assert!(seen.iter().all(|&n| n == 1), "every clip in exactly one shard");
        assert!(sizes.iter().all(|&n| n > 30), "a balanced split: {sizes:?}");
        // By name, not by position or folder.
        let s = Shard { index: 2, count: 4 };
        assert_eq!(s.owns_name("clip_007"), !s.select(&[PathBuf::from("/elsewhere/clip_007.hclip")]).is_empty());
    }
}
