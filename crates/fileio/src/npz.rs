//! NumPy `.npz` archives of named f64 / u8 arrays (the format BeyondMimic and most
//! robotics tooling exchange motions in), written atomically.
//!
//! An `.npz` is a zip of `.npy` files: the zip side is the `zip` crate with deflate only
//! (what `np.savez` and `np.savez_compressed` write), the `.npy` side is `npyz`. Taking
//! npyz's own npz wrapper would pull zip's default codecs (zstd, bzip2, AES) into the
//! build, C libraries no NumPy archive uses.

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
            let mut zip = zip::ZipWriter::new(&mut buf);
            for (name, shape, data) in &self.arrays {
                zip.start_file(format!("{name}.npy"), options()).map_err(std::io::Error::other)?;
                match data {
                    Data::F64(v) => {
                        let mut a = npyz::WriteOptions::<f64>::new().default_dtype().shape(shape).writer(&mut zip).begin_nd()?;
                        a.extend(v.iter().copied())?;
                        a.finish()?;
                    }
                    Data::U8(v) => {
                        let mut a = npyz::WriteOptions::<u8>::new().default_dtype().shape(shape).writer(&mut zip).begin_nd()?;
                        a.extend(v.iter().copied())?;
                        a.finish()?;
                    }
                }
            }
            zip.finish().map_err(std::io::Error::other)?;
        }
        Ok(buf.into_inner())
    }

    pub fn write_atomic(&self, path: &Path) -> std::io::Result<()> {
        crate::write_atomic(path, &self.to_bytes()?)
    }
}

/// The longest `.npy` header accepted, and the deepest bracket nesting in it. Headers of
/// plain arrays are about 120 bytes with two levels (`{...(...)}`); the limits stop
/// crafted headers before npyz's header parser (a backtracking grammar) sees them — 118
/// nested braces kept it busy for minutes (found by fuzzing).
const MAX_HEADER_BYTES: usize = 4096;
const MAX_HEADER_DEPTH: usize = 4;

/// Checks an `.npy` header's size and shape (magic, version, length, printable ASCII,
/// bracket depth) without parsing it.
fn check_npy_header(r: &mut impl Read) -> std::io::Result<()> {
    let bad = |m: &str| std::io::Error::new(std::io::ErrorKind::InvalidData, format!("malformed .npy header: {m}"));
    let mut pre = [0u8; 8];
    r.read_exact(&mut pre).map_err(|_| bad("truncated"))?;
    if &pre[..6] != b"\x93NUMPY" {
        return Err(bad("no NUMPY magic"));
    }
    let len = match pre[6] {
        1 => {
            let mut b = [0u8; 2];
            r.read_exact(&mut b).map_err(|_| bad("truncated"))?;
            u16::from_le_bytes(b) as usize
        }
        2 | 3 => {
            let mut b = [0u8; 4];
            r.read_exact(&mut b).map_err(|_| bad("truncated"))?;
            u32::from_le_bytes(b) as usize
        }
        v => return Err(bad(&format!("unknown version {v}"))),
    };
    if len > MAX_HEADER_BYTES {
        return Err(bad(&format!("{len} bytes long (at most {MAX_HEADER_BYTES})")));
    }
    let mut text = vec![0u8; len];
    r.read_exact(&mut text).map_err(|_| bad("truncated"))?;
    let mut depth = 0usize;
    for &c in &text {
        match c {
            b'{' | b'(' | b'[' => {
                depth += 1;
                if depth > MAX_HEADER_DEPTH {
                    return Err(bad(&format!("nested deeper than {MAX_HEADER_DEPTH} brackets")));
                }
            }
            b'}' | b')' | b']' => depth = depth.saturating_sub(1),
            b' '..=b'~' | b'\n' => {}
            _ => return Err(bad("not printable ASCII")),
        }
    }
    Ok(())
}

fn invalid_data(e: impl ToString) -> std::io::Error {
    std::io::Error::new(std::io::ErrorKind::InvalidData, e.to_string())
}

/// An `.npz` being read: its arrays by name, each entry's `.npy` header checked
/// ([`check_npy_header`]) before npyz parses it.
pub struct NpzArchive<R: Read + Seek> {
    zip: zip::ZipArchive<R>,
}

impl NpzArchive<std::io::BufReader<std::fs::File>> {
    pub fn open(path: &Path) -> std::io::Result<Self> {
        Self::new(std::io::BufReader::new(std::fs::File::open(path)?))
    }
}

impl<R: Read + Seek> NpzArchive<R> {
    pub fn new(reader: R) -> std::io::Result<Self> {
        Ok(NpzArchive { zip: zip::ZipArchive::new(reader).map_err(invalid_data)? })
    }

