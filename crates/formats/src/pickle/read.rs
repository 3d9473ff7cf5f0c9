//! Reading pickles: a stack machine over the opcodes that never executes
//! anything, then the expansion of its objects into a [`Value`] within the
//! depth and size limits (see the module doc of [`super`]).

use std::borrow::Cow;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

use crate::array::{Array, ArrayData, ElementType, RawArrayError};

use super::opcodes::*;
use super::Value;

/// How deeply containers may nest in the result (the SHOW files nest 3
/// deep). Deeper values are refused so that expanding, dropping, printing or
/// comparing a [`Value`], all recursive, cannot overflow the stack.
pub const MAX_DEPTH: usize = 1000;

/// Bytes of [`Value`] tree allowed per input byte. An unshared pickle needs at
/// most one `Value` (56 bytes) per input byte plus its payload; the rest is
/// headroom for objects the pickle shares through the memo, which are copied
/// once per reference.
pub const MAX_EXPANSION: u64 = 256;

/// Bytes of [`Value`] tree allowed on top of [`MAX_EXPANSION`], so that small
/// pickles are never refused for sharing.
pub const EXPANSION_SLACK: u64 = 64 << 20;

/// A pickle that cannot be read: where, at which opcode, and what is wrong.
/// For errors found after the run (nesting, sharing), `offset` and `opcode`
/// are those that made the offending object.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("byte {offset}: {}{kind}", opcode_prefix(*.opcode))]
pub struct PickleError {
    /// Byte offset of the opcode in the input.
    pub offset: usize,
    /// The opcode byte; `None` when the input ended before one.
    pub opcode: Option<u8>,
    pub kind: PickleErrorKind,
}

fn opcode_prefix(opcode: Option<u8>) -> String {
    match opcode.and_then(opcode_name) {
        Some(name) => format!("{name}: "),
        None => String::new(),
    }
}

/// What is wrong with a pickle at a given opcode.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PickleErrorKind {
    #[error("input ends without a STOP opcode")]
    NoStop,
    #[error("unknown opcode 0x{0:02x}")]
    UnknownOpcode(u8),
    #[error("{0} are not supported")]
    Unsupported(&'static str),
    #[error("protocol {0} is not supported (0-5 are)")]
    Protocol(u8),
    #[error("argument needs {needed} more bytes than the input has")]
    Truncated { needed: usize },
    #[error("text argument has no terminating newline")]
    UnterminatedLine,
    #[error("declares {declared} bytes but only {remaining} remain")]
    LengthPastEnd { declared: u64, remaining: usize },
    #[error("declares a negative length {0}")]
    NegativeLength(i64),
    #[error("needs {needed} values on the stack, found {found}")]
    StackUnderflow { needed: usize, found: usize },
    #[error("no MARK on the stack")]
    NoMark,
    #[error("memo has no entry {0}")]
    MemoMissing(u64),
    #[error("expected {expected}, found {found}")]
    WrongType {
        expected: &'static str,
        found: &'static str,
    },
    #[error("odd number of values ({0}) for key/value pairs")]
    OddItems(usize),
    #[error("text is not valid UTF-8")]
    BadUtf8,
    #[error("character U+{0:04X} is not latin-1")]
    NotLatin1(u32),
    #[error("integer of {0} bytes does not fit in 64 bits")]
    IntTooLarge(usize),
    #[error("{what}: expected {expected}")]
    BadCall {
        what: String,
        expected: &'static str,
    },
    #[error("unsupported numpy dtype `{0}`")]
    UnsupportedDtype(String),
    #[error("array shape {0:?} is too large")]
    ShapeOverflow(Vec<usize>),
    #[error("array of shape {shape:?} and dtype {dtype} needs {expected} bytes, data has {found}")]
    ArraySize {
        shape: Vec<usize>,
        dtype: String,
        expected: usize,
        found: usize,
    },
    #[error("numpy array never received its state (no BUILD)")]
    ArrayWithoutState,
    #[error("nesting deeper than {0} levels")]
    TooDeep(usize),
    #[error("object contains itself")]
    Recursive,
    #[error("value expands past {0} bytes (shared objects repeated too often)")]
    TooLarge(u64),
}

/// A pickle file that cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum PickleFileError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: {error}", path.display())]
    Parse { path: PathBuf, error: PickleError },
}

