//! N-dimensional numeric arrays as the numpy-based corpora store them (SHOW
//! and Streamer pickles, BEAT2 and TED-export `.npz` files, the SMPL-X model).
//!
//! Data is always held in C (row-major) order and native byte order: readers
//! convert Fortran-ordered and big-endian sources on the way in.

/// The element values of an [`Array`], by numpy dtype.
#[derive(Clone, Debug, PartialEq)]
pub enum ArrayData {
    F32(Vec<f32>),
    F64(Vec<f64>),
    I8(Vec<i8>),
    I16(Vec<i16>),
    I32(Vec<i32>),
    I64(Vec<i64>),
    U8(Vec<u8>),
    U16(Vec<u16>),
    U32(Vec<u32>),
    U64(Vec<u64>),
    Bool(Vec<bool>),
    /// Fixed-width byte strings (`|S4`): `width` bytes per element, NUL-padded.
    Bytes {
        width: usize,
        data: Vec<u8>,
    },
}

/// A numpy array: shape and C-ordered data. A 0-d array (a numpy scalar) has
/// an empty shape and one element.
#[derive(Clone, Debug, PartialEq)]
pub struct Array {
    pub shape: Vec<usize>,
    pub data: ArrayData,
}

impl Array {
    /// Number of elements: the product of the shape (1 for a scalar).
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// numpy's name of the element type, e.g. `float32`, `|S4`.
    pub fn dtype_name(&self) -> String {
        match &self.data {
            ArrayData::F32(_) => "float32".into(),
            ArrayData::F64(_) => "float64".into(),
            ArrayData::I8(_) => "int8".into(),
            ArrayData::I16(_) => "int16".into(),
            ArrayData::I32(_) => "int32".into(),
            ArrayData::I64(_) => "int64".into(),
            ArrayData::U8(_) => "uint8".into(),
            ArrayData::U16(_) => "uint16".into(),
            ArrayData::U32(_) => "uint32".into(),
            ArrayData::U64(_) => "uint64".into(),
            ArrayData::Bool(_) => "bool".into(),
            ArrayData::Bytes { width, .. } => format!("|S{width}"),
        }
    }

    /// The values widened to f64, for any numeric or boolean dtype; `None`
    /// for byte strings.
    pub fn to_f64(&self) -> Option<Vec<f64>> {
        Some(match &self.data {
            ArrayData::F32(v) => v.iter().map(|x| f64::from(*x)).collect(),
            ArrayData::F64(v) => v.clone(),
            ArrayData::I8(v) => v.iter().map(|x| f64::from(*x)).collect(),
            ArrayData::I16(v) => v.iter().map(|x| f64::from(*x)).collect(),
            ArrayData::I32(v) => v.iter().map(|x| f64::from(*x)).collect(),
            ArrayData::I64(v) => v.iter().map(|x| *x as f64).collect(),
            ArrayData::U8(v) => v.iter().map(|x| f64::from(*x)).collect(),
            ArrayData::U16(v) => v.iter().map(|x| f64::from(*x)).collect(),
            ArrayData::U32(v) => v.iter().map(|x| f64::from(*x)).collect(),
            ArrayData::U64(v) => v.iter().map(|x| *x as f64).collect(),
            ArrayData::Bool(v) => v.iter().map(|x| f64::from(u8::from(*x))).collect(),
            ArrayData::Bytes { .. } => return None,
        })
    }
}
