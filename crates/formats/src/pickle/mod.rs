//! A safe reader, and a writer, of Python pickles as the SHOW and Streamer
//! motion corpora ship them: nested dicts, lists and tuples of numbers,
//! strings and numpy arrays, written by `pickle.dump` at protocol 2 (often
//! from torch code) or 4/5.
//!
//! Reading ([`parse`], [`load`]) is described first; writing ([`to_bytes`],
//! [`write()`]) produces protocol-2 pickles encoded as Python 3 and numpy
//! write them (see the last section).
//!
//! Nothing in a pickle is ever executed. The reader is a small stack machine
//! that knows what a handful of globals *mean* and turns everything else into
//! a [`Value::Opaque`] naming the global:
//!
//! - `numpy.core.multiarray._reconstruct` (also `numpy._core`, numpy 2) plus
//!   the `BUILD` state `(version, shape, dtype, is_fortran, data)`, the
//!   protocol 5 `numpy.core.numeric._frombuffer(buffer, dtype, shape, order)`,
//!   and `numpy.core.multiarray.scalar(dtype, bytes)` become [`Value::Array`].
//!   dtypes `f4 f8 i1 i2 i4 i8 u1 u2 u4 u8 b1 S<n>`, byte order `<`, `>`,
//!   `|`, `=`; big-endian data is decoded and Fortran order reordered (by
//!   [`Array::from_raw`], shared with the `.npy` reader), so the [`Array`] is
//!   C-ordered and native, as `crate::array` requires.
//! - `numpy.dtype(descr, align, copy)` with its `BUILD` state (byte order).
//! - `_codecs.encode(str, 'latin1')`, how Python 3 writes `bytes` at
//!   protocol 2 (the SHOW file stores all array data this way), becomes
//!   `Bytes`; `builtins.bytes()` is `b''`.
//! - `collections.OrderedDict()` and `collections.defaultdict(..)` become a
//!   plain `Dict`; `builtins.set`/`frozenset` a `Set`.
//! - Any other global (`torch._utils._rebuild_tensor_v2` in SHOW's
//!   `losses_to_log`, `posix.system`, ...) and anything called or built from
//!   it is `Opaque { module, name }`; its arguments and state are dropped.
//!
//! Opcodes read: every protocol 1-5 binary opcode (`BININT*`, `LONG1/4`,
//! `BINFLOAT`, `*BINSTRING`, `*BINUNICODE*`, `*BINBYTES*`, `BYTEARRAY8`,
//! tuples, lists, dicts, sets, `BINPUT`/`BINGET`/`MEMOIZE`, `GLOBAL`,
//! `STACK_GLOBAL`, `REDUCE`, `BUILD`, `NEWOBJ(_EX)`, `FRAME`, `PROTO`,
//! `READONLY_BUFFER`) and the structural protocol-0 ones they are mixed with
//! (`MARK`, `STOP`, `POP`, `POP_MARK`, `DUP`, `NONE`, `APPEND`, `SETITEM`,
//! `TUPLE`, `LIST`, `DICT`). Refused with an error: protocol-0 text opcodes
//! (`INT`, `FLOAT`, `STRING`, `GET`, `PUT`, `INST`, `OBJ`, ...; Python has
//! not written them since protocol 1), persistent ids (torch's zip
//! checkpoints, another format), the extension registry (`EXT*`),
//! out-of-band buffers (`NEXT_BUFFER`), integers outside `i64`, and numpy
//! dtypes not listed above (object, complex, structured, `U`, `f2`).
//!
//! As `pickle.load(f, encoding='latin1')` does, Python 2 `str`
//! (`BINSTRING`) is decoded as latin-1 into `Str`, and where numpy wants
//! bytes a `str` is encoded back as latin-1. Text holding lone surrogates
//! (which Python can write) is refused as bad UTF-8. Duplicate dict keys are
//! all kept in order; [`Value::get`] returns the last, as Python would. Bytes
//! after `STOP` are ignored, as Python does.
//!
//! Hostile input gives a [`PickleError`], never a panic, hang or runaway
//! allocation: a declared length must fit in the input left; values nest at
//! most [`MAX_DEPTH`] deep; a self-containing object is refused; and as
//! objects shared through the memo are copied out, the expanded value may
//! use at most [`MAX_EXPANSION`] bytes per input byte (plus
//! [`EXPANSION_SLACK`]). Otherwise work is linear in the input, and so is
//! memory: at worst about 100 bytes of objects, stack and memo per input
//! byte (a run of one-byte opcodes), plus the value itself.
//!
//! # Writing
//!
//! [`to_bytes`] and [`write()`] serialise a [`Value`] as `pickle.dump(v, f,
//! protocol=2)` with numpy would, for files the project writes in the
//! corpora's own form (the synthesiser's SHOW/Streamer-style motion files):
//! `BINUNICODE` text, `BININT*`/`LONG1` ints, `BINFLOAT` floats, bytes as
//! `_codecs.encode(<latin-1 text>, 'latin1')` (protocol 2 has no bytes
//! opcode), dicts and lists filled by `SETITEMS`/`APPENDS` in batches of
//! 1000, and each array as numpy's `_reconstruct` plus `BUILD` state, with
//! `numpy.core.multiarray` as the module name (numpy 1.x and 2.x read it),
//! little-endian dtypes and C-ordered data; 0-d arrays stay 0-d arrays.
//! CPython reads the result back as the same Python values, and [`parse`]
//! as the same [`Value`]. A [`Value::Opaque`] has no data to write and is
//! an error, as are unhashable dict keys and arrays whose data does not
//! fit their shape.
//!
//! [`read`] holds the reader, [`write`] the writer, [`opcodes`] the opcode
//! table both use (public for tests that build or walk pickles byte by byte).