/// Reads a whole pickle file; see [`parse`].
///
/// Errors name the file: `"{path}: byte {offset}: {what}"`.
pub fn load(path: &Path) -> Result<Value, PickleFileError> {
    let bytes = std::fs::read(path).map_err(|source| PickleFileError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse(&bytes).map_err(|error| PickleFileError::Parse {
        path: path.to_path_buf(),
        error,
    })
}

/// Reads one pickle from `bytes` (up to its `STOP`). A top-level list holding
/// exactly one dict is unwrapped to that dict, as the SHOW and Streamer
/// loaders do (`if isinstance(x, list): x = x[0]`).
///
/// Errors: any malformed, truncated or refused input (see the module doc).
pub fn parse(bytes: &[u8]) -> Result<Value, PickleError> {
    let mut machine = Machine::new(bytes);
    let root = machine.run()?;
    let limit = MAX_EXPANSION
        .saturating_mul(bytes.len() as u64)
        .saturating_add(EXPANSION_SLACK);
    let mut out = Expander {
        machine: &machine,
        on_path: vec![false; machine.objects.len()],
        left: limit,
        limit,
    };
    let value = out.value(root, 0)?;
    Ok(match value {
        Value::List(items) if matches!(items.as_slice(), [Value::Dict(_)]) => items
            .into_iter()
            .next()
            .expect("the list was matched as one dict"),
        other => other,
    })
}

// ---------------------------------------------------------------------------
// The machine. Python objects are shared and mutable (a dict is memoized,
// then filled; a dtype is memoized, then given its byte order by BUILD), so
// the machine keeps every object in an arena and the stack and memo hold
// indices into it. The tree of `Value`s is expanded from the arena at STOP.

type Id = usize;

use PickleErrorKind as E;

/// A module attribute named by GLOBAL or STACK_GLOBAL.
#[derive(Clone, Debug, PartialEq)]
struct Global {
    module: String,
    name: String,
}

impl Global {
    fn is(&self, modules: &[&str], name: &str) -> bool {
        self.name == name && modules.contains(&self.module.as_str())
    }

    fn dotted(&self) -> String {
        format!("{}.{}", self.module, self.name)
    }
}

/// A `numpy.dtype` object: its descriptor (`"f4"`, `"S4"`) and byte order
/// (`<`, `>`, `|`, `=`), set by its BUILD state.
#[derive(Clone, Debug, PartialEq)]
struct Dtype {
    descr: String,
    order: char,
    /// Structured or subarray dtypes (fields in the BUILD state).
    structured: bool,
}

#[derive(Clone, Debug, PartialEq)]
enum Obj {
    None,
    Bool(bool),
    Int(i64),
    Float(f64),
    Bytes(Vec<u8>),
    Str(String),
    List(Vec<Id>),
    Tuple(Vec<Id>),
    Dict(Vec<(Id, Id)>),
    Set(Vec<Id>),
    /// A global not (yet) called.
    Global(Global),
    /// What calling or instantiating a global made; never executed.
    Opaque(Global),
    Dtype(Dtype),
    /// `_reconstruct` made an ndarray; its BUILD has not come yet.
    PendingArray,
    Array(Array),
}

impl Obj {
    fn kind(&self) -> &'static str {
        match self {
            Obj::None => "None",
            Obj::Bool(_) => "bool",
            Obj::Int(_) => "int",
            Obj::Float(_) => "float",
            Obj::Bytes(_) => "bytes",
            Obj::Str(_) => "str",
            Obj::List(_) => "list",
            Obj::Tuple(_) => "tuple",
            Obj::Dict(_) => "dict",
            Obj::Set(_) => "set",
            Obj::Global(_) => "global",
            Obj::Opaque(_) => "opaque object",
            Obj::Dtype(_) => "numpy dtype",
            Obj::PendingArray => "numpy array without state",
            Obj::Array(_) => "numpy array",
        }
    }
}

struct Machine<'a> {
    input: &'a [u8],
    pos: usize,
    objects: Vec<Obj>,
    /// Offset and opcode that made each object, for errors found later.
    origins: Vec<(usize, u8)>,
    /// The values above the innermost MARK.
    stack: Vec<Id>,
    /// The stacks saved by each open MARK (Python's metastack).
    marks: Vec<Vec<Id>>,
    memo: HashMap<u64, Id>,
    /// Offset and opcode being run.
    at: (usize, u8),
}

impl<'a> Machine<'a> {
    fn new(input: &'a [u8]) -> Self {
        Machine {
            input,
            pos: 0,
            objects: Vec::new(),
            origins: Vec::new(),
            stack: Vec::new(),
            marks: Vec::new(),
            memo: HashMap::new(),
            at: (0, 0),
        }
    }

    /// Runs opcodes up to STOP; returns the object it pops.
    fn run(&mut self) -> Result<Id, PickleError> {
        loop {
            let offset = self.pos;
            let Some(&op) = self.input.get(offset) else {
                return Err(PickleError {
                    offset,
                    opcode: None,
                    kind: E::NoStop,
                });
            };
            self.pos += 1;
            self.at = (offset, op);
            match self.step(op) {
                Ok(Some(root)) => return Ok(root),
                Ok(None) => {}
                Err(kind) => {
                    return Err(PickleError {
                        offset,
                        opcode: Some(op),
                        kind,
                    })
                }
            }
        }
    }

