//! The `.rrd` writer on the rerun SDK (feature `rerun`): a recording stream saving to a
//! file, with the few archetypes the episode layout uses.

use crate::{RecordError, Result};
use std::path::Path;

pub(crate) struct RrdStream {
    rec: rerun::RecordingStream,
}

fn color(rgb: [u8; 3]) -> rerun::Color {
    rerun::Color::from_rgb(rgb[0], rgb[1], rgb[2])
}

fn log_err(e: rerun::RecordingStreamError) -> RecordError {
    RecordError::Log(Box::new(e))
}

impl RrdStream {
    /// A stream saving to `tmp`; errors name `file`, the recording's final path.
    pub(crate) fn create(file: &Path, tmp: &Path, application: &'static str) -> Result<RrdStream> {
        let rec = rerun::RecordingStreamBuilder::new(application)
            .save(tmp)
            .map_err(|e| RecordError::Start { file: file.to_path_buf(), source: Box::new(e) })?;
        rec.log_static("world", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP()).map_err(log_err)?;
        Ok(RrdStream { rec })
    }

    pub(crate) fn set_frame(&mut self, frame: i64, time_s: f64) {
        self.rec.set_time_sequence("frame", frame);
        self.rec.set_duration_secs("time", time_s);
    }

    pub(crate) fn points(&mut self, entity: &str, points: &[[f32; 3]], radius: f32, rgb: [u8; 3]) -> Result<()> {
        let p = rerun::Points3D::new(points.iter().copied()).with_radii([radius]).with_colors([color(rgb)]);
        self.rec.log(entity, &p).map_err(log_err)
    }

    pub(crate) fn lines(&mut self, entity: &str, segments: &[[[f32; 3]; 2]], rgb: [u8; 3]) -> Result<()> {
        self.rec.log(entity, &rerun::LineStrips3D::new(segments.iter().copied()).with_colors([color(rgb)])).map_err(log_err)
    }

    pub(crate) fn scalar(&mut self, entity: &str, value: f64) -> Result<()> {
        self.rec.log(entity, &rerun::Scalars::single(value)).map_err(log_err)
    }

    /// Flushes and closes the file sink (so the file can be renamed into place).
    pub(crate) fn close(&mut self, file: &Path) -> Result<()> {
        self.rec.flush_blocking().map_err(|e| RecordError::Flush { file: file.to_path_buf(), source: Box::new(e) })?;
        self.rec = rerun::RecordingStream::disabled();
        Ok(())
    }
}
