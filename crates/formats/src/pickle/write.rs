//! Writing pickles: protocol 2, as CPython and numpy write it (see the
//! module doc of [`super`]).

use std::borrow::Cow;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

use crate::array::{Array, ArrayData, ElementType};

use super::opcodes::*;
use super::{Value, MAX_DEPTH};

/// Why a [`Value`] cannot be written as a pickle.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PickleWriteErrorKind {
    /// A [`Value::Opaque`]: a reference to Python code whose data was
    /// dropped when it was read.
    #[error("opaque object {module}.{name} stands for Python code, not data")]
    Opaque { module: String, name: String },
    /// A list, dict, set or array as a dict key or set item: `pickle.load`
    /// would fail on it.
    #[error("a {0} cannot be a dict key or set item: Python cannot hash it")]
    Unhashable(&'static str),
    /// The array's data does not fit its shape.
    #[error(
        "array of shape {shape:?} and dtype {dtype} needs {expected} data bytes, holds {found}"
    )]
    ArraySize {
        shape: Vec<usize>,
        dtype: String,
        expected: usize,
        found: usize,
    },
    /// The array's byte size does not fit numpy's signed 64-bit sizes.
    #[error("array shape {0:?} is too large for numpy")]
    ShapeOverflow(Vec<usize>),
    /// `|S0`: numpy makes no arrays of zero-width strings.
    #[error("zero-width byte strings (|S0) are not a numpy array dtype")]
    ZeroWidthBytes,
    /// A `U` array: the writer has no unicode dtype (store text as a `str`).
    #[error("unicode arrays (<U) are not written; store the text as a str")]
    Unicode,
    /// More than [`MAX_DEPTH`] containers nested, which [`parse`] refuses.
    #[error("nesting deeper than {0} levels")]
    TooDeep(usize),
    /// A str, or bytes (written as latin-1 text), whose UTF-8 form does not
    /// fit BINUNICODE's 4-byte length.
    #[error("{what} of {len} UTF-8 bytes does not fit protocol 2 (4 GiB at most)")]
    TooLong { what: &'static str, len: usize },
}

