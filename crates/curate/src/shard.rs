//! Curation split across processes or machines. In: shard I of N (clips assigned by name
//! as `retarget --shard` assigns them, [`bodyhand_retarget::shard`], so a job that
//! retargets shard I can curate shard I next without waiting for the others) and the
//! retargeted folder; out: the per-clip stages' records and curated clips of the clips
//! shard I owns, in the shared output folder, and `curate.shard-I-of-N.json` saying that
//! shard finished and with which curator fingerprint.
//!
//! Selection is not per clip (it compares every curated clip's descriptors with the
//! others'), so it is not sharded: [`merge_shards`] reads every clip's record back in
//! the order one process would hold them, for [`crate::finish_corpus`] to select over,
//! which makes the merged folder the one a single `curate` run makes.

use crate::error::CurateError;
use crate::pipeline::{claim, clean, curate_files, list_clips, list_clips_or_none, subfolders, ClipResult, Curator};
use bodyhand_retarget::shard::{clip_name, Shard};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// What `curate.shard-I-of-N.json` holds.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ShardRecord {
    pub shard: String,
    /// The curator's fingerprint ([`Curator::fingerprint_dirs`]) the shard ran with.
    pub fingerprint: String,
    /// The clips it curated, by name.
    pub clips: Vec<String>,
}

/// Shard I's record file name in a curated folder.
pub fn record_file(shard: Shard) -> String {
    shard.file_named("curate")
}

/// Runs the per-clip stages over the clips of `input` (a retargeted folder) that `shard`
/// owns into `out`, resuming what an earlier run of it finished, and writes its record.
/// Other shards may be writing into `out` at the same time; their temporaries are left
/// for [`merge_shards`]. A shard may own no clip (it still records that it finished).
pub fn curate_shard(cur: &Curator, input: &Path, out: &Path, shard: Shard, tick: impl Fn() + Sync) -> Result<Vec<ClipResult>, CurateError> {
    let files = shard.select(&list_clips_or_none(input)?);
    let fingerprint = cur.fingerprint_dirs(&[input]).map_err(CurateError::Fingerprint)?;
    let results = curate_files(cur, &files, &fingerprint, out, false, tick)?;
    let record = ShardRecord { shard: shard.to_string(), fingerprint, clips: results.iter().map(|r| r.clip.clone()).collect() };
    let path = out.join(record_file(shard));
    bodyhand_fileio::write_json_atomic(&path, &record).map_err(|source| CurateError::Write { file: path.clone(), source })?;
    Ok(results)
}

/// Every clip's per-clip result, read back from the records the `count` shards wrote into
/// `out`, in the order of `input`'s clips (a single run's order; `resumed` cleared, as a
/// single run that redid nothing would not say it resumed). Refuses in one line, writing
/// nothing, while a shard has not finished or when one ran with another curator
/// fingerprint than `cur` has now (robot, curation configuration or retargeted input);
/// then removes what killed shards left half-written.
pub fn merge_shards(cur: &Curator, input: &Path, out: &Path, count: usize) -> Result<Vec<ClipResult>, CurateError> {
    if count == 0 {
        return Err(CurateError::NoShards { out: out.to_path_buf() });
    }
    let fingerprint = cur.fingerprint_dirs(&[input]).map_err(CurateError::Fingerprint)?;
    for index in 0..count {
        let shard = Shard { index, count };
        let path = out.join(record_file(shard));
        let text = std::fs::read_to_string(&path).map_err(|source| CurateError::ShardUnfinished {
            out: out.to_path_buf(),
            shard: shard.to_string(),
            record: path.clone(),
            source,
        })?;
        let record: ShardRecord = serde_json::from_str(&text).map_err(|source| CurateError::ShardRecord { file: path.clone(), source })?;
        if record.fingerprint != fingerprint {
            return Err(CurateError::ShardFingerprint {
                file: path,
                shard: shard.to_string(),
                there: record.fingerprint.chars().take(12).collect(),
                now: fingerprint.chars().take(12).collect(),
            });
        }
    }
    claim(out, &fingerprint)?;
    let files = list_clips(input)?;
    let (_, rec_dir) = subfolders(out);
    let mut results = Vec::with_capacity(files.len());
    for f in &files {
        let name = clip_name(f);
        let stem = f.file_name().and_then(|n| n.to_str()).unwrap_or("clip").trim_end_matches(".retarget.npz");
        let rec = rec_dir.join(format!("{stem}.json"));
        let owner = Shard::of_name(name, count);
        let r: ClipResult = std::fs::read(&rec)
            .ok()
            .and_then(|b| serde_json::from_slice(&b).ok())
            .filter(|r: &ClipResult| r.output.as_ref().is_none_or(|o| Path::new(o).is_file()))
            .ok_or_else(|| CurateError::MissingRecord {
                out: out.to_path_buf(),
                clip: name.to_string(),
                owner: owner.to_string(),
                input: input.to_path_buf(),
            })?;
        results.push(ClipResult { resumed: false, ..r });
    }
    clean(out)?;
    Ok(results)
}
