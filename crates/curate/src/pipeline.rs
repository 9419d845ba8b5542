//! One clip through the per-clip stages, and a corpus through them in parallel.
//!
//! Stage order: geometric validation, transient repair, foot-height alignment, quality
//! screening. Screening runs last so that a repairable branch flip is not counted as a
//! joint-speed violation and contact detection sees the aligned floor.

use crate::align;
use crate::config::CurateConfig;
use crate::descriptors::{self, Descriptor, GROUPS};
use crate::error::CurateError;
use crate::geometric;
use crate::quality;
use crate::record::{Decision, Verdict};
use crate::repair::{self, Chains};
use crate::replay::Replay;
use crate::select::{self, Candidate, Target};
use bodyhand_retarget::{resample_qpos, RetargetedClip};
use bodyhand_robot::Robot;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

pub const STAGES: [&str; 4] = [geometric::STAGE, repair::STAGE, align::STAGE, quality::STAGE];

/// Robot-side data shared by all workers.
pub struct Curator<'a> {
    pub robot: &'a Robot,
    pub cfg: CurateConfig,
    chains: Chains,
    joint_adrs: Vec<usize>,
}

impl<'a> Curator<'a> {
    /// What a curated folder's contents depend on besides the clips' names: the robot
    /// (name and model sizes), the curation configuration, and the stamp of every input
    /// folder (`retarget.fingerprint`: its robot, calibration and IK settings).
    pub fn fingerprint(&self, inputs: &[PathBuf]) -> std::io::Result<String> {
        let dirs: Vec<&Path> = inputs.iter().filter_map(|p| p.parent()).collect();
        self.fingerprint_dirs(&dirs)
    }

    /// [`Curator::fingerprint`] of the clips in `dirs`, for a shard that may own none of
    /// them.
    pub fn fingerprint_dirs(&self, dirs: &[&Path]) -> std::io::Result<String> {
        let mut f = bodyhand_fileio::Fingerprint::new().part(self.robot.signature()).json(&self.cfg);
        let mut dirs = dirs.to_vec();
        dirs.sort();
        dirs.dedup();
        for d in dirs {
            f = f.file(&d.join(bodyhand_retarget::FINGERPRINT_FILE))?;
        }
        Ok(f.hex())
    }

