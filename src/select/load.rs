//! Opening feature and action files: `.npy` or safetensors, memory-mapped.
//!
//! An [`ArrayFile`] maps the file and checks its header against its size
//! before anything is read, so a 100k × 4096 training set is never copied and
//! a truncated file or an absurd declared shape is an error, not a crash.
//! Data are little-endian and C order, as numpy and safetensors write them.

use std::fs::File;
use std::path::{Path, PathBuf};

use half::{bf16, f16};
use memmap2::Mmap;

use super::error::SelectError;
use super::features::{FeatureData, FeatureMatrix};
use super::npy;

/// The element type of a stored array.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DType {
    /// IEEE half precision.
    F16,
    /// bfloat16 (safetensors only; numpy has no such dtype).
    BF16,
    /// Single precision.
    F32,
    /// Double precision.
    F64,
    /// Signed 8-bit integer.
    I8,
    /// Signed 16-bit integer.
    I16,
    /// Signed 32-bit integer.
    I32,
    /// Signed 64-bit integer.
    I64,
    /// Unsigned 8-bit integer.
    U8,
    /// Unsigned 16-bit integer.
    U16,
    /// Unsigned 32-bit integer.
    U32,
    /// Unsigned 64-bit integer.
    U64,
    /// Boolean, one byte.
    Bool,
}

impl DType {
    /// Bytes per element.
    pub fn size(self) -> usize {
        match self {
            DType::I8 | DType::U8 | DType::Bool => 1,
            DType::F16 | DType::BF16 | DType::I16 | DType::U16 => 2,
            DType::F32 | DType::I32 | DType::U32 => 4,
            DType::F64 | DType::I64 | DType::U64 => 8,
        }
    }

    /// Whether this is a floating-point type.
    pub fn is_float(self) -> bool {
        matches!(self, DType::F16 | DType::BF16 | DType::F32 | DType::F64)
    }

    /// The short name used in messages (`f32`, `i64`, …).
    pub fn name(self) -> &'static str {
        match self {
            DType::F16 => "f16",
            DType::BF16 => "bf16",
            DType::F32 => "f32",
            DType::F64 => "f64",
            DType::I8 => "i8",
            DType::I16 => "i16",
            DType::I32 => "i32",
            DType::I64 => "i64",
            DType::U8 => "u8",
            DType::U16 => "u16",
            DType::U32 => "u32",
            DType::U64 => "u64",
            DType::Bool => "bool",
        }
    }

    /// The dtype of a numpy `descr` such as `<f4`; the error is a message.
    fn from_npy(descr: &str) -> Result<DType, String> {
        let (order, code) = descr.split_at_checked(1).unwrap_or(("", descr));
        let dtype = match code {
            "f2" | "e" => DType::F16,
            "f4" | "f" => DType::F32,
            "f8" | "d" => DType::F64,
            "i1" | "b" => DType::I8,
            "i2" | "h" => DType::I16,
            "i4" | "i" => DType::I32,
            "i8" | "q" => DType::I64,
            "u1" | "B" => DType::U8,
            "u2" | "H" => DType::U16,
            "u4" | "I" => DType::U32,
            "u8" | "Q" => DType::U64,
            "b1" | "?" => DType::Bool,
            _ => return Err(format!("dtype `{descr}` is not supported")),
        };
        let little = match order {
            "<" | "|" => true,
            "=" => cfg!(target_endian = "little"),
            ">" => false,
            _ => return Err(format!("dtype `{descr}` is not supported")),
        };
        if !little && dtype.size() > 1 {
            return Err(format!("dtype `{descr}` is big-endian"));
        }
        Ok(dtype)
    }

    fn from_safetensors(dtype: safetensors::Dtype) -> Option<DType> {
        use safetensors::Dtype as S;
        Some(match dtype {
            S::F16 => DType::F16,
            S::BF16 => DType::BF16,
            S::F32 => DType::F32,
            S::F64 => DType::F64,
            S::I8 => DType::I8,
            S::I16 => DType::I16,
            S::I32 => DType::I32,
            S::I64 => DType::I64,
            S::U8 => DType::U8,
            S::U16 => DType::U16,
            S::U32 => DType::U32,
            S::U64 => DType::U64,
            S::BOOL => DType::Bool,
            _ => return None,
        })
    }
}

