//! N-dimensional numeric arrays as the numpy-based corpora store them (SHOW
//! and Streamer pickles, BEAT2 and TED-export `.npz` files, the SMPL-X model),
//! and numpy's element types, shared by the two readers of them
//! (`crate::npz` and `crate::pickle`).
//!
//! Data is always held in C (row-major) order and native byte order: readers
//! convert Fortran-ordered and big-endian sources on the way in, through
//! [`Array::from_raw`], which checks the data length against the shape.
//!
//! [`ElementType`] is the closed set of numpy dtypes [`ArrayData`] can hold
//! (half floats widened to f32; byte and unicode strings as numpy pads
//! them, [`Array::strings`] giving their text):
//! [`ElementType::parse`] reads numpy's byte-order character, type code and
//! item size (`<`, `f`, `8` of `<f8`), and [`ElementType::descr`] writes the
//! type string back (`<f8`, `|u1`, `|S4`), as `.npy` headers and error
//! messages show it.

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
    /// Fixed-width unicode strings (`<U9`): `width` UCS-4 code points per
    /// element, NUL-padded, as numpy stores them (a code point may be one
    /// that is no `char`, such as a lone surrogate).
    Unicode {
        width: usize,
        data: Vec<u32>,
    },
}

/// A numpy array: shape and C-ordered data. A 0-d array (a numpy scalar) has
/// an empty shape and one element.
#[derive(Clone, Debug, PartialEq)]
pub struct Array {
    pub shape: Vec<usize>,
    pub data: ArrayData,
}

/// The numpy element type of an [`ArrayData`] variant, without byte order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ElementType {
    F32,
    F64,
    I8,
    I16,
    I32,
    I64,
    U8,
    U16,
    U32,
    U64,
    Bool,
    /// `S<width>`: fixed-width byte strings, `width` bytes each.
    Bytes(usize),
    /// `U<width>`: fixed-width UCS-4 strings, `width` code points (4 bytes
    /// each) per element.
    Unicode(usize),
    /// `f2`: IEEE half floats, decoded (exactly) into [`ArrayData::F32`];
    /// no [`ArrayData`] holds them as such.
    F16,
}

/// Why a numpy type string names no [`ElementType`]. The text says what the
/// type is, so that a reader's error can name the refused dtype and why.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{}", self.reason())]
pub enum UnsupportedElement {
    /// Byte order other than `<`, `>`, `|`, `=`.
    ByteOrder,
    /// `S` or `a` followed by something other than a decimal width.
    ByteStringWidth,
    /// `O`: Python objects.
    Object,
    /// `U` followed by something other than a decimal width.
    UnicodeWidth,
    /// `c`: complex numbers.
    Complex,
    /// `M`, `m`: datetimes and timedeltas.
    Datetime,
    /// `V`: void and structured records.
    Void,
    /// Any other code, or a size the code does not come in (`i3`, `f16`).
    Unknown,
}

impl UnsupportedElement {
    /// The reason as static text, e.g. `float16 has no ArrayData variant`.
    pub fn reason(self) -> &'static str {
        match self {
            UnsupportedElement::ByteOrder => "unknown byte order",
            UnsupportedElement::ByteStringWidth => "byte-string width is not a number",
            UnsupportedElement::Object => "object arrays need pickle",
            UnsupportedElement::UnicodeWidth => "unicode width is not a number",
            UnsupportedElement::Complex => "complex numbers are not supported",
            UnsupportedElement::Datetime => "datetimes are not supported",
            UnsupportedElement::Void => "void/structured dtypes are not supported",
            UnsupportedElement::Unknown => "unknown type code",
        }
    }
}

/// Raw array data that does not fit its shape and element type.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum RawArrayError {
    /// The shape's element or byte count does not fit in a `usize`.
    #[error("shape {shape:?} overflows the address space")]
    Overflow { shape: Vec<usize> },
    /// `found` data bytes where the shape and element type need `expected`.
    #[error("shape {shape:?} of {} needs {expected} data bytes, found {found}", element.descr(*big_endian))]
    Size {
        shape: Vec<usize>,
        element: ElementType,
        big_endian: bool,
        expected: usize,
        found: usize,
    },
}

