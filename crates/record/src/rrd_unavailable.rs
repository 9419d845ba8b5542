//! A build without the `rerun` feature: no stream can be made, so creating one is the
//! one-line error saying how to build recordings in, and the methods cannot be reached.

use crate::{RecordError, Result};
use std::convert::Infallible;
use std::path::Path;

pub(crate) struct RrdStream {
    never: Infallible,
}

impl RrdStream {
    pub(crate) fn create(file: &Path, _tmp: &Path, _application: &'static str) -> Result<RrdStream> {
        Err(RecordError::NotBuilt { file: file.to_path_buf() })
    }

    pub(crate) fn set_frame(&mut self, _frame: i64, _time_s: f64) {
        match self.never {}
    }

    pub(crate) fn points(&mut self, _entity: &str, _points: &[[f32; 3]], _radius: f32, _rgb: [u8; 3]) -> Result<()> {
        match self.never {}
    }

    pub(crate) fn lines(&mut self, _entity: &str, _segments: &[[[f32; 3]; 2]], _rgb: [u8; 3]) -> Result<()> {
        match self.never {}
    }

    pub(crate) fn scalar(&mut self, _entity: &str, _value: f64) -> Result<()> {
        match self.never {}
    }

    pub(crate) fn close(&mut self, _file: &Path) -> Result<()> {
        match self.never {}
    }
}