/// The bytes behind an array: a read-only map of the file, or an aligned copy
/// when the data in the file are not aligned for their type.
enum Storage {
    Mapped { map: Mmap, start: usize, len: usize },
    Owned { words: Vec<u64>, len: usize },
}

impl Storage {
    fn bytes(&self) -> &[u8] {
        match self {
            Storage::Mapped { map, start, len } => &map[*start..*start + *len],
            Storage::Owned { words, len } => &bytemuck::cast_slice::<u64, u8>(words)[..*len],
        }
    }
}

/// One array read from a `.npy` file or one tensor of a safetensors file.
pub struct ArrayFile {
    path: PathBuf,
    name: String,
    dtype: DType,
    shape: Vec<usize>,
    storage: Storage,
}

impl std::fmt::Debug for ArrayFile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ArrayFile")
            .field("path", &self.path)
            .field("dtype", &self.dtype)
            .field("shape", &self.shape)
            .finish_non_exhaustive()
    }
}

impl ArrayFile {
    /// Open `path` (format detected from its first bytes). For a safetensors
    /// file with several tensors, `tensor` names the one to read; a file with
    /// a single tensor is read whatever `tensor` says.
    pub fn open(path: &Path, tensor: Option<&str>) -> Result<ArrayFile, SelectError> {
        let io = |source| SelectError::Io {
            path: path.to_path_buf(),
            source,
        };
        if cfg!(target_endian = "big") {
            return Err(array(
                path,
                "reading arrays needs a little-endian machine",
                None,
            ));
        }
        let file = File::open(path).map_err(io)?;
        let len = file.metadata().map_err(io)?.len();
        // SAFETY: the map is read-only and private to this process. Like every
        // memory-mapped reader, we rely on the file not being truncated or
        // rewritten while the selection runs; the module documentation says so.
        let map = if len == 0 {
            None
        } else {
            unsafe { Mmap::map(&file) }.ok()
        };
        let map = match map {
            Some(map) => map,
            None => {
                // Special files (pipes) and empty files: read what there is.
                let bytes = std::fs::read(path).map_err(io)?;
                return Self::parse_owned(path, tensor, &bytes);
            }
        };
        if map.starts_with(npy::MAGIC) {
            let (dtype, shape, start, len) = Self::npy_layout(path, &map)?;
            Self::build(
                path,
                None,
                dtype,
                shape,
                Storage::Mapped { map, start, len },
            )
        } else {
            let (name, dtype, shape, start, len) = Self::safetensors_layout(path, &map, tensor)?;
            Self::build(
                path,
                Some(name),
                dtype,
                shape,
                Storage::Mapped { map, start, len },
            )
        }
    }

    /// Read a whole `.npy` or safetensors file already in memory; `origin` names it in
    /// errors. Checks exactly what [`ArrayFile::open`] checks.
    pub fn from_bytes(
        origin: &Path,
        bytes: &[u8],
        tensor: Option<&str>,
    ) -> Result<ArrayFile, SelectError> {
        if cfg!(target_endian = "big") {
            return Err(array(
                origin,
                "reading arrays needs a little-endian machine",
                None,
            ));
        }
        Self::parse_owned(origin, tensor, bytes)
    }

    /// Parse an in-memory copy of a whole file (used when mapping is impossible).
    fn parse_owned(
        path: &Path,
        tensor: Option<&str>,
        bytes: &[u8],
    ) -> Result<ArrayFile, SelectError> {
        let (name, dtype, shape, start, len) = if bytes.starts_with(npy::MAGIC) {
            let (dtype, shape, start, len) = Self::npy_layout(path, bytes)?;
            (None, dtype, shape, start, len)
        } else {
            let (name, dtype, shape, start, len) = Self::safetensors_layout(path, bytes, tensor)?;
            (Some(name), dtype, shape, start, len)
        };
        let storage = owned_copy(&bytes[start..start + len]);
        Self::build(path, name, dtype, shape, storage)
    }