    /// Runs one opcode; `Some(root)` at STOP.
    fn step(&mut self, op: u8) -> Result<Option<Id>, E> {
        match op {
            PROTO => {
                let version = self.u8()?;
                if version > 5 {
                    return Err(E::Protocol(version));
                }
            }
            // Frames only help a buffered reader; the whole input is here.
            FRAME => {
                let len = self.u64()?;
                self.check_len(len)?;
            }
            STOP => return self.pop().map(Some),
            MARK => {
                let outer = std::mem::take(&mut self.stack);
                self.marks.push(outer);
            }
            // Python pops the MARK itself when the stack above it is empty.
            POP => {
                if self.stack.pop().is_none() {
                    self.pop_mark()?;
                }
            }
            POP_MARK => {
                self.pop_mark()?;
            }
            DUP => {
                let top = self.top()?;
                self.stack.push(top);
            }
            READONLY_BUFFER => {
                self.top()?;
            }

            NONE => self.push(Obj::None),
            NEWTRUE => self.push(Obj::Bool(true)),
            NEWFALSE => self.push(Obj::Bool(false)),
            BININT => {
                let v = i32::from_le_bytes(self.array()?);
                self.push(Obj::Int(v.into()));
            }
            BININT1 => {
                let v = self.u8()?;
                self.push(Obj::Int(v.into()));
            }
            BININT2 => {
                let v = u16::from_le_bytes(self.array()?);
                self.push(Obj::Int(v.into()));
            }
            LONG1 => {
                let len = self.u8()?;
                let bytes = self.take_declared(len.into())?;
                self.push_long(bytes)?;
            }
            LONG4 => {
                let len = self.len_i32()?;
                let bytes = self.take_declared(len)?;
                self.push_long(bytes)?;
            }
            // The one big-endian number in the format (pickletools: float8).
            BINFLOAT => {
                let v = f64::from_be_bytes(self.array()?);
                self.push(Obj::Float(v));
            }

            SHORT_BINSTRING => {
                let len = self.u8()?;
                let bytes = self.take_declared(len.into())?;
                self.push(Obj::Str(bytes.iter().map(|&b| char::from(b)).collect()));
            }
            BINSTRING => {
                let len = self.len_i32()?;
                let bytes = self.take_declared(len)?;
                self.push(Obj::Str(bytes.iter().map(|&b| char::from(b)).collect()));
            }
            SHORT_BINUNICODE => {
                let len = self.u8()?;
                self.push_unicode(len.into())?;
            }
            BINUNICODE => {
                let len = u32::from_le_bytes(self.array()?);
                self.push_unicode(len.into())?;
            }
            BINUNICODE8 => {
                let len = self.u64()?;
                self.push_unicode(len)?;
            }
            SHORT_BINBYTES => {
                let len = self.u8()?;
                self.push_bytes(len.into())?;
            }
            BINBYTES => {
                let len = u32::from_le_bytes(self.array()?);
                self.push_bytes(len.into())?;
            }
            BINBYTES8 | BYTEARRAY8 => {
                let len = self.u64()?;
                self.push_bytes(len)?;
            }

            EMPTY_TUPLE => self.push(Obj::Tuple(Vec::new())),
            TUPLE1 | TUPLE2 | TUPLE3 => {
                let items = self.pop_n(usize::from(op - TUPLE1) + 1)?;
                self.push(Obj::Tuple(items));
            }
            TUPLE => {
                let items = self.pop_mark()?;
                self.push(Obj::Tuple(items));
            }
            EMPTY_LIST => self.push(Obj::List(Vec::new())),
            LIST => {
                let items = self.pop_mark()?;
                self.push(Obj::List(items));
            }
            APPEND => {
                let item = self.pop()?;
                self.extend_list(vec![item])?;
            }
            APPENDS => {
                let items = self.pop_mark()?;
                self.extend_list(items)?;
            }
            EMPTY_DICT => self.push(Obj::Dict(Vec::new())),
            DICT => {
                let items = self.pop_mark()?;
                let pairs = pairs(items)?;
                self.push(Obj::Dict(pairs));
            }
            SETITEM => {
                let items = self.pop_n(2)?;
                self.extend_dict(items)?;
            }
            SETITEMS => {
                let items = self.pop_mark()?;
                self.extend_dict(items)?;
            }
            EMPTY_SET => self.push(Obj::Set(Vec::new())),
            ADDITEMS => {
                let items = self.pop_mark()?;
                let target = self.top()?;
                match self.obj_mut(target) {
                    Obj::Set(set) => set.extend(items),
                    other => return Err(wrong("a set", other)),
                }
            }
            FROZENSET => {
                let items = self.pop_mark()?;
                self.push(Obj::Set(items));
            }

            BINPUT => {
                let index = self.u8()?;
                self.memo_put(index.into())?;
            }
            LONG_BINPUT => {
                let index = u32::from_le_bytes(self.array()?);
                self.memo_put(index.into())?;
            }
            MEMOIZE => self.memo_put(self.memo.len() as u64)?,
            BINGET => {
                let index = self.u8()?;
                self.memo_get(index.into())?;
            }
            LONG_BINGET => {
                let index = u32::from_le_bytes(self.array()?);
                self.memo_get(index.into())?;
            }

            GLOBAL => {
                let module = self.line()?;
                let name = self.line()?;
                self.push(Obj::Global(Global { module, name }));
            }
            STACK_GLOBAL => {
                let name = self.pop()?;
                let module = self.pop()?;
                let global = Global {
                    module: self.text_of(module)?.to_owned(),
                    name: self.text_of(name)?.to_owned(),
                };
                self.push(Obj::Global(global));
            }
            REDUCE => {
                let args = self.pop()?;
                let callable = self.pop()?;
                let made = self.reduce(callable, args)?;
                self.push(made);
            }
            // cls.__new__(cls, *args[, **kwargs]): an instance we never make.
            NEWOBJ | NEWOBJ_EX => {
                let arg_count = if op == NEWOBJ { 1 } else { 2 };
                self.pop_n(arg_count)?;
                let class = self.pop()?;
                let made = match self.obj(class) {
                    Obj::Global(g) | Obj::Opaque(g) => Obj::Opaque(g.clone()),
                    other => return Err(wrong("a class", other)),
                };
                self.push(made);
            }
            BUILD => {
                let state = self.pop()?;
                let target = self.top()?;
                self.build(target, state)?;
            }

            INT | LONG | FLOAT | STRING | UNICODE | GET | PUT => {
                return Err(E::Unsupported("protocol-0 text opcodes"))
            }
            INST | OBJ => return Err(E::Unsupported("protocol-0 class instances")),
            PERSID | BINPERSID => return Err(E::Unsupported("persistent ids")),
            EXT1 | EXT2 | EXT4 => return Err(E::Unsupported("extension registry codes")),
            NEXT_BUFFER => return Err(E::Unsupported("out-of-band buffers")),
            _ => return Err(E::UnknownOpcode(op)),
        }
        Ok(None)
    }

