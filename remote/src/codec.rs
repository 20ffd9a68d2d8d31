//! msgpack with numpy arrays, as openpi-client's `msgpack_numpy` writes them.
//!
//! An array is a msgpack map whose keys are msgpack *bin* strings (Python `bytes`):
//! `__ndarray__` → `true`, `data` → the raw bytes (C order), `dtype` → numpy's
//! `dtype.str` (`"<f4"`, `"<f8"`, `"|u1"`, …), `shape` → an array of integers. Other
//! maps use plain string keys. Decoding accepts either key kind. Only plain numeric
//! dtypes are read: object (`O`), void (`V`) and complex (`c`) arrays are refused, so
//! nothing in a frame is ever turned into code.

use rmpv::Value;

/// What is wrong with a frame, naming the key at fault.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{key}`: {message}")]
pub struct ProtocolError {
    /// The key (or `frame` for the frame as a whole).
    pub key: String,
    /// What was expected and what came.
    pub message: String,
}

impl ProtocolError {
    /// An error about `key`.
    pub fn new(key: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            key: key.into(),
            message: message.into(),
        }
    }
}

/// Deepest nesting a frame may have (maps in maps); openpi's frames are 2–3 deep.
pub const MAX_DEPTH: usize = 16;

/// Most msgpack values (scalars, strings, containers) one frame may hold. openpi's
/// requests hold a few dozen (arrays are single bin values); without a cap, a
/// 16 MiB frame of one-byte integers would decode into 16 M values of 32+ bytes each.
pub const MAX_VALUES: usize = 1 << 16;

/// Walks one msgpack value from `pos` without allocating: its end, counting values
/// and checking depth and lengths against the bytes there are.
fn scan(b: &[u8], pos: usize, depth: usize, count: &mut usize) -> Result<usize, String> {
    if depth > MAX_DEPTH {
        return Err(format!("nested deeper than {MAX_DEPTH} levels"));
    }
    *count += 1;
    if *count > MAX_VALUES {
        return Err(format!("more than {MAX_VALUES} values"));
    }
    let eof = || "truncated".to_string();
    let m = *b.get(pos).ok_or_else(eof)?;
    let uint = |at: usize, n: usize| -> Result<usize, String> {
        let s = b.get(at..at + n).ok_or_else(eof)?;
        Ok(s.iter().fold(0usize, |a, &x| (a << 8) | x as usize))
    };
    let p = pos + 1;
    // (bytes of header after the marker, payload bytes, child values)
    let (head, payload, children) = match m {
        0x00..=0x7f | 0xe0..=0xff | 0xc0 | 0xc2 | 0xc3 => (0, 0, 0),
        0x80..=0x8f => (0, 0, 2 * (m & 0x0f) as usize),
        0x90..=0x9f => (0, 0, (m & 0x0f) as usize),
        0xa0..=0xbf => (0, (m & 0x1f) as usize, 0),
        0xc4 | 0xd9 => (1, uint(p, 1)?, 0),
        0xc5 | 0xda => (2, uint(p, 2)?, 0),
        0xc6 | 0xdb => (4, uint(p, 4)?, 0),
        0xc7 => (2, uint(p, 1)?, 0),
        0xc8 => (3, uint(p, 2)?, 0),
        0xc9 => (5, uint(p, 4)?, 0),
        0xca => (0, 4, 0),
        0xcb => (0, 8, 0),
        0xcc | 0xd0 => (0, 1, 0),
        0xcd | 0xd1 => (0, 2, 0),
        0xce | 0xd2 => (0, 4, 0),
        0xcf | 0xd3 => (0, 8, 0),
        0xd4 => (1, 1, 0),
        0xd5 => (1, 2, 0),
        0xd6 => (1, 4, 0),
        0xd7 => (1, 8, 0),
        0xd8 => (1, 16, 0),
        0xdc => (2, 0, uint(p, 2)?),
        0xdd => (4, 0, uint(p, 4)?),
        0xde => (2, 0, 2 * uint(p, 2)?),
        0xdf => (4, 0, 2 * uint(p, 4)?),
        0xc1 => return Err("byte 0xc1 is not a msgpack marker".into()),
    };
    let mut end = p + head + payload;
    if end > b.len() || children > b.len() - end.min(b.len()) {
        return Err(eof());
    }
    for _ in 0..children {
        end = scan(b, end, depth + 1, count)?;
    }
    Ok(end)
}

