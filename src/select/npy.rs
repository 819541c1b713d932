//! The `.npy` format: header parsing for the loader, and a small writer.
//!
//! A `.npy` file is the magic `\x93NUMPY`, a version (1, 2 or 3), a header
//! length (u16 in version 1, u32 after), a Python dict literal
//! `{'descr': '<f4', 'fortran_order': False, 'shape': (3, 4), }` padded with
//! spaces to a multiple of 64 bytes and ended by `\n`, then the raw data.
//! The writer exists so tests, benchmarks and tools need no numpy.

use std::io::Write;

/// The six magic bytes every `.npy` file starts with.
pub const MAGIC: &[u8; 6] = b"\x93NUMPY";

/// What a `.npy` header says about the array that follows it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Header {
    /// numpy's dtype string, such as `<f4`.
    pub descr: String,
    /// Column-major (Fortran) layout; we only read C order.
    pub fortran_order: bool,
    /// The array's shape; empty for a scalar.
    pub shape: Vec<usize>,
    /// Byte offset of the data from the start of the file.
    pub data_offset: usize,
}

/// Parse the header at the start of `bytes`; the error is a reason for a message.
pub fn parse_header(bytes: &[u8]) -> Result<Header, String> {
    if bytes.len() < 10 || &bytes[..6] != MAGIC {
        return Err("it does not start with the .npy magic \\x93NUMPY".to_string());
    }
    let major = bytes[6];
    let (len, start) = match major {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10usize),
        2 | 3 => {
            if bytes.len() < 12 {
                return Err("the header is cut short".to_string());
            }
            let len = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
            (len as usize, 12)
        }
        v => return Err(format!("format version {v} is not 1, 2 or 3")),
    };
    let end = start
        .checked_add(len)
        .filter(|&end| end <= bytes.len())
        .ok_or_else(|| format!("the header declares {len} bytes but the file is shorter"))?;
    let text = std::str::from_utf8(&bytes[start..end])
        .map_err(|_| "the header is not text".to_string())?;
    let dict = Parser::new(text).dict()?;
    let mut descr = None;
    let mut fortran_order = None;
    let mut shape = None;
    for (key, value) in dict {
        match (key.as_str(), value) {
            ("descr", Value::Str(s)) => descr = Some(s),
            ("descr", _) => {
                return Err("structured (record) dtypes are not supported".to_string());
            }
            ("fortran_order", Value::Bool(b)) => fortran_order = Some(b),
            ("shape", Value::Tuple(dims)) => shape = Some(dims),
            (key @ ("fortran_order" | "shape"), _) => {
                return Err(format!("the header's `{key}` has the wrong type"));
            }
            _ => {}
        }
    }
    Ok(Header {
        descr: descr.ok_or("the header has no `descr`")?,
        fortran_order: fortran_order.ok_or("the header has no `fortran_order`")?,
        shape: shape.ok_or("the header has no `shape`")?,
        data_offset: end,
    })
}

/// A value in the header dict.
enum Value {
    Str(String),
    Bool(bool),
    Tuple(Vec<usize>),
    /// Anything else (a list for a record dtype); only `descr` may be one.
    Other,
}

/// A recursive-descent parser for the Python literal subset numpy writes.
struct Parser<'a> {
    text: &'a str,
    pos: usize,
}

impl<'a> Parser<'a> {
    fn new(text: &'a str) -> Self {
        Parser { text, pos: 0 }
    }