    // --- input ---------------------------------------------------------

    fn remaining(&self) -> usize {
        self.input.len().saturating_sub(self.pos)
    }

    /// The next `n` bytes of a fixed-size argument.
    fn take(&mut self, n: usize) -> Result<&'a [u8], E> {
        let input: &'a [u8] = self.input;
        let bytes = input
            .get(self.pos..)
            .and_then(|rest| rest.get(..n))
            .ok_or(E::Truncated {
                needed: n - self.remaining().min(n),
            })?;
        self.pos += n;
        Ok(bytes)
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N], E> {
        let bytes = self.take(N)?;
        Ok(bytes.try_into().expect("take returned N bytes"))
    }

    fn u8(&mut self) -> Result<u8, E> {
        let [b] = self.array()?;
        Ok(b)
    }

    fn u64(&mut self) -> Result<u64, E> {
        Ok(u64::from_le_bytes(self.array()?))
    }

    /// A signed 4-byte length (BINSTRING, LONG4).
    fn len_i32(&mut self) -> Result<u64, E> {
        let len = i32::from_le_bytes(self.array()?);
        u64::try_from(len).map_err(|_| E::NegativeLength(len.into()))
    }

    /// Refuses a declared length past the end of the input, before anything
    /// is allocated for it.
    fn check_len(&self, len: u64) -> Result<usize, E> {
        let remaining = self.remaining();
        match usize::try_from(len) {
            Ok(n) if n <= remaining => Ok(n),
            _ => Err(E::LengthPastEnd {
                declared: len,
                remaining,
            }),
        }
    }

    /// The payload of a length-prefixed opcode.
    fn take_declared(&mut self, len: u64) -> Result<&'a [u8], E> {
        let n = self.check_len(len)?;
        self.take(n)
    }

    /// A newline-terminated UTF-8 line (GLOBAL's module and name).
    fn line(&mut self) -> Result<String, E> {
        let rest = self.input.get(self.pos..).unwrap_or_default();
        let len = rest
            .iter()
            .position(|&b| b == b'\n')
            .ok_or(E::UnterminatedLine)?;
        let line = self.take(len)?;
        self.pos += 1;
        let line = std::str::from_utf8(line).map_err(|_| E::BadUtf8)?;
        Ok(line.to_owned())
    }

    // --- objects and stack ---------------------------------------------

    fn alloc(&mut self, obj: Obj) -> Id {
        self.objects.push(obj);
        self.origins.push(self.at);
        self.objects.len() - 1
    }

    fn push(&mut self, obj: Obj) {
        let id = self.alloc(obj);
        self.stack.push(id);
    }

    fn obj(&self, id: Id) -> &Obj {
        self.objects
            .get(id)
            .expect("object ids are only made by Machine::alloc")
    }

    fn obj_mut(&mut self, id: Id) -> &mut Obj {
        self.objects
            .get_mut(id)
            .expect("object ids are only made by Machine::alloc")
    }

    fn pop(&mut self) -> Result<Id, E> {
        self.stack.pop().ok_or(E::StackUnderflow {
            needed: 1,
            found: 0,
        })
    }

    fn top(&self) -> Result<Id, E> {
        self.stack.last().copied().ok_or(E::StackUnderflow {
            needed: 1,
            found: 0,
        })
    }

    /// The top `n` values, bottom first.
    fn pop_n(&mut self, n: usize) -> Result<Vec<Id>, E> {
        let found = self.stack.len();
        if found < n {
            return Err(E::StackUnderflow { needed: n, found });
        }
        Ok(self.stack.split_off(found - n))
    }

    /// The values above the innermost MARK, which is removed.
    fn pop_mark(&mut self) -> Result<Vec<Id>, E> {
        let outer = self.marks.pop().ok_or(E::NoMark)?;
        Ok(std::mem::replace(&mut self.stack, outer))
    }

    fn memo_put(&mut self, index: u64) -> Result<(), E> {
        let top = self.top()?;
        self.memo.insert(index, top);
        Ok(())
    }

    fn memo_get(&mut self, index: u64) -> Result<(), E> {
        let id = *self.memo.get(&index).ok_or(E::MemoMissing(index))?;
        self.stack.push(id);
        Ok(())
    }

    fn push_long(&mut self, bytes: &[u8]) -> Result<(), E> {
        let v = long_le(bytes).ok_or(E::IntTooLarge(bytes.len()))?;
        self.push(Obj::Int(v));
        Ok(())
    }

    fn push_unicode(&mut self, len: u64) -> Result<(), E> {
        let bytes = self.take_declared(len)?;
        let text = std::str::from_utf8(bytes).map_err(|_| E::BadUtf8)?;
        self.push(Obj::Str(text.to_owned()));
        Ok(())
    }

    fn push_bytes(&mut self, len: u64) -> Result<(), E> {
        let bytes = self.take_declared(len)?;
        self.push(Obj::Bytes(bytes.to_vec()));
        Ok(())
    }

    /// APPEND(S) onto the list below. An opaque object (a list subclass)
    /// swallows the items, since its contents are not ours to interpret.
    fn extend_list(&mut self, items: Vec<Id>) -> Result<(), E> {
        let target = self.top()?;
        match self.obj_mut(target) {
            Obj::List(list) => list.extend(items),
            Obj::Opaque(_) => {}
            other => return Err(wrong("a list", other)),
        }
        Ok(())
    }

    /// SETITEM(S) onto the dict below; as [`Machine::extend_list`] for opaque
    /// targets. Repeated keys are kept (see [`Value::get`]).
    fn extend_dict(&mut self, items: Vec<Id>) -> Result<(), E> {
        let new = pairs(items)?;
        let target = self.top()?;
        match self.obj_mut(target) {
            Obj::Dict(dict) => dict.extend(new),
            Obj::Opaque(_) => {}
            other => return Err(wrong("a dict", other)),
        }
        Ok(())
    }

    fn text_of(&self, id: Id) -> Result<&str, E> {
        match self.obj(id) {
            Obj::Str(s) => Ok(s),
            other => Err(wrong("a str", other)),
        }
    }

    // --- calls -----------------------------------------------------------

    /// REDUCE and NEWOBJ: what calling `callable(*args)` means as data.
    fn reduce(&self, callable: Id, args: Id) -> Result<Obj, E> {
        let args = match self.obj(args) {
            Obj::Tuple(items) => items.as_slice(),
            other => return Err(wrong("an argument tuple", other)),
        };
        let func = match self.obj(callable) {
            Obj::Global(g) => g,
            // Calling what a call returned: still nothing we interpret.
            Obj::Opaque(g) => return Ok(Obj::Opaque(g.clone())),
            other => return Err(wrong("a global to call", other)),
        };
        const MULTIARRAY: &[&str] = &["numpy.core.multiarray", "numpy._core.multiarray"];
        const NUMERIC: &[&str] = &["numpy.core.numeric", "numpy._core.numeric"];
        const BUILTINS: &[&str] = &["builtins", "__builtin__"];
        if func.is(MULTIARRAY, "_reconstruct") {
            // (subtype, shape, dtype_code): only the subtype matters; the
            // array itself comes with BUILD.
            return match args.first().map(|&id| self.obj(id)) {
                Some(Obj::Global(class)) if class.is(&["numpy"], "ndarray") => {
                    Ok(Obj::PendingArray)
                }
                // A subclass (matrix, masked array): not ours to interpret.
                Some(Obj::Global(class)) => Ok(Obj::Opaque(class.clone())),
                _ => Err(bad_call(func, "(ndarray class, shape, dtype code)")),
            };
        }
        if func.is(MULTIARRAY, "scalar") {
            let [dtype, data] = args else {
                return Err(bad_call(func, "(dtype, bytes)"));
            };
            let element = self.element_of(*dtype)?;
            let raw = self.bytes_of(*data)?;
            return Ok(Obj::Array(make_array(Vec::new(), element, false, &raw)?));
        }
        if func.is(NUMERIC, "_frombuffer") {
            let [buffer, dtype, shape, order] = args else {
                return Err(bad_call(func, "(buffer, dtype, shape, order)"));
            };
            let element = self.element_of(*dtype)?;
            let raw = self.bytes_of(*buffer)?;
            let shape = self.shape_of(*shape)?;
            let fortran = match self.obj(*order) {
                Obj::Str(s) if s == "C" => false,
                Obj::Str(s) if s == "F" => true,
                _ => return Err(bad_call(func, "order 'C' or 'F'")),
            };
            return Ok(Obj::Array(make_array(shape, element, fortran, &raw)?));
        }
        if func.is(&["numpy"], "dtype") {
            let descr = match args.first().map(|&id| self.obj(id)) {
                Some(Obj::Str(s)) => s.clone(),
                _ => return Err(bad_call(func, "(descr str, align, copy)")),
            };
            return Ok(Obj::Dtype(Dtype {
                descr,
                order: '=',
                structured: false,
            }));
        }
        if func.is(&["_codecs"], "encode") {
            return self.codecs_encode(func, args);
        }
        if func.is(BUILTINS, "bytes") && args.is_empty() {
            return Ok(Obj::Bytes(Vec::new()));
        }
        if func.is(BUILTINS, "set") || func.is(BUILTINS, "frozenset") {
            return match args {
                [] => Ok(Obj::Set(Vec::new())),
                [items] => match self.obj(*items) {
                    Obj::List(items) | Obj::Tuple(items) => Ok(Obj::Set(items.clone())),
                    _ => Err(bad_call(func, "a list of items")),
                },
                _ => Err(bad_call(func, "a list of items")),
            };
        }
        // The items of both arrive by SETITEMS; defaultdict's one argument is
        // its factory, which we never call.
        if (func.is(&["collections"], "OrderedDict") && args.is_empty())
            || func.is(&["collections"], "defaultdict")
        {
            return Ok(Obj::Dict(Vec::new()));
        }
        Ok(Obj::Opaque(func.clone()))
    }

    /// `_codecs.encode(text, encoding)`: how Python 3 pickles `bytes` at
    /// protocol 2 (as latin-1 text, so a Python 2 reader gets a `str`).
    fn codecs_encode(&self, func: &Global, args: &[Id]) -> Result<Obj, E> {
        const EXPECTED: &str = "(str, 'latin1')";
        let (text, encoding) = match args {
            [text] => (self.text_of(*text)?, "utf-8"),
            [text, encoding] => (self.text_of(*text)?, self.text_of(*encoding)?),
            _ => return Err(bad_call(func, EXPECTED)),
        };
        match encoding {
            "latin1" | "latin-1" => Ok(Obj::Bytes(latin1(text)?)),
            "utf-8" | "utf8" => Ok(Obj::Bytes(text.as_bytes().to_vec())),
            _ => Err(bad_call(func, EXPECTED)),
        }
    }

    // --- BUILD -----------------------------------------------------------

    /// BUILD: `target.__setstate__(state)` for the numpy types we know;
    /// ignored for opaque objects.
    fn build(&mut self, target: Id, state: Id) -> Result<(), E> {
        let built = match self.obj(target) {
            Obj::PendingArray => Obj::Array(self.array_state(state)?),
            Obj::Dtype(dtype) => Obj::Dtype(self.dtype_state(dtype, state)?),
            Obj::Opaque(_) => return Ok(()),
            other => {
                return Err(wrong(
                    "a numpy array, a numpy dtype or an opaque object",
                    other,
                ))
            }
        };
        *self.obj_mut(target) = built;
        Ok(())
    }

    /// `ndarray.__setstate__((version, shape, dtype, is_fortran, data))`;
    /// numpy also accepts the 4-tuple without `version`.
    fn array_state(&self, state: Id) -> Result<Array, E> {
        const WHAT: &str = "numpy.ndarray state";
        const EXPECTED: &str = "(version, shape, dtype, is_fortran, data)";
        let bad = || E::BadCall {
            what: WHAT.into(),
            expected: EXPECTED,
        };
        let Obj::Tuple(fields) = self.obj(state) else {
            return Err(bad());
        };
        let (shape, dtype, fortran, data) = match fields.as_slice() {
            [_, shape, dtype, fortran, data] | [shape, dtype, fortran, data] => {
                (*shape, *dtype, *fortran, *data)
            }
            _ => return Err(bad()),
        };
        let shape = self.shape_of(shape)?;
        let element = self.element_of(dtype)?;
        let fortran = match self.obj(fortran) {
            Obj::Bool(b) => *b,
            Obj::Int(i) => *i != 0,
            _ => return Err(bad()),
        };
        let raw = self.bytes_of(data)?;
        make_array(shape, element, fortran, &raw)
    }

    /// `dtype.__setstate__((version, order, subarray, names, fields, ...))`.
    fn dtype_state(&self, dtype: &Dtype, state: Id) -> Result<Dtype, E> {
        let bad = || E::BadCall {
            what: "numpy.dtype state".into(),
            expected: "(version, byte order, subarray, names, fields, ...)",
        };
        let Obj::Tuple(fields) = self.obj(state) else {
            return Err(bad());
        };
        let [_, order, rest @ ..] = fields.as_slice() else {
            return Err(bad());
        };
        let order = match self.obj(*order) {
            Obj::Str(s) if matches!(s.as_str(), "<" | ">" | "|" | "=") => {
                s.chars().next().expect("matched a one-character str")
            }
            _ => return Err(bad()),
        };
        let structured = rest
            .iter()
            .take(3)
            .any(|&id| !matches!(self.obj(id), Obj::None));
        Ok(Dtype {
            descr: dtype.descr.clone(),
            order,
            structured,
        })
    }

    fn shape_of(&self, id: Id) -> Result<Vec<usize>, E> {
        let bad = || E::BadCall {
            what: "numpy array shape".into(),
            expected: "a tuple of non-negative ints",
        };
        let Obj::Tuple(dims) = self.obj(id) else {
            return Err(bad());
        };
        dims.iter()
            .map(|&d| match self.obj(d) {
                Obj::Int(n) => usize::try_from(*n).map_err(|_| bad()),
                _ => Err(bad()),
            })
            .collect()
    }

    fn element_of(&self, id: Id) -> Result<(ElementType, bool), E> {
        match self.obj(id) {
            Obj::Dtype(dtype) => parse_dtype(dtype),
            other => Err(wrong("a numpy dtype", other)),
        }
    }

    /// Raw array data: bytes, or (Python 2 pickles read as latin-1) a str.
    fn bytes_of(&self, id: Id) -> Result<Cow<'_, [u8]>, E> {
        match self.obj(id) {
            Obj::Bytes(b) => Ok(Cow::Borrowed(b)),
            Obj::Str(s) => Ok(Cow::Owned(latin1(s)?)),
            other => Err(wrong("bytes", other)),
        }
    }
}

