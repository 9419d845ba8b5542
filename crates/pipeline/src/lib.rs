//! bodyhand-pipeline: the stages run one after another over a corpus, as a library.
//! In: a robot, its calibration pairs, a [`SuiteSpec`] (motions per regime, seed, length,
//! regimes, mirror) and curation settings. Out: a folder with the synthesized corpus,
//! `calibration.json`, the retargeted clips, the curated clips with their decisions, and
//! `suite.json` listing the first N curated motions of each regime
//! (`bodyhand_plant::suite::SuiteManifest`), built whole, as one shard of N, or merged from
//! N finished shards ([`SuiteJob`]). A rerun after a kill resumes; a folder built with
//! other settings is refused by its fingerprint.
//!
//! The command line (`bodyhand suite build`, `demo`, `bench curate`) and the Python package
//! call it with their own [`Progress`] reporter.

pub mod progress;
pub mod retarget_batch;
pub mod suite;

pub use progress::Progress;
pub use retarget_batch::retarget_files;
pub use suite::{build_suite, build_suite_job, Built, SuiteError, SuiteJob, SuiteSpec, SUITE_FINGERPRINT_FILE};
