//! How a long pipeline run reports what it does: a line now and then, and counted
//! stages (a progress bar on the command line, nothing in a test).

/// The observer of a pipeline run. `step` may be called from any worker thread.
pub trait Progress: Sync {
    /// A message for the person running it (stderr on the command line).
    fn info(&self, message: &str);
    /// A stage of `len` steps named `what` begins.
    fn begin(&self, what: &str, len: u64);
    /// One step of the current stage is done.
    fn step(&self);
    /// The current stage is over.
    fn end(&self);
}
