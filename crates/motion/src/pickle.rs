//! The subset of Python's pickle format that numpy object arrays of parameter dicts use
//! (GRAB's `body` / `lhand` / `rhand` entries): dicts, lists, tuples, strings, numbers
//! and numpy arrays (`numpy.core.multiarray._reconstruct` + `BUILD`, numpy scalars).
//! In: the pickle bytes of an `.npy` object array. Out: a [`Py`] tree. Nothing is
//! executed: any other global or callable becomes [`Py::Opaque`], and every length is
//! checked against the bytes left, so hostile input gives an error, never a panic.

use std::collections::HashMap;

/// A decoded value.
#[derive(Debug, Clone, PartialEq)]
pub enum Py {
    None,
    Bool(bool),
    Int(i64),
    Float(f64),
    Str(String),
    Bytes(Vec<u8>),
    List(Vec<Py>),
    Tuple(Vec<Py>),
    Dict(Vec<(Py, Py)>),
    /// A numeric numpy array as f64, row-major.
    Array {
        shape: Vec<usize>,
        data: Vec<f64>,
    },
    /// A numpy object array: its elements.
    ObjectArray {
        shape: Vec<usize>,
        items: Vec<Py>,
    },
    /// A numpy dtype: its type string (e.g. `f8`, `O8`, `U4`) and byte order.
    Dtype {
        kind: String,
        little_endian: bool,
    },
    /// A global (module, name) and what it was called with, if at all.
    Global(String, String),
    /// `_reconstruct(...)` before its `BUILD` state arrives.
    PendingArray,
    /// Anything else; kept so the stack stays balanced.
    Opaque,
}

impl Py {
    /// The value of key `k` of a dict.
    pub fn get(&self, k: &str) -> Option<&Py> {
        match self {
            Py::Dict(items) => items.iter().find(|(key, _)| matches!(key, Py::Str(s) if s == k)).map(|(_, v)| v),
            _ => None,
        }
    }

    /// A 0-d object array's element (how `np.savez` stores a dict), else the value itself.
    pub fn item(&self) -> &Py {
        match self {
            Py::ObjectArray { shape, items } if shape.is_empty() && items.len() == 1 => &items[0],
            v => v,
        }
    }
}

/// Why a pickle could not be decoded (the opcode or structure, and where).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct PickleError(pub String);

fn err(m: impl Into<String>) -> PickleError {
    PickleError(m.into())
}

struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], PickleError> {
        if n > self.b.len() - self.at {
            return Err(err(format!("pickle truncated at byte {} (wanted {n} more)", self.at)));
        }
        let s = &self.b[self.at..self.at + n];
        self.at += n;
        Ok(s)
    }
    fn u8(&mut self) -> Result<u8, PickleError> {
        Ok(self.take(1)?[0])
    }
    fn le(&mut self, n: usize) -> Result<u64, PickleError> {
        Ok(self.take(n)?.iter().rev().fold(0u64, |a, &x| (a << 8) | x as u64))
    }
    fn line(&mut self) -> Result<String, PickleError> {
        let rest = &self.b[self.at..];
        let n = rest.iter().position(|&c| c == b'\n').ok_or_else(|| err("pickle GLOBAL without a newline"))?;
        let s = String::from_utf8_lossy(&rest[..n]).to_string();
        self.at += n + 1;
        Ok(s)
    }
}

const MARK_LIMIT: usize = 1 << 16;