    fn rest(&self) -> &'a str {
        &self.text[self.pos..]
    }

    fn skip_ws(&mut self) {
        let trimmed = self.rest().trim_start();
        self.pos = self.text.len() - trimmed.len();
    }

    fn eat(&mut self, c: char) -> bool {
        self.skip_ws();
        if self.rest().starts_with(c) {
            self.pos += c.len_utf8();
            true
        } else {
            false
        }
    }

    fn expect(&mut self, c: char) -> Result<(), String> {
        if self.eat(c) {
            Ok(())
        } else {
            Err(format!(
                "the header dict is malformed (expected `{c}` at byte {})",
                self.pos
            ))
        }
    }

    fn dict(&mut self) -> Result<Vec<(String, Value)>, String> {
        self.expect('{')?;
        let mut entries = Vec::new();
        loop {
            if self.eat('}') {
                return Ok(entries);
            }
            let key = self.string()?;
            self.expect(':')?;
            let value = self.value()?;
            entries.push((key, value));
            if !self.eat(',') {
                self.expect('}')?;
                return Ok(entries);
            }
        }
    }

    fn string(&mut self) -> Result<String, String> {
        self.skip_ws();
        let quote = match self.rest().chars().next() {
            Some(q @ ('\'' | '"')) => q,
            _ => {
                return Err(format!(
                    "the header dict is malformed (expected a string at byte {})",
                    self.pos
                ));
            }
        };
        let body = &self.rest()[1..];
        let close = body
            .find(quote)
            .ok_or_else(|| "the header has an unterminated string".to_string())?;
        let s = body[..close].to_string();
        self.pos += 1 + close + 1;
        Ok(s)
    }

    fn value(&mut self) -> Result<Value, String> {
        self.skip_ws();
        let rest = self.rest();
        if rest.starts_with('\'') || rest.starts_with('"') {
            return self.string().map(Value::Str);
        }
        if let Some(r) = rest.strip_prefix("True") {
            self.pos = self.text.len() - r.len();
            return Ok(Value::Bool(true));
        }
        if let Some(r) = rest.strip_prefix("False") {
            self.pos = self.text.len() - r.len();
            return Ok(Value::Bool(false));
        }
        if self.eat('(') {
            let mut dims = Vec::new();
            loop {
                if self.eat(')') {
                    return Ok(Value::Tuple(dims));
                }
                dims.push(self.integer()?);
                if !self.eat(',') {
                    self.expect(')')?;
                    return Ok(Value::Tuple(dims));
                }
            }
        }
        if rest.starts_with('[') {
            self.skip_balanced()?;
            return Ok(Value::Other);
        }
        Err(format!(
            "the header dict holds a value it cannot read at byte {}",
            self.pos
        ))
    }

    fn integer(&mut self) -> Result<usize, String> {
        self.skip_ws();
        let digits = self.rest().bytes().take_while(u8::is_ascii_digit).count();
        if digits == 0 {
            return Err(format!(
                "the shape holds something that is not a size at byte {}",
                self.pos
            ));
        }
        let text = &self.rest()[..digits];
        let n = text
            .parse::<usize>()
            .map_err(|_| format!("the shape holds the size {text}, which is too large"))?;
        self.pos += digits;
        // Python 2 wrote longs as `3L`.
        if self.rest().starts_with('L') {
            self.pos += 1;
        }
        Ok(n)
    }

    fn skip_balanced(&mut self) -> Result<(), String> {
        let mut depth = 0usize;
        for (i, c) in self.rest().char_indices() {
            match c {
                '[' | '(' => depth += 1,
                ']' | ')' => {
                    depth = depth.saturating_sub(1);
                    if depth == 0 {
                        self.pos += i + 1;
                        return Ok(());
                    }
                }
                _ => {}
            }
        }
        Err("the header has an unbalanced bracket".to_string())
    }
}

/// Build a version-1 header (padded to 64 bytes) for a C-order array.
pub fn header_bytes(descr: &str, shape: &[usize]) -> Vec<u8> {
    let dims = match shape {
        [n] => format!("({n},)"),
        _ => {
            let parts: Vec<String> = shape.iter().map(usize::to_string).collect();
            format!("({})", parts.join(", "))
        }
    };
    let mut dict = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {dims}, }}");
    let unpadded = MAGIC.len() + 2 + 2 + dict.len() + 1;
    let padding = (64 - unpadded % 64) % 64;
    dict.extend(std::iter::repeat_n(' ', padding));
    dict.push('\n');
    let mut out = Vec::with_capacity(unpadded + padding);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&[1, 0]);
    // The dict of a C-order header is far below u16::MAX for any realistic rank.
    out.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    out.extend_from_slice(dict.as_bytes());
    out
}

/// An element type the writer can store, with its numpy dtype string.
pub trait Element: Copy {
    /// numpy's little-endian dtype string, such as `<f4`.
    const DESCR: &'static str;
    /// Append the little-endian bytes of `self`.
    fn put(self, out: &mut Vec<u8>);
}

macro_rules! element {
    ($t:ty, $descr:literal) => {
        impl Element for $t {
            const DESCR: &'static str = $descr;
            fn put(self, out: &mut Vec<u8>) {
                out.extend_from_slice(&self.to_le_bytes());
            }
        }
    };
}
element!(f32, "<f4");
element!(f64, "<f8");
element!(half::f16, "<f2");
element!(i32, "<i4");
element!(i64, "<i8");
element!(u8, "|u1");