    pub fn new(robot: &'a Robot, cfg: CurateConfig) -> Result<Curator<'a>, CurateError> {
        Replay::new(robot, &cfg.robot)?;
        let joint_adrs = robot.body_joints.iter().map(|j| j.qpos_adr).collect();
        Ok(Curator { robot, chains: Chains::new(robot), cfg, joint_adrs })
    }

    pub fn replay(&self) -> Replay {
        Replay::new(self.robot, &self.cfg.robot).expect("checked in Curator::new")
    }

    fn check(&self, clip: &RetargetedClip) -> Result<Vec<usize>, CurateError> {
        if clip.meta.robot != self.robot.name {
            return Err(CurateError::OtherRobot {
                clip: clip.meta.name.clone(),
                clip_robot: clip.meta.robot.clone(),
                robot: self.robot.name.clone(),
            });
        }
        if clip.meta.nq != self.robot.nq() || clip.qpos.iter().any(|q| q.len() != self.robot.nq()) {
            return Err(CurateError::Nq {
                clip: clip.meta.name.clone(),
                nq: clip.meta.nq,
                robot: self.robot.name.clone(),
                robot_nq: self.robot.nq(),
            });
        }
        if !(clip.meta.fps > 0.0) || clip.frames() < 4 {
            return Err(CurateError::TooShort { clip: clip.meta.name.clone() });
        }
        clip.meta
            .effectors
            .iter()
            .map(|n| {
                self.robot.effector(n).map(|e| e.site_id).ok_or_else(|| CurateError::UnknownEffector {
                    clip: clip.meta.name.clone(),
                    effector: n.clone(),
                    robot: self.robot.name.clone(),
                })
            })
            .collect()
    }

    fn refresh_errors(&self, replay: &mut Replay, clip: &mut RetargetedClip, sites: &[usize], frames: &[usize]) {
        let e = sites.len();
        let (mut tp, mut tq) = (vec![[0.0; 3]; e], vec![[0.0; 4]; e]);
        for &f in frames {
            let t = &clip.targets[f];
            for (k, et) in std::iter::once(&t.root).chain(&t.effectors).enumerate().take(e) {
                tp[k] = et.pos;
                tq[k] = et.quat;
            }
            replay.effector_errors(&clip.qpos[f], sites, &tp, &tq, &mut clip.pos_err[f], &mut clip.ori_err[f]);
        }
    }

    /// Moves the robot, its targets and the foot trace up by `shift` (m).
    fn shift_height(&self, clip: &mut RetargetedClip, trace: &mut crate::replay::FootTrace, shift: f64) {
        if shift == 0.0 {
            return;
        }
        let z = self.robot.root_qpos_adr + 2;
        for q in &mut clip.qpos {
            q[z] += shift;
        }
        for t in &mut clip.targets {
            for et in std::iter::once(&mut t.root).chain(t.effectors.iter_mut()) {
                et.pos[2] += shift;
            }
        }
        for low in trace.low.iter_mut().flatten() {
            *low += shift;
        }
        for c in trace.centre.iter_mut().flatten() {
            c[2] += shift;
        }
    }

    /// The selection descriptors of one clip as given (no repair or screening), after
    /// the foot-height alignment the curated clips get, so they compare with a curated
    /// corpus; returns the alignment decision too (a rejected alignment leaves the
    /// clip unshifted).
    pub fn describe(&self, replay: &mut Replay, mut clip: RetargetedClip) -> Result<(Vec<Descriptor>, Decision), CurateError> {
        self.check(&clip)?;
        let fps = clip.meta.fps;
        let mut trace = replay.foot_trace(&clip.qpos);
        let (mut d, shift) = align::align(&trace, fps, &self.cfg.align);
        d.clip = clip.meta.name.clone();
        self.shift_height(&mut clip, &mut trace, shift);
        Ok((descriptors::describe(self.robot, replay, &clip.qpos, fps, &trace, self.cfg.quality.contact_height_m), d))
    }

    /// Runs the per-clip stages; returns every stage's decision (up to the first
    /// rejection) and the curated clip when it passed all of them.
    pub fn curate(
        &self,
        replay: &mut Replay,
        mut clip: RetargetedClip,
    ) -> Result<(Vec<Decision>, Option<(RetargetedClip, Vec<Descriptor>)>), CurateError> {
        let sites = self.check(&clip)?;
        let name = clip.meta.name.clone();
        let fps = clip.meta.fps;
        let mut out = Vec::with_capacity(STAGES.len());
        let push = |mut d: Decision, out: &mut Vec<Decision>| {
            d.clip = name.clone();
            let rejected = d.rejected();
            out.push(d);
            rejected
        };
        if push(geometric::validate(&clip, &self.cfg.geometric), &mut out) {
            return Ok((out, None));
        }
        let (d, changed) = repair::repair(&mut clip.qpos, fps, &self.chains, &self.cfg.repair);
        if push(d, &mut out) {
            return Ok((out, None));
        }
        if !changed.is_empty() {
            self.refresh_errors(replay, &mut clip, &sites, &changed);
        }
        let mut trace = replay.foot_trace(&clip.qpos);
        let (d, shift) = align::align(&trace, fps, &self.cfg.align);
        if push(d, &mut out) {
            return Ok((out, None));
        }
        self.shift_height(&mut clip, &mut trace, shift);
        if shift != 0.0 || !changed.is_empty() {
            clip.qpos_50hz = resample_qpos(&clip.qpos, fps, bodyhand_motion::timing::CONTROL_HZ, self.robot.root_qpos_adr);
        }
        let diag = quality::diagnose(&clip.qpos, fps, &self.joint_adrs, &trace, replay, &self.cfg.quality);
        if push(quality::screen(&diag, &self.cfg.quality), &mut out) {
            return Ok((out, None));
        }
        let desc = descriptors::describe(self.robot, replay, &clip.qpos, fps, &trace, self.cfg.quality.contact_height_m);
        Ok((out, Some((clip, desc))))
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FunnelRow {
    pub stage: String,
    pub clips: usize,
    pub hours: f64,
}

/// What a corpus run leaves: one entry per input clip, plus the funnel.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ClipResult {
    pub clip: String,
    pub file: String,
    /// Input frames (0 in records written before this field existed).
    #[serde(default)]
    pub frames: usize,
    pub hours: f64,
    pub decisions: Vec<Decision>,
    /// The curated clip's path when it passed every per-clip stage.
    pub output: Option<String>,
    pub resumed: bool,
    pub mirrored: bool,
    /// Selection descriptors of a curated clip (empty when rejected earlier).
    pub descriptors: Vec<Descriptor>,
}

impl ClipResult {
    pub fn passed(&self, stage: &str) -> bool {
        self.decisions.iter().any(|d| d.stage == stage && !d.rejected())
    }
}

pub fn funnel(results: &[ClipResult]) -> Vec<FunnelRow> {
    let mut rows = vec![FunnelRow { stage: "input".into(), clips: results.len(), hours: results.iter().map(|r| r.hours).sum() }];
    for s in STAGES.iter().copied().chain(std::iter::once(SELECTION)) {
        let kept: Vec<&ClipResult> = results.iter().filter(|r| r.passed(s)).collect();
        rows.push(FunnelRow { stage: s.to_string(), clips: kept.len(), hours: kept.iter().map(|r| r.hours).sum() });
    }
    rows
}

pub fn rejected_by_reason(results: &[ClipResult]) -> BTreeMap<String, usize> {
    let mut m = BTreeMap::new();
    for d in results.iter().flat_map(|r| &r.decisions).filter(|d| d.rejected()) {
        *m.entry(format!("{}/{}", d.stage, d.reason)).or_insert(0) += 1;
    }
    m
}

pub fn repaired_count(results: &[ClipResult]) -> BTreeMap<String, usize> {
    let mut m = BTreeMap::new();
    for d in results.iter().flat_map(|r| &r.decisions).filter(|d| d.verdict == Verdict::Repaired) {
        *m.entry(d.stage.clone()).or_insert(0) += 1;
    }
    m
}

/// The retargeted clips of a directory (`*.retarget.npz`), sorted by name.
pub fn list_clips(dir: &Path) -> Result<Vec<PathBuf>, CurateError> {
    let v = list_clips_or_none(dir)?;
    if v.is_empty() {
        return Err(CurateError::NoClips { dir: dir.to_path_buf() });
    }
    Ok(v)
}

/// [`list_clips`], empty when the directory holds none.
pub fn list_clips_or_none(dir: &Path) -> Result<Vec<PathBuf>, CurateError> {
    let rd = std::fs::read_dir(dir).map_err(|source| CurateError::ReadDir { dir: dir.to_path_buf(), source })?;
    let mut v: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.ends_with(".retarget.npz")))
        .collect();
    v.sort();
    Ok(v)
}

