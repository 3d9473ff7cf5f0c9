//! Pickle values built for tests and the tests that need them whole: the
//! writer's output read back by the reader. The same values go to CPython
//! in `oracles::pickle`.

use gestadapt_formats::array::{Array, ArrayData};
use gestadapt_formats::pickle::opcodes::*;
use gestadapt_formats::pickle::{load, parse, to_bytes, write, PickleWriteError, Value, MAX_DEPTH};

pub fn s(text: &str) -> Value {
    Value::Str(text.into())
}

pub fn arr(shape: &[usize], data: ArrayData) -> Value {
    Value::Array(Array {
        shape: shape.to_vec(),
        data,
    })
}

/// Little-endian bytes of the elements, as numpy's `tobytes()` of a
/// `<`-ordered copy.
pub fn le_bytes(data: &ArrayData) -> Vec<u8> {
    fn flat<T, const N: usize>(v: &[T], f: fn(&T) -> [u8; N]) -> Vec<u8> {
        v.iter().flat_map(f).collect()
    }
    match data {
        ArrayData::F32(v) => flat(v, |x| x.to_le_bytes()),
        ArrayData::F64(v) => flat(v, |x| x.to_le_bytes()),
        ArrayData::I8(v) => flat(v, |x| x.to_le_bytes()),
        ArrayData::I16(v) => flat(v, |x| x.to_le_bytes()),
        ArrayData::I32(v) => flat(v, |x| x.to_le_bytes()),
        ArrayData::I64(v) => flat(v, |x| x.to_le_bytes()),
        ArrayData::U8(v) => v.clone(),
        ArrayData::U16(v) => flat(v, |x| x.to_le_bytes()),
        ArrayData::U32(v) => flat(v, |x| x.to_le_bytes()),
        ArrayData::U64(v) => flat(v, |x| x.to_le_bytes()),
        ArrayData::Bool(v) => v.iter().map(|&b| u8::from(b)).collect(),
        ArrayData::Bytes { data, .. } => data.clone(),
        ArrayData::Unicode { data, .. } => flat(data, |x| x.to_le_bytes()),
    }
}

/// Equal, comparing floats (and float array elements) by bits, so that
/// NaNs compare.
pub fn same(a: &Value, b: &Value) -> bool {
    let all =
        |x: &[Value], y: &[Value]| x.len() == y.len() && x.iter().zip(y).all(|(x, y)| same(x, y));
    match (a, b) {
        (Value::Float(x), Value::Float(y)) => x.to_bits() == y.to_bits(),
        (Value::Array(x), Value::Array(y)) => {
            x.shape == y.shape
                && x.dtype_name() == y.dtype_name()
                && le_bytes(&x.data) == le_bytes(&y.data)
        }
        (Value::List(x), Value::List(y))
        | (Value::Tuple(x), Value::Tuple(y))
        | (Value::Set(x), Value::Set(y)) => all(x, y),
        (Value::Dict(x), Value::Dict(y)) => {
            x.len() == y.len()
                && x.iter()
                    .zip(y)
                    .all(|((k, v), (l, w))| same(k, l) && same(v, w))
        }
        _ => a == b,
    }
}