/// Decodes one pickle (up to its STOP).
pub fn unpickle(bytes: &[u8]) -> Result<Py, PickleError> {
    let mut r = Reader { b: bytes, at: 0 };
    let mut stack: Vec<Py> = Vec::new();
    let mut marks: Vec<usize> = Vec::new();
    let mut memo: HashMap<u64, Py> = HashMap::new();
    let pop = |stack: &mut Vec<Py>| stack.pop().ok_or_else(|| err("pickle stack underflow"));
    let since_mark = |stack: &mut Vec<Py>, marks: &mut Vec<usize>| -> Result<Vec<Py>, PickleError> {
        let m = marks.pop().ok_or_else(|| err("pickle MARK missing"))?;
        if m > stack.len() {
            return Err(err("pickle MARK past the stack"));
        }
        Ok(stack.split_off(m))
    };
    loop {
        let op = r.u8()?;
        match op {
            0x80 => {
                r.u8()?;
            }
            0x95 => {
                r.take(8)?;
            }
            b'.' => return pop(&mut stack),
            b'N' => stack.push(Py::None),
            0x88 => stack.push(Py::Bool(true)),
            0x89 => stack.push(Py::Bool(false)),
            b'K' => stack.push(Py::Int(r.u8()? as i64)),
            b'M' => stack.push(Py::Int(r.le(2)? as i64)),
            b'J' => stack.push(Py::Int(r.le(4)? as u32 as i32 as i64)),
            0x8a => {
                let n = r.u8()? as usize;
                let v = r.take(n)?;
                if n > 8 {
                    stack.push(Py::Opaque);
                } else {
                    let mut x = v.iter().rev().fold(0i64, |a, &b| (a << 8) | b as i64);
                    if n > 0 && n < 8 && v[n - 1] & 0x80 != 0 {
                        x -= 1i64 << (8 * n);
                    }
                    stack.push(Py::Int(x));
                }
            }
            b'G' => {
                let b = r.take(8)?;
                stack.push(Py::Float(f64::from_be_bytes(b.try_into().map_err(|_| err("BINFLOAT"))?)));
            }
            b'X' | 0x8c | 0x8d => {
                let n = match op {
                    b'X' => r.le(4)?,
                    0x8c => r.u8()? as u64,
                    _ => r.le(8)?,
                } as usize;
                stack.push(Py::Str(String::from_utf8_lossy(r.take(n)?).to_string()));
            }
            b'C' | b'B' | 0x8e | b'U' | b'T' => {
                let n = match op {
                    b'C' | b'U' => r.u8()? as u64,
                    b'B' | b'T' => r.le(4)?,
                    _ => r.le(8)?,
                } as usize;
                stack.push(Py::Bytes(r.take(n)?.to_vec()));
            }
            b'(' => {
                if marks.len() >= MARK_LIMIT {
                    return Err(err("pickle nested too deep"));
                }
                marks.push(stack.len());
            }
            b')' => stack.push(Py::Tuple(vec![])),
            0x85..=0x87 => {
                let n = (op - 0x84) as usize;
                if stack.len() < n {
                    return Err(err("pickle stack underflow"));
                }
                let t = stack.split_off(stack.len() - n);
                stack.push(Py::Tuple(t));
            }
            b't' => {
                let t = since_mark(&mut stack, &mut marks)?;
                stack.push(Py::Tuple(t));
            }
            b']' => stack.push(Py::List(vec![])),
            b'l' => {
                let t = since_mark(&mut stack, &mut marks)?;
                stack.push(Py::List(t));
            }
            b'a' => {
                let v = pop(&mut stack)?;
                match stack.last_mut() {
                    Some(Py::List(l)) => l.push(v),
                    _ => return Err(err("pickle APPEND to a non-list")),
                }
            }
            b'e' => {
                let items = since_mark(&mut stack, &mut marks)?;
                match stack.last_mut() {
                    Some(Py::List(l)) => l.extend(items),
                    _ => return Err(err("pickle APPENDS to a non-list")),
                }
            }
            b'}' => stack.push(Py::Dict(vec![])),
            b'd' => {
                let items = since_mark(&mut stack, &mut marks)?;
                stack.push(Py::Dict(pairs(items)?));
            }
            b's' => {
                let v = pop(&mut stack)?;
                let k = pop(&mut stack)?;
                match stack.last_mut() {
                    Some(Py::Dict(d)) => d.push((k, v)),
                    _ => return Err(err("pickle SETITEM on a non-dict")),
                }
            }
            b'u' => {
                let items = since_mark(&mut stack, &mut marks)?;
                let p = pairs(items)?;
                match stack.last_mut() {
                    Some(Py::Dict(d)) => d.extend(p),
                    _ => return Err(err("pickle SETITEMS on a non-dict")),
                }
            }
            b'q' | b'r' | 0x94 => {
                let k = match op {
                    b'q' => r.u8()? as u64,
                    b'r' => r.le(4)?,
                    _ => memo.len() as u64,
                };
                let top = stack.last().ok_or_else(|| err("pickle PUT on an empty stack"))?.clone();
                memo.insert(k, top);
            }
            b'h' | b'j' => {
                let k = if op == b'h' { r.u8()? as u64 } else { r.le(4)? };
                stack.push(memo.get(&k).cloned().ok_or_else(|| err(format!("pickle GET of unknown memo {k}")))?);
            }
            b'c' => {
                let module = r.line()?;
                let name = r.line()?;
                stack.push(Py::Global(module, name));
            }
            0x93 => {
                let name = pop(&mut stack)?;
                let module = pop(&mut stack)?;
                match (module, name) {
                    (Py::Str(m), Py::Str(n)) => stack.push(Py::Global(m, n)),
                    _ => stack.push(Py::Opaque),
                }
            }
            b'R' => {
                let args = pop(&mut stack)?;
                let f = pop(&mut stack)?;
                stack.push(reduce(f, args)?);
            }
            b'b' => {
                let state = pop(&mut stack)?;
                let obj = pop(&mut stack)?;
                stack.push(build(obj, state)?);
            }
            b'0' => {
                pop(&mut stack)?;
            }
            b'2' => {
                let top = stack.last().ok_or_else(|| err("pickle DUP on an empty stack"))?.clone();
                stack.push(top);
            }
            _ => return Err(err(format!("pickle opcode 0x{op:02x} at byte {} is not read here", r.at - 1))),
        }
    }
}

