//! NumPy arrays on the wire, the two ways policy servers send them.
//!
//! - **msgpack-numpy** (openpi): an array is a msgpack map whose keys are msgpack *bin*
//!   strings (`b"__ndarray__"`, `b"data"`, `b"dtype"`, `b"shape"`), with the raw bytes in
//!   `data`, NumPy's dtype string (`"|u1"`, `"<f4"`, `"<f8"`) in `dtype` and the shape as an
//!   array of integers. A NumPy scalar is `{b"__npgeneric__": true, b"data": value,
//!   b"dtype": …}`.
//! - **json_numpy** (OpenVLA's REST server): `{"__numpy__": base64 of the raw bytes,
//!   "dtype": …, "shape": […]}`.
//!
//! Decoding is for untrusted replies: the element count must match the bytes, only
//! little-endian or byte-sized numeric dtypes are read, and every value must be finite.

use base64::Engine;
use rmpv::Value;

/// Largest element count of an array read from a server (a 7 × 4096 latent is 28 672).
pub const MAX_ARRAY_ELEMENTS: usize = 1 << 24;

/// An array read from a server, widened to `f64`, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Array {
    /// Its shape (empty for a scalar).
    pub shape: Vec<usize>,
    /// Its elements.
    pub data: Vec<f64>,
}

impl Array {
    /// The rows of a 2-D array, or the one row of a 1-D one.
    pub fn rows(&self) -> Result<Vec<&[f64]>, String> {
        match self.shape.as_slice() {
            [n] => Ok(vec![&self.data[..*n]]),
            [_, 0] => Err("the array has rows of length 0".into()),
            [_, n] => Ok(self.data.chunks(*n).collect()),
            other => Err(format!("expected a 1-D or 2-D array, got shape {other:?}")),
        }
    }
}

/// The msgpack-numpy encoding of a `u8` image of `height × width × 3`.
pub fn msgpack_image(rgb: &[u8], width: u32, height: u32) -> Value {
    msgpack_array("|u1", rgb.to_vec(), &[height as usize, width as usize, 3])
}

/// The msgpack-numpy encoding of a float32 vector.
pub fn msgpack_f32(values: &[f64]) -> Value {
    let bytes = values
        .iter()
        .flat_map(|v| (*v as f32).to_le_bytes())
        .collect();
    msgpack_array("<f4", bytes, &[values.len()])
}

fn msgpack_array(dtype: &str, data: Vec<u8>, shape: &[usize]) -> Value {
    Value::Map(vec![
        (Value::Binary(b"__ndarray__".to_vec()), Value::Boolean(true)),
        (Value::Binary(b"data".to_vec()), Value::Binary(data)),
        (Value::Binary(b"dtype".to_vec()), Value::from(dtype)),
        (
            Value::Binary(b"shape".to_vec()),
            Value::Array(shape.iter().map(|n| Value::from(*n as u64)).collect()),
        ),
    ])
}

/// The value under `key` in a msgpack map whose keys may be str or bin.
pub fn map_get<'a>(value: &'a Value, key: &str) -> Option<&'a Value> {
    let Value::Map(entries) = value else {
        return None;
    };
    entries.iter().find_map(|(k, v)| {
        let matches = match k {
            Value::String(s) => s.as_str() == Some(key),
            Value::Binary(b) => b.as_slice() == key.as_bytes(),
            _ => false,
        };
        matches.then_some(v)
    })
}

/// A msgpack-numpy array (or a plain msgpack list of numbers, or list of lists) as an
/// [`Array`].
pub fn msgpack_to_array(value: &Value) -> Result<Array, String> {
    if map_get(value, "__ndarray__").is_some() {
        let field = |k: &str| map_get(value, k).ok_or_else(|| format!("the array has no `{k}`"));
        let data = match field("data")? {
            Value::Binary(b) => b.as_slice(),
            _ => return Err("the array's `data` is not bytes".into()),
        };
        let dtype = match field("dtype")? {
            Value::String(s) => s.as_str().ok_or("the array's `dtype` is not UTF-8")?,
            Value::Binary(b) => std::str::from_utf8(b).map_err(|_| "the dtype is not UTF-8")?,
            _ => return Err("the array's `dtype` is not a string".into()),
        };
        let shape = match field("shape")? {
            Value::Array(dims) => shape_of(dims.iter().map(Value::as_u64))?,
            _ => return Err("the array's `shape` is not a list".into()),
        };
        return decode_raw(data, dtype, shape);
    }
    if let Some(v) = map_get(value, "__npgeneric__").and(map_get(value, "data")) {
        let x = v.as_f64().ok_or("the NumPy scalar is not a number")?;
        return finite(Array {
            shape: vec![],
            data: vec![x],
        });
    }
    nested_numbers(
        value,
        |v| match v {
            Value::Array(items) => Some(items.iter().collect()),
            _ => None,
        },
        |v| v.as_f64(),
    )
}

