//! NumPy `.npz` archives of named f64 / u8 arrays (the format BeyondMimic and most
//! robotics tooling exchange motions in), written atomically.

use npyz::WriterBuilder;
use std::io::{Cursor, Read, Seek};
use std::path::Path;

enum Data {
    F64(Vec<f64>),
    U8(Vec<u8>),
}

/// An archive being assembled in memory; `write_atomic` puts it on disk whole.
#[derive(Default)]
pub struct NpzOut {
    arrays: Vec<(String, Vec<u64>, Data)>,
}

impl NpzOut {
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a C-order f64 array. Panics if `shape` does not match `data.len()`
    /// (a programming error, never user input).
    pub fn f64(&mut self, name: &str, shape: &[usize], data: Vec<f64>) -> &mut Self {
        assert_eq!(shape.iter().product::<usize>(), data.len(), "array '{name}' shape {shape:?}");
        self.arrays.push((name.into(), shape.iter().map(|&s| s as u64).collect(), Data::F64(data)));
        self
    }

    /// Adds a 1-D u8 array (e.g. UTF-8 JSON metadata).
    pub fn bytes(&mut self, name: &str, data: Vec<u8>) -> &mut Self {
        self.arrays.push((name.into(), vec![data.len() as u64], Data::U8(data)));
        self
    }

    pub fn to_bytes(&self) -> std::io::Result<Vec<u8>> {
        let mut buf = Cursor::new(Vec::new());
        // A fixed entry time (the zip epoch): the same arrays give the same bytes, so a
        // rerun's outputs can be compared with an earlier run's.
        let options = || zip::write::FileOptions::default().last_modified_time(zip::DateTime::default());
        {
            let mut w = npyz::npz::NpzWriter::new(&mut buf);
            for (name, shape, data) in &self.arrays {
                match data {
                    Data::F64(v) => {
                        let mut a = w.array::<f64>(name, options())?.default_dtype().shape(shape).begin_nd()?;
                        a.extend(v.iter().copied())?;
                        a.finish()?;
                    }
                    Data::U8(v) => {
                        let mut a = w.array::<u8>(name, options())?.default_dtype().shape(shape).begin_nd()?;
                        a.extend(v.iter().copied())?;
                        a.finish()?;
                    }
                }
            }
            w.zip_writer().finish().map_err(std::io::Error::other)?;
        }
        Ok(buf.into_inner())
    }

    pub fn write_atomic(&self, path: &Path) -> std::io::Result<()> {
        crate::write_atomic(path, &self.to_bytes()?)
    }
}

/// Reading side: arrays by name, with their shapes.
pub struct NpzIn<R: Read + Seek> {
    archive: npyz::npz::NpzArchive<R>,
}

impl NpzIn<std::io::BufReader<std::fs::File>> {
    pub fn open(path: &Path) -> std::io::Result<Self> {
        Ok(NpzIn { archive: npyz::npz::NpzArchive::open(path)? })
    }
}

impl<R: Read + Seek> NpzIn<R> {
    pub fn names(&self) -> Vec<String> {
        self.archive.array_names().map(String::from).collect()
    }

    /// An f64 array and its shape; `Ok(None)` when absent.
    pub fn f64(&mut self, name: &str) -> std::io::Result<Option<(Vec<usize>, Vec<f64>)>> {
        match self.archive.by_name(name)? {
            None => Ok(None),
            Some(npy) => {
                let shape = npy.shape().iter().map(|&s| s as usize).collect();
                Ok(Some((shape, npy.into_vec::<f64>()?)))
            }
        }
    }

    pub fn bytes(&mut self, name: &str) -> std::io::Result<Option<Vec<u8>>> {
        match self.archive.by_name(name)? {
            None => Ok(None),
            Some(npy) => Ok(Some(npy.into_vec::<u8>()?)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npz_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.npz");
        let mut out = NpzOut::new();
        out.f64("qpos", &[2, 3], vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.5]).bytes("meta", b"{\"x\":1}".to_vec());
        out.write_atomic(&p).unwrap();
        let mut r = NpzIn::open(&p).unwrap();
        let (shape, v) = r.f64("qpos").unwrap().unwrap();
        assert_eq!(shape, vec![2, 3]);
        assert_eq!(v, vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.5]);
        assert_eq!(r.bytes("meta").unwrap().unwrap(), b"{\"x\":1}");
        assert!(r.f64("missing").unwrap().is_none());
    }
}