fn pairs(items: Vec<Py>) -> Result<Vec<(Py, Py)>, PickleError> {
    if !items.len().is_multiple_of(2) {
        return Err(err("pickle dict with an odd item count"));
    }
    let mut it = items.into_iter();
    let mut out = Vec::new();
    while let (Some(k), Some(v)) = (it.next(), it.next()) {
        out.push((k, v));
    }
    Ok(out)
}

fn is_numpy(module: &str) -> bool {
    matches!(module, "numpy.core.multiarray" | "numpy._core.multiarray" | "numpy")
}

fn reduce(f: Py, args: Py) -> Result<Py, PickleError> {
    let Py::Global(module, name) = f else { return Ok(Py::Opaque) };
    let args = match args {
        Py::Tuple(a) => a,
        _ => return Ok(Py::Opaque),
    };
    Ok(match (is_numpy(&module), name.as_str()) {
        (true, "_reconstruct") => Py::PendingArray,
        (true, "dtype") => match args.first() {
            Some(Py::Str(k)) => Py::Dtype { kind: k.clone(), little_endian: true },
            _ => Py::Opaque,
        },
        (true, "scalar") => match (args.first(), args.get(1)) {
            (Some(Py::Dtype { kind, little_endian }), Some(Py::Bytes(b))) => {
                let v = numeric(kind, *little_endian, b)?;
                match v.as_slice() {
                    [x] => Py::Float(*x),
                    _ => Py::Opaque,
                }
            }
            _ => Py::Opaque,
        },
        _ if module == "_codecs" && name == "encode" => match args.first() {
            Some(Py::Str(s)) => Py::Bytes(s.chars().map(|c| c as u32 as u8).collect()),
            _ => Py::Opaque,
        },
        _ => Py::Opaque,
    })
}

