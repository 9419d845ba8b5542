//! Output conventions shared by every subcommand: JSON on stdout with `--json`,
//! human-readable lines and progress bars on stderr.

use indicatif::{ProgressBar, ProgressStyle};
use std::sync::Mutex;

pub struct Ctx {
    pub json: bool,
}

impl Ctx {
    /// Prints the command's summary: JSON on stdout, or `human` on stderr.
    pub fn emit(&self, value: &serde_json::Value, human: impl FnOnce() -> String) {
        if self.json {
            println!("{}", serde_json::to_string_pretty(value).expect("JSON values always serialize"));
        } else {
            eprintln!("{}", human());
        }
    }

    /// Progress messages go to stderr whatever the mode.
    pub fn info(&self, msg: impl AsRef<str>) {
        eprintln!("{}", msg.as_ref());
    }

    pub fn progress(&self, len: u64, what: &str) -> ProgressBar {
        let pb = ProgressBar::new(len);
        pb.set_style(
            ProgressStyle::with_template("{msg:>12} [{bar:40}] {pos}/{len} ({per_sec}, eta {eta})")
                .expect("static template")
                .progress_chars("=> "),
        );
        pb.set_message(what.to_string());
        pb
    }

    /// A library pipeline's reporter: its lines on stderr, its stages as progress bars.
    pub fn bars(&self) -> Bars<'_> {
        Bars { ctx: self, bar: Mutex::new(None) }
    }
}

/// [`Ctx`] as a `bodyhand_pipeline::Progress`.
pub struct Bars<'a> {
    ctx: &'a Ctx,
    bar: Mutex<Option<ProgressBar>>,
}

impl Bars<'_> {
    fn with_bar(&self, f: impl FnOnce(&mut Option<ProgressBar>)) {
        // A poisoned lock only means a worker panicked mid-report; the bar is still usable.
        let mut guard = self.bar.lock().unwrap_or_else(|p| p.into_inner());
        f(&mut guard);
    }
}

impl bodyhand_pipeline::Progress for Bars<'_> {
    fn info(&self, message: &str) {
        self.ctx.info(message);
    }
    fn begin(&self, what: &str, len: u64) {
        self.with_bar(|b| *b = Some(self.ctx.progress(len, what)));
    }
    fn step(&self) {
        self.with_bar(|b| {
            if let Some(bar) = b {
                bar.inc(1);
            }
        });
    }
    fn end(&self) {
        self.with_bar(|b| {
            if let Some(bar) = b.take() {
                bar.finish_and_clear();
            }
        });
    }
}