fn wrong(expected: &'static str, found: &Obj) -> E {
    E::WrongType {
        expected,
        found: found.kind(),
    }
}

fn bad_call(func: &Global, expected: &'static str) -> E {
    E::BadCall {
        what: func.dotted(),
        expected,
    }
}

/// Pairs up the flat key, value, key, value... of SETITEMS and DICT.
fn pairs(items: Vec<Id>) -> Result<Vec<(Id, Id)>, E> {
    if !items.len().is_multiple_of(2) {
        return Err(E::OddItems(items.len()));
    }
    let mut it = items.into_iter();
    let mut out = Vec::with_capacity(it.len() / 2);
    while let (Some(k), Some(v)) = (it.next(), it.next()) {
        out.push((k, v));
    }
    Ok(out)
}

/// A little-endian two's-complement integer (LONG1, LONG4); `None` outside
/// `i64`. Zero bytes is 0.
fn long_le(bytes: &[u8]) -> Option<i64> {
    let negative = bytes.last().is_some_and(|b| b & 0x80 != 0);
    let fill = if negative { 0xff } else { 0x00 };
    let (low, high) = bytes.split_at(bytes.len().min(8));
    // Bytes past the eighth may only repeat the sign, and the eighth must
    // carry it.
    if high.iter().any(|&b| b != fill) {
        return None;
    }
    if !high.is_empty() && low.last().is_some_and(|b| (b & 0x80 != 0) != negative) {
        return None;
    }
    let mut buf = [fill; 8];
    for (dst, src) in buf.iter_mut().zip(low) {
        *dst = *src;
    }
    Some(i64::from_le_bytes(buf))
}