pub mod opcodes;
mod read;
mod write;

pub use read::{
    load, parse, PickleError, PickleErrorKind, PickleFileError, EXPANSION_SLACK, MAX_DEPTH,
    MAX_EXPANSION,
};
pub use write::{to_bytes, write, PickleWriteError, PickleWriteErrorKind};

use crate::array::Array;

/// The data of a pickle; nothing in it is executable.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    None,
    Bool(bool),
    Int(i64),
    Float(f64),
    Bytes(Vec<u8>),
    Str(String),
    List(Vec<Value>),
    Tuple(Vec<Value>),
    /// Key/value pairs in insertion order.
    Dict(Vec<(Value, Value)>),
    /// A `set` or `frozenset`, in pickle order.
    Set(Vec<Value>),
    /// A numpy ndarray, or a numpy scalar as a 0-d array.
    Array(Array),
    /// Any other global (a class or function reference), or what calling or
    /// instantiating it would have made. Never executed: the call's arguments
    /// and state are dropped.
    Opaque {
        module: String,
        name: String,
    },
}

impl Value {
    /// The value under a `str` (or Python 2 `bytes`) key of a dict; the last
    /// one if the key repeats. `None` if `self` is not a dict or lacks `key`.
    pub fn get(&self, key: &str) -> Option<&Value> {
        let Value::Dict(pairs) = self else {
            return None;
        };
        pairs
            .iter()
            .rev()
            .find(|(k, _)| match k {
                Value::Str(s) => s == key,
                Value::Bytes(b) => b == key.as_bytes(),
                _ => false,
            })
            .map(|(_, v)| v)
    }

    pub fn as_array(&self) -> Option<&Array> {
        match self {
            Value::Array(a) => Some(a),
            _ => None,
        }
    }

    pub fn as_str(&self) -> Option<&str> {
        match self {
            Value::Str(s) => Some(s),
            _ => None,
        }
    }

    pub fn as_int(&self) -> Option<i64> {
        match self {
            Value::Int(i) => Some(*i),
            _ => None,
        }
    }

    /// A Python `float`, or an `int` widened to f64.
    pub fn as_f64(&self) -> Option<f64> {
        match self {
            Value::Float(f) => Some(*f),
            Value::Int(i) => Some(*i as f64),
            _ => None,
        }
    }

    pub fn as_dict(&self) -> Option<&[(Value, Value)]> {
        match self {
            Value::Dict(pairs) => Some(pairs),
            _ => None,
        }
    }

    /// The items of a list or a tuple.
    pub fn as_list(&self) -> Option<&[Value]> {
        match self {
            Value::List(items) | Value::Tuple(items) => Some(items),
            _ => None,
        }
    }

    /// A short name of the variant (`"dict"`, `"numpy array"`, ...) for
    /// error messages.
    pub fn kind(&self) -> &'static str {
        match self {
            Value::None => "None",
            Value::Bool(_) => "bool",
            Value::Int(_) => "int",
            Value::Float(_) => "float",
            Value::Bytes(_) => "bytes",
            Value::Str(_) => "str",
            Value::List(_) => "list",
            Value::Tuple(_) => "tuple",
            Value::Dict(_) => "dict",
            Value::Set(_) => "set",
            Value::Array(_) => "numpy array",
            Value::Opaque { .. } => "opaque object",
        }
    }
}

#[cfg(test)]
mod tests;