/// Curates every clip in `files` into `out` (curated clips in `out/clips/`, one
/// decision file per clip in `out/records/`). A clip whose record already exists is
/// not redone (resume), so an interrupted run picks up where it stopped.
///
/// A run killed at any point leaves whole files only (each is written atomically) plus
/// temporaries, which the rerun removes; a clip written without its record is redone.
/// The folder is stamped ([`FINGERPRINT_FILE`]) with what its contents depend on, so a
/// rerun with another robot, configuration or retargeted input is refused.
pub fn curate_corpus(cur: &Curator, files: &[PathBuf], out: &Path, tick: impl Fn() + Sync) -> Result<Vec<ClipResult>, CurateError> {
    let fingerprint = cur.fingerprint(files).map_err(CurateError::Fingerprint)?;
    curate_files(cur, files, &fingerprint, out, true, tick)
}

/// The folders a curated folder holds: curated clips and per-clip records.
pub(crate) fn subfolders(out: &Path) -> (PathBuf, PathBuf) {
    (out.join("clips"), out.join("records"))
}

/// Claims `out` for a curator of fingerprint `fingerprint`.
pub(crate) fn claim(out: &Path, fingerprint: &str) -> Result<(), CurateError> {
    bodyhand_fileio::claim_folder(
        out,
        FINGERPRINT_FILE,
        fingerprint,
        "its clips were curated with another robot, curation configuration or retargeted input",
        "curate into a new --out folder or empty this one",
    )
    .map_err(CurateError::Claim)
}