/// Decodes one msgpack value filling the whole frame (checked first by a walk that
/// allocates nothing: at most [`MAX_VALUES`] values, [`MAX_DEPTH`] levels).
pub fn decode(frame: &[u8]) -> Result<Value, ProtocolError> {
    let mut count = 0;
    let end = scan(frame, 0, 0, &mut count)
        .map_err(|e| ProtocolError::new("frame", format!("not valid msgpack: {e}")))?;
    if end != frame.len() {
        return Err(ProtocolError::new(
            "frame",
            format!("{} bytes left after the msgpack value", frame.len() - end),
        ));
    }
    let mut rd = frame;
    let v = rmpv::decode::read_value_with_max_depth(&mut rd, MAX_DEPTH)
        .map_err(|e| ProtocolError::new("frame", format!("not valid msgpack: {e}")))?;
    if !rd.is_empty() {
        return Err(ProtocolError::new(
            "frame",
            format!("{} bytes left after the msgpack value", rd.len()),
        ));
    }
    Ok(v)
}

/// Encodes a value.
pub fn encode(v: &Value) -> Vec<u8> {
    let mut out = Vec::new();
    // writing into a Vec cannot fail
    let _ = rmpv::encode::write_value(&mut out, v);
    out
}

/// A key's value in a msgpack map whose keys are strings or bin strings.
pub fn get<'a>(map: &'a [(Value, Value)], key: &str) -> Option<&'a Value> {
    map.iter().find_map(|(k, v)| match k {
        Value::String(s) if s.as_str() == Some(key) => Some(v),
        Value::Binary(b) if b.as_slice() == key.as_bytes() => Some(v),
        _ => None,
    })
}

/// The entries of a map, or an error naming `key`.
pub fn as_map<'a>(v: &'a Value, key: &str) -> Result<&'a [(Value, Value)], ProtocolError> {
    match v {
        Value::Map(m) => Ok(m),
        o => Err(ProtocolError::new(
            key,
            format!("expected a map, got {}", kind(o)),
        )),
    }
}

/// A map's keys as text (bin keys decoded as UTF-8), for messages.
pub fn key_name(k: &Value) -> Option<String> {
    match k {
        Value::String(s) => s.as_str().map(str::to_string),
        Value::Binary(b) => std::str::from_utf8(b).ok().map(str::to_string),
        _ => None,
    }
}

/// A short name of a value's msgpack type, for messages.
pub fn kind(v: &Value) -> &'static str {
    match v {
        Value::Nil => "nil",
        Value::Boolean(_) => "a boolean",
        Value::Integer(_) => "an integer",
        Value::F32(_) | Value::F64(_) => "a float",
        Value::String(_) => "a string",
        Value::Binary(_) => "bytes",
        Value::Array(_) => "an array",
        Value::Map(m) if get(m, "__ndarray__").is_some() => "a numpy array",
        Value::Map(_) => "a map",
        Value::Ext(..) => "an extension value",
    }
}

/// Element types read from and written to frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DType {
    /// `<f4`
    F32,
    /// `<f8`
    F64,
    /// `|u1`
    U8,
}

impl DType {
    /// numpy's `dtype.str`.
    pub fn numpy(self) -> &'static str {
        match self {
            DType::F32 => "<f4",
            DType::F64 => "<f8",
            DType::U8 => "|u1",
        }
    }

    /// Bytes per element.
    pub fn size(self) -> usize {
        match self {
            DType::F32 => 4,
            DType::F64 => 8,
            DType::U8 => 1,
        }
    }

    /// Parses numpy's `dtype.str`; refuses object, void, complex, big-endian and
    /// any other type with a message naming it.
    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "<f4" | "=f4" => Ok(DType::F32),
            "<f8" | "=f8" => Ok(DType::F64),
            "|u1" | "<u1" | "=u1" => Ok(DType::U8),
            o if o.contains('O') => Err(format!(
                "dtype `{o}` is an object array: refused (frames carry plain numbers only, never serialised objects)"
            )),
            o if o.contains('V') || o.contains('c') => {
                Err(format!("dtype `{o}` (void or complex) is not accepted"))
            }
            o if o.starts_with('>') => Err(format!(
                "dtype `{o}` is big-endian; send little-endian arrays"
            )),
            o => Err(format!("dtype `{o}` is not accepted")),
        }
    }
}