impl ElementType {
    /// Parses numpy's spelling of a dtype: the byte-order character (`<`
    /// little-endian, `>` big-endian, `=` native, `|` not applicable, which
    /// numpy also reads as native), the type code (`f`, `i`, `u`, `b`, `S`,
    /// or its old alias `a`) and the item size as written after the code
    /// (`"8"`; for `S` the width, `"0"` included). Returns the type and
    /// whether its bytes are big-endian.
    ///
    /// Errors: [`UnsupportedElement`], naming what the type is when numpy
    /// has it but [`ArrayData`] does not (`O`, `c`, `M`, `V`).
    pub fn parse(
        order: char,
        code: char,
        size: &str,
    ) -> Result<(ElementType, bool), UnsupportedElement> {
        let big_endian = match order {
            '<' => false,
            '>' => true,
            '=' | '|' => cfg!(target_endian = "big"),
            _ => return Err(UnsupportedElement::ByteOrder),
        };
        let element = match (code, size) {
            ('f', "4") => ElementType::F32,
            ('f', "8") => ElementType::F64,
            ('f', "2") => ElementType::F16,
            ('i', "1") => ElementType::I8,
            ('i', "2") => ElementType::I16,
            ('i', "4") => ElementType::I32,
            ('i', "8") => ElementType::I64,
            ('u', "1") => ElementType::U8,
            ('u', "2") => ElementType::U16,
            ('u', "4") => ElementType::U32,
            ('u', "8") => ElementType::U64,
            ('b', "1") => ElementType::Bool,
            ('S' | 'a', width) => match width.parse::<usize>() {
                Ok(width) => ElementType::Bytes(width),
                Err(_) => return Err(UnsupportedElement::ByteStringWidth),
            },
            ('O', _) => return Err(UnsupportedElement::Object),
            ('U', width) => match width.parse::<usize>() {
                Ok(width) => ElementType::Unicode(width),
                Err(_) => return Err(UnsupportedElement::UnicodeWidth),
            },
            ('c', _) => return Err(UnsupportedElement::Complex),
            ('M' | 'm', _) => return Err(UnsupportedElement::Datetime),
            ('V', _) => return Err(UnsupportedElement::Void),
            _ => return Err(UnsupportedElement::Unknown),
        };
        Ok((element, big_endian))
    }

    /// The element type of `data`.
    pub fn of(data: &ArrayData) -> ElementType {
        match data {
            ArrayData::F32(_) => ElementType::F32,
            ArrayData::F64(_) => ElementType::F64,
            ArrayData::I8(_) => ElementType::I8,
            ArrayData::I16(_) => ElementType::I16,
            ArrayData::I32(_) => ElementType::I32,
            ArrayData::I64(_) => ElementType::I64,
            ArrayData::U8(_) => ElementType::U8,
            ArrayData::U16(_) => ElementType::U16,
            ArrayData::U32(_) => ElementType::U32,
            ArrayData::U64(_) => ElementType::U64,
            ArrayData::Bool(_) => ElementType::Bool,
            ArrayData::Bytes { width, .. } => ElementType::Bytes(*width),
            ArrayData::Unicode { width, .. } => ElementType::Unicode(*width),
        }
    }

    /// Bytes per element.
    pub fn item_size(self) -> usize {
        match self {
            ElementType::I8 | ElementType::U8 | ElementType::Bool => 1,
            ElementType::I16 | ElementType::U16 | ElementType::F16 => 2,
            ElementType::F32 | ElementType::I32 | ElementType::U32 => 4,
            ElementType::F64 | ElementType::I64 | ElementType::U64 => 8,
            ElementType::Bytes(width) => width,
            // A width this large fails `data_bytes`' overflow check first
            // wherever a shape is involved; saturate rather than wrap.
            ElementType::Unicode(width) => width.saturating_mul(4),
        }
    }