/// Encodes text as latin-1, as `str.encode('latin1')`.
fn latin1(text: &str) -> Result<Vec<u8>, E> {
    text.chars()
        .map(|c| u8::try_from(u32::from(c)).map_err(|_| E::NotLatin1(c.into())))
        .collect()
}

// ---------------------------------------------------------------------------
// numpy element types and array data (shared with `.npy` in `crate::array`).

/// The element type and byte order (`true`: big-endian) of a dtype.
fn parse_dtype(dtype: &Dtype) -> Result<(ElementType, bool), E> {
    let unsupported = || E::UnsupportedDtype(format!("{}{}", dtype.order, dtype.descr));
    if dtype.structured {
        return Err(unsupported());
    }
    let mut chars = dtype.descr.chars();
    let code = chars.next().ok_or_else(unsupported)?;
    // numpy's dtype() reads any decimal spelling of the size (`f08`), so
    // pass the number on as `ElementType::parse` expects it written.
    let size: usize = chars.as_str().parse().map_err(|_| unsupported())?;
    match ElementType::parse(dtype.order, code, &size.to_string()) {
        // numpy pickles byte strings as `S<n>` with n > 0, never the `a`
        // alias or zero width.
        Ok((ElementType::Bytes(_), _)) if code != 'S' || size == 0 => Err(unsupported()),
        // numpy pickles `U` with the item size in bytes, and `f2` has not
        // been seen in a corpus pickle: neither is read here.
        Ok((ElementType::Unicode(_) | ElementType::F16, _)) => Err(unsupported()),
        Ok(parsed) => Ok(parsed),
        Err(_) => Err(unsupported()),
    }
}