/// Removes what killed writers left in `out` and its subfolders.
pub(crate) fn clean(out: &Path) -> Result<(), CurateError> {
    let (clips_dir, rec_dir) = subfolders(out);
    for d in [out, &clips_dir, &rec_dir] {
        bodyhand_fileio::remove_stale_temporaries(d).map_err(|source| CurateError::Write { file: d.to_path_buf(), source })?;
    }
    Ok(())
}

/// [`curate_corpus`] with the folder's fingerprint given; `clean_first` is false for a
/// shard, which other shards may be writing beside (their temporaries are theirs).
pub(crate) fn curate_files(
    cur: &Curator,
    files: &[PathBuf],
    fingerprint: &str,
    out: &Path,
    clean_first: bool,
    tick: impl Fn() + Sync,
) -> Result<Vec<ClipResult>, CurateError> {
    let (clips_dir, rec_dir) = subfolders(out);
    for d in [&clips_dir, &rec_dir] {
        std::fs::create_dir_all(d).map_err(|source| CurateError::CreateDir { dir: d.clone(), source })?;
    }
    if clean_first {
        clean(out)?;
    }
    claim(out, fingerprint)?;
    let results: Result<Vec<ClipResult>, CurateError> = files
        .par_iter()
        .map_init(
            || cur.replay(),
            |replay, path| {
                let fname = path.file_name().and_then(|n| n.to_str()).unwrap_or("clip").to_string();
                let stem = fname.trim_end_matches(".retarget.npz").to_string();
                let rec_path = rec_dir.join(format!("{stem}.json"));
                if let Some(prev) = std::fs::read(&rec_path).ok().and_then(|b| serde_json::from_slice::<ClipResult>(&b).ok()) {
                    if prev.output.as_ref().is_none_or(|o| Path::new(o).is_file()) {
                        tick();
                        return Ok(ClipResult { resumed: true, ..prev });
                    }
                }
                let clip = RetargetedClip::load(path)?;
                let frames = clip.frames();
                let hours = frames as f64 / clip.meta.fps / 3600.0;
                let mirrored = clip.meta.flags.mirrored || clip.meta.mirror_of.is_some();
                let (decisions, curated) =
                    cur.curate(replay, clip).map_err(|e| CurateError::InClip { file: path.clone(), source: Box::new(e) })?;
                let (output, descriptors) = match curated {
                    Some((c, desc)) => {
                        let p = clips_dir.join(&fname);
                        c.save(&p).map_err(|source| CurateError::Write { file: p.clone(), source })?;
                        (Some(p.display().to_string()), desc)
                    }
                    None => (None, Vec::new()),
                };
                let clip = decisions.first().map_or(stem.clone(), |d| d.clip.clone());
                let r = ClipResult {
                    clip,
                    file: path.display().to_string(),
                    frames,
                    hours,
                    decisions,
                    output,
                    resumed: false,
                    mirrored,
                    descriptors,
                };
                bodyhand_fileio::write_json_atomic(&rec_path, &r)
                    .map_err(|source| CurateError::Write { file: rec_path.clone(), source })?;
                tick();
                Ok(r)
            },
        )
        .collect();
    results
}

pub const SELECTION: &str = "selection";

/// The file a curated folder records its curator's fingerprint in.
pub const FINGERPRINT_FILE: &str = "curate.fingerprint";

/// Worker threads [`curate_corpus`] runs on (the rayon pool's size).
pub fn worker_threads() -> usize {
    rayon::current_num_threads()
}

