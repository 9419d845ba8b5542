//! BVH parser: never panics, every error carries the 1-based line and column.
//! The MOTION block is parsed one frame per line, in parallel over lines.

use super::{Bvh, BvhJoint, Channel, MAX_DEPTH};
use rayon::prelude::*;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("line {line}, column {column}: {message}")]
pub struct BvhError {
    pub line: usize,
    pub column: usize,
    pub message: String,
}

struct Cursor<'a> {
    s: &'a [u8],
    pos: usize,
    line: usize,
    line_start: usize,
}

struct Token<'a> {
    text: &'a str,
    line: usize,
    column: usize,
}

impl<'a> Cursor<'a> {
    fn err_here(&self, message: impl Into<String>) -> BvhError {
        BvhError { line: self.line, column: self.pos - self.line_start + 1, message: message.into() }
    }

    fn skip_ws(&mut self) {
        while let Some(&b) = self.s.get(self.pos) {
            match b {
                b'\n' => {
                    self.pos += 1;
                    self.line += 1;
                    self.line_start = self.pos;
                }
                b' ' | b'\t' | b'\r' | 0x0c | 0x0b => self.pos += 1,
                _ => break,
            }
        }
    }

    /// Skips spaces and tabs but not newlines.
    fn skip_blank(&mut self) {
        while let Some(b' ' | b'\t' | b'\r') = self.s.get(self.pos) {
            self.pos += 1;
        }
    }

    fn token(&mut self) -> Result<Option<Token<'a>>, BvhError> {
        self.skip_ws();
        let start = self.pos;
        let (line, column) = (self.line, self.pos - self.line_start + 1);
        while let Some(&b) = self.s.get(self.pos) {
            if b.is_ascii_whitespace() {
                break;
            }
            self.pos += 1;
        }
        if start == self.pos {
            return Ok(None);
        }
        let text = std::str::from_utf8(&self.s[start..self.pos]).map_err(|_| BvhError {
            line,
            column,
            message: "text is not valid UTF-8".into(),
        })?;
        Ok(Some(Token { text, line, column }))
    }

    fn expect_token(&mut self, what: &str) -> Result<Token<'a>, BvhError> {
        match self.token()? {
            Some(t) => Ok(t),
            None => Err(self.err_here(format!("unexpected end of file, expected {what}"))),
        }
    }

    fn expect_keyword(&mut self, kw: &str) -> Result<Token<'a>, BvhError> {
        let t = self.expect_token(kw)?;
        if t.text.eq_ignore_ascii_case(kw) {
            Ok(t)
        } else {
            Err(tok_err(&t, format!("expected {kw}, found {:?}", t.text)))
        }
    }

    /// The rest of the current line, trimmed (joint names may contain spaces).
    fn rest_of_line(&mut self) -> Result<Token<'a>, BvhError> {
        self.skip_blank();
        let (line, column) = (self.line, self.pos - self.line_start + 1);
        let start = self.pos;
        while let Some(&b) = self.s.get(self.pos) {
            if b == b'\n' {
                break;
            }
            self.pos += 1;
        }
        let text = std::str::from_utf8(&self.s[start..self.pos])
            .map_err(|_| BvhError { line, column, message: "text is not valid UTF-8".into() })?
            .trim();
        Ok(Token { text, line, column })
    }

    fn number(&mut self, what: &str) -> Result<f64, BvhError> {
        let t = self.expect_token(what)?;
        parse_number(t.text.as_bytes()).ok_or_else(|| tok_err(&t, format!("{what}: {:?} is not a finite number", t.text)))
    }
}

fn tok_err(t: &Token, message: impl Into<String>) -> BvhError {
    BvhError { line: t.line, column: t.column, message: message.into() }
}