/// Checks `raw` against `shape` and the element type, then decodes it into
/// a C-ordered, native [`Array`].
fn make_array(
    shape: Vec<usize>,
    (element, big_endian): (ElementType, bool),
    fortran: bool,
    raw: &[u8],
) -> Result<Array, E> {
    Array::from_raw(shape, element, big_endian, fortran, raw).map_err(|error| match error {
        RawArrayError::Overflow { shape } => E::ShapeOverflow(shape),
        RawArrayError::Size {
            shape,
            element,
            big_endian,
            expected,
            found,
        } => E::ArraySize {
            shape,
            dtype: element.descr(big_endian),
            expected,
            found,
        },
    })
}

// ---------------------------------------------------------------------------
// Expanding the arena into a tree of values.

struct Expander<'m, 'a> {
    machine: &'m Machine<'a>,
    /// Objects being expanded on the current path, to refuse cycles.
    on_path: Vec<bool>,
    /// Bytes of `Value` tree still allowed.
    left: u64,
    limit: u64,
}

impl Expander<'_, '_> {
    fn value(&mut self, id: Id, depth: usize) -> Result<Value, PickleError> {
        let machine = self.machine;
        let fail = |kind| {
            let (offset, op) = machine.origins.get(id).copied().unwrap_or_default();
            PickleError {
                offset,
                opcode: Some(op),
                kind,
            }
        };
        let obj = machine.obj(id);
        let container = matches!(
            obj,
            Obj::List(_) | Obj::Tuple(_) | Obj::Set(_) | Obj::Dict(_)
        );
        // `depth` counts the containers around this value.
        if container && depth >= MAX_DEPTH {
            return Err(fail(E::TooDeep(MAX_DEPTH)));
        }
        let cost = std::mem::size_of::<Value>() as u64 + payload_bytes(obj);
        self.left = self
            .left
            .checked_sub(cost)
            .ok_or_else(|| fail(E::TooLarge(self.limit)))?;
        if self.set_on_path(id, true) {
            return Err(fail(E::Recursive));
        }
        let items = |this: &mut Self, ids: &[Id]| -> Result<Vec<Value>, PickleError> {
            ids.iter().map(|&i| this.value(i, depth + 1)).collect()
        };
        let value = match obj {
            Obj::None => Value::None,
            Obj::Bool(b) => Value::Bool(*b),
            Obj::Int(i) => Value::Int(*i),
            Obj::Float(f) => Value::Float(*f),
            Obj::Bytes(b) => Value::Bytes(b.clone()),
            Obj::Str(s) => Value::Str(s.clone()),
            Obj::List(ids) => Value::List(items(self, ids)?),
            Obj::Tuple(ids) => Value::Tuple(items(self, ids)?),
            Obj::Set(ids) => Value::Set(items(self, ids)?),
            Obj::Dict(pairs) => Value::Dict(
                pairs
                    .iter()
                    .map(|&(k, v)| Ok((self.value(k, depth + 1)?, self.value(v, depth + 1)?)))
                    .collect::<Result<_, PickleError>>()?,
            ),
            Obj::Global(g) | Obj::Opaque(g) => Value::Opaque {
                module: g.module.clone(),
                name: g.name.clone(),
            },
            Obj::Dtype(_) => Value::Opaque {
                module: "numpy".into(),
                name: "dtype".into(),
            },
            Obj::PendingArray => return Err(fail(E::ArrayWithoutState)),
            Obj::Array(a) => Value::Array(a.clone()),
        };
        self.set_on_path(id, false);
        Ok(value)
    }