/// Every kind of value, every dtype, 0-d to 3-d arrays, odd floats and
/// ints, text and bytes of every latin-1 value, batches past 1000, and
/// more than 256 memo entries.
pub fn every_kind() -> Value {
    let nan_payload = f64::from_bits(0x7ff8_0000_dead_beef);
    let mut f32s: Vec<f32> = (0..24).map(|i| i as f32 * 0.37 - 4.0).collect();
    f32s[..5].copy_from_slice(&[f32::NAN, -f32::NAN, f32::INFINITY, -0.0, f32::from_bits(1)]);
    let all_bytes: Vec<u8> = (0..=255).collect();
    let chars: Vec<Value> = (0..=255u8)
        .chain(0..=255)
        .map(|c| Value::Str(char::from(c).to_string()))
        .collect();
    let ints = [
        0,
        1,
        255,
        256,
        65535,
        65536,
        -1,
        -256,
        i32::MAX.into(),
        i32::MIN.into(),
        1 << 31,
        -(1 << 31) - 1,
        1 << 40,
        -(1 << 39),
        -(1 << 40),
        i64::MAX,
        i64::MIN,
    ];
    Value::Dict(vec![
        (s("f32_3d"), arr(&[2, 3, 4], ArrayData::F32(f32s))),
        (
            s("f64"),
            arr(
                &[6],
                ArrayData::F64(vec![
                    nan_payload,
                    f64::NEG_INFINITY,
                    -0.0,
                    1e-310,
                    f64::MAX,
                    0.1,
                ]),
            ),
        ),
        (s("i8"), arr(&[4], ArrayData::I8(vec![-128, -1, 0, 127]))),
        (
            s("i16"),
            arr(&[2, 2], ArrayData::I16(vec![i16::MIN, -1, 1, i16::MAX])),
        ),
        (
            s("i32"),
            arr(&[3], ArrayData::I32(vec![i32::MIN, 0, i32::MAX])),
        ),
        (s("i64_0d"), arr(&[], ArrayData::I64(vec![i64::MIN]))),
        (s("u8_all"), arr(&[256], ArrayData::U8(all_bytes.clone()))),
        (s("u8_one"), arr(&[1], ArrayData::U8(b"b".to_vec()))),
        (s("u16"), arr(&[1, 2], ArrayData::U16(vec![0, u16::MAX]))),
        (s("u32"), arr(&[2], ArrayData::U32(vec![7, u32::MAX]))),
        (s("u64"), arr(&[2, 1], ArrayData::U64(vec![0, u64::MAX]))),
        (
            s("bool"),
            arr(&[2, 2], ArrayData::Bool(vec![true, false, false, true])),
        ),
        (
            s("s4"),
            arr(
                &[3],
                ArrayData::Bytes {
                    width: 4,
                    data: b"seth\0\0\0\0ab\xff\0".to_vec(),
                },
            ),
        ),
        (
            s("s4_0d"),
            arr(
                &[],
                ArrayData::Bytes {
                    width: 4,
                    data: b"abcd".to_vec(),
                },
            ),
        ),
        (s("f32_0d"), arr(&[], ArrayData::F32(vec![2.5]))),
        (s("f32_empty"), arr(&[0, 3], ArrayData::F32(vec![]))),
        (
            s("f64_4d"),
            arr(&[1, 2, 1, 2], ArrayData::F64(vec![1.0, 2.0, 3.0, 4.0])),
        ),
        (
            s("nested"),
            Value::List(vec![
                Value::Tuple(vec![
                    Value::Int(1),
                    Value::List(vec![Value::Dict(vec![(s("k"), Value::Tuple(vec![]))])]),
                ]),
                Value::Tuple(vec![
                    Value::None,
                    Value::Bool(true),
                    Value::Bool(false),
                    s("four"),
                ]),
                Value::Tuple(vec![Value::Int(9)]),
                Value::Tuple(vec![Value::Int(1), Value::Int(2), Value::Int(3)]),
                Value::Dict(vec![]),
                Value::List(vec![]),
                Value::List(vec![s("single")]),
            ]),
        ),
        (s("text"), s("héllo wörld € 😀 \n\0 ÿ")),
        (s("empty_text"), s("")),
        (s("all_bytes"), Value::Bytes(all_bytes)),
        (s("empty_bytes"), Value::Bytes(vec![])),
        (s("high_byte"), Value::Bytes(vec![0x80])),
        (
            s("ints"),
            Value::List(ints.iter().map(|&i| Value::Int(i)).collect()),
        ),
        (
            s("floats"),
            Value::List(
                [
                    nan_payload,
                    -f64::NAN,
                    f64::INFINITY,
                    f64::NEG_INFINITY,
                    -0.0,
                    1e-310,
                    0.1,
                ]
                .map(Value::Float)
                .to_vec(),
            ),
        ),
        (s("chars"), Value::List(chars)),
        (
            s("long_list"),
            Value::List((0..1001).map(Value::Int).collect()),
        ),
        (
            s("long_dict"),
            Value::Dict(
                (0..2001)
                    .map(|i| (s(&format!("key{i}")), Value::Int(-i)))
                    .collect(),
            ),
        ),
        (Value::Int(7), s("int key")),
        (Value::Float(1.5), s("float key")),
        (Value::None, s("None key")),
        (Value::Bytes(b"bk".to_vec()), s("bytes key")),
        (
            Value::Tuple(vec![Value::Int(1), s("tuple key")]),
            Value::Set(vec![Value::Int(3)]),
        ),
        (s("empty_set"), Value::Set(vec![])),
    ])
}

/// A SHOW-like file (T frames) with invented values.
pub fn show_like(t: usize) -> Value {
    let f32s = |n: usize, scale: f32| -> Vec<f32> {
        (0..n)
            .map(|i| ((i * 7919 % 1000) as f32 / 1000.0 - 0.5) * scale)
            .collect()
    };
    Value::Dict(vec![
        (
            s("jaw_pose"),
            arr(&[t, 3], ArrayData::F32(f32s(t * 3, 0.2))),
        ),
        (
            s("global_orient"),
            arr(&[t, 1, 3], ArrayData::F32(f32s(t * 3, 3.0))),
        ),
        (
            s("body_pose_axis"),
            arr(&[t, 63], ArrayData::F32(f32s(t * 63, 1.0))),
        ),
        (
            s("left_hand_pose"),
            arr(&[t, 12], ArrayData::F32(f32s(t * 12, 2.0))),
        ),
        (s("betas"), arr(&[1, 300], ArrayData::F32(f32s(300, 4.0)))),
        (s("speaker_name"), s("x")),
        (s("width"), Value::Int(1280)),
    ])
}