/// Decimal number; `None` for anything that is not a finite number.
/// Fast path (exact, correctly rounded): up to 15 significant digits and a power of ten
/// within ±22, which covers every value a BVH exporter writes; otherwise the standard parser.
pub(crate) fn parse_number(b: &[u8]) -> Option<f64> {
    let mut i = 0;
    let neg = match b.first() {
        Some(b'-') => {
            i = 1;
            true
        }
        Some(b'+') => {
            i = 1;
            false
        }
        _ => false,
    };
    let mut mant: u64 = 0;
    let mut digits = 0usize;
    let mut frac_digits = 0i32;
    let mut any = false;
    while let Some(&c) = b.get(i) {
        if c.is_ascii_digit() {
            if mant != 0 || c != b'0' {
                digits += 1;
            }
            mant = mant.wrapping_mul(10).wrapping_add((c - b'0') as u64);
            any = true;
            i += 1;
        } else {
            break;
        }
    }
    if b.get(i) == Some(&b'.') {
        i += 1;
        while let Some(&c) = b.get(i) {
            if c.is_ascii_digit() {
                if mant != 0 || c != b'0' {
                    digits += 1;
                }
                mant = mant.wrapping_mul(10).wrapping_add((c - b'0') as u64);
                frac_digits += 1;
                any = true;
                i += 1;
            } else {
                break;
            }
        }
    }
    if any && i == b.len() && digits <= 15 && frac_digits <= 22 {
        let v = mant as f64 / POW10[frac_digits as usize];
        return Some(if neg { -v } else { v });
    }
    // Exponents, long mantissas: the standard parser, which also rejects garbage.
    let s = std::str::from_utf8(b).ok()?;
    if s.bytes().any(|c| c.is_ascii_alphabetic() && c != b'e' && c != b'E') {
        return None; // "nan", "inf", "infinity" are not numbers here
    }
    let v: f64 = s.parse().ok()?;
    v.is_finite().then_some(v)
}