    /// Where the data of a `.npy` file lie, after checking the header against the size.
    fn npy_layout(
        path: &Path,
        bytes: &[u8],
    ) -> Result<(DType, Vec<usize>, usize, usize), SelectError> {
        let format = |reason: String| SelectError::Format {
            path: path.to_path_buf(),
            format: "npy",
            reason,
        };
        let header = npy::parse_header(bytes).map_err(format)?;
        let dtype = DType::from_npy(&header.descr).map_err(|problem| {
            array(
                path,
                &problem,
                Some("save the array as little-endian float32/float16 or an integer type, e.g. a.astype('<f4')"),
            )
        })?;
        if header.fortran_order && header.shape.len() > 1 {
            return Err(array(
                path,
                "the array is stored in Fortran (column-major) order",
                Some("save it in C order: numpy.save(path, numpy.ascontiguousarray(a))"),
            ));
        }
        let available = (bytes.len() - header.data_offset) as u64;
        let expected = data_len(path, &header.shape, dtype, available)?;
        if available > expected {
            return Err(format(format!(
                "{} bytes follow the data its header declares ({expected} bytes)",
                available - expected
            )));
        }
        Ok((dtype, header.shape, header.data_offset, expected as usize))
    }

    /// Where the chosen tensor of a safetensors file lies.
    fn safetensors_layout(
        path: &Path,
        bytes: &[u8],
        tensor: Option<&str>,
    ) -> Result<(String, DType, Vec<usize>, usize, usize), SelectError> {
        let format = |reason: String| SelectError::Format {
            path: path.to_path_buf(),
            format: if bytes.len() >= 8 && bytes.get(8) == Some(&b'{') {
                "safetensors"
            } else {
                ".npy or safetensors"
            },
            reason,
        };
        let tensors =
            safetensors::SafeTensors::deserialize(bytes).map_err(|e| format(e.to_string()))?;
        let mut names: Vec<&str> = tensors.names().into_iter().collect();
        names.sort_unstable();
        let available = names.join(", ");
        let name = match (names.as_slice(), tensor) {
            ([], _) => return Err(format("it holds no tensor".to_string())),
            ([only], _) => (*only).to_string(),
            (_, Some(wanted)) if names.contains(&wanted) => wanted.to_string(),
            (_, Some(wanted)) => {
                return Err(SelectError::Tensor {
                    path: path.to_path_buf(),
                    problem: format!("there is no tensor named `{wanted}`"),
                    available,
                });
            }
            (_, None) => {
                return Err(SelectError::Tensor {
                    path: path.to_path_buf(),
                    problem: "which tensor to read is ambiguous".to_string(),
                    available,
                });
            }
        };
        let view = tensors.tensor(&name).map_err(|e| format(e.to_string()))?;
        let dtype = DType::from_safetensors(view.dtype()).ok_or_else(|| {
            array(
                path,
                &format!(
                    "tensor `{name}` has dtype {:?}, which is not supported",
                    view.dtype()
                ),
                Some("store features as F32, F16 or BF16 and classes as an integer type"),
            )
        })?;
        let data = view.data();
        let start = data.as_ptr() as usize - bytes.as_ptr() as usize;
        // safetensors checked the byte length against the shape already.
        Ok((name, dtype, view.shape().to_vec(), start, data.len()))
    }

    fn build(
        path: &Path,
        tensor: Option<String>,
        dtype: DType,
        shape: Vec<usize>,
        storage: Storage,
    ) -> Result<ArrayFile, SelectError> {
        // Zero-copy needs the data aligned for their type; npy headers are padded
        // to 64 bytes, but a safetensors tensor may start anywhere.
        let storage = if storage.bytes().as_ptr().align_offset(dtype.size()) == 0 {
            storage
        } else {
            owned_copy(storage.bytes())
        };
        let name = match tensor {
            Some(t) => format!("{} [{t}]", path.display()),
            None => path.display().to_string(),
        };
        Ok(ArrayFile {
            path: path.to_path_buf(),
            name,
            dtype,
            shape,
            storage,
        })
    }

    /// The file this array came from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// How messages name this array: the path, plus the tensor for safetensors.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The stored element type.
    pub fn dtype(&self) -> DType {
        self.dtype
    }

    /// The stored shape.
    pub fn shape(&self) -> &[usize] {
        &self.shape
    }