/// Write `data` with `shape` as a `.npy` file to `writer`.
///
/// The caller keeps `data.len()` equal to the product of `shape`; a mismatch
/// is reported as `InvalidInput` rather than writing a corrupt file.
pub fn write<T: Element, W: Write>(
    mut writer: W,
    shape: &[usize],
    data: &[T],
) -> std::io::Result<()> {
    let count = shape.iter().try_fold(1usize, |acc, &d| acc.checked_mul(d));
    if count != Some(data.len()) {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!("{} elements do not fill shape {shape:?}", data.len()),
        ));
    }
    writer.write_all(&header_bytes(T::DESCR, shape))?;
    let mut buf = Vec::with_capacity(64 * 1024);
    for chunk in data.chunks(8192) {
        buf.clear();
        for &x in chunk {
            x.put(&mut buf);
        }
        writer.write_all(&buf)?;
    }
    writer.flush()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A version-1 file prefix holding exactly `dict` as its header.
    fn raw(dict: &str) -> Vec<u8> {
        let mut bytes = MAGIC.to_vec();
        bytes.extend_from_slice(&[1, 0]);
        bytes.extend_from_slice(&(dict.len() as u16).to_le_bytes());
        bytes.extend_from_slice(dict.as_bytes());
        bytes
    }

    #[test]
    fn parses_what_numpy_writes() {
        // What numpy 1.x writes: 118 header bytes, data at 128.
        let dict = "{'descr': '<f4', 'fortran_order': False, 'shape': (100, 4096), }";
        let text = raw(&format!("{dict:<117}\n"));
        let h = parse_header(&text).unwrap();
        assert_eq!(h.descr, "<f4");
        assert!(!h.fortran_order);
        assert_eq!(h.shape, vec![100, 4096]);
        assert_eq!(h.data_offset, 128);
    }

    #[test]
    fn writer_header_round_trips_and_is_aligned() {
        for shape in [vec![], vec![7], vec![3, 4], vec![2, 3, 5]] {
            let bytes = header_bytes("<i8", &shape);
            assert_eq!(bytes.len() % 64, 0);
            let h = parse_header(&bytes).unwrap();
            assert_eq!(h.shape, shape);
            assert_eq!(h.descr, "<i8");
            assert_eq!(h.data_offset, bytes.len());
        }
    }

    #[test]
    fn versions_two_and_three_and_python2_longs() {
        let dict = "{\"descr\": \"<f2\", \"fortran_order\": True, \"shape\": (2L, 3L)}\n";
        let mut bytes = MAGIC.to_vec();
        bytes.extend_from_slice(&[3, 0]);
        bytes.extend_from_slice(&(dict.len() as u32).to_le_bytes());
        bytes.extend_from_slice(dict.as_bytes());
        let h = parse_header(&bytes).unwrap();
        assert_eq!(h.shape, vec![2, 3]);
        assert!(h.fortran_order);
        assert_eq!(h.data_offset, 12 + dict.len());
    }

    #[test]
    fn rejects_bad_headers_with_reasons() {
        assert!(
            parse_header(b"PK\x03\x04 not npy")
                .unwrap_err()
                .contains("magic")
        );
        let mut v4 = MAGIC.to_vec();
        v4.extend_from_slice(&[4, 0, 0, 0]);
        assert!(parse_header(&v4).unwrap_err().contains("version 4"));
        let mut long = MAGIC.to_vec();
        long.extend_from_slice(&[1, 0, 0xff, 0xff, b'{']);
        assert!(parse_header(&long).unwrap_err().contains("shorter"));
        let dict = |d: &str| parse_header(&raw(d)).unwrap_err();
        assert!(dict("{'descr': '<f4', 'fortran_order': False, 'shape': (x,), }").contains("size"));
        assert!(
            dict("{'descr': '<f4', 'fortran_order': False, 'shape': (99999999999999999999999,), }")
                .contains("too large")
        );
        assert!(
            dict("{'descr': [('a', '<f4')], 'fortran_order': False, 'shape': (2,), }")
                .contains("structured")
        );
        assert!(dict("{'descr': '<f4', 'shape': (2,), }").contains("fortran_order"));
        assert!(
            dict("{'descr': '<f4', 'fortran_order': 0, 'shape': (2,)}").contains("cannot read")
        );
        assert!(dict("{'descr': '<f4' 'shape'}").contains("malformed"));
        assert!(dict("{'descr: '<f4'}").contains("malformed"));
    }

    #[test]
    fn writes_data_after_the_header() {
        let mut out = Vec::new();
        write(&mut out, &[2, 2], &[1.0f32, 2.0, 3.0, 4.0]).unwrap();
        let h = parse_header(&out).unwrap();
        assert_eq!(out.len(), h.data_offset + 16);
        assert_eq!(
            &out[h.data_offset..h.data_offset + 4],
            &1.0f32.to_le_bytes()
        );
        assert!(write(&mut Vec::new(), &[3], &[1.0f32]).is_err());
    }
}