pub(super) fn parse(text: &[u8]) -> Result<Bvh, BvhError> {
    let text = text.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(text);
    let mut c = Cursor { s: text, pos: 0, line: 1, line_start: 0 };
    let first = c.token()?.ok_or_else(|| c.err_here("empty file: expected HIERARCHY"))?;
    if !first.text.eq_ignore_ascii_case("HIERARCHY") {
        return Err(tok_err(&first, format!("expected HIERARCHY, found {:?}", first.text)));
    }
    let root = c.expect_token("ROOT")?;
    if !root.text.eq_ignore_ascii_case("ROOT") {
        return Err(tok_err(&root, format!("missing ROOT: expected ROOT, found {:?}", root.text)));
    }
    let mut joints: Vec<BvhJoint> = Vec::new();
    let mut names = std::collections::HashSet::new();
    let mut num_channels = 0usize;
    // Open scopes: Some(joint index) for a joint, None for an End Site.
    let mut stack: Vec<Option<usize>> = Vec::new();
    open_joint(&mut c, &mut stack, &mut joints, &mut names)?;
    let mut have_offset = vec![false];
    while !stack.is_empty() {
        let t = c.expect_token("a joint entry or }")?;
        let top = *stack.last().expect("loop condition");
        let kw = t.text;
        if kw == "}" {
            if let Some(j) = top {
                if !have_offset[j] {
                    return Err(tok_err(&t, format!("joint {:?} has no OFFSET", joints[j].name)));
                }
            }
            stack.pop();
        } else if kw.eq_ignore_ascii_case("OFFSET") {
            let mut o = [0.0; 3];
            for v in &mut o {
                *v = c.number("OFFSET value")?;
            }
            match top {
                Some(j) => {
                    if have_offset[j] {
                        return Err(tok_err(&t, format!("joint {:?} has two OFFSETs", joints[j].name)));
                    }
                    have_offset[j] = true;
                    joints[j].offset = o;
                }
                None => {
                    let owner = stack.iter().rev().find_map(|s| *s).expect("End Site is inside a joint");
                    joints[owner].end_site = Some(o);
                }
            }
        } else if kw.eq_ignore_ascii_case("CHANNELS") {
            let Some(j) = top else {
                return Err(tok_err(&t, "End Site cannot have CHANNELS"));
            };
            if j + 1 != joints.len() {
                return Err(tok_err(&t, format!("CHANNELS of joint {:?} come after its child joints", joints[j].name)));
            }
            if !joints[j].channels.is_empty() {
                return Err(tok_err(&t, format!("joint {:?} has two CHANNELS lines", joints[j].name)));
            }
            let nt = c.expect_token("channel count")?;
            let n: usize = nt.text.parse().map_err(|_| tok_err(&nt, format!("channel count {:?} is not a whole number", nt.text)))?;
            if n > 6 {
                return Err(tok_err(&nt, format!("{n} channels: a joint has at most 6")));
            }
            let mut seen = [false; 6];
            for _ in 0..n {
                let ct = c.expect_token("channel name")?;
                let ch = Channel::from_name(ct.text).ok_or_else(|| tok_err(&ct, format!("unknown channel {:?}", ct.text)))?;
                let k = ch.axis() + if ch.is_rotation() { 3 } else { 0 };
                if seen[k] {
                    return Err(tok_err(&ct, format!("channel {} listed twice", ch.name())));
                }
                seen[k] = true;
                joints[j].channels.push(ch);
            }
            joints[j].first_channel = num_channels;
            num_channels += n;
        } else if kw.eq_ignore_ascii_case("JOINT") {
            if top.is_none() {
                return Err(tok_err(&t, "a JOINT cannot be inside an End Site"));
            }
            // Channels are numbered in file order; a child's CHANNELS after the parent's
            // closing would break that, and BVH puts CHANNELS before children anyway.
            open_joint(&mut c, &mut stack, &mut joints, &mut names)?;
            have_offset.push(false);
        } else if kw.eq_ignore_ascii_case("End") {
            let site = c.expect_token("Site")?;
            if !site.text.eq_ignore_ascii_case("Site") {
                return Err(tok_err(&site, format!("expected End Site, found End {:?}", site.text)));
            }
            let Some(j) = top else {
                return Err(tok_err(&t, "End Site inside an End Site"));
            };
            if joints[j].end_site.is_some() {
                return Err(tok_err(&t, format!("joint {:?} has two End Sites", joints[j].name)));
            }
            c.expect_keyword("{")?;
            if stack.len() >= MAX_DEPTH {
                return Err(tok_err(&t, format!("hierarchy deeper than {MAX_DEPTH} joints")));
            }
            joints[j].end_site = Some([0.0; 3]);
            stack.push(None);
        } else if kw.eq_ignore_ascii_case("ROOT") {
            return Err(tok_err(&t, "ROOT inside a joint (only one ROOT hierarchy is supported)"));
        } else if kw.eq_ignore_ascii_case("MOTION") {
            return Err(tok_err(&t, format!("MOTION before the hierarchy is closed ({} unclosed braces)", stack.len())));
        } else {
            return Err(tok_err(&t, format!("unexpected {kw:?} in the hierarchy")));
        }
    }
    // Channel numbering must follow joint order for frame layout.
    let mut k = 0;
    for j in &mut joints {
        j.first_channel = k;
        k += j.channels.len();
    }
    let m = c.expect_token("MOTION")?;
    if m.text.eq_ignore_ascii_case("ROOT") {
        return Err(tok_err(&m, "a second ROOT hierarchy is not supported"));
    }
    if !m.text.eq_ignore_ascii_case("MOTION") {
        return Err(tok_err(&m, format!("expected MOTION, found {:?}", m.text)));
    }
    if num_channels == 0 {
        return Err(tok_err(&m, "the hierarchy has no channels"));
    }
    c.expect_keyword("Frames:")?;
    let nt = c.expect_token("frame count")?;
    let n_frames: usize = nt.text.parse().map_err(|_| tok_err(&nt, format!("frame count {:?} is not a whole number", nt.text)))?;
    if n_frames == 0 {
        return Err(tok_err(&nt, "zero frames: the clip has no motion"));
    }
    let ft = c.expect_keyword("Frame")?;
    let t2 = c.expect_token("Time:")?;
    if !t2.text.eq_ignore_ascii_case("Time:") {
        return Err(tok_err(&t2, format!("expected \"Frame Time:\", found {:?}", t2.text)));
    }
    let frame_time = c.number("frame time")?;
    if frame_time <= 0.0 {
        return Err(tok_err(&ft, format!("frame time {frame_time} must be positive")));
    }
    // Frame lines: one per frame, blank lines skipped. The text is cut into chunks at line
    // boundaries; a first parallel pass counts lines, a second parses each chunk into its
    // own slice of the frame buffer.
    let after = &text[c.pos..];
    let first_nl = memchr_newline(after);
    if after[..first_nl.unwrap_or(after.len())].iter().any(|b| !b.is_ascii_whitespace()) {
        return Err(c.err_here("frame values must start on the line after \"Frame Time:\""));
    }
    let body = first_nl.map_or(&after[after.len()..], |nl| &after[nl + 1..]);
    let first_line = c.line + 1;
    let target = (body.len() / (rayon::current_num_threads() * 8).max(1)).max(1 << 16);
    let mut bounds = vec![0usize];
    while *bounds.last().expect("non-empty") < body.len() {
        let q = (bounds.last().expect("non-empty") + target).min(body.len());
        let q = if q == body.len() { q } else { memchr_newline(&body[q..]).map_or(body.len(), |e| q + e + 1) };
        bounds.push(q);
    }
    let counts: Vec<(usize, usize)> = bounds.par_windows(2).map(|w| count_lines(&body[w[0]..w[1]])).collect();
    let found: usize = counts.iter().map(|c| c.1).sum();
    let total_lines: usize = counts.iter().map(|c| c.0).sum();
    if found < n_frames {
        return Err(BvhError {
            line: (first_line + total_lines).saturating_sub(1).max(1),
            column: 1,
            message: format!("truncated MOTION: \"Frames: {n_frames}\" declared but only {found} frame lines found"),
        });
    }
    if found > n_frames {
        let mut seen = 0;
        for_each_line(body, |k, l| {
            if !is_blank(l) {
                seen += 1;
                if seen == n_frames + 1 {
                    return Some(k);
                }
            }
            None
        })
        .map_or(Ok(()), |k| {
            Err(BvhError { line: first_line + k, column: 1, message: format!("more frame lines than \"Frames: {n_frames}\" declares") })
        })?;
    }
    let mut frames = vec![0.0f64; n_frames * num_channels];
    let mut slices: Vec<(&[u8], usize, &mut [f64])> = Vec::with_capacity(counts.len());
    let mut remaining: &mut [f64] = &mut frames;
    let mut line0 = first_line;
    for (w, &(lines, nonblank)) in bounds.windows(2).zip(&counts) {
        let (mine, more) = std::mem::take(&mut remaining).split_at_mut(nonblank * num_channels);
        slices.push((&body[w[0]..w[1]], line0, mine));
        remaining = more;
        line0 += lines;
    }
    let first_err = slices
        .into_par_iter()
        .filter_map(|(chunk, line0, out)| {
            let mut rows = out.chunks_exact_mut(num_channels);
            let mut err = None;
            for_each_line(chunk, |k, l| {
                if is_blank(l) {
                    return None;
                }
                let row = rows.next().expect("counted in the first pass");
                match parse_frame_line(l, row, line0 + k) {
                    Ok(()) => None,
                    Err(e) => {
                        err = Some(e);
                        Some(())
                    }
                }
            });
            err
        })
        .min_by_key(|e| (e.line, e.column));
    if let Some(e) = first_err {
        return Err(e);
    }
    Ok(Bvh { joints, frame_time, frames, num_channels })
}