    fn cast<T: bytemuck::Pod>(&self) -> Result<&[T], SelectError> {
        bytemuck::try_cast_slice(self.storage.bytes()).map_err(|e| {
            array(
                &self.path,
                &format!("cannot view the data as {}: {e}", self.dtype.name()),
                None,
            )
        })
    }

    fn rows_and_width(&self, what: &str) -> Result<(usize, usize), SelectError> {
        match self.shape.as_slice() {
            [] => Err(self.shape_error(what, "a scalar")),
            [0, ..] => Err(self.shape_error(what, "no rows")),
            [rows, rest @ ..] => Ok((*rows, rest.iter().product())),
        }
    }

    fn shape_error(&self, what: &str, found: &str) -> SelectError {
        array(
            &self.path,
            &format!(
                "{what} must have one row per sample, but the array (shape {:?}) has {found}",
                self.shape
            ),
            None,
        )
    }

    /// A view of this array as a feature matrix: one row per sample, trailing
    /// dimensions flattened (so `[N, 7, 4096]` latents are `N × 28672`).
    pub fn features(&self) -> Result<FeatureMatrix<'_>, SelectError> {
        if self.shape.len() < 2 {
            return Err(array(
                &self.path,
                &format!(
                    "features must be a 2-D array [samples, dim], found shape {:?}",
                    self.shape
                ),
                Some("a single feature vector is written as shape [1, dim]"),
            ));
        }
        let (_, dim) = self.rows_and_width("features")?;
        let data = match self.dtype {
            DType::F32 => FeatureData::F32(self.cast::<f32>()?),
            DType::F16 => FeatureData::F16(self.cast::<f16>()?),
            DType::BF16 => FeatureData::BF16(self.cast::<bf16>()?),
            DType::F64 => FeatureData::F64(self.cast::<f64>()?),
            other => {
                return Err(array(
                    &self.path,
                    &format!("features must be floating point, found {}", other.name()),
                    Some("store latents as float32 or float16"),
                ));
            }
        };
        FeatureMatrix::new(&self.name, dim, data)
    }

    /// The array as discrete action classes: shape `[N]` or `[N, 1]`, any integer type.
    pub fn classes(&self) -> Result<Vec<i64>, SelectError> {
        let (rows, width) = self.rows_and_width("classes")?;
        if self.shape.len() > 2 || width != 1 {
            return Err(array(
                &self.path,
                &format!(
                    "discrete actions must be one class per row (shape [N]), found shape {:?}",
                    self.shape
                ),
                Some("drop --discrete for continuous action vectors"),
            ));
        }
        let path = &self.path;
        let big = |row: usize| {
            array(
                path,
                &format!("row {row}: class id does not fit in a signed 64-bit integer"),
                None,
            )
        };
        let classes: Vec<i64> = match self.dtype {
            DType::I8 => self.cast::<i8>()?.iter().map(|&v| i64::from(v)).collect(),
            DType::I16 => self.cast::<i16>()?.iter().map(|&v| i64::from(v)).collect(),
            DType::I32 => self.cast::<i32>()?.iter().map(|&v| i64::from(v)).collect(),
            DType::I64 => self.cast::<i64>()?.to_vec(),
            DType::U8 | DType::Bool => self.cast::<u8>()?.iter().map(|&v| i64::from(v)).collect(),
            DType::U16 => self.cast::<u16>()?.iter().map(|&v| i64::from(v)).collect(),
            DType::U32 => self.cast::<u32>()?.iter().map(|&v| i64::from(v)).collect(),
            DType::U64 => self
                .cast::<u64>()?
                .iter()
                .enumerate()
                .map(|(row, &v)| i64::try_from(v).map_err(|_| big(row)))
                .collect::<Result<_, _>>()?,
            other => {
                return Err(array(
                    &self.path,
                    &format!(
                        "discrete actions must be integer class ids, found {}",
                        other.name()
                    ),
                    Some("drop --discrete to treat the actions as continuous vectors"),
                ));
            }
        };
        debug_assert_eq!(classes.len(), rows);
        Ok(classes)
    }

    /// The array as continuous action vectors `[N, action_dim]` (trailing
    /// dimensions flattened, so an action chunk `[N, horizon, 7]` is one vector;
    /// shape `[N]` is one-dimensional actions), converted to f32.
    pub fn vectors(&self) -> Result<(Vec<f32>, usize), SelectError> {
        let (_, width) = self.rows_and_width("actions")?;
        let values: Vec<f32> = match self.dtype {
            DType::F32 => self.cast::<f32>()?.to_vec(),
            DType::F16 => self.cast::<f16>()?.iter().map(|v| v.to_f32()).collect(),
            DType::BF16 => self.cast::<bf16>()?.iter().map(|v| v.to_f32()).collect(),
            DType::F64 => self.cast::<f64>()?.iter().map(|&v| v as f32).collect(),
            other => {
                return Err(array(
                    &self.path,
                    &format!(
                        "continuous actions must be floating point, found {}",
                        other.name()
                    ),
                    Some("pass --discrete if these are class ids"),
                ));
            }
        };
        Ok((values, width))
    }
}