/// A numpy array read from a frame (data checked against dtype and shape).
#[derive(Debug, Clone, PartialEq)]
pub struct NdArray {
    /// Element type.
    pub dtype: DType,
    /// Shape (C order).
    pub shape: Vec<usize>,
    /// `product(shape) * dtype.size()` bytes.
    pub data: Vec<u8>,
}

/// Largest element count accepted in one array (a 4K RGB frame has 25 M); guards the
/// shape product against overflow.
const MAX_ELEMENTS: usize = 1 << 28;

impl NdArray {
    /// Reads an array in openpi-client's encoding from `v`; errors name `key`.
    pub fn from_value(v: &Value, key: &str) -> Result<Self, ProtocolError> {
        let m = match v {
            Value::Map(m) if get(m, "__ndarray__").is_some() => m,
            o => {
                return Err(ProtocolError::new(
                    key,
                    format!(
                        "expected a numpy array (a map with `__ndarray__`, `data`, `dtype`, `shape`), got {}",
                        kind(o)
                    ),
                ));
            }
        };
        let field = |f: &str| {
            get(m, f).ok_or_else(|| ProtocolError::new(key, format!("numpy array without `{f}`")))
        };
        let dtype = match field("dtype")? {
            Value::String(s) => s.as_str().unwrap_or(""),
            Value::Binary(b) => std::str::from_utf8(b).unwrap_or(""),
            o => {
                return Err(ProtocolError::new(
                    key,
                    format!("`dtype` is {}, expected a string", kind(o)),
                ));
            }
        };
        let dtype = DType::parse(dtype).map_err(|m| ProtocolError::new(key, m))?;
        let shape = match field("shape")? {
            Value::Array(a) => a
                .iter()
                .map(|d| {
                    d.as_u64()
                        .map(|d| d as usize)
                        .ok_or_else(|| ProtocolError::new(key, "`shape` holds a non-integer"))
                })
                .collect::<Result<Vec<_>, _>>()?,
            o => {
                return Err(ProtocolError::new(
                    key,
                    format!("`shape` is {}, expected an array of integers", kind(o)),
                ));
            }
        };
        let count = shape
            .iter()
            .try_fold(1usize, |n, &d| {
                n.checked_mul(d).filter(|&n| n <= MAX_ELEMENTS)
            })
            .ok_or_else(|| ProtocolError::new(key, format!("shape {shape:?} is too large")))?;
        let data = match field("data")? {
            Value::Binary(b) => b,
            o => {
                return Err(ProtocolError::new(
                    key,
                    format!("`data` is {}, expected bytes", kind(o)),
                ));
            }
        };
        if data.len() != count * dtype.size() {
            return Err(ProtocolError::new(
                key,
                format!(
                    "{} data bytes for shape {shape:?} of {} (expected {})",
                    data.len(),
                    dtype.numpy(),
                    count * dtype.size()
                ),
            ));
        }
        Ok(Self {
            dtype,
            shape,
            data: data.clone(),
        })
    }

    /// Float values (f32 or f64 arrays), checked finite; errors name `key`.
    pub fn to_f32(&self, key: &str) -> Result<Vec<f32>, ProtocolError> {
        let v = self.floats(key)?;
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return Err(ProtocolError::new(
                key,
                format!("value {i} is {} (values must be finite)", v[i]),
            ));
        }
        Ok(v)
    }

    /// Float values (f32 or f64 arrays) as f32, non-finite ones kept; errors name
    /// `key`.
    pub fn floats(&self, key: &str) -> Result<Vec<f32>, ProtocolError> {
        match self.dtype {
            DType::F32 => Ok(self
                .data
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect()),
            DType::F64 => Ok(self
                .data
                .chunks_exact(8)
                .map(|c| f64::from_le_bytes(std::array::from_fn(|i| c[i])) as f32)
                .collect()),
            DType::U8 => Err(ProtocolError::new(
                key,
                "dtype `|u1`, expected float32 (`<f4`) or float64 (`<f8`)",
            )),
        }
    }

    /// Checks the shape; errors name `key`.
    pub fn expect_shape(&self, key: &str, shape: &[usize]) -> Result<(), ProtocolError> {
        if self.shape != shape {
            return Err(ProtocolError::new(
                key,
                format!("shape {:?}, expected {shape:?}", self.shape),
            ));
        }
        Ok(())
    }
}