    /// numpy's type string for this type in the given byte order, as
    /// `dtype.str` gives it: `<f8` or `>f8`, and `|` where byte order does
    /// not apply (`|u1`, `|b1`, `|S4`). `descr(false)` is what `np.save`
    /// writes on a little-endian machine.
    pub fn descr(self, big_endian: bool) -> String {
        let code = match self {
            ElementType::F32 | ElementType::F64 | ElementType::F16 => 'f',
            ElementType::I8 | ElementType::I16 | ElementType::I32 | ElementType::I64 => 'i',
            ElementType::U8 | ElementType::U16 | ElementType::U32 | ElementType::U64 => 'u',
            ElementType::Bool => 'b',
            ElementType::Bytes(_) => 'S',
            ElementType::Unicode(_) => 'U',
        };
        let size = match self {
            ElementType::Unicode(width) => width,
            _ => self.item_size(),
        };
        let order = if matches!(self, ElementType::Bytes(_))
            || (self.item_size() == 1 && !matches!(self, ElementType::Unicode(_)))
        {
            '|'
        } else if big_endian {
            '>'
        } else {
            '<'
        };
        format!("{order}{code}{size}")
    }

    /// Bytes of data an array of this type and `shape` holds.
    ///
    /// Errors: [`RawArrayError::Overflow`] when that does not fit in a
    /// `usize`.
    pub fn data_bytes(self, shape: &[usize]) -> Result<usize, RawArrayError> {
        // Multiplied in the order `Array::len` does, so that it cannot
        // overflow on an array this accepts.
        shape
            .iter()
            .try_fold(1usize, |n, &d| n.checked_mul(d))
            .and_then(|n| n.checked_mul(self.item_size()))
            .ok_or_else(|| RawArrayError::Overflow {
                shape: shape.to_vec(),
            })
    }

    /// Decodes C-ordered raw data whose length is a multiple of the item
    /// size.
    fn decode(self, big_endian: bool, raw: &[u8]) -> ArrayData {
        let big = big_endian;
        match self {
            ElementType::F32 => {
                ArrayData::F32(numbers(raw, big, f32::from_le_bytes, f32::from_be_bytes))
            }
            ElementType::F64 => {
                ArrayData::F64(numbers(raw, big, f64::from_le_bytes, f64::from_be_bytes))
            }
            ElementType::I8 => ArrayData::I8(raw.iter().map(|&b| b as i8).collect()),
            ElementType::I16 => {
                ArrayData::I16(numbers(raw, big, i16::from_le_bytes, i16::from_be_bytes))
            }
            ElementType::I32 => {
                ArrayData::I32(numbers(raw, big, i32::from_le_bytes, i32::from_be_bytes))
            }
            ElementType::I64 => {
                ArrayData::I64(numbers(raw, big, i64::from_le_bytes, i64::from_be_bytes))
            }
            ElementType::U8 => ArrayData::U8(raw.to_vec()),
            ElementType::U16 => {
                ArrayData::U16(numbers(raw, big, u16::from_le_bytes, u16::from_be_bytes))
            }
            ElementType::U32 => {
                ArrayData::U32(numbers(raw, big, u32::from_le_bytes, u32::from_be_bytes))
            }
            ElementType::U64 => {
                ArrayData::U64(numbers(raw, big, u64::from_le_bytes, u64::from_be_bytes))
            }
            // numpy reads any non-zero byte as True.
            ElementType::Bool => ArrayData::Bool(raw.iter().map(|&b| b != 0).collect()),
            ElementType::Bytes(width) => ArrayData::Bytes {
                width,
                data: raw.to_vec(),
            },
            ElementType::Unicode(width) => ArrayData::Unicode {
                width,
                data: numbers(raw, big, u32::from_le_bytes, u32::from_be_bytes),
            },
            ElementType::F16 => ArrayData::F32(numbers(
                raw,
                big,
                |b| f16_to_f32(u16::from_le_bytes(b)),
                |b| f16_to_f32(u16::from_be_bytes(b)),
            )),
        }
    }
}