/// A value that cannot be pickled, or a pickle file that cannot be written.
#[derive(Debug, thiserror::Error)]
pub enum PickleWriteError {
    /// `at` says where in the value, as Python indexing from `value`:
    /// `value["losses"]["loss"]`, `value[2]` (of a list or tuple),
    /// `value[key 0]` (the first key of a dict itself), `value[item 1]` (of
    /// a set). `file` is the file [`write()`] was asked for; nothing was
    /// created.
    #[error("{}cannot pickle {at}: {kind}", file_prefix(.file.as_deref()))]
    Value {
        file: Option<PathBuf>,
        at: String,
        kind: PickleWriteErrorKind,
    },
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

fn file_prefix(file: Option<&Path>) -> String {
    file.map(|f| format!("{}: ", f.display()))
        .unwrap_or_default()
}

/// Serialises a value as a protocol-2 pickle, as Python 3's `pickle.dump(v,
/// f, protocol=2)` writes it, which CPython's `pickle.load` (with numpy
/// 1.x or 2.x installed for arrays) reads back as the same dicts, lists,
/// tuples, sets, `str`, `bytes`, `int`s, `float`s (bit for bit, NaNs
/// included), bools, `None` and C-ordered, little-endian `numpy.ndarray`s.
/// [`parse`] reads it back equal, except that a top-level list of exactly
/// one dict is unwrapped by [`parse`] as it always is.
///
/// - A 0-d array (empty shape) is written as a 0-d `ndarray`, as SHOW's
///   `focal_length` is, not as a numpy scalar.
/// - Arrays are written as numpy does at protocol 2:
///   `numpy.core.multiarray._reconstruct(numpy.ndarray, (0,), b'b')` and
///   `BUILD (1, shape, dtype, False, data)`, the dtype being
///   `numpy.dtype('f4', False, True)` with `BUILD (3, '<', None, None,
///   None, -1, -1, 0)` (`'|'` and, for `S<n>`, `n, 1` where numpy writes
///   them). The `numpy.core` module name is what numpy 1.x has and numpy
///   2.x still reads, without a warning.
/// - `bytes` (array data included) are `_codecs.encode(<latin-1 text>,
///   'latin1')`, Python 3's form at protocol 2, which has no bytes opcode;
///   `b''` is `__builtin__.bytes()`, as CPython writes it.
/// - A set is `__builtin__.set([items])`, as CPython writes it.
/// - Written once and then memoized (`BINPUT`/`BINGET`): each global,
///   `'latin1'`, each dtype, and the objects CPython keeps as singletons
///   (`''` and one-character latin-1 `str`s, `b''` and one-byte `bytes`).
///   These are what CPython's pickler, which memoizes by identity, shares
///   when it dumps the same values (as loaded from us, arrays rebuilt with
///   canonical dtypes), so after `pickletools.optimize` (which drops unused
///   `BINPUT`s and renumbers) the output equals CPython's own protocol-2
///   dump byte for byte (tested with numpy 2, whose `numpy._core` module
///   name is put back to `numpy.core` for the comparison).
/// - Keys that are equal in Python (`1`, `1.0` and `True`; a repeated
///   key) are all written; `pickle.load` keeps the last value, as
///   [`Value::get`] does.
///
/// Opcodes written: `PROTO 2`, `NONE`, `NEWTRUE`, `NEWFALSE`, `BININT1`,
/// `BININT2`, `BININT`, `LONG1`, `BINFLOAT`, `BINUNICODE`, `EMPTY_TUPLE`,
/// `TUPLE1..3`, `MARK`+`TUPLE`, `EMPTY_LIST`, `APPEND`, `APPENDS`,
/// `EMPTY_DICT`, `SETITEM`, `SETITEMS` (in batches of 1000, and `APPEND`
/// or `SETITEM` only for a lone item, as CPython's `_pickle` writes them),
/// `GLOBAL`, `REDUCE`, `BUILD`, `BINPUT`/`LONG_BINPUT`,
/// `BINGET`/`LONG_BINGET`, `STOP`.
///
/// Errors ([`PickleWriteError::Value`], naming where): a [`Value::Opaque`];
/// an unhashable dict key or set item (list, dict, set, array, or a tuple
/// holding one); an array whose data does not fit its shape, whose byte
/// size exceeds `i64`, or of `|S0`; nesting deeper than [`MAX_DEPTH`]; a
/// str or bytes of 4 GiB or more in UTF-8.
pub fn to_bytes(value: &Value) -> Result<Vec<u8>, PickleWriteError> {
    let mut writer = Writer {
        out: vec![PROTO, 2],
        memo: HashMap::new(),
        path: Vec::new(),
    };
    writer.value(value, 0, false)?;
    writer.out.push(STOP);
    Ok(writer.out)
}

/// Writes `value` as a protocol-2 pickle file (see [`to_bytes`]): to a
/// temporary file beside `path`, synced, then renamed over `path`, so a
/// killed run never leaves a partial file.
///
/// Errors: [`PickleWriteError::Value`] (with `file` set) before anything is
/// created; [`PickleWriteError::Io`] naming `path`.
pub fn write(path: &Path, value: &Value) -> Result<(), PickleWriteError> {
    use std::io::Write as _;
    let bytes = to_bytes(value).map_err(|error| match error {
        PickleWriteError::Value { at, kind, .. } => PickleWriteError::Value {
            file: Some(path.to_path_buf()),
            at,
            kind,
        },
        other => other,
    })?;
    let io = |source| PickleWriteError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut temp = crate::atomic::temp_beside(path).map_err(io)?;
    temp.write_all(&bytes).map_err(io)?;
    temp.as_file().sync_all().map_err(io)?;
    temp.persist(path).map_err(|e| io(e.error))?;
    Ok(())
}

/// An object written once and then fetched from the memo: what CPython's
/// pickler (whose memo goes by object identity) shares too.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
enum Shared {
    Global(&'static str, &'static str),
    /// The `'latin1'` argument of `_codecs.encode` (one interned constant).
    Latin1,
    /// A built `numpy.dtype`, by its type string (`<f4`): numpy arrays of
    /// one type share one dtype object.
    Dtype(String),
    /// `''` or a one-character latin-1 `str`: CPython singletons.
    Str(String),
    /// `b''` or one-byte `bytes` (numpy's `b'b'` among them): CPython
    /// singletons.
    Bytes(Vec<u8>),
}

/// One step of the way from the root to a value, for error messages.
enum Step<'v> {
    /// Item of a list or tuple.
    Index(usize),
    /// The `n`th key of a dict itself.
    Key(usize),
    /// The value under the `n`th key of a dict.
    Under(&'v Value, usize),
    /// The `n`th item of a set.
    Item(usize),
}

/// Python's `repr` of a key, where it is short and plain.
fn key_text(key: &Value) -> Option<String> {
    Some(match key {
        Value::Str(s) => format!("{s:?}"),
        Value::Int(i) => i.to_string(),
        Value::Bool(b) => if *b { "True" } else { "False" }.into(),
        Value::None => "None".into(),
        _ => return None,
    })
}

/// CPython's batch size for APPENDS and SETITEMS.
const BATCH: usize = 1000;

struct Writer<'v> {
    out: Vec<u8>,
    /// Memo index of each shared object written so far.
    memo: HashMap<Shared, u32>,
    /// Where the value being written sits, from the root.
    path: Vec<Step<'v>>,
}