/// A json_numpy array: `{"__numpy__": base64, "dtype": …, "shape": […]}`.
pub fn json_numpy(rgb: &[u8], width: u32, height: u32) -> serde_json::Value {
    serde_json::json!({
        "__numpy__": base64::engine::general_purpose::STANDARD.encode(rgb),
        "dtype": "|u1",
        "shape": [height, width, 3],
    })
}

/// A json_numpy array (or a plain JSON list of numbers) as an [`Array`].
pub fn json_to_array(value: &serde_json::Value) -> Result<Array, String> {
    if let Some(encoded) = value.get("__numpy__") {
        let text = encoded
            .as_str()
            .ok_or("the array's `__numpy__` is not a base64 string")?;
        let data = base64::engine::general_purpose::STANDARD
            .decode(text)
            .map_err(|e| format!("the array's `__numpy__` is not base64: {e}"))?;
        let dtype = value
            .get("dtype")
            .and_then(|d| d.as_str())
            .ok_or("the array has no `dtype` string")?;
        let shape = match value.get("shape") {
            Some(serde_json::Value::Array(dims)) => {
                shape_of(dims.iter().map(serde_json::Value::as_u64))?
            }
            _ => return Err("the array has no `shape` list".into()),
        };
        return decode_raw(&data, dtype, shape);
    }
    nested_numbers(
        value,
        |v| v.as_array().map(|a| a.iter().collect()),
        |v| v.as_f64(),
    )
}

/// A shape from its dimensions (`None` where one is not a non-negative integer).
fn shape_of(dims: impl Iterator<Item = Option<u64>>) -> Result<Vec<usize>, String> {
    dims.map(|d| {
        d.and_then(|n| usize::try_from(n).ok())
            .ok_or_else(|| "a dimension of the array's shape is not a count".to_string())
    })
    .collect()
}

/// Numbers in nested lists, all rows of one length.
fn nested_numbers<V>(
    value: &V,
    items: impl Fn(&V) -> Option<Vec<&V>>,
    number: impl Fn(&V) -> Option<f64>,
) -> Result<Array, String> {
    let not_array = "expected an array: a NumPy array or a list of numbers";
    let outer = items(value).ok_or(not_array)?;
    if outer.len() > MAX_ARRAY_ELEMENTS {
        return Err(format!(
            "the array has more than {MAX_ARRAY_ELEMENTS} elements"
        ));
    }
    if outer.iter().all(|v| number(v).is_some()) {
        let data: Vec<f64> = outer.iter().filter_map(|v| number(v)).collect();
        return finite(Array {
            shape: vec![data.len()],
            data,
        });
    }
    let mut data = Vec::new();
    let mut width = None;
    for row in &outer {
        let row = items(row).ok_or(not_array)?;
        if *width.get_or_insert(row.len()) != row.len() {
            return Err("the array's rows differ in length".into());
        }
        for v in row {
            data.push(number(v).ok_or("the array holds something that is not a number")?);
        }
        if data.len() > MAX_ARRAY_ELEMENTS {
            return Err(format!(
                "the array has more than {MAX_ARRAY_ELEMENTS} elements"
            ));
        }
    }
    finite(Array {
        shape: vec![outer.len(), width.unwrap_or(0)],
        data,
    })
}