/// An IEEE 754 binary16 value widened to f32, which holds every half
/// exactly: subnormals become normal f32s, infinities and NaNs stay so.
fn f16_to_f32(bits: u16) -> f32 {
    let sign = u32::from(bits >> 15) << 31;
    let exponent = u32::from((bits >> 10) & 0x1F);
    let mantissa = u32::from(bits & 0x3FF);
    let magnitude = match (exponent, mantissa) {
        (0, 0) => 0,
        // Subnormal: mantissa · 2^-24, exact in f32.
        (0, m) => {
            let value = (m as f32) * 2f32.powi(-24);
            return if sign == 0 { value } else { -value };
        }
        (0x1F, m) => 0x7F80_0000 | (m << 13),
        (e, m) => ((e + 127 - 15) << 23) | (m << 13),
    };
    f32::from_bits(sign | magnitude)
}

/// Decodes `N`-byte numbers; a trailing partial item cannot occur, as
/// [`Array::from_raw`] checked the length.
fn numbers<const N: usize, T>(
    raw: &[u8],
    big_endian: bool,
    le: fn([u8; N]) -> T,
    be: fn([u8; N]) -> T,
) -> Vec<T> {
    raw.chunks_exact(N)
        .map(|chunk| {
            let bytes: [u8; N] = chunk.try_into().expect("chunks_exact yields N bytes");
            if big_endian {
                be(bytes)
            } else {
                le(bytes)
            }
        })
        .collect()
}

/// Reorders Fortran-ordered (first index fastest) items of `size` bytes into
/// C order (last index fastest). `raw` holds exactly `product(shape)` items
/// and `size` is not zero.
fn fortran_to_c(raw: &[u8], shape: &[usize], size: usize) -> Vec<u8> {
    // Item stride of each axis in the Fortran layout.
    let strides: Vec<usize> = shape
        .iter()
        .scan(1usize, |stride, &d| {
            let s = *stride;
            *stride *= d;
            Some(s)
        })
        .collect();
    let mut out = Vec::with_capacity(raw.len());
    let mut index = vec![0usize; shape.len()];
    // The Fortran item of the current C-order index, kept up to date as the
    // index advances rather than recomputed from all axes.
    let mut item = 0usize;
    for _ in 0..raw.len() / size {
        let start = item * size;
        out.extend_from_slice(
            raw.get(start..start + size)
                .expect("the item index is within the checked shape"),
        );
        // Advance the C-order index: last axis fastest.
        for ((i, &d), &stride) in index.iter_mut().zip(shape).zip(&strides).rev() {
            *i += 1;
            item += stride;
            if *i < d {
                break;
            }
            item -= stride * d;
            *i = 0;
        }
    }
    out
}