impl<'v> Writer<'v> {
    fn fail(&self, kind: PickleWriteErrorKind) -> PickleWriteError {
        let mut at = String::from("value");
        for step in &self.path {
            match step {
                Step::Index(i) => at.push_str(&format!("[{i}]")),
                Step::Key(n) => at.push_str(&format!("[key {n}]")),
                Step::Under(key, n) => match key_text(key) {
                    Some(text) => at.push_str(&format!("[{text}]")),
                    None => at.push_str(&format!("[value of key {n}]")),
                },
                Step::Item(n) => at.push_str(&format!("[item {n}]")),
            }
        }
        PickleWriteError::Value {
            file: None,
            at,
            kind,
        }
    }

    /// Writes `value`, which sits inside `depth` containers; `key`: it is
    /// (part of) a dict key or set item, so must be hashable.
    fn value(&mut self, value: &'v Value, depth: usize, key: bool) -> Result<(), PickleWriteError> {
        use PickleWriteErrorKind as W;
        let container = matches!(
            value,
            Value::List(_) | Value::Tuple(_) | Value::Dict(_) | Value::Set(_)
        );
        // As `parse` counts: the deepest value it reads sits inside
        // MAX_DEPTH - 1 containers.
        if container && depth >= MAX_DEPTH {
            return Err(self.fail(W::TooDeep(MAX_DEPTH)));
        }
        if key
            && matches!(
                value,
                Value::List(_) | Value::Dict(_) | Value::Set(_) | Value::Array(_)
            )
        {
            return Err(self.fail(W::Unhashable(value.kind())));
        }
        match value {
            Value::None => self.out.push(NONE),
            Value::Bool(b) => self.out.push(if *b { NEWTRUE } else { NEWFALSE }),
            Value::Int(i) => self.int(*i),
            Value::Float(f) => {
                self.out.push(BINFLOAT);
                self.out.extend_from_slice(&f.to_be_bytes());
            }
            Value::Str(s) => {
                let result = self.text(s, "str");
                result.map_err(|kind| self.fail(kind))?;
            }
            Value::Bytes(b) => {
                let result = self.bytes(b);
                result.map_err(|kind| self.fail(kind))?;
            }
            Value::Tuple(items) => {
                if items.is_empty() {
                    self.out.push(EMPTY_TUPLE);
                    return Ok(());
                }
                if items.len() > 3 {
                    self.out.push(MARK);
                }
                for (i, item) in items.iter().enumerate() {
                    self.path.push(Step::Index(i));
                    self.value(item, depth + 1, key)?;
                    self.path.pop();
                }
                self.out.push(match items.len() {
                    1 => TUPLE1,
                    2 => TUPLE2,
                    3 => TUPLE3,
                    _ => TUPLE,
                });
            }
            Value::List(items) => {
                self.out.push(EMPTY_LIST);
                self.appends(items, depth, false, Step::Index)?;
            }
            Value::Set(items) => {
                self.global("__builtin__", "set");
                self.out.push(EMPTY_LIST);
                self.appends(items, depth, true, Step::Item)?;
                self.out.extend_from_slice(&[TUPLE1, REDUCE]);
            }
            Value::Dict(pairs) => {
                // Batched as lists are (see `appends`).
                self.out.push(EMPTY_DICT);
                let lone = pairs.len() == 1;
                for (batch, chunk) in pairs.chunks(BATCH).enumerate() {
                    if !lone {
                        self.out.push(MARK);
                    }
                    for (j, (k, v)) in chunk.iter().enumerate() {
                        let n = batch * BATCH + j;
                        self.path.push(Step::Key(n));
                        self.value(k, depth + 1, true)?;
                        self.path.pop();
                        self.path.push(Step::Under(k, n));
                        self.value(v, depth + 1, false)?;
                        self.path.pop();
                    }
                    self.out.push(if lone { SETITEM } else { SETITEMS });
                }
            }
            Value::Array(array) => {
                let result = self.array(array);
                result.map_err(|kind| self.fail(kind))?;
            }
            Value::Opaque { module, name } => {
                return Err(self.fail(W::Opaque {
                    module: module.clone(),
                    name: name.clone(),
                }))
            }
        }
        Ok(())
    }