/// Raw bytes of a NumPy dtype and shape, widened to f64.
fn decode_raw(data: &[u8], dtype: &str, shape: Vec<usize>) -> Result<Array, String> {
    let count = shape
        .iter()
        .try_fold(1usize, |n, d| n.checked_mul(*d))
        .filter(|n| *n <= MAX_ARRAY_ELEMENTS)
        .ok_or_else(|| format!("the array's shape {shape:?} is too large"))?;
    let size = match dtype {
        "|u1" | "|i1" | "|b1" => 1,
        "<f4" | "<i4" | "<u4" => 4,
        "<f8" | "<i8" | "<u8" => 8,
        "<f2" | "<i2" | "<u2" => 2,
        other => {
            return Err(format!(
                "dtype `{other}` is not read: send little-endian numbers (float32 or float64)"
            ));
        }
    };
    if data.len() != count * size {
        return Err(format!(
            "the array's shape {shape:?} of `{dtype}` needs {} bytes, it has {}",
            count * size,
            data.len()
        ));
    }
    let values = data.chunks_exact(size).map(|c| match (dtype, c) {
        ("|u1" | "|b1", [b]) => f64::from(*b),
        ("|i1", [b]) => f64::from(*b as i8),
        ("<f2", [a, b]) => f64::from(half::f16::from_le_bytes([*a, *b])),
        ("<i2", [a, b]) => f64::from(i16::from_le_bytes([*a, *b])),
        ("<u2", [a, b]) => f64::from(u16::from_le_bytes([*a, *b])),
        ("<f4", _) => f64::from(f32::from_le_bytes([c[0], c[1], c[2], c[3]])),
        ("<i4", _) => f64::from(i32::from_le_bytes([c[0], c[1], c[2], c[3]])),
        ("<u4", _) => f64::from(u32::from_le_bytes([c[0], c[1], c[2], c[3]])),
        ("<f8", _) => f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]),
        ("<i8", _) => i64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]) as f64,
        _ => u64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]) as f64,
    });
    finite(Array {
        shape,
        data: values.collect(),
    })
}

fn finite(array: Array) -> Result<Array, String> {
    match array.data.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(format!("element {i} of the array is not finite")),
        None => Ok(array),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn msgpack_arrays_round_trip_with_bin_keys() {
        let v = msgpack_f32(&[0.5, -1.0, 2.0]);
        let Value::Map(entries) = &v else { panic!() };
        assert!(entries.iter().all(|(k, _)| matches!(k, Value::Binary(_))));
        let a = msgpack_to_array(&v).unwrap();
        assert_eq!(a.shape, vec![3]);
        assert_eq!(a.data, vec![0.5, -1.0, 2.0]);
    }

    #[test]
    fn bad_arrays_are_refused() {
        let short = msgpack_array("<f4", vec![0; 7], &[2]);
        assert!(
            msgpack_to_array(&short)
                .unwrap_err()
                .contains("needs 8 bytes")
        );
        let big_endian = msgpack_array(">f4", vec![0; 8], &[2]);
        assert!(msgpack_to_array(&big_endian).unwrap_err().contains("dtype"));
        let huge = msgpack_array("<f4", vec![], &[1 << 40, 1 << 40]);
        assert!(msgpack_to_array(&huge).unwrap_err().contains("too large"));
        let nan = msgpack_array("<f8", f64::NAN.to_le_bytes().to_vec(), &[1]);
        assert!(msgpack_to_array(&nan).unwrap_err().contains("finite"));
    }

    #[test]
    fn plain_lists_and_json_numpy_read() {
        let rows = Value::Array(vec![
            Value::Array(vec![Value::from(1.0), Value::from(2)]),
            Value::Array(vec![Value::from(3.0), Value::from(4.0)]),
        ]);
        let a = msgpack_to_array(&rows).unwrap();
        assert_eq!(a.shape, vec![2, 2]);
        assert_eq!(a.rows().unwrap()[1], &[3.0, 4.0]);
        let bytes: Vec<u8> = [0.25f64, 1.0]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let j = serde_json::json!({
            "__numpy__": base64::engine::general_purpose::STANDARD.encode(bytes),
            "dtype": "<f8",
            "shape": [2],
        });
        assert_eq!(json_to_array(&j).unwrap().data, vec![0.25, 1.0]);
        assert_eq!(
            json_to_array(&serde_json::json!([1, 2.5])).unwrap().data,
            vec![1.0, 2.5]
        );
        let image = json_numpy(&[1, 2, 3], 1, 1);
        assert_eq!(image["shape"], serde_json::json!([1, 1, 3]));
    }
}
