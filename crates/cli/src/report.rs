//! Output conventions shared by every subcommand: JSON on stdout with `--json`,
//! human-readable lines and progress bars on stderr.

use indicatif::{ProgressBar, ProgressStyle};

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
}