/// The opcodes of a pickle the writer made, checking that each is a
/// protocol-2 opcode the writer means to use and that STOP ends it.
fn written_opcodes(bytes: &[u8]) -> Vec<u8> {
    assert_eq!(bytes[..2], [PROTO, 2]);
    let mut ops = Vec::new();
    let mut i = 2;
    loop {
        let op = bytes[i];
        i += 1;
        ops.push(op);
        let arg = match op {
            BINPUT | BINGET | BININT1 => 1,
            BININT2 => 2,
            BININT | LONG_BINPUT | LONG_BINGET => 4,
            BINFLOAT => 8,
            LONG1 => 1 + usize::from(bytes[i]),
            BINUNICODE => 4 + u32::from_le_bytes(bytes[i..i + 4].try_into().unwrap()) as usize,
            GLOBAL => {
                let line =
                    |from: usize| bytes[from..].iter().position(|&b| b == b'\n').unwrap() + 1;
                let module = line(i);
                module + line(i + module)
            }
            NONE | NEWTRUE | NEWFALSE | MARK | TUPLE | TUPLE1 | TUPLE2 | TUPLE3 | EMPTY_TUPLE
            | EMPTY_LIST | APPEND | APPENDS | EMPTY_DICT | SETITEM | SETITEMS | REDUCE | BUILD => 0,
            STOP => {
                assert_eq!(i, bytes.len(), "bytes after STOP");
                return ops;
            }
            _ => panic!(
                "byte {}: opcode 0x{op:02x} ({:?}) is not one the writer uses",
                i - 1,
                opcode_name(op)
            ),
        };
        i += arg;
    }
}

#[test]
fn writer_round_trips_every_kind_of_value_through_the_reader() {
    let v = every_kind();
    let bytes = to_bytes(&v).unwrap();
    let back = parse(&bytes).unwrap();
    assert!(same(&back, &v), "read back differently:\n{back:?}");
    // Without the bits comparison the NaNs would differ.
    assert_ne!(back, v);
    let mut used: Vec<&str> = written_opcodes(&bytes)
        .into_iter()
        .map(|op| opcode_name(op).unwrap())
        .collect();
    used.sort_unstable();
    used.dedup();
    assert_eq!(
        used,
        [
            "APPEND",
            "APPENDS",
            "BINFLOAT",
            "BINGET",
            "BININT",
            "BININT1",
            "BININT2",
            "BINPUT",
            "BINUNICODE",
            "BUILD",
            "EMPTY_DICT",
            "EMPTY_LIST",
            "EMPTY_TUPLE",
            "GLOBAL",
            "LONG1",
            "LONG_BINGET",
            "LONG_BINPUT",
            "MARK",
            "NEWFALSE",
            "NEWTRUE",
            "NONE",
            "REDUCE",
            "SETITEM",
            "SETITEMS",
            "STOP",
            "TUPLE",
            "TUPLE1",
            "TUPLE2",
            "TUPLE3",
        ]
    );
    // A value nested as deep as the reader allows round-trips too.
    let mut deep = Value::Int(1);
    for _ in 0..MAX_DEPTH {
        deep = Value::List(vec![deep]);
    }
    assert_eq!(parse(&to_bytes(&deep).unwrap()).unwrap(), deep);
}

#[test]
fn write_replaces_the_file_whole_or_not_at_all() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("take.pkl");
    std::fs::write(&path, b"old").unwrap();
    let v = show_like(4);
    write(&path, &v).unwrap();
    assert_eq!(load(&path).unwrap(), v);
    let bad = Value::Dict(vec![(
        s("x"),
        Value::Opaque {
            module: "m".into(),
            name: "f".into(),
        },
    )]);
    let err = write(&path, &bad).unwrap_err();
    assert_eq!(
        err.to_string(),
        format!(
            "{}: cannot pickle value[\"x\"]: opaque object m.f stands for Python code, not data",
            path.display()
        )
    );
    let err = write(&dir.path().join("missing/take.pkl"), &v).unwrap_err();
    assert!(matches!(err, PickleWriteError::Io { .. }), "{err}");
    // The file is untouched by the failed write, and no partial file
    // is left beside it.
    assert_eq!(load(&path).unwrap(), v);
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, ["take.pkl"]);
}