/// A numpy array value (bin keys, as openpi-client's `unpack_array` looks them up).
pub fn ndarray(dtype: DType, shape: &[usize], data: Vec<u8>) -> Value {
    let bin = |s: &str| Value::Binary(s.as_bytes().to_vec());
    Value::Map(vec![
        (bin("__ndarray__"), Value::Boolean(true)),
        (bin("data"), Value::Binary(data)),
        (bin("dtype"), Value::from(dtype.numpy())),
        (
            bin("shape"),
            Value::Array(shape.iter().map(|&d| Value::from(d as u64)).collect()),
        ),
    ])
}

/// A float32 array.
pub fn f32_array(shape: &[usize], values: &[f32]) -> Value {
    let data = values.iter().flat_map(|x| x.to_le_bytes()).collect();
    ndarray(DType::F32, shape, data)
}

/// A string-keyed map.
pub fn map(entries: Vec<(&str, Value)>) -> Value {
    Value::Map(
        entries
            .into_iter()
            .map(|(k, v)| (Value::from(k), v))
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arrays_round_trip_with_bin_keys() {
        let v = f32_array(&[2, 3], &[1.0, 2.0, 3.0, 4.0, 5.0, -6.5]);
        let Value::Map(m) = &v else { panic!() };
        assert!(m.iter().all(|(k, _)| matches!(k, Value::Binary(_))));
        let back = NdArray::from_value(&decode(&encode(&v)).unwrap(), "x").unwrap();
        assert_eq!(back.shape, vec![2, 3]);
        assert_eq!(
            back.to_f32("x").unwrap(),
            vec![1.0, 2.0, 3.0, 4.0, 5.0, -6.5]
        );
    }

    #[test]
    fn bad_arrays_are_named() {
        let short = ndarray(DType::F32, &[3], vec![0; 8]);
        let e = NdArray::from_value(&short, "observation.state").unwrap_err();
        assert_eq!(e.key, "observation.state");
        assert!(e.message.contains("8 data bytes"), "{e}");
        let obj = ndarray(DType::F32, &[1], vec![0; 4]);
        let Value::Map(mut m) = obj else { panic!() };
        m[2].1 = Value::from("|O");
        let e = NdArray::from_value(&Value::Map(m), "k").unwrap_err();
        assert!(e.message.contains("object array"), "{e}");
        let nan = f32_array(&[2], &[1.0, f32::NAN]);
        let e = NdArray::from_value(&nan, "k")
            .unwrap()
            .to_f32("k")
            .unwrap_err();
        assert!(e.message.contains("value 1 is NaN"), "{e}");
        let huge = ndarray(DType::F32, &[1 << 20, 1 << 20], vec![]);
        assert!(NdArray::from_value(&huge, "k").is_err());
    }

    #[test]
    fn garbage_and_trailing_bytes_are_refused() {
        assert!(decode(&[0xc1]).is_err());
        assert!(decode(&[0x91]).is_err());
        let mut b = encode(&Value::from(1));
        b.push(0);
        assert!(decode(&b).unwrap_err().message.contains("left after"));
        // an array claiming 4 G elements in 5 bytes, and 1 M one-byte values
        assert!(decode(&[0xdd, 0xff, 0xff, 0xff, 0xff]).is_err());
        let mut many = vec![0xdd, 0x00, 0x10, 0x00, 0x00];
        many.resize(5 + (1 << 20), 0x01);
        let e = decode(&many).unwrap_err();
        assert!(e.message.contains("more than"), "{e}");
        // every kind of value the walk knows decodes as rmpv reads it
        let v = map(vec![
            ("a", Value::from(-3)),
            ("b", Value::F64(1.5)),
            ("c", Value::Binary(vec![1; 300])),
            (
                "d",
                Value::Array(vec![Value::Nil, Value::from(70000u64), Value::from("x")]),
            ),
            ("e", Value::Ext(3, vec![0; 5])),
        ]);
        assert_eq!(decode(&encode(&v)).unwrap(), v);
    }
}