/// Reads a joint header (name, then "{") and opens its scope.
fn open_joint(
    c: &mut Cursor,
    stack: &mut Vec<Option<usize>>,
    joints: &mut Vec<BvhJoint>,
    names: &mut std::collections::HashSet<String>,
) -> Result<(), BvhError> {
    let name_tok = c.rest_of_line()?;
    let mut name = name_tok.text;
    let mut brace_inline = false;
    if let Some(n) = name.strip_suffix('{') {
        name = n.trim_end();
        brace_inline = true;
    }
    if name.is_empty() {
        return Err(tok_err(&name_tok, "joint has no name"));
    }
    // A brace or a control character inside a name would not survive writing the file
    // back (found by fuzzing: a name ending in "{" read back as an inline brace).
    if name.contains(['{', '}']) || name.chars().any(char::is_control) {
        return Err(tok_err(&name_tok, format!("joint name {name:?} contains a brace or a control character")));
    }
    if !names.insert(name.to_string()) {
        return Err(tok_err(&name_tok, format!("joint name {name:?} appears twice")));
    }
    if !brace_inline {
        c.expect_keyword("{")?;
    }
    if stack.len() >= MAX_DEPTH {
        return Err(tok_err(&name_tok, format!("hierarchy deeper than {MAX_DEPTH} joints")));
    }
    let parent = stack.iter().rev().find_map(|s| *s);
    joints.push(BvhJoint::new(name, parent, [0.0; 3], Vec::new()));
    stack.push(Some(joints.len() - 1));
    Ok(())
}

fn memchr_newline(s: &[u8]) -> Option<usize> {
    memchr::memchr(b'\n', s)
}