    /// The items of a list just written, as CPython's `_pickle` batches
    /// them: a lone item with APPEND; otherwise each batch of up to 1000,
    /// even a last one of one item, between MARK and APPENDS.
    fn appends(
        &mut self,
        items: &'v [Value],
        depth: usize,
        key: bool,
        step: fn(usize) -> Step<'v>,
    ) -> Result<(), PickleWriteError> {
        let lone = items.len() == 1;
        for (batch, chunk) in items.chunks(BATCH).enumerate() {
            if !lone {
                self.out.push(MARK);
            }
            for (j, item) in chunk.iter().enumerate() {
                self.path.push(step(batch * BATCH + j));
                self.value(item, depth + 1, key)?;
                self.path.pop();
            }
            self.out.push(if lone { APPEND } else { APPENDS });
        }
        Ok(())
    }

    /// An int as CPython's `save_long` writes it at protocol 2.
    fn int(&mut self, v: i64) {
        if let Ok(b) = u8::try_from(v) {
            self.out.extend_from_slice(&[BININT1, b]);
        } else if let Ok(w) = u16::try_from(v) {
            self.out.push(BININT2);
            self.out.extend_from_slice(&w.to_le_bytes());
        } else if let Ok(i) = i32::try_from(v) {
            self.out.push(BININT);
            self.out.extend_from_slice(&i.to_le_bytes());
        } else {
            // The shortest little-endian two's complement, as
            // pickle.encode_long: drop top bytes that only repeat the sign.
            let bytes = v.to_le_bytes();
            let mut len = bytes.len();
            while len > 1 {
                let (last, prev) = (bytes[len - 1], bytes[len - 2]);
                let redundant =
                    (last == 0x00 && prev & 0x80 == 0) || (last == 0xff && prev & 0x80 != 0);
                if !redundant {
                    break;
                }
                len -= 1;
            }
            self.out.extend_from_slice(&[LONG1, len as u8]);
            self.out.extend_from_slice(&bytes[..len]);
        }
    }

    /// BINUNICODE: a 4-byte length and UTF-8; shared if a CPython
    /// singleton.
    fn text(&mut self, s: &str, what: &'static str) -> Result<(), PickleWriteErrorKind> {
        let mut chars = s.chars();
        let singleton = match (chars.next(), chars.next()) {
            (None, _) => true,
            (Some(c), None) => u32::from(c) < 256,
            _ => false,
        };
        if singleton {
            return self.shared(Shared::Str(s.to_owned()), |w| w.text_once(s, what));
        }
        self.text_once(s, what)
    }

    fn text_once(&mut self, s: &str, what: &'static str) -> Result<(), PickleWriteErrorKind> {
        let len = u32::try_from(s.len())
            .map_err(|_| PickleWriteErrorKind::TooLong { what, len: s.len() })?;
        self.out.push(BINUNICODE);
        self.out.extend_from_slice(&len.to_le_bytes());
        self.out.extend_from_slice(s.as_bytes());
        Ok(())
    }

    /// `bytes` as CPython writes them at protocol 2; shared if a CPython
    /// singleton.
    fn bytes(&mut self, b: &[u8]) -> Result<(), PickleWriteErrorKind> {
        match b {
            [] => self.shared(Shared::Bytes(Vec::new()), |w| {
                w.global("__builtin__", "bytes");
                w.out.extend_from_slice(&[EMPTY_TUPLE, REDUCE]);
                Ok(())
            }),
            [x] => self.shared(Shared::Bytes(b.to_vec()), |w| {
                w.global("_codecs", "encode");
                w.text(&char::from(*x).to_string(), "str")?;
                w.shared(Shared::Latin1, |w| w.text_once("latin1", "str"))?;
                w.out.extend_from_slice(&[TUPLE2, REDUCE]);
                Ok(())
            }),
            _ => self.latin1_bytes(b),
        }
    }