    /// The arrays' names (the entries ending in `.npy`, without it), in archive order.
    pub fn array_names(&self) -> impl Iterator<Item = &str> {
        self.zip.file_names().filter_map(|f| f.strip_suffix(".npy"))
    }

    /// The array `name`; `Ok(None)` when the archive has no such entry.
    pub fn by_name(&mut self, name: &str) -> std::io::Result<Option<npyz::NpyFile<zip::read::ZipFile<'_>>>> {
        let file = format!("{name}.npy");
        match self.zip.by_name(&file) {
            Ok(mut entry) => check_npy_header(&mut entry).map_err(|e| std::io::Error::new(e.kind(), format!("array {name:?}: {e}")))?,
            Err(zip::result::ZipError::FileNotFound) => return Ok(None),
            Err(zip::result::ZipError::Io(e)) => return Err(e),
            Err(e) => return Err(invalid_data(e)),
        }
        let entry = self.zip.by_name(&file).map_err(invalid_data)?;
        Ok(Some(npyz::NpyFile::new(entry)?))
    }
}

impl<R: Read + Seek> NpzArchive<R> {
    /// The pickle stream of an object array (`descr` `'|O'`, as `np.savez` writes a dict
    /// or a list), up to `max_bytes`; `Ok(None)` when absent or not an object array. The
    /// bytes are not unpickled here: a reader decodes only the types it knows.
    pub fn object_pickle(&mut self, name: &str, max_bytes: u64) -> std::io::Result<Option<Vec<u8>>> {
        let file = format!("{name}.npy");
        let mut entry = match self.zip.by_name(&file) {
            Ok(e) => e,
            Err(zip::result::ZipError::FileNotFound) => return Ok(None),
            Err(zip::result::ZipError::Io(e)) => return Err(e),
            Err(e) => return Err(invalid_data(e)),
        };
        let mut pre = [0u8; 10];
        entry.read_exact(&mut pre).map_err(|_| invalid_data(format!("array {name:?}: truncated .npy header")))?;
        if &pre[..6] != b"\x93NUMPY" {
            return Err(invalid_data(format!("array {name:?}: no NUMPY magic")));
        }
        let len = match pre[6] {
            1 => u16::from_le_bytes([pre[8], pre[9]]) as usize,
            2 | 3 => {
                let mut b = [0u8; 2];
                entry.read_exact(&mut b)?;
                u32::from_le_bytes([pre[8], pre[9], b[0], b[1]]) as usize
            }
            v => return Err(invalid_data(format!("array {name:?}: unknown .npy version {v}"))),
        };
        if len > MAX_HEADER_BYTES {
            return Err(invalid_data(format!("array {name:?}: .npy header of {len} bytes")));
        }
        let mut header = vec![0u8; len];
        entry.read_exact(&mut header)?;
        let header = String::from_utf8_lossy(&header);
        if !(header.contains("'descr': '|O'") || header.contains("'descr': 'O'")) {
            return Ok(None);
        }
        let mut body = Vec::new();
        entry.by_ref().take(max_bytes + 1).read_to_end(&mut body)?;
        if body.len() as u64 > max_bytes {
            return Err(invalid_data(format!("array {name:?}: object array over {max_bytes} bytes")));
        }
        Ok(Some(body))
    }
}

/// Reading side: arrays by name, with their shapes.
pub struct NpzIn<R: Read + Seek> {
    archive: NpzArchive<R>,
}

impl NpzIn<std::io::BufReader<std::fs::File>> {
    pub fn open(path: &Path) -> std::io::Result<Self> {
        Ok(NpzIn { archive: NpzArchive::open(path)? })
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

    #[test]
    fn deeply_nested_or_oversized_headers_are_refused_before_parsing() {
        let header = |text: &[u8]| {
            let mut v = b"\x93NUMPY\x01\x00".to_vec();
            v.extend((text.len() as u16).to_le_bytes());
            v.extend(text);
            v
        };
        let plain = header(b"{'descr': '<f8', 'fortran_order': False, 'shape': (3, 3), }\n");
        assert!(check_npy_header(&mut plain.as_slice()).is_ok());
        let nested = header(&[b'{'; 118]);
        let e = check_npy_header(&mut nested.as_slice()).unwrap_err().to_string();
        assert!(e.contains("nested deeper"), "{e}");
        let long = header(&vec![b' '; 5000]);
        assert!(check_npy_header(&mut long.as_slice()).unwrap_err().to_string().contains("5000 bytes"));
        assert!(check_npy_header(&mut &b"\x93NUMPX\x01\x00\x00\x00"[..]).is_err());
    }
}