/// Density-aware selection over the clips that passed every per-clip stage; appends a
/// selection decision to each and returns the coverage ratio and the number of
/// non-constant descriptors.
pub fn select_corpus(results: &mut [ClipResult], cfg: &select::SelectConfig, target: Option<Target>) -> (f64, usize) {
    let idx: Vec<usize> = (0..results.len()).filter(|&i| results[i].output.is_some() && !results[i].descriptors.is_empty()).collect();
    let Some(&first) = idx.first() else { return (1.0, 0) };
    let groups: Vec<usize> = results[first].descriptors.iter().map(|d| GROUPS.iter().position(|g| *g == d.group).unwrap_or(0)).collect();
    let cands: Vec<Candidate> = idx
        .iter()
        .map(|&i| {
            let r = &results[i];
            Candidate {
                hours: r.hours,
                mirrored: r.mirrored,
                dynamic: descriptors::dynamic_level(&r.descriptors),
                values: r.descriptors.iter().map(|d| d.value).collect(),
            }
        })
        .collect();
    let sel = select::select(&cands, &groups, cfg, target);
    for (k, &i) in idx.iter().enumerate() {
        let r = &mut results[i];
        r.decisions.retain(|d| d.stage != SELECTION);
        let mut d = match sel.removed[k] {
            None => Decision::new(SELECTION, Verdict::Kept, "ok", &[("descriptors", groups.len() as f64)]),
            Some((why, dist)) => {
                Decision::new(SELECTION, Verdict::Rejected, why, &[("nearest_distance", dist), ("descriptors", groups.len() as f64)])
            }
        };
        d.clip = r.clip.clone();
        r.decisions.push(d);
    }
    (sel.coverage_ratio, sel.non_constant_descriptors)
}

/// The corpus-level end of a curation run over every clip's per-clip result (one run's,
/// or the shards' read back by [`crate::shard::merge_shards`]): density-aware selection,
/// `decisions.jsonl`, the plots and `report.json`, whose contents it returns. `input` is
/// the retargeted folder as the caller named it (the report names it).
pub fn finish_corpus(
    cur: &Curator,
    results: &mut [ClipResult],
    input: &Path,
    out: &Path,
    target: Option<Target>,
) -> Result<serde_json::Value, CurateError> {
    let (coverage_ratio, non_constant) = select_corpus(results, &cur.cfg.selection, target);
    write_decisions(results, out)?;
    let plots = crate::plots::write_plots(results, &cur.cfg, out)?;
    let selected: Vec<&str> = results.iter().filter(|r| r.passed(SELECTION)).filter_map(|r| r.output.as_deref()).collect();
    let descriptor_count = results.iter().map(|r| r.descriptors.len()).max().unwrap_or(0);
    let summary = serde_json::json!({
        "input": input.display().to_string(),
        "out": out.display().to_string(),
        "decisions": out.join("decisions.jsonl").display().to_string(),
        "funnel": funnel(results),
        "rejected_by_reason": rejected_by_reason(results),
        "repaired_by_stage": repaired_count(results),
        "coverage_ratio": coverage_ratio,
        "descriptors": descriptor_count,
        "non_constant_descriptors": non_constant,
        "selected": selected,
        "plots": plots.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
        "resumed": results.iter().filter(|r| r.resumed).count(),
    });
    let report = out.join("report.json");
    bodyhand_fileio::write_json_atomic(&report, &summary).map_err(|source| CurateError::Write { file: report.clone(), source })?;
    Ok(summary)
}

/// Writes every decision as JSON Lines into `out/decisions.jsonl`.
pub fn write_decisions(results: &[ClipResult], out: &Path) -> Result<(), CurateError> {
    let mut lines = Vec::new();
    for d in results.iter().flat_map(|r| &r.decisions) {
        lines.extend(serde_json::to_vec(d).expect("a decision serializes"));
        lines.push(b'\n');
    }
    let p = out.join("decisions.jsonl");
    bodyhand_fileio::write_atomic(&p, &lines).map_err(|source| CurateError::Write { file: p, source })
}