    /// `_codecs.encode(<bytes as latin-1 text>, 'latin1')`, the text
    /// written straight from the bytes.
    fn latin1_bytes(&mut self, b: &[u8]) -> Result<(), PickleWriteErrorKind> {
        // Bytes 0x80-0xff become two-byte UTF-8 characters U+0080-U+00FF.
        let len = b.len() + b.iter().filter(|&&x| x >= 0x80).count();
        let len32 = u32::try_from(len).map_err(|_| PickleWriteErrorKind::TooLong {
            what: "bytes (as latin-1 text)",
            len,
        })?;
        self.global("_codecs", "encode");
        self.out.reserve(len + 16);
        self.out.push(BINUNICODE);
        self.out.extend_from_slice(&len32.to_le_bytes());
        for &x in b {
            if x < 0x80 {
                self.out.push(x);
            } else {
                self.out
                    .extend_from_slice(&[0xc0 | (x >> 6), 0x80 | (x & 0x3f)]);
            }
        }
        self.shared(Shared::Latin1, |w| w.text_once("latin1", "str"))?;
        self.out.extend_from_slice(&[TUPLE2, REDUCE]);
        Ok(())
    }

    /// A GLOBAL, memoized.
    fn global(&mut self, module: &'static str, name: &'static str) {
        let written = self.shared(Shared::Global(module, name), |w| {
            w.out.push(GLOBAL);
            for part in [module, name] {
                w.out.extend_from_slice(part.as_bytes());
                w.out.push(b'\n');
            }
            Ok(())
        });
        written.expect("writing a GLOBAL cannot fail");
    }

    /// Fetches `key` from the memo, or writes it with `write` and memoizes
    /// it.
    fn shared(
        &mut self,
        key: Shared,
        write: impl FnOnce(&mut Self) -> Result<(), PickleWriteErrorKind>,
    ) -> Result<(), PickleWriteErrorKind> {
        match self.memo.get(&key) {
            Some(&index) => self.memo_get(index),
            None => {
                write(self)?;
                self.memo_put(key);
            }
        }
        Ok(())
    }

    fn memo_put(&mut self, key: Shared) {
        let index = u32::try_from(self.memo.len()).expect("fewer than 2^32 shared objects");
        match u8::try_from(index) {
            Ok(i) => self.out.extend_from_slice(&[BINPUT, i]),
            Err(_) => {
                self.out.push(LONG_BINPUT);
                self.out.extend_from_slice(&index.to_le_bytes());
            }
        }
        self.memo.insert(key, index);
    }

    fn memo_get(&mut self, index: u32) {
        match u8::try_from(index) {
            Ok(i) => self.out.extend_from_slice(&[BINGET, i]),
            Err(_) => {
                self.out.push(LONG_BINGET);
                self.out.extend_from_slice(&index.to_le_bytes());
            }
        }
    }

    /// An ndarray as numpy's `__reduce__` gives it at protocol 2.
    fn array(&mut self, array: &Array) -> Result<(), PickleWriteErrorKind> {
        use PickleWriteErrorKind as W;
        let element = ElementType::of(&array.data);
        if element == ElementType::Bytes(0) {
            return Err(W::ZeroWidthBytes);
        }
        if let ElementType::Unicode(_) = element {
            return Err(W::Unicode);
        }
        let overflow = || W::ShapeOverflow(array.shape.clone());
        // numpy's own check on load: itemsize times each dimension in turn
        // must stay within npy_intp.
        let mut dims = Vec::with_capacity(array.shape.len());
        let mut expected = i64::try_from(element.item_size()).map_err(|_| overflow())?;
        for &d in &array.shape {
            let d = i64::try_from(d).map_err(|_| overflow())?;
            expected = expected.checked_mul(d).ok_or_else(overflow)?;
            dims.push(d);
        }
        let expected = usize::try_from(expected).map_err(|_| overflow())?;
        let descr = element.descr(false);
        let found = data_len(&array.data);
        if found != expected {
            return Err(W::ArraySize {
                shape: array.shape.clone(),
                dtype: descr,
                expected,
                found,
            });
        }
        self.global("numpy.core.multiarray", "_reconstruct");
        self.global("numpy", "ndarray");
        self.out.extend_from_slice(&[BININT1, 0, TUPLE1]);
        self.bytes(b"b")?;
        self.out
            .extend_from_slice(&[TUPLE3, REDUCE, MARK, BININT1, 1]);
        match dims.len() {
            0 => self.out.push(EMPTY_TUPLE),
            n => {
                if n > 3 {
                    self.out.push(MARK);
                }
                for &d in &dims {
                    self.int(d);
                }
                self.out.push(match n {
                    1 => TUPLE1,
                    2 => TUPLE2,
                    3 => TUPLE3,
                    _ => TUPLE,
                });
            }
        }
        self.dtype(element, descr)?;
        self.out.push(NEWFALSE); // C order
        self.bytes(&le_data(&array.data))?;
        self.out.extend_from_slice(&[TUPLE, BUILD]);
        Ok(())
    }