impl Array {
    /// Builds an array from numpy's raw data bytes: `bytes` holds
    /// `product(shape)` items of `element`, big- or little-endian, in
    /// Fortran (first index fastest) or C order. The result is C-ordered
    /// and native, as [`Array`] requires.
    ///
    /// Errors: [`RawArrayError::Overflow`] when the shape's size does not
    /// fit in a `usize`; [`RawArrayError::Size`] when `bytes` is not exactly
    /// that size.
    pub fn from_raw(
        shape: Vec<usize>,
        element: ElementType,
        big_endian: bool,
        fortran_order: bool,
        bytes: &[u8],
    ) -> Result<Array, RawArrayError> {
        let expected = element.data_bytes(&shape)?;
        if bytes.len() != expected {
            return Err(RawArrayError::Size {
                shape,
                element,
                big_endian,
                expected,
                found: bytes.len(),
            });
        }
        // Fortran and C order differ only where two axes are longer than
        // one. Empty data (a zero dimension, or zero-width strings whose
        // shape may be vast) has nothing to reorder.
        let reorder =
            fortran_order && shape.iter().filter(|&&d| d > 1).count() > 1 && !bytes.is_empty();
        let data = if reorder {
            element.decode(
                big_endian,
                &fortran_to_c(bytes, &shape, element.item_size()),
            )
        } else {
            element.decode(big_endian, bytes)
        };
        Ok(Array { shape, data })
    }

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
            ArrayData::Unicode { width, .. } => format!("<U{width}"),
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
            ArrayData::Bytes { .. } | ArrayData::Unicode { .. } => return None,
        })
    }

    /// The elements as text, for byte (`S`) and unicode (`U`) strings;
    /// `None` for other dtypes. numpy's rule applies: trailing NULs are
    /// padding and dropped. Bytes are read as UTF-8, and bytes or code
    /// points that are no text become U+FFFD.
    pub fn strings(&self) -> Option<Vec<String>> {
        match &self.data {
            ArrayData::Bytes { width, data } => Some(if *width == 0 {
                vec![String::new(); self.len()]
            } else {
                data.chunks(*width)
                    .map(|item| {
                        let end = item.iter().rposition(|&b| b != 0).map_or(0, |k| k + 1);
                        String::from_utf8_lossy(&item[..end]).into_owned()
                    })
                    .collect()
            }),
            ArrayData::Unicode { width, data } => Some(if *width == 0 {
                vec![String::new(); self.len()]
            } else {
                data.chunks(*width)
                    .map(|item| {
                        let end = item.iter().rposition(|&c| c != 0).map_or(0, |k| k + 1);
                        item[..end]
                            .iter()
                            .map(|&c| char::from_u32(c).unwrap_or(char::REPLACEMENT_CHARACTER))
                            .collect()
                    })
                    .collect()
            }),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const EVERY_TYPE: [ElementType; 13] = [
        ElementType::F32,
        ElementType::F64,
        ElementType::I8,
        ElementType::I16,
        ElementType::I32,
        ElementType::I64,
        ElementType::U8,
        ElementType::U16,
        ElementType::U32,
        ElementType::U64,
        ElementType::Bool,
        ElementType::Bytes(4),
        ElementType::Bytes(0),
    ];

    /// Splits a type string such as `<f8` into its three parts.
    fn parse(descr: &str) -> Result<(ElementType, bool), UnsupportedElement> {
        let mut chars = descr.chars();
        let order = chars.next().unwrap();
        let code = chars.next().unwrap();
        ElementType::parse(order, code, chars.as_str())
    }

    #[test]
    fn descr_parses_back_to_the_same_type_and_order() {
        for element in EVERY_TYPE {
            for big_endian in [false, true] {
                let descr = element.descr(big_endian);
                let (parsed, big) = parse(&descr).unwrap();
                assert_eq!(parsed, element, "{descr}");
                // `|` types have no byte order: they parse as native.
                let expected = if descr.starts_with('|') {
                    cfg!(target_endian = "big")
                } else {
                    big_endian
                };
                assert_eq!(big, expected, "{descr}");
                assert_eq!(parsed.item_size(), descr[2..].parse::<usize>().unwrap());
            }
        }
        assert_eq!(ElementType::F64.descr(false), "<f8");
        assert_eq!(ElementType::I32.descr(true), ">i4");
        assert_eq!(ElementType::U8.descr(true), "|u1");
        assert_eq!(ElementType::Bool.descr(false), "|b1");
        assert_eq!(ElementType::Bytes(4).descr(true), "|S4");
        assert_eq!(
            parse("=a3"),
            Ok((ElementType::Bytes(3), cfg!(target_endian = "big")))
        );
    }

    #[test]
    fn unsupported_types_say_what_they_are() {
        let reason = |descr| parse(descr).unwrap_err().to_string();
        assert_eq!(reason("|Sx"), "byte-string width is not a number");
        assert_eq!(reason("<U"), "unicode width is not a number");
        assert_eq!(reason("|O8"), "object arrays need pickle");
        assert_eq!(reason("<c8"), "complex numbers are not supported");
        assert_eq!(reason("<M8"), "datetimes are not supported");
        assert_eq!(reason("|V8"), "void/structured dtypes are not supported");
        // A known code in a size numpy has but ArrayData does not, or a size
        // spelled other than numpy writes it.
        assert_eq!(reason("<f16"), "unknown type code");
        assert_eq!(reason("<i3"), "unknown type code");
        assert_eq!(reason("<f08"), "unknown type code");
        assert_eq!(reason("!f8"), "unknown byte order");
        assert_eq!(
            UnsupportedElement::Complex.reason(),
            UnsupportedElement::Complex.to_string()
        );
    }

    #[test]
    fn element_type_of_data_matches_its_dtype_name() {
        let data = [
            ArrayData::F32(vec![]),
            ArrayData::F64(vec![]),
            ArrayData::I8(vec![]),
            ArrayData::I16(vec![]),
            ArrayData::I32(vec![]),
            ArrayData::I64(vec![]),
            ArrayData::U8(vec![]),
            ArrayData::U16(vec![]),
            ArrayData::U32(vec![]),
            ArrayData::U64(vec![]),
            ArrayData::Bool(vec![]),
            ArrayData::Bytes {
                width: 4,
                data: vec![],
            },
        ];
        for (data, element) in data.into_iter().zip(EVERY_TYPE) {
            assert_eq!(ElementType::of(&data), element);
            // Decoding no bytes gives back the same variant.
            assert_eq!(element.decode(false, &[]), data);
        }
    }

    #[test]
    fn big_endian_bytes_are_swapped() {
        let array = |element, big_endian, bytes: &[u8]| {
            Array::from_raw(vec![2], element, big_endian, false, bytes)
                .unwrap()
                .data
        };
        // 0x0102 and 0xFFFE, each written both ways.
        assert_eq!(
            array(ElementType::U16, true, &[1, 2, 0xFF, 0xFE]),
            ArrayData::U16(vec![0x0102, 0xFFFE])
        );
        assert_eq!(
            array(ElementType::U16, false, &[2, 1, 0xFE, 0xFF]),
            ArrayData::U16(vec![0x0102, 0xFFFE])
        );
        let mut be = Vec::new();
        let mut le = Vec::new();
        for x in [1.5f64, -2.25e-300] {
            be.extend_from_slice(&x.to_be_bytes());
            le.extend_from_slice(&x.to_le_bytes());
        }
        assert_eq!(
            array(ElementType::F64, true, &be),
            ArrayData::F64(vec![1.5, -2.25e-300])
        );
        assert_eq!(
            array(ElementType::F64, false, &le),
            ArrayData::F64(vec![1.5, -2.25e-300])
        );
        // -2 as a big-endian i32 is FF FF FF FE.
        assert_eq!(
            array(
                ElementType::I32,
                true,
                &[0, 0, 0, 7, 0xFF, 0xFF, 0xFF, 0xFE]
            ),
            ArrayData::I32(vec![7, -2])
        );
        // One-byte types and strings are the same either way; any non-zero
        // byte is True, as in numpy.
        assert_eq!(
            array(ElementType::I8, true, &[0x80, 0x7F]),
            ArrayData::I8(vec![-128, 127])
        );
        assert_eq!(
            array(ElementType::Bool, true, &[0, 2]),
            ArrayData::Bool(vec![false, true])
        );
        assert_eq!(
            array(ElementType::Bytes(2), true, b"abcd"),
            ArrayData::Bytes {
                width: 2,
                data: b"abcd".to_vec()
            }
        );
    }

    #[test]
    fn fortran_order_is_reordered_to_c_order() {
        // Each byte holds its own position in the Fortran data, so the C
        // data lists where each C element came from. Shape (2, 3): Fortran
        // data is column by column, [a00 a10 a01 a11 a02 a12], so C element
        // (i, j) sits at i + 2 j.
        let positions = |shape: &[usize]| {
            let count: usize = shape.iter().product();
            let bytes: Vec<u8> = (0..count as u8).collect();
            Array::from_raw(shape.to_vec(), ElementType::U8, false, true, &bytes)
                .unwrap()
                .data
        };
        assert_eq!(positions(&[2, 3]), ArrayData::U8(vec![0, 2, 4, 1, 3, 5]));
        assert_eq!(positions(&[3]), ArrayData::U8(vec![0, 1, 2]));
        assert_eq!(positions(&[2, 1, 2]), ArrayData::U8(vec![0, 2, 1, 3]));
        // Shape (2, 3, 2): C element (i, j, k) sits at i + 2 j + 6 k.
        assert_eq!(
            positions(&[2, 3, 2]),
            ArrayData::U8(vec![0, 6, 2, 8, 4, 10, 1, 7, 3, 9, 5, 11])
        );
        assert_eq!(positions(&[0, 3]), ArrayData::U8(vec![]));

        // Multi-byte items move whole, and are swapped as well: shape (3, 2)
        // of big-endian u16 holding 0..6 in Fortran order.
        let fortran: Vec<u8> = [0u16, 2, 4, 1, 3, 5]
            .iter()
            .flat_map(|v| v.to_be_bytes())
            .collect();
        assert_eq!(
            Array::from_raw(vec![3, 2], ElementType::U16, true, true, &fortran)
                .unwrap()
                .data,
            ArrayData::U16(vec![0, 1, 2, 3, 4, 5])
        );
        // Strings of shape (2, 2), Fortran order: "ab" "cd" are column 0.
        assert_eq!(
            Array::from_raw(vec![2, 2], ElementType::Bytes(2), false, true, b"abcdefgh")
                .unwrap()
                .data,
            ArrayData::Bytes {
                width: 2,
                data: b"abefcdgh".to_vec()
            }
        );
        // Zero-width strings of a vast shape hold no bytes, so nothing is
        // reordered (which would take 2^32 steps).
        let vast = Array::from_raw(vec![65536, 65536], ElementType::Bytes(0), false, true, &[]);
        assert_eq!(vast.unwrap().len(), 1 << 32);
    }

    #[test]
    fn wrong_sizes_give_exact_messages() {
        let error = |shape: &[usize], element, big_endian, bytes: &[u8]| {
            Array::from_raw(shape.to_vec(), element, big_endian, false, bytes)
                .unwrap_err()
                .to_string()
        };
        assert_eq!(
            error(&[2, 3], ElementType::F64, false, &[0; 40]),
            "shape [2, 3] of <f8 needs 48 data bytes, found 40"
        );
        assert_eq!(
            error(&[2], ElementType::I32, true, &[0; 9]),
            "shape [2] of >i4 needs 8 data bytes, found 9"
        );
        assert_eq!(
            error(&[], ElementType::Bytes(3), false, b""),
            "shape [] of |S3 needs 3 data bytes, found 0"
        );
        // The element count fits, the byte count does not.
        assert_eq!(
            error(&[1 << 62], ElementType::F32, false, &[]),
            "shape [4611686018427387904] overflows the address space"
        );
        assert_eq!(
            ElementType::F64.data_bytes(&[1 << 40, 1 << 40]),
            Err(RawArrayError::Overflow {
                shape: vec![1 << 40, 1 << 40]
            })
        );
        assert_eq!(ElementType::F64.data_bytes(&[]), Ok(8));
        assert_eq!(ElementType::I16.data_bytes(&[3, 0]), Ok(0));
    }

    #[test]
    fn unicode_strings_decode_in_either_byte_order_and_strip_padding() {
        // "smplx2020" in a <U9 and "neutral" padded to <U9: UCS-4 code
        // points, little- then big-endian.
        let ucs4 = |text: &str, width: usize, big: bool| -> Vec<u8> {
            let mut points: Vec<u32> = text.chars().map(u32::from).collect();
            points.resize(width, 0);
            points
                .iter()
                .flat_map(|p| {
                    if big {
                        p.to_be_bytes()
                    } else {
                        p.to_le_bytes()
                    }
                })
                .collect()
        };
        for big in [false, true] {
            let mut raw = ucs4("smplx2020", 9, big);
            raw.extend(ucs4("neutral", 9, big));
            let array =
                Array::from_raw(vec![2], ElementType::Unicode(9), big, false, &raw).unwrap();
            assert_eq!(array.dtype_name(), "<U9");
            assert_eq!(array.strings().unwrap(), ["smplx2020", "neutral"]);
            assert_eq!(array.to_f64(), None);
        }
        assert_eq!(parse("<U9"), Ok((ElementType::Unicode(9), false)));
        assert_eq!(parse(">U7"), Ok((ElementType::Unicode(7), true)));
        assert_eq!(ElementType::Unicode(9).item_size(), 36);
        assert_eq!(ElementType::Unicode(9).descr(false), "<U9");
        assert_eq!(ElementType::Unicode(9).descr(true), ">U9");
        // Zero width: no bytes, one empty string per element.
        let empty = Array::from_raw(vec![3], ElementType::Unicode(0), false, false, &[]).unwrap();
        assert_eq!(empty.strings().unwrap(), ["", "", ""]);
        // A lone surrogate and a value past U+10FFFF are no `char`.
        let bad = Array {
            shape: vec![],
            data: ArrayData::Unicode {
                width: 3,
                data: vec![0x41, 0xD800, 0x11_0000],
            },
        };
        assert_eq!(bad.strings().unwrap(), ["A\u{FFFD}\u{FFFD}"]);
        // Byte strings: inner NULs stay, trailing ones go; bad UTF-8 is U+FFFD.
        let bytes = Array {
            shape: vec![2],
            data: ArrayData::Bytes {
                width: 4,
                data: b"a\0b\0\xffx\0\0".to_vec(),
            },
        };
        assert_eq!(bytes.strings().unwrap(), ["a\0b", "\u{FFFD}x"]);
        assert_eq!(
            Array {
                shape: vec![],
                data: ArrayData::F32(vec![1.0])
            }
            .strings(),
            None
        );
    }

    #[test]
    fn half_floats_widen_exactly() {
        // 0x3C00 = 1, 0xC000 = -2, 0x7BFF = 65504 (largest), 0x0001 =
        // 2^-24 (smallest subnormal), 0x8000 = -0, 0x7C00 = inf, 0x3555 =
        // 0.333251953125 (1 + 341/1024) / 4.
        let bits: [u16; 7] = [0x3C00, 0xC000, 0x7BFF, 0x0001, 0x8000, 0x7C00, 0x3555];
        let raw: Vec<u8> = bits.iter().flat_map(|b| b.to_le_bytes()).collect();
        let (element, big) = parse("<f2").unwrap();
        assert_eq!(element.item_size(), 2);
        assert_eq!(element.descr(false), "<f2");
        let array = Array::from_raw(vec![7], element, big, false, &raw).unwrap();
        let ArrayData::F32(values) = &array.data else {
            panic!("half floats decode to f32: {:?}", array.data);
        };
        assert_eq!(&values[..3], &[1.0, -2.0, 65504.0],);
        assert_eq!(values[3], 2f32.powi(-24));
        assert!(values[4] == 0.0 && values[4].is_sign_negative());
        assert_eq!(values[5], f32::INFINITY);
        assert_eq!(values[6], 0.333_251_95);
        let be: Vec<u8> = bits.iter().flat_map(|b| b.to_be_bytes()).collect();
        assert_eq!(
            Array::from_raw(vec![7], element, true, false, &be).unwrap(),
            array
        );
        // NaN stays NaN.
        let nan = Array::from_raw(vec![], element, false, false, &0x7E00u16.to_le_bytes()).unwrap();
        assert!(matches!(&nan.data, ArrayData::F32(v) if v[0].is_nan()));
    }
}