fn is_blank(l: &[u8]) -> bool {
    l.iter().all(|b| b.is_ascii_whitespace())
}

/// Calls `f(line index within chunk, line)` for each line (a final line without a newline
/// counts); stops at the first `Some`.
fn for_each_line<T>(chunk: &[u8], mut f: impl FnMut(usize, &[u8]) -> Option<T>) -> Option<T> {
    let mut start = 0;
    let mut k = 0;
    while start < chunk.len() {
        let end = memchr_newline(&chunk[start..]).map_or(chunk.len(), |e| start + e);
        if let Some(r) = f(k, &chunk[start..end]) {
            return Some(r);
        }
        start = end + 1;
        k += 1;
    }
    None
}

/// (lines, non-blank lines) of a chunk.
fn count_lines(chunk: &[u8]) -> (usize, usize) {
    let mut lines = 0;
    let mut nonblank = 0;
    for_each_line(chunk, |_, l| {
        lines += 1;
        nonblank += usize::from(!is_blank(l));
        None::<()>
    });
    (lines, nonblank)
}

const POW10_U64: [u64; 20] = [
    1,
    10,
    100,
    1_000,
    10_000,
    100_000,
    1_000_000,
    10_000_000,
    100_000_000,
    1_000_000_000,
    10_000_000_000,
    100_000_000_000,
    1_000_000_000_000,
    10_000_000_000_000,
    100_000_000_000_000,
    1_000_000_000_000_000,
    10_000_000_000_000_000,
    100_000_000_000_000_000,
    1_000_000_000_000_000_000,
    10_000_000_000_000_000_000,
];

const ASCII_ZEROS: u64 = 0x3030_3030_3030_3030;
const HIGH_NIBBLES: u64 = 0xF0F0_F0F0_F0F0_F0F0;
const SIXES: u64 = 0x0606_0606_0606_0606;

/// The run of ASCII digits at `l[i..]`: its value (wrapping past 19 digits) and length.
/// Eight bytes are classified and converted at once (SWAR) while eight remain in the line;
/// a frame value has at most a few integer and ~6 fraction digits, so one step covers each.
#[inline(always)]
fn read_digits(l: &[u8], mut i: usize) -> (u64, usize) {
    let start = i;
    let mut acc: u64 = 0;
    while let Some(bytes) = l.get(i..i + 8) {
        let w = u64::from_le_bytes(bytes.try_into().expect("slice of 8 bytes"));
        // A byte is a digit iff its high nibble is 3 before and after adding 6. A carry out
        // of a byte >= 0xFA only disturbs the bytes after it, which come after a non-digit.
        let not_digit = ((w & HIGH_NIBBLES) ^ ASCII_ZEROS) | ((w.wrapping_add(SIXES) & HIGH_NIBBLES) ^ ASCII_ZEROS);
        let run = if not_digit == 0 { 8 } else { (not_digit.trailing_zeros() / 8) as usize };
        if run > 0 {
            // Digits to the top bytes, leading zero digits below: the value is unchanged.
            let v = w.wrapping_sub(ASCII_ZEROS) << (8 * (8 - run));
            acc = acc.wrapping_mul(POW10_U64[run]).wrapping_add(eight_digits(v));
        }
        i += run;
        if run < 8 {
            return (acc, i - start);
        }
    }
    while let Some(&c) = l.get(i) {
        if !c.is_ascii_digit() {
            break;
        }
        acc = acc.wrapping_mul(10).wrapping_add((c - b'0') as u64);
        i += 1;
    }
    (acc, i - start)
}

/// Eight digit values (0-9), the first in the lowest byte, to their decimal number.
#[inline(always)]
fn eight_digits(v: u64) -> u64 {
    let v = v.wrapping_mul(10).wrapping_add(v >> 8);
    let lo = (v & 0x0000_00FF_0000_00FF).wrapping_mul(100 + (1_000_000 << 32));
    let hi = ((v >> 16) & 0x0000_00FF_0000_00FF).wrapping_mul(1 + (10_000 << 32));
    lo.wrapping_add(hi) >> 32
}

const POW10: [f64; 23] =
    [1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22];