/// Bytes that `shape` of `dtype` needs, checked against what the file holds.
fn data_len(
    path: &Path,
    shape: &[usize],
    dtype: DType,
    available: u64,
) -> Result<u64, SelectError> {
    let truncated = |expected: u64| SelectError::Truncated {
        path: path.to_path_buf(),
        shape: shape.to_vec(),
        expected,
        found: available,
    };
    let count = shape
        .iter()
        .try_fold(1u64, |acc, &d| acc.checked_mul(d as u64));
    let bytes = count.and_then(|c| c.checked_mul(dtype.size() as u64));
    match bytes {
        Some(b) if b <= available => Ok(b),
        Some(b) => Err(truncated(b)),
        None => Err(truncated(u64::MAX)),
    }
}

fn owned_copy(bytes: &[u8]) -> Storage {
    let mut words = vec![0u64; bytes.len().div_ceil(8)];
    bytemuck::cast_slice_mut::<u64, u8>(&mut words)[..bytes.len()].copy_from_slice(bytes);
    Storage::Owned {
        words,
        len: bytes.len(),
    }
}

fn array(path: &Path, problem: &str, help: Option<&str>) -> SelectError {
    SelectError::Array {
        path: path.to_path_buf(),
        problem: problem.to_string(),
        help: help.map(str::to_string),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write_npy<T: npy::Element>(dir: &Path, name: &str, shape: &[usize], data: &[T]) -> PathBuf {
        let path = dir.join(name);
        let file = File::create(&path).unwrap();
        npy::write(std::io::BufWriter::new(file), shape, data).unwrap();
        path
    }

    #[test]
    fn maps_f32_and_f16_npy() {
        let dir = tempfile::tempdir().unwrap();
        let p = write_npy(dir.path(), "a.npy", &[2, 3], &[1.0f32, 2., 3., 4., 5., 6.]);
        let a = ArrayFile::open(&p, None).unwrap();
        assert_eq!(a.dtype(), DType::F32);
        let m = a.features().unwrap();
        assert_eq!((m.rows(), m.dim()), (2, 3));
        let h: Vec<f16> = [1.0f32, -2.0].iter().map(|&v| f16::from_f32(v)).collect();
        let p = write_npy(dir.path(), "h.npy", &[1, 2], &h);
        let a = ArrayFile::open(&p, None).unwrap();
        assert_eq!(a.dtype(), DType::F16);
        assert!(matches!(a.features().unwrap().data(), FeatureData::F16(_)));
    }

    #[test]
    fn truncated_and_oversized_files_are_errors() {
        let dir = tempfile::tempdir().unwrap();
        let p = write_npy(dir.path(), "a.npy", &[4, 4], &[0.5f32; 16]);
        let bytes = std::fs::read(&p).unwrap();
        std::fs::write(&p, &bytes[..bytes.len() - 5]).unwrap();
        let err = ArrayFile::open(&p, None).unwrap_err();
        assert!(
            matches!(
                err,
                SelectError::Truncated {
                    expected: 64,
                    found: 59,
                    ..
                }
            ),
            "{err}"
        );

        let mut huge = npy::header_bytes("<f4", &[1 << 40, 1 << 30]);
        huge.extend_from_slice(&[0; 16]);
        std::fs::write(&p, &huge).unwrap();
        let err = ArrayFile::open(&p, None).unwrap_err();
        assert!(matches!(err, SelectError::Truncated { .. }), "{err}");

        let mut extra = bytes.clone();
        extra.push(0);
        std::fs::write(&p, &extra).unwrap();
        assert!(matches!(
            ArrayFile::open(&p, None),
            Err(SelectError::Format { .. })
        ));

        std::fs::write(&p, b"").unwrap();
        assert!(matches!(
            ArrayFile::open(&p, None),
            Err(SelectError::Format { .. })
        ));
        let missing = dir.path().join("missing.npy");
        assert!(matches!(
            ArrayFile::open(&missing, None),
            Err(SelectError::Io { .. })
        ));
    }

    #[test]
    fn dtypes_are_checked_per_use() {
        let dir = tempfile::tempdir().unwrap();
        let p = write_npy(dir.path(), "c.npy", &[3], &[0i64, 2, 1]);
        let a = ArrayFile::open(&p, None).unwrap();
        assert_eq!(a.classes().unwrap(), vec![0, 2, 1]);
        assert!(a.features().is_err());
        assert!(a.vectors().is_err());
        let p = write_npy(dir.path(), "u.npy", &[2, 1], &[7u8, 9]);
        assert_eq!(
            ArrayFile::open(&p, None).unwrap().classes().unwrap(),
            vec![7, 9]
        );
        let p = write_npy(dir.path(), "v.npy", &[2, 2], &[0.5f64, 1., 2., 3.]);
        let a = ArrayFile::open(&p, None).unwrap();
        assert_eq!(a.vectors().unwrap(), (vec![0.5, 1., 2., 3.], 2));
        assert!(a.classes().is_err());
        let p = write_npy(dir.path(), "one.npy", &[4], &[0.5f32; 4]);
        assert!(ArrayFile::open(&p, None).unwrap().features().is_err());
    }

    #[test]
    fn big_endian_and_fortran_order_are_explained() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("be.npy");
        let mut bytes = npy::header_bytes(">f4", &[1, 1]);
        bytes.extend_from_slice(&[0; 4]);
        std::fs::write(&p, &bytes).unwrap();
        let err = ArrayFile::open(&p, None).unwrap_err().to_string();
        assert!(err.contains("big-endian"), "{err}");
        let mut bytes = npy::header_bytes("<f4", &[2, 2]);
        let at = bytes.windows(5).position(|w| w == b"False").unwrap();
        bytes[at..at + 5].copy_from_slice(b"True ");
        bytes.extend_from_slice(&[0; 16]);
        std::fs::write(&p, &bytes).unwrap();
        let err = ArrayFile::open(&p, None).unwrap_err().to_string();
        assert!(err.contains("Fortran"), "{err}");
    }

    #[test]
    fn safetensors_tensors_are_chosen_by_name() {
        use safetensors::tensor::TensorView;
        let dir = tempfile::tempdir().unwrap();
        let feats: Vec<u8> = [1.0f32, 0.0, 0.0, 1.0]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        // An odd-sized u8 tensor first, so the f32 tensor may be misaligned.
        let classes = vec![1u8, 0, 1];
        let views = vec![
            (
                "a_classes",
                TensorView::new(safetensors::Dtype::U8, vec![3], &classes).unwrap(),
            ),
            (
                "features",
                TensorView::new(safetensors::Dtype::F32, vec![2, 2], &feats).unwrap(),
            ),
        ];
        let p = dir.path().join("x.safetensors");
        safetensors::serialize_to_file(views, None, &p).unwrap();
        let err = ArrayFile::open(&p, None).unwrap_err().to_string();
        assert!(err.contains("a_classes, features"), "{err}");
        assert!(ArrayFile::open(&p, Some("nope")).is_err());
        let a = ArrayFile::open(&p, Some("features")).unwrap();
        assert_eq!(a.features().unwrap().rows(), 2);
        assert!(a.name().ends_with("[features]"));
        let c = ArrayFile::open(&p, Some("a_classes")).unwrap();
        assert_eq!(c.classes().unwrap(), vec![1, 0, 1]);
    }

    #[test]
    fn garbage_is_a_format_error() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("g.bin");
        std::fs::write(&p, b"hello, this is not an array at all").unwrap();
        assert!(matches!(
            ArrayFile::open(&p, None),
            Err(SelectError::Format { .. })
        ));
    }
}