fn build(obj: Py, state: Py) -> Result<Py, PickleError> {
    match obj {
        Py::Dtype { kind, .. } => {
            // (version, byte order, ...): '<' little, '>' big, '|' not applicable.
            let little = match &state {
                Py::Tuple(s) => !matches!(s.get(1), Some(Py::Str(o)) if o == ">"),
                _ => true,
            };
            Ok(Py::Dtype { kind, little_endian: little })
        }
        Py::PendingArray => {
            let Py::Tuple(s) = state else { return Err(err("numpy array state is not a tuple")) };
            // (version, shape, dtype, is_fortran, data)
            let (Some(Py::Tuple(shape)), Some(dtype), Some(fortran), Some(data)) = (s.get(1), s.get(2), s.get(3), s.get(4)) else {
                return Err(err("numpy array state is not (version, shape, dtype, fortran, data)"));
            };
            let shape: Vec<usize> = shape
                .iter()
                .map(|d| match d {
                    Py::Int(n) if *n >= 0 => Ok(*n as usize),
                    _ => Err(err("numpy array shape is not non-negative integers")),
                })
                .collect::<Result<_, _>>()?;
            let count = shape.iter().try_fold(1usize, |a, &d| a.checked_mul(d)).ok_or_else(|| err("numpy array shape overflows"))?;
            if matches!(fortran, Py::Bool(true)) && shape.len() > 1 {
                return Err(err("Fortran-ordered numpy arrays are not read"));
            }
            match (dtype, data) {
                (Py::Dtype { kind, .. }, Py::List(items)) if kind.starts_with('O') => {
                    if items.len() != count {
                        return Err(err(format!("object array of shape {shape:?} holds {} items", items.len())));
                    }
                    Ok(Py::ObjectArray { shape, items: items.clone() })
                }
                (Py::Dtype { kind, little_endian }, Py::Bytes(b)) => {
                    if kind.starts_with('U') || kind.starts_with('S') {
                        let text = if kind.starts_with('U') {
                            b.chunks(4)
                                .filter_map(|c| c.try_into().ok().map(u32::from_le_bytes))
                                .filter_map(char::from_u32)
                                .collect::<String>()
                        } else {
                            String::from_utf8_lossy(b).to_string()
                        };
                        return Ok(Py::Str(text.trim_end_matches('\0').to_string()));
                    }
                    let data = numeric(kind, *little_endian, b)?;
                    if data.len() != count {
                        return Err(err(format!("numpy array of shape {shape:?} holds {} values", data.len())));
                    }
                    Ok(Py::Array { shape, data })
                }
                _ => Ok(Py::Opaque),
            }
        }
        _ => Ok(Py::Opaque),
    }
}

/// Numeric values of raw bytes of a dtype kind (`f8`, `f4`, `i8`, `i4`, `i2`, `i1`, `u*`,
/// `b1`).
fn numeric(kind: &str, little: bool, b: &[u8]) -> Result<Vec<f64>, PickleError> {
    let (c, size) = kind.split_at(1.min(kind.len()));
    let size: usize = size.parse().map_err(|_| err(format!("numpy dtype {kind:?} is not read")))?;
    if !matches!(size, 1 | 2 | 4 | 8) || !b.len().is_multiple_of(size) {
        return Err(err(format!("numpy dtype {kind:?} with {} bytes", b.len())));
    }
    let word = |w: &[u8]| -> u64 {
        if little {
            w.iter().rev().fold(0u64, |a, &x| (a << 8) | x as u64)
        } else {
            w.iter().fold(0u64, |a, &x| (a << 8) | x as u64)
        }
    };
    b.chunks(size)
        .map(|w| {
            let u = word(w);
            Ok(match (c, size) {
                ("f", 8) => f64::from_bits(u),
                ("f", 4) => f32::from_bits(u as u32) as f64,
                ("i", n) => {
                    let shift = 64 - 8 * n as u32;
                    ((u << shift) as i64 >> shift) as f64
                }
                ("u" | "b", _) => u as f64,
                _ => return Err(err(format!("numpy dtype {kind:?} is not read"))),
            })
        })
        .collect()
}