    /// `numpy.dtype(code, False, True)` and its state, memoized once built
    /// (between REDUCE and BUILD, as pickle memoizes it).
    fn dtype(&mut self, element: ElementType, descr: String) -> Result<(), PickleWriteErrorKind> {
        let key = Shared::Dtype(descr.clone());
        if let Some(&index) = self.memo.get(&key) {
            self.memo_get(index);
            return Ok(());
        }
        let (order, code) = descr.split_at(1);
        self.global("numpy", "dtype");
        self.text(code, "str")?;
        self.out
            .extend_from_slice(&[NEWFALSE, NEWTRUE, TUPLE3, REDUCE]);
        self.memo_put(key);
        self.out.extend_from_slice(&[MARK, BININT1, 3]);
        self.text(order, "str")?;
        self.out.extend_from_slice(&[NONE, NONE, NONE]);
        // Item size and alignment: given for flexible types only.
        let (size, align) = match element {
            ElementType::Bytes(width) => (i64::try_from(width).unwrap_or(i64::MAX), 1),
            _ => (-1, -1),
        };
        self.int(size);
        self.int(align);
        self.int(0);
        self.out.extend_from_slice(&[TUPLE, BUILD]);
        Ok(())
    }
}

/// Bytes of data `data` holds.
fn data_len(data: &ArrayData) -> usize {
    let item = ElementType::of(data).item_size();
    match data {
        ArrayData::Bytes { data, .. } => data.len(),
        ArrayData::Unicode { data, .. } => data.len() * 4,
        ArrayData::F32(v) => v.len() * item,
        ArrayData::F64(v) => v.len() * item,
        ArrayData::I8(v) => v.len() * item,
        ArrayData::I16(v) => v.len() * item,
        ArrayData::I32(v) => v.len() * item,
        ArrayData::I64(v) => v.len() * item,
        ArrayData::U8(v) => v.len() * item,
        ArrayData::U16(v) => v.len() * item,
        ArrayData::U32(v) => v.len() * item,
        ArrayData::U64(v) => v.len() * item,
        ArrayData::Bool(v) => v.len() * item,
    }
}

/// The data as numpy's `tobytes()` of a little-endian, C-ordered array.
fn le_data(data: &ArrayData) -> Cow<'_, [u8]> {
    fn flat<T, const N: usize>(v: &[T], f: fn(&T) -> [u8; N]) -> Cow<'static, [u8]> {
        Cow::Owned(v.iter().flat_map(f).collect())
    }
    match data {
        ArrayData::U8(v) => Cow::Borrowed(v),
        ArrayData::Bytes { data, .. } => Cow::Borrowed(data),
        ArrayData::Unicode { data, .. } => flat(data, |x| x.to_le_bytes()),
        ArrayData::I8(v) => Cow::Owned(v.iter().map(|&x| x as u8).collect()),
        ArrayData::Bool(v) => Cow::Owned(v.iter().map(|&b| u8::from(b)).collect()),
        ArrayData::F32(v) => flat(v, |x| x.to_le_bytes()),
        ArrayData::F64(v) => flat(v, |x| x.to_le_bytes()),
        ArrayData::I16(v) => flat(v, |x| x.to_le_bytes()),
        ArrayData::I32(v) => flat(v, |x| x.to_le_bytes()),
        ArrayData::I64(v) => flat(v, |x| x.to_le_bytes()),
        ArrayData::U16(v) => flat(v, |x| x.to_le_bytes()),
        ArrayData::U32(v) => flat(v, |x| x.to_le_bytes()),
        ArrayData::U64(v) => flat(v, |x| x.to_le_bytes()),
    }
}