    /// Marks `id` as being expanded (or done); returns the previous mark.
    fn set_on_path(&mut self, id: Id, on: bool) -> bool {
        let mark = self
            .on_path
            .get_mut(id)
            .expect("on_path has one entry per object");
        std::mem::replace(mark, on)
    }
}

/// Heap bytes a copy of `obj` takes beyond its `Value`.
fn payload_bytes(obj: &Obj) -> u64 {
    let n = match obj {
        Obj::Bytes(b) => b.len(),
        Obj::Str(s) => s.len(),
        Obj::Global(g) | Obj::Opaque(g) => g.module.len() + g.name.len(),
        Obj::Array(a) => {
            let items = match &a.data {
                ArrayData::F32(v) => v.len() * 4,
                ArrayData::F64(v) => v.len() * 8,
                ArrayData::I8(v) => v.len(),
                ArrayData::I16(v) => v.len() * 2,
                ArrayData::I32(v) => v.len() * 4,
                ArrayData::I64(v) => v.len() * 8,
                ArrayData::U8(v) => v.len(),
                ArrayData::U16(v) => v.len() * 2,
                ArrayData::U32(v) => v.len() * 4,
                ArrayData::U64(v) => v.len() * 8,
                ArrayData::Bool(v) => v.len(),
                ArrayData::Bytes { data, .. } => data.len(),
                ArrayData::Unicode { data, .. } => data.len() * 4,
            };
            items + a.shape.len() * std::mem::size_of::<usize>()
        }
        _ => 0,
    };
    n as u64
}