/// Parses one frame line into `out`, scanning each value once: plain decimals (the form
/// every exporter writes) are converted on the fly, anything else goes to [`parse_number`].
fn parse_frame_line(l: &[u8], out: &mut [f64], line: usize) -> Result<(), BvhError> {
    let n = l.len();
    let mut i = 0;
    let mut k = 0;
    loop {
        while i < n && matches!(l[i], b' ' | b'\t' | b'\r' | 0x0b | 0x0c) {
            i += 1;
        }
        if i >= n {
            break;
        }
        let s = i;
        if k == out.len() {
            let found = k + count_tokens(&l[s..]);
            return Err(BvhError {
                line,
                column: s + 1,
                message: format!("frame has {found} values, the hierarchy declares {} channels", out.len()),
            });
        }
        let neg = l[i] == b'-';
        if neg || l[i] == b'+' {
            i += 1;
        }
        let (int_part, int_digits) = read_digits(l, i);
        i += int_digits;
        let mut mant = int_part;
        let mut digits = int_digits;
        let mut frac = 0usize;
        if i < n && l[i] == b'.' {
            i += 1;
            let (frac_part, frac_digits) = read_digits(l, i);
            i += frac_digits;
            frac = frac_digits;
            digits += frac_digits;
            // Past 19 digits the fast path is not taken, so the wrapped value is unused.
            mant = mant.wrapping_mul(POW10_U64[frac.min(19)]).wrapping_add(frac_part);
        }
        let at_end = i >= n || l[i].is_ascii_whitespace();
        // 15 digits (leading zeros included) keep the mantissa exact in an f64.
        out[k] = if at_end && digits > 0 && digits <= 15 && frac <= 22 {
            let v = mant as f64 / POW10[frac];
            if neg {
                -v
            } else {
                v
            }
        } else {
            while i < n && !l[i].is_ascii_whitespace() {
                i += 1;
            }
            parse_number(&l[s..i]).ok_or_else(|| BvhError {
                line,
                column: s + 1,
                message: format!("{:?} is not a finite number", String::from_utf8_lossy(&l[s..i])),
            })?
        };
        k += 1;
    }
    if k != out.len() {
        return Err(BvhError {
            line,
            column: l.len() + 1,
            message: format!("frame has {k} values, the hierarchy declares {} channels", out.len()),
        });
    }
    Ok(())
}

fn count_tokens(l: &[u8]) -> usize {
    l.split(|b| b.is_ascii_whitespace()).filter(|t| !t.is_empty()).count()
}

#[cfg(test)]
mod tests {
    use super::{parse_frame_line, read_digits};

    #[test]
    fn digit_runs_of_every_length_and_terminator() {
        for len in 0..25usize {
            for term in [b" ".as_slice(), b".5", b"\n", b"e3", b"\xff", b""] {
                let digits: Vec<u8> = (0..len).map(|k| b"9081726354"[k % 10]).collect();
                let mut text = digits.clone();
                text.extend_from_slice(term);
                text.extend_from_slice(b"12345678");
                let (v, n) = read_digits(&text, 0);
                let expect_n = len + if term.is_empty() { 8 } else { 0 };
                assert_eq!(n, expect_n, "len {len} term {term:?}");
                if expect_n <= 19 {
                    let s = std::str::from_utf8(&text[..n]).unwrap();
                    assert_eq!(v, if n == 0 { 0 } else { s.parse::<u64>().unwrap() }, "{s}");
                }
            }
        }
    }

    #[test]
    fn frame_values_read_exactly_as_the_standard_parser() {
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        for _ in 0..2000 {
            let mut words = Vec::new();
            for _ in 0..7 {
                let r = next();
                let int = (r % 100_000) >> (r % 17);
                let frac_len = (r >> 20) % 12;
                let frac: String = (0..frac_len).map(|k| char::from(b'0' + ((r >> (24 + 3 * k)) % 10) as u8)).collect();
                let sign = if r & (1 << 60) != 0 { "-" } else { "" };
                words.push(if frac_len == 0 { format!("{sign}{int}") } else { format!("{sign}{int}.{frac}") });
            }
            words.push("1.5e2".into());
            let line = words.join(if next() % 2 == 0 { " " } else { "\t " });
            let mut out = vec![0.0; words.len()];
            parse_frame_line(line.as_bytes(), &mut out, 1).unwrap();
            for (w, v) in words.iter().zip(&out) {
                assert_eq!(v.to_bits(), w.parse::<f64>().unwrap().to_bits(), "{w} in {line:?}");
            }
        }
    }
}
