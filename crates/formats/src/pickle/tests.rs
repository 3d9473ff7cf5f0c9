use super::opcodes::*;
use super::*;
use crate::array::ArrayData;
use gestadapt_testkit::shared;
use PickleErrorKind as E;

// --- a tiny pickle writer, opcode by opcode -------------------------

struct Pk(Vec<u8>);

impl Pk {
    fn proto(version: u8) -> Pk {
        Pk(vec![PROTO, version])
    }
    fn op(&mut self, op: u8) -> &mut Pk {
        self.0.push(op);
        self
    }
    fn raw(&mut self, bytes: &[u8]) -> &mut Pk {
        self.0.extend_from_slice(bytes);
        self
    }
    /// An int as Python writes it: BININT1, BININT2, BININT or LONG1.
    fn int(&mut self, v: i64) -> &mut Pk {
        if let Ok(b) = u8::try_from(v) {
            self.op(BININT1).raw(&[b])
        } else if let Ok(w) = u16::try_from(v) {
            self.op(BININT2).raw(&w.to_le_bytes())
        } else if let Ok(i) = i32::try_from(v) {
            self.op(BININT).raw(&i.to_le_bytes())
        } else {
            let mut bytes = v.to_le_bytes().to_vec();
            // Shortest two's complement, as pickle.encode_long.
            while let [.., prev, last] = bytes[..] {
                let redundant =
                    (last == 0 && prev & 0x80 == 0) || (last == 0xff && prev & 0x80 != 0);
                if !redundant {
                    break;
                }
                bytes.pop();
            }
            self.op(LONG1).raw(&[bytes.len() as u8]).raw(&bytes)
        }
    }
    fn float(&mut self, v: f64) -> &mut Pk {
        self.op(BINFLOAT).raw(&v.to_be_bytes())
    }
    fn uni(&mut self, s: &str) -> &mut Pk {
        self.op(BINUNICODE)
            .raw(&(s.len() as u32).to_le_bytes())
            .raw(s.as_bytes())
    }
    fn short_uni(&mut self, s: &str) -> &mut Pk {
        self.op(SHORT_BINUNICODE)
            .raw(&[s.len() as u8])
            .raw(s.as_bytes())
    }
    fn binbytes(&mut self, b: &[u8]) -> &mut Pk {
        self.op(BINBYTES)
            .raw(&(b.len() as u32).to_le_bytes())
            .raw(b)
    }
    fn global(&mut self, module: &str, name: &str) -> &mut Pk {
        self.op(GLOBAL)
            .raw(module.as_bytes())
            .raw(b"\n")
            .raw(name.as_bytes())
            .raw(b"\n")
    }
    fn put(&mut self, index: u8) -> &mut Pk {
        self.op(BINPUT).raw(&[index])
    }
    fn get(&mut self, index: u8) -> &mut Pk {
        self.op(BINGET).raw(&[index])
    }
    fn tuple_of_ints(&mut self, dims: &[i64]) -> &mut Pk {
        if dims.is_empty() {
            return self.op(EMPTY_TUPLE);
        }
        self.op(MARK);
        for &d in dims {
            self.int(d);
        }
        self.op(TUPLE)
    }
    /// `bytes` as Python 3 writes them at protocol 2.
    fn latin1_bytes(&mut self, b: &[u8]) -> &mut Pk {
        let text: String = b.iter().map(|&c| char::from(c)).collect();
        self.global("_codecs", "encode")
            .uni(&text)
            .uni("latin1")
            .op(TUPLE2)
            .op(REDUCE)
    }
    /// `numpy.dtype(descr)` with its BUILD state, as numpy writes it.
    fn dtype(&mut self, descr: &str, order: &str) -> &mut Pk {
        self.global("numpy", "dtype")
            .uni(descr)
            .op(NEWFALSE)
            .op(NEWTRUE)
            .op(TUPLE3)
            .op(REDUCE)
            .op(MARK)
            .int(3)
            .uni(order)
            .op(NONE)
            .op(NONE)
            .op(NONE)
            .int(-1)
            .int(-1)
            .int(0)
            .op(TUPLE)
            .op(BUILD)
    }
    /// An ndarray as numpy writes it at protocol 2: `_reconstruct`,
    /// then BUILD with `(1, shape, dtype, is_fortran, data)`.
    fn ndarray(
        &mut self,
        descr: &str,
        order: &str,
        dims: &[i64],
        fortran: bool,
        raw: &[u8],
    ) -> &mut Pk {
        self.global("numpy.core.multiarray", "_reconstruct")
            .global("numpy", "ndarray")
            .int(0)
            .op(TUPLE1)
            .latin1_bytes(b"b")
            .op(TUPLE3)
            .op(REDUCE)
            .op(MARK)
            .int(1)
            .tuple_of_ints(dims)
            .dtype(descr, order)
            .op(if fortran { NEWTRUE } else { NEWFALSE })
            .latin1_bytes(raw)
            .op(TUPLE)
            .op(BUILD)
    }
    fn stop(&mut self) -> Vec<u8> {
        self.op(STOP);
        self.0.clone()
    }
}

fn parse_ok(bytes: &[u8]) -> Value {
    parse(bytes).unwrap_or_else(|e| panic!("parse failed: {e}"))
}

fn s(text: &str) -> Value {
    Value::Str(text.into())
}

fn f64_bytes_le(values: &[f64]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

/// A pickle using most of what SHOW files use: memo, nested dicts, an
/// array, an opaque torch global, a list of floats.
fn kitchen_sink() -> Vec<u8> {
    let mut p = Pk::proto(2);
    p.op(EMPTY_DICT).put(0).op(MARK);
    p.uni("losses").op(EMPTY_DICT).op(MARK).uni("loss");
    p.global("torch._utils", "_rebuild_tensor_v2")
        .put(1)
        .op(MARK);
    p.global("torch.storage", "_load_from_bytes")
        .latin1_bytes(b"\x80\x02storage")
        .op(TUPLE1)
        .op(REDUCE);
    p.int(0).op(EMPTY_TUPLE).op(EMPTY_TUPLE).op(NEWTRUE);
    p.global("collections", "OrderedDict")
        .op(EMPTY_TUPLE)
        .op(REDUCE)
        .op(TUPLE)
        .op(REDUCE);
    p.op(SETITEMS);
    p.uni("width")
        .int(1280)
        .uni("center")
        .op(EMPTY_LIST)
        .op(MARK)
        .float(640.0)
        .float(360.0)
        .op(APPENDS);
    p.uni("pose")
        .ndarray("f4", "<", &[2, 3], false, &[0u8; 24])
        .put(2);
    p.uni("again")
        .get(2)
        .uni("name")
        .uni("seth")
        .uni("big")
        .int(1 << 40);
    p.op(SETITEMS);
    p.stop()
}

// --- well-formed pickles --------------------------------------------

#[test]
fn protocol2_scalars_containers_and_memo() {
    let mut p = Pk::proto(2);
    p.op(EMPTY_DICT).put(0).op(MARK);
    p.uni("none").op(NONE);
    p.uni("true").op(NEWTRUE).uni("false").op(NEWFALSE);
    p.uni("small")
        .int(7)
        .uni("mid")
        .int(1000)
        .uni("neg")
        .int(-5);
    p.uni("i32").int(-70000).uni("big").int(1 << 40);
    p.uni("min").int(i64::MIN).uni("max").int(i64::MAX);
    p.uni("long0").op(LONG1).raw(&[0]);
    p.uni("float").float(-1.5);
    p.uni("text").uni("héllo");
    // A Python 2 str, read as latin-1.
    p.uni("py2")
        .op(SHORT_BINSTRING)
        .raw(&[4, b'c', b'a', b'f', 0xe9]);
    p.uni("list")
        .op(EMPTY_LIST)
        .put(1)
        .op(MARK)
        .int(1)
        .int(2)
        .op(APPENDS);
    p.uni("tuple").int(1).uni("a").op(TUPLE2);
    p.uni("empty").op(EMPTY_TUPLE);
    p.uni("same_list").get(1);
    p.op(SETITEMS);
    let v = parse_ok(&p.stop());
    let keys: Vec<&str> = v
        .as_dict()
        .unwrap()
        .iter()
        .map(|(k, _)| k.as_str().unwrap())
        .collect();
    assert_eq!(
        keys,
        [
            "none",
            "true",
            "false",
            "small",
            "mid",
            "neg",
            "i32",
            "big",
            "min",
            "max",
            "long0",
            "float",
            "text",
            "py2",
            "list",
            "tuple",
            "empty",
            "same_list"
        ]
    );
    assert_eq!(v.get("none"), Some(&Value::None));
    assert_eq!(v.get("true"), Some(&Value::Bool(true)));
    assert_eq!(v.get("false"), Some(&Value::Bool(false)));
    assert_eq!(v.get("small").and_then(Value::as_int), Some(7));
    assert_eq!(v.get("mid").and_then(Value::as_int), Some(1000));
    assert_eq!(v.get("neg").and_then(Value::as_int), Some(-5));
    assert_eq!(v.get("i32").and_then(Value::as_int), Some(-70000));
    assert_eq!(v.get("big").and_then(Value::as_int), Some(1 << 40));
    assert_eq!(v.get("min").and_then(Value::as_int), Some(i64::MIN));
    assert_eq!(v.get("max").and_then(Value::as_int), Some(i64::MAX));
    assert_eq!(v.get("long0").and_then(Value::as_int), Some(0));
    assert_eq!(v.get("float").and_then(Value::as_f64), Some(-1.5));
    assert_eq!(v.get("text").and_then(Value::as_str), Some("héllo"));
    assert_eq!(v.get("py2").and_then(Value::as_str), Some("café"));
    assert_eq!(
        v.get("list"),
        Some(&Value::List(vec![Value::Int(1), Value::Int(2)]))
    );
    assert_eq!(v.get("same_list"), v.get("list"));
    assert_eq!(
        v.get("tuple"),
        Some(&Value::Tuple(vec![Value::Int(1), s("a")]))
    );
    assert_eq!(v.get("empty"), Some(&Value::Tuple(vec![])));
    assert_eq!(v.get("missing"), None);
}

#[test]
fn long_integers_at_the_i64_edges() {
    // 2**63 needs 9 bytes: out of range, refused; -2**63 as 9 bytes
    // with a redundant sign byte still fits.
    let too_big = [LONG1, 9, 0, 0, 0, 0, 0, 0, 0, 0x80, 0x00, STOP];
    let err = parse(&[&[PROTO, 2][..], &too_big].concat()).unwrap_err();
    assert_eq!(err.kind, PickleErrorKind::IntTooLarge(9));
    let min_padded = [PROTO, 2, LONG1, 9, 0, 0, 0, 0, 0, 0, 0, 0x80, 0xff, STOP];
    assert_eq!(parse_ok(&min_padded), Value::Int(i64::MIN));
    let minus_one = [PROTO, 2, LONG4, 1, 0, 0, 0, 0xff, STOP];
    assert_eq!(parse_ok(&minus_one), Value::Int(-1));
}

#[test]
fn protocol4_frame_memoize_stack_global_bytes_and_sets() {
    let mut body = Pk(Vec::new());
    body.op(EMPTY_DICT).op(MEMOIZE).op(MARK);
    body.short_uni("key").op(MEMOIZE);
    body.short_uni("mod")
        .short_uni("Cls")
        .op(STACK_GLOBAL)
        .op(MEMOIZE);
    body.short_uni("again").get(1); // the memoized "key"
    body.short_uni("bytes")
        .op(SHORT_BINBYTES)
        .raw(&[3, 1, 2, 3]);
    body.short_uni("bytes8")
        .op(BINBYTES8)
        .raw(&2u64.to_le_bytes())
        .raw(b"xy");
    body.short_uni("text8")
        .op(BINUNICODE8)
        .raw(&2u64.to_le_bytes())
        .raw(b"ok");
    body.short_uni("set")
        .op(EMPTY_SET)
        .op(MARK)
        .int(1)
        .int(2)
        .op(ADDITEMS);
    body.short_uni("frozen").op(MARK).int(3).op(FROZENSET);
    body.short_uni("long")
        .op(LONG_BINPUT)
        .raw(&7u32.to_le_bytes())
        .int(5);
    body.short_uni("long_get")
        .op(LONG_BINGET)
        .raw(&7u32.to_le_bytes());
    body.op(SETITEMS).op(STOP);
    let mut p = Pk::proto(4);
    p.op(FRAME)
        .raw(&(body.0.len() as u64).to_le_bytes())
        .raw(&body.0);
    let v = parse_ok(&p.0);
    let opaque = Value::Opaque {
        module: "mod".into(),
        name: "Cls".into(),
    };
    assert_eq!(v.get("key"), Some(&opaque));
    assert_eq!(v.get("again"), Some(&s("key")));
    assert_eq!(v.get("bytes"), Some(&Value::Bytes(vec![1, 2, 3])));
    assert_eq!(v.get("bytes8"), Some(&Value::Bytes(b"xy".to_vec())));
    assert_eq!(v.get("text8"), Some(&s("ok")));
    assert_eq!(
        v.get("set"),
        Some(&Value::Set(vec![Value::Int(1), Value::Int(2)]))
    );
    assert_eq!(v.get("frozen"), Some(&Value::Set(vec![Value::Int(3)])));
    assert_eq!(v.get("long_get"), Some(&s("long")));
}

#[test]
fn protocol5_bytearray_and_frombuffer_fortran_array() {
    // C values 10*i + j for shape (2, 3); the buffer is in Fortran order.
    let fortran: Vec<f64> = (0..3)
        .flat_map(|j| (0..2).map(move |i| f64::from(10 * i + j)))
        .collect();
    let raw = f64_bytes_le(&fortran);
    let mut p = Pk::proto(5);
    p.op(MARK);
    p.short_uni("numpy._core.numeric")
        .short_uni("_frombuffer")
        .op(STACK_GLOBAL);
    p.op(MARK);
    p.op(BYTEARRAY8)
        .raw(&(raw.len() as u64).to_le_bytes())
        .raw(&raw)
        .op(READONLY_BUFFER);
    p.dtype("f8", "<")
        .tuple_of_ints(&[2, 3])
        .short_uni("F")
        .op(TUPLE)
        .op(REDUCE);
    p.op(BYTEARRAY8).raw(&2u64.to_le_bytes()).raw(b"hi");
    p.op(LIST);
    let v = parse_ok(&p.stop());
    let items = v.as_list().unwrap();
    let array = items[0].as_array().unwrap();
    assert_eq!(array.shape, [2, 3]);
    assert_eq!(
        array.data,
        ArrayData::F64(vec![0.0, 1.0, 2.0, 10.0, 11.0, 12.0])
    );
    assert_eq!(items[1], Value::Bytes(b"hi".to_vec()));
}

#[test]
fn fortran_ordered_float64_array_becomes_c_order() {
    // C values 100*i + 10*j + k for shape (2, 3, 4); Fortran order runs
    // i fastest, then j, then k.
    let mut fortran = Vec::new();
    for k in 0..4 {
        for j in 0..3 {
            for i in 0..2 {
                fortran.push(f64::from(100 * i + 10 * j + k));
            }
        }
    }
    let v = parse_ok(
        &Pk::proto(2)
            .ndarray("f8", "<", &[2, 3, 4], true, &f64_bytes_le(&fortran))
            .stop(),
    );
    let array = v.as_array().unwrap();
    assert_eq!(array.shape, [2, 3, 4]);
    let expected: Vec<f64> = (0..2)
        .flat_map(|i| {
            (0..3).flat_map(move |j| (0..4).map(move |k| f64::from(100 * i + 10 * j + k)))
        })
        .collect();
    assert_eq!(array.data, ArrayData::F64(expected));
}

#[test]
fn big_endian_int32_array_is_byte_swapped() {
    let values = [1i32, -2, 70000];
    let raw: Vec<u8> = values.iter().flat_map(|v| v.to_be_bytes()).collect();
    let v = parse_ok(&Pk::proto(2).ndarray("i4", ">", &[3], false, &raw).stop());
    assert_eq!(v.as_array().unwrap().data, ArrayData::I32(values.to_vec()));
}

#[test]
fn numpy_2_module_and_other_dtypes() {
    let mut p = Pk::proto(2);
    p.op(MARK);
    p.global("numpy._core.multiarray", "_reconstruct")
        .global("numpy", "ndarray");
    p.int(0).op(TUPLE1).latin1_bytes(b"b").op(TUPLE3).op(REDUCE);
    p.op(MARK)
        .int(1)
        .tuple_of_ints(&[2])
        .dtype("S4", "|")
        .op(NEWFALSE)
        .latin1_bytes(b"seth\0ab\0")
        .op(TUPLE)
        .op(BUILD);
    p.ndarray("b1", "|", &[3], false, &[1, 0, 1]);
    p.ndarray("u2", ">", &[2], false, &[0x01, 0x02, 0xff, 0xff]);
    p.ndarray("i8", "<", &[1], false, &(-3i64).to_le_bytes());
    // An empty array: numpy writes b'' as `__builtin__.bytes()`.
    p.ndarray("f4", "<", &[0, 3], false, &[]);
    p.op(LIST);
    let v = parse_ok(&p.stop());
    let arrays: Vec<&Array> = v
        .as_list()
        .unwrap()
        .iter()
        .map(|a| a.as_array().unwrap())
        .collect();
    assert_eq!(
        arrays[0].data,
        ArrayData::Bytes {
            width: 4,
            data: b"seth\0ab\0".to_vec()
        }
    );
    assert_eq!(arrays[0].dtype_name(), "|S4");
    assert_eq!(arrays[1].data, ArrayData::Bool(vec![true, false, true]));
    assert_eq!(arrays[2].data, ArrayData::U16(vec![0x0102, 0xffff]));
    assert_eq!(arrays[3].data, ArrayData::I64(vec![-3]));
    assert_eq!(
        (arrays[4].shape.as_slice(), arrays[4].len()),
        (&[0, 3][..], 0)
    );

    let mut p = Pk::proto(2);
    p.global("numpy.core.multiarray", "_reconstruct")
        .global("numpy", "ndarray");
    p.int(0).op(TUPLE1).latin1_bytes(b"b").op(TUPLE3).op(REDUCE);
    p.op(MARK)
        .int(1)
        .tuple_of_ints(&[0])
        .dtype("f4", "<")
        .op(NEWFALSE);
    p.global("__builtin__", "bytes")
        .op(EMPTY_TUPLE)
        .op(REDUCE)
        .op(TUPLE)
        .op(BUILD);
    assert_eq!(
        parse_ok(&p.stop()).as_array().unwrap().data,
        ArrayData::F32(vec![])
    );
}

#[test]
fn numpy_scalars_are_zero_d_arrays() {
    // As numpy writes `np.float32(2.5)` at protocol 4.
    let mut p = Pk::proto(4);
    p.op(MARK);
    p.short_uni("numpy.core.multiarray")
        .short_uni("scalar")
        .op(STACK_GLOBAL)
        .op(MEMOIZE);
    p.dtype("f4", "<")
        .op(SHORT_BINBYTES)
        .raw(&[4])
        .raw(&2.5f32.to_le_bytes())
        .op(TUPLE2)
        .op(REDUCE);
    p.get(0)
        .dtype("i8", ">")
        .op(SHORT_BINBYTES)
        .raw(&[8])
        .raw(&(-7i64).to_be_bytes())
        .op(TUPLE2)
        .op(REDUCE);
    p.op(TUPLE);
    let v = parse_ok(&p.stop());
    let items = v.as_list().unwrap();
    let a = items[0].as_array().unwrap();
    assert_eq!((a.shape.len(), &a.data), (0, &ArrayData::F32(vec![2.5])));
    let b = items[1].as_array().unwrap();
    assert_eq!((b.shape.len(), &b.data), (0, &ArrayData::I64(vec![-7])));
}

/// Python objects are shared: the SHOW file memoizes a dtype *before*
/// its BUILD gives it a byte order, then reuses it by BINGET.
#[test]
fn memoized_dtype_keeps_the_byte_order_its_build_set_later() {
    let raw: Vec<u8> = [1i32, 2].iter().flat_map(|v| v.to_be_bytes()).collect();
    let mut p = Pk::proto(2);
    p.op(MARK);
    p.global("numpy.core.multiarray", "_reconstruct")
        .put(0)
        .global("numpy", "ndarray")
        .put(1);
    p.int(0).op(TUPLE1).latin1_bytes(b"b").op(TUPLE3).op(REDUCE);
    p.op(MARK).int(1).tuple_of_ints(&[2]);
    p.global("numpy", "dtype")
        .uni("i4")
        .op(NEWFALSE)
        .op(NEWTRUE)
        .op(TUPLE3)
        .op(REDUCE)
        .put(2);
    p.op(MARK)
        .int(3)
        .uni(">")
        .op(NONE)
        .op(NONE)
        .op(NONE)
        .int(-1)
        .int(-1)
        .int(0)
        .op(TUPLE)
        .op(BUILD);
    p.op(NEWFALSE).latin1_bytes(&raw).op(TUPLE).op(BUILD);
    p.get(0)
        .get(1)
        .int(0)
        .op(TUPLE1)
        .latin1_bytes(b"b")
        .op(TUPLE3)
        .op(REDUCE);
    p.op(MARK)
        .int(1)
        .tuple_of_ints(&[2])
        .get(2)
        .op(NEWFALSE)
        .latin1_bytes(&raw)
        .op(TUPLE)
        .op(BUILD);
    p.op(LIST);
    let v = parse_ok(&p.stop());
    for item in v.as_list().unwrap() {
        assert_eq!(item.as_array().unwrap().data, ArrayData::I32(vec![1, 2]));
    }
}

#[test]
fn shared_dict_filled_after_it_was_memoized() {
    // l = [d, d] where d gets its item only afterwards.
    let mut p = Pk::proto(2);
    p.op(EMPTY_LIST)
        .put(0)
        .op(MARK)
        .op(EMPTY_DICT)
        .put(1)
        .get(1)
        .op(APPENDS);
    p.get(1).uni("a").int(1).op(SETITEM).op(POP);
    let v = parse_ok(&p.stop());
    let d = Value::Dict(vec![(s("a"), Value::Int(1))]);
    assert_eq!(v, Value::List(vec![d.clone(), d]));
}

#[test]
fn a_bare_list_of_one_dict_is_unwrapped() {
    let one = parse_ok(
        &Pk::proto(2)
            .op(EMPTY_LIST)
            .op(EMPTY_DICT)
            .uni("a")
            .int(1)
            .op(SETITEM)
            .op(APPEND)
            .stop(),
    );
    assert_eq!(one, Value::Dict(vec![(s("a"), Value::Int(1))]));
    let two = parse_ok(
        &Pk::proto(2)
            .op(MARK)
            .op(EMPTY_DICT)
            .op(EMPTY_DICT)
            .op(LIST)
            .stop(),
    );
    assert_eq!(
        two,
        Value::List(vec![Value::Dict(vec![]), Value::Dict(vec![])])
    );
    let int = parse_ok(&Pk::proto(2).op(EMPTY_LIST).int(1).op(APPEND).stop());
    assert_eq!(int, Value::List(vec![Value::Int(1)]));
}

#[test]
fn repeated_dict_keys_are_kept_and_the_last_wins() {
    let v = parse_ok(
        &Pk::proto(2)
            .op(MARK)
            .uni("k")
            .int(1)
            .uni("k")
            .int(2)
            .op(DICT)
            .stop(),
    );
    assert_eq!(v.as_dict().unwrap().len(), 2);
    assert_eq!(v.get("k"), Some(&Value::Int(2)));
}

#[test]
fn unknown_globals_are_opaque_and_never_called() {
    let v = parse_ok(&kitchen_sink());
    let losses = v.get("losses").unwrap();
    assert_eq!(
        losses.get("loss"),
        Some(&Value::Opaque {
            module: "torch._utils".into(),
            name: "_rebuild_tensor_v2".into()
        })
    );
    // NEWOBJ, BUILD and APPENDS on an opaque instance.
    let mut p = Pk::proto(2);
    p.global("mod", "MyList")
        .op(EMPTY_TUPLE)
        .op(NEWOBJ)
        .op(MARK)
        .int(1)
        .op(APPENDS);
    p.op(EMPTY_DICT).op(BUILD);
    let v = parse_ok(&p.stop());
    assert_eq!(
        v,
        Value::Opaque {
            module: "mod".into(),
            name: "MyList".into()
        }
    );
}

/// `pickle.dumps(E())` where `E.__reduce__` returns
/// `(os.system, ('touch /tmp/pwned',))`, at protocols 2 and 4.
#[test]
fn os_system_reduce_is_opaque_and_does_not_run() {
    const P2: &[u8] =
        b"\x80\x02cposix\nsystem\nq\x00X\x10\x00\x00\x00touch /tmp/pwnedq\x01\x85q\x02Rq\x03.";
    const P4: &[u8] = b"\x80\x04\x95+\x00\x00\x00\x00\x00\x00\x00\x8c\x05posix\x94\x8c\x06system\x94\x93\x94\x8c\x10touch /tmp/pwned\x94\x85\x94R\x94.";
    let pwned = std::path::Path::new("/tmp/pwned");
    let existed = pwned.exists();
    for bytes in [P2, P4] {
        assert_eq!(
            parse_ok(bytes),
            Value::Opaque {
                module: "posix".into(),
                name: "system".into()
            }
        );
    }
    if existed {
        eprintln!("SKIPPED part of os_system_reduce_is_opaque_and_does_not_run: /tmp/pwned existed before");
    } else {
        assert!(!pwned.exists(), "/tmp/pwned was created");
    }
}

// --- hostile pickles: errors, never panics ---------------------------

#[test]
fn every_truncation_of_a_valid_pickle_is_an_error() {
    let full = kitchen_sink();
    parse_ok(&full);
    for len in 0..full.len() {
        assert!(parse(&full[..len]).is_err(), "prefix of {len} bytes parsed");
    }
}

#[test]
fn unknown_opcode_message() {
    let err = parse(&[PROTO, 2, 0xff, STOP]).unwrap_err();
    assert_eq!(err.to_string(), "byte 2: unknown opcode 0xff");
    let err = parse(b"\x80\x02I1\n.").unwrap_err();
    assert_eq!(
        err.to_string(),
        "byte 2: INT: protocol-0 text opcodes are not supported"
    );
    let err = parse(&[PROTO, 6, STOP]).unwrap_err();
    assert_eq!(
        err.to_string(),
        "byte 0: PROTO: protocol 6 is not supported (0-5 are)"
    );
}

#[test]
fn declared_length_past_the_end_message() {
    let err = parse(&[
        PROTO, 2, BINUNICODE, 0xff, 0xff, 0xff, 0x7f, b'a', b'b', STOP,
    ])
    .unwrap_err();
    assert_eq!(
        err.to_string(),
        "byte 2: BINUNICODE: declares 2147483647 bytes but only 3 remain"
    );
    let huge = u64::MAX.to_le_bytes();
    for op in [BINBYTES8, BINUNICODE8, BYTEARRAY8, FRAME] {
        let err = parse(&[&[PROTO, 4, op][..], &huge, b"."].concat()).unwrap_err();
        assert!(
            matches!(
                err.kind,
                PickleErrorKind::LengthPastEnd {
                    declared: u64::MAX,
                    remaining: 1
                }
            ),
            "{err}"
        );
    }
    for op in [BINBYTES, BINSTRING, LONG4] {
        let err = parse(&[PROTO, 2, op, 0xff, 0xff, 0xff, 0x7f, STOP]).unwrap_err();
        assert!(
            matches!(err.kind, PickleErrorKind::LengthPastEnd { .. }),
            "{err}"
        );
    }
    let err = parse(&[PROTO, 2, BINSTRING, 0xff, 0xff, 0xff, 0xff, STOP]).unwrap_err();
    assert_eq!(err.kind, PickleErrorKind::NegativeLength(-1));
}

#[test]
fn deep_nesting_is_refused_without_overflowing_the_stack() {
    let nested = |depth: usize| {
        let mut p = Pk::proto(2);
        p.raw(&vec![EMPTY_LIST; depth])
            .raw(&vec![APPEND; depth - 1]);
        p.stop()
    };
    // Run where the stack is the test harness's 2 MiB.
    let deepest_ok = std::thread::spawn(move || parse(&nested(MAX_DEPTH)).map(|_| ()));
    assert_eq!(deepest_ok.join().unwrap(), Ok(()));
    let err = parse(&nested(MAX_DEPTH + 1)).unwrap_err();
    assert_eq!(
        err.to_string(),
        format!(
            "byte {}: EMPTY_LIST: nesting deeper than 1000 levels",
            2 + MAX_DEPTH
        )
    );
    let err = parse(&nested(100_000)).unwrap_err();
    assert_eq!(err.kind, PickleErrorKind::TooDeep(MAX_DEPTH));
}

#[test]
fn self_containing_and_exponentially_shared_values_are_refused() {
    let err = parse(&Pk::proto(2).op(EMPTY_LIST).put(0).get(0).op(APPEND).stop()).unwrap_err();
    assert_eq!(
        err.to_string(),
        "byte 2: EMPTY_LIST: object contains itself"
    );
    // l0 = [b'x' * 1000]; l(n+1) = [l(n), l(n)]: 2**60 copies of l0 in
    // a few hundred bytes.
    let mut p = Pk::proto(3);
    p.op(EMPTY_LIST).binbytes(&[b'x'; 1000]).op(APPEND);
    for _ in 0..60 {
        p.put(0).get(0).op(TUPLE2);
    }
    let err = parse(&p.stop()).unwrap_err();
    assert!(matches!(err.kind, PickleErrorKind::TooLarge(_)), "{err}");
}

#[test]
fn stack_and_memo_misuse_are_errors() {
    let cases: [(&[u8], PickleErrorKind); 6] = [
        (
            &[PROTO, 2, STOP],
            E::StackUnderflow {
                needed: 1,
                found: 0,
            },
        ),
        (&[PROTO, 2, TUPLE, STOP], E::NoMark),
        (&[PROTO, 2, BINGET, 9, STOP], E::MemoMissing(9)),
        (
            &[PROTO, 2, NONE, TUPLE3, STOP],
            E::StackUnderflow {
                needed: 3,
                found: 1,
            },
        ),
        (
            &[PROTO, 2, EMPTY_DICT, MARK, NONE, SETITEMS, STOP],
            E::OddItems(1),
        ),
        (
            &[PROTO, 2, NONE, NONE, APPEND, STOP],
            E::WrongType {
                expected: "a list",
                found: "None",
            },
        ),
    ];
    for (bytes, kind) in cases {
        assert_eq!(parse(bytes).unwrap_err().kind, kind, "{bytes:?}");
    }
    assert_eq!(
        parse(b"\x80\x02cposix").unwrap_err().kind,
        E::UnterminatedLine
    );
    assert_eq!(
        parse(&[PROTO, 2, NONE]).unwrap_err().to_string(),
        "byte 3: input ends without a STOP opcode"
    );
    assert_eq!(
        parse(&[PROTO, 2, BININT2, 1]).unwrap_err().to_string(),
        "byte 2: BININT2: argument needs 1 more bytes than the input has"
    );
}

#[test]
fn bad_array_states_message() {
    // Shape (2, 3) of float64 needs 48 bytes; give 40.
    let bytes = Pk::proto(2)
        .ndarray("f8", "<", &[2, 3], false, &[0; 40])
        .stop();
    let err = parse(&bytes).unwrap_err();
    assert_eq!(
        err.to_string(),
        format!(
            "byte {}: BUILD: array of shape [2, 3] and dtype <f8 needs 48 bytes, data has 40",
            bytes.len() - 2
        )
    );
    let err = parse(&Pk::proto(2).ndarray("c8", "<", &[1], false, &[0; 8]).stop()).unwrap_err();
    assert_eq!(err.kind, E::UnsupportedDtype("<c8".into()));
    let err = parse(
        &Pk::proto(2)
            .ndarray("f8", "<", &[1 << 40, 1 << 40], false, &[])
            .stop(),
    )
    .unwrap_err();
    assert_eq!(err.kind, E::ShapeOverflow(vec![1 << 40, 1 << 40]));
    let err = parse(&Pk::proto(2).ndarray("f8", "<", &[-1], false, &[]).stop()).unwrap_err();
    assert!(matches!(err.kind, E::BadCall { .. }), "{err}");
    // _reconstruct without its BUILD.
    let mut p = Pk::proto(2);
    p.global("numpy.core.multiarray", "_reconstruct")
        .global("numpy", "ndarray");
    p.int(0).op(TUPLE1).latin1_bytes(b"b").op(TUPLE3).op(REDUCE);
    assert_eq!(parse(&p.stop()).unwrap_err().kind, E::ArrayWithoutState);
    // A non-latin-1 character where bytes are meant.
    let err = parse(
        &Pk::proto(2)
            .global("_codecs", "encode")
            .uni("€")
            .uni("latin1")
            .op(TUPLE2)
            .op(REDUCE)
            .stop(),
    )
    .unwrap_err();
    assert_eq!(err.kind, E::NotLatin1(0x20ac));
}

/// xorshift64*: a seeded generator, so failures replay.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

fn mutate(rng: &mut Rng, base: &[u8]) -> Vec<u8> {
    let mut bytes = base.to_vec();
    for _ in 0..1 + rng.below(4) {
        let at = rng.below(bytes.len());
        match rng.below(6) {
            0 => bytes[at] = rng.next() as u8,
            1 => bytes[at] ^= 1 << rng.below(8),
            2 => bytes.insert(at, rng.next() as u8),
            3 => {
                bytes.remove(at);
            }
            4 => bytes.truncate(at),
            _ => {
                let end = (at + 1 + rng.below(16)).min(bytes.len());
                let chunk = bytes[at..end].to_vec();
                let to = rng.below(bytes.len());
                bytes.splice(to..to, chunk);
            }
        }
        if bytes.is_empty() {
            break;
        }
    }
    bytes
}

#[test]
fn random_mutations_never_panic() {
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    let base = kitchen_sink();
    let mut ok = 0;
    for _ in 0..5000 {
        ok += usize::from(parse(&mutate(&mut rng, &base)).is_ok());
    }
    eprintln!("kitchen sink: {ok} of 5000 mutants still parse");
    if let Some(path) = shared("random_mutations_never_panic", SHOW_SAMPLE) {
        let base = std::fs::read(path).unwrap();
        let mut ok = 0;
        for _ in 0..200 {
            ok += usize::from(parse(&mutate(&mut rng, &base)).is_ok());
        }
        eprintln!("SHOW sample: {ok} of 200 mutants still parse");
    }
}

// --- the real SHOW file -----------------------------------------------

const SHOW_SAMPLE: &str = "samples/show/seth_demo_all.pkl";

#[test]
fn show_sample_keys_dtypes_and_shapes() {
    let Some(path) = shared("show_sample_keys_dtypes_and_shapes", SHOW_SAMPLE) else {
        return;
    };
    let v = load(&path).unwrap();
    for (key, value) in v.as_dict().unwrap() {
        match value {
            Value::Array(a) => eprintln!("{key:?}: {} {:?}", a.dtype_name(), a.shape),
            Value::Dict(d) => eprintln!(
                "{key:?}: dict of {} ({})",
                d.len(),
                d.first().map_or("", |(_, v)| v.kind())
            ),
            other => eprintln!("{key:?}: {}", other.kind()),
        }
    }
    // Shapes from shared/samples/README.md (T = 300 frames).
    let shapes: [(&str, &[usize]); 15] = [
        ("jaw_pose", &[300, 3]),
        ("leye_pose", &[300, 3]),
        ("reye_pose", &[300, 3]),
        ("global_orient", &[300, 1, 3]),
        ("body_pose_axis", &[300, 63]),
        ("left_hand_pose", &[300, 12]),
        ("right_hand_pose", &[300, 12]),
        ("betas", &[1, 300]),
        ("expression", &[300, 100]),
        ("transl", &[300, 3]),
        ("camera_transl", &[3]),
        ("focal_length", &[]),
        ("pose_embedding", &[300, 32]),
        ("mica_head_transl", &[1, 3]),
        ("jaw_pose", &[300, 3]),
    ];
    for (key, shape) in shapes {
        let a = v
            .get(key)
            .and_then(Value::as_array)
            .unwrap_or_else(|| panic!("{key} is not an array"));
        assert_eq!(
            (a.dtype_name().as_str(), a.shape.as_slice()),
            ("float32", shape),
            "{key}"
        );
    }
    assert_eq!(v.get("width").and_then(Value::as_int), Some(1280));
    assert_eq!(v.get("height").and_then(Value::as_int), Some(720));
    assert_eq!(v.get("batch_size").and_then(Value::as_int), Some(300));
    assert_eq!(v.get("speaker_name").and_then(Value::as_str), Some("seth"));
    assert_eq!(
        v.get("center").and_then(Value::as_list).map(<[Value]>::len),
        Some(2)
    );
    let losses = v.get("losses_to_log").and_then(Value::as_dict).unwrap();
    assert!(!losses.is_empty());
    for (key, loss) in losses {
        assert_eq!(
            loss,
            &Value::Opaque {
                module: "torch._utils".into(),
                name: "_rebuild_tensor_v2".into()
            },
            "{key:?}"
        );
    }
}

#[test]
fn load_names_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("clip.pkl");
    std::fs::write(&path, [PROTO, 2, NONE]).unwrap();
    let err = load(&path).unwrap_err();
    assert_eq!(
        err.to_string(),
        format!(
            "{}: byte 3: input ends without a STOP opcode",
            path.display()
        )
    );
    let missing = dir.path().join("missing.pkl");
    let err = load(&missing).unwrap_err();
    assert!(matches!(err, PickleFileError::Io { .. }));
    assert!(
        err.to_string()
            .starts_with(&format!("{}: ", missing.display())),
        "{err}"
    );
}

// --- the writer -------------------------------------------------------

fn arr(shape: &[usize], data: ArrayData) -> Value {
    Value::Array(Array {
        shape: shape.to_vec(),
        data,
    })
}

/// The exact bytes of two small arrays: numpy's protocol-2 form, with
/// the globals, `'latin1'`, the dtype and the singletons (`'a'`, `'b'`,
/// `'<'`, `b'b'`) memoized in order of first use.
#[test]
fn writer_writes_arrays_exactly_as_numpy_does() {
    let v = Value::Dict(vec![
        (s("a"), arr(&[2], ArrayData::F32(vec![1.0, -2.0]))),
        (s("b"), arr(&[], ArrayData::F32(vec![0.5]))),
    ]);
    let latin1_text = |data: &[u8]| data.iter().map(|&b| char::from(b)).collect::<String>();
    let data_a: Vec<u8> = [1.0f32, -2.0]
        .iter()
        .flat_map(|x| x.to_le_bytes())
        .collect();
    let mut p = Pk::proto(2);
    p.op(EMPTY_DICT).op(MARK).uni("a").put(0);
    p.global("numpy.core.multiarray", "_reconstruct").put(1);
    p.global("numpy", "ndarray").put(2).int(0).op(TUPLE1);
    p.global("_codecs", "encode").put(3).uni("b").put(4);
    p.uni("latin1").put(5).op(TUPLE2).op(REDUCE).put(6);
    p.op(TUPLE3).op(REDUCE).op(MARK).int(1).int(2).op(TUPLE1);
    p.global("numpy", "dtype").put(7).uni("f4");
    p.op(NEWFALSE).op(NEWTRUE).op(TUPLE3).op(REDUCE).put(8);
    p.op(MARK).int(3).uni("<").put(9).op(NONE).op(NONE).op(NONE);
    p.int(-1).int(-1).int(0).op(TUPLE).op(BUILD);
    p.op(NEWFALSE).get(3).uni(&latin1_text(&data_a)).get(5);
    p.op(TUPLE2).op(REDUCE).op(TUPLE).op(BUILD);
    p.get(4); // the key 'b' is the 'b' of b'b'
    p.get(1)
        .get(2)
        .int(0)
        .op(TUPLE1)
        .get(6)
        .op(TUPLE3)
        .op(REDUCE);
    p.op(MARK).int(1).op(EMPTY_TUPLE).get(8).op(NEWFALSE);
    p.get(3).uni(&latin1_text(&0.5f32.to_le_bytes())).get(5);
    p.op(TUPLE2).op(REDUCE).op(TUPLE).op(BUILD);
    p.op(SETITEMS);
    assert_eq!(to_bytes(&v).unwrap(), p.stop());

    // Scalars and containers as CPython writes them at protocol 2.
    let v = Value::List(vec![
        Value::Int(300),
        Value::Int(-2),
        Value::Int(1 << 32),
        Value::Float(1.5),
        s("é€"),
        Value::Bytes(vec![0, 0xff]),
        Value::Bytes(vec![]),
        Value::Tuple(vec![Value::None; 4]),
        Value::Set(vec![Value::Bool(true)]),
        Value::Dict(vec![(Value::Int(1), Value::Bool(false))]),
    ]);
    let mut p = Pk::proto(2);
    p.op(EMPTY_LIST).op(MARK);
    p.op(BININT2).raw(&300u16.to_le_bytes());
    p.op(BININT).raw(&(-2i32).to_le_bytes());
    p.op(LONG1).raw(&[5, 0, 0, 0, 0, 1]);
    p.op(BINFLOAT).raw(&1.5f64.to_be_bytes());
    p.uni("é€");
    p.global("_codecs", "encode").put(0).uni("\u{0}\u{ff}");
    p.uni("latin1").put(1).op(TUPLE2).op(REDUCE);
    p.global("__builtin__", "bytes")
        .put(2)
        .op(EMPTY_TUPLE)
        .op(REDUCE)
        .put(3);
    p.op(MARK).op(NONE).op(NONE).op(NONE).op(NONE).op(TUPLE);
    p.global("__builtin__", "set")
        .put(4)
        .op(EMPTY_LIST)
        .op(NEWTRUE)
        .op(APPEND);
    p.op(TUPLE1).op(REDUCE);
    p.op(EMPTY_DICT).int(1).op(NEWFALSE).op(SETITEM);
    p.op(APPENDS);
    assert_eq!(to_bytes(&v).unwrap(), p.stop());
}

#[test]
fn writer_errors_say_what_and_where() {
    let message = |v: &Value| to_bytes(v).unwrap_err().to_string();
    let torch = Value::Opaque {
        module: "torch._utils".into(),
        name: "_rebuild_tensor_v2".into(),
    };
    let show = Value::Dict(vec![
        (s("width"), Value::Int(1280)),
        (
            s("losses_to_log"),
            Value::Dict(vec![(s("loss_kpts_hand"), torch.clone())]),
        ),
    ]);
    assert_eq!(
        message(&show),
        "cannot pickle value[\"losses_to_log\"][\"loss_kpts_hand\"]: opaque object \
             torch._utils._rebuild_tensor_v2 stands for Python code, not data"
    );
    assert_eq!(
        message(&torch),
        "cannot pickle value: opaque object torch._utils._rebuild_tensor_v2 stands for \
             Python code, not data"
    );
    let err = to_bytes(&torch).unwrap_err();
    assert!(matches!(
        err,
        PickleWriteError::Value {
            file: None,
            kind: PickleWriteErrorKind::Opaque { .. },
            ..
        }
    ));
    let cases = [
        (
            Value::List(vec![Value::None, Value::Tuple(vec![torch.clone()])]),
            "value[1][0]: opaque object torch._utils._rebuild_tensor_v2 stands for Python \
                 code, not data",
        ),
        (
            Value::Dict(vec![(Value::Float(0.5), torch.clone())]),
            "value[value of key 0]: opaque object torch._utils._rebuild_tensor_v2 stands \
                 for Python code, not data",
        ),
        (
            Value::Dict(vec![
                (Value::Int(1), Value::None),
                (Value::List(vec![]), Value::None),
            ]),
            "value[key 1]: a list cannot be a dict key or set item: Python cannot hash it",
        ),
        (
            Value::Dict(vec![(
                Value::Tuple(vec![Value::Int(1), arr(&[], ArrayData::U8(vec![1]))]),
                Value::None,
            )]),
            "value[key 0][1]: a numpy array cannot be a dict key or set item: Python \
                 cannot hash it",
        ),
        (
            Value::List(vec![Value::Set(vec![Value::Int(1), Value::Set(vec![])])]),
            "value[0][item 1]: a set cannot be a dict key or set item: Python cannot hash it",
        ),
        (
            Value::Dict(vec![(
                s("pose"),
                arr(&[2, 3], ArrayData::F64(vec![0.0; 5])),
            )]),
            "value[\"pose\"]: array of shape [2, 3] and dtype <f8 needs 48 data bytes, holds 40",
        ),
        (
            arr(
                &[2],
                ArrayData::Bytes {
                    width: 0,
                    data: vec![],
                },
            ),
            "value: zero-width byte strings (|S0) are not a numpy array dtype",
        ),
        (
            arr(&[1 << 62, 0], ArrayData::F32(vec![])),
            "value: array shape [4611686018427387904, 0] is too large for numpy",
        ),
    ];
    for (v, expected) in cases {
        assert_eq!(message(&v), format!("cannot pickle {expected}"));
    }
    let mut deep = Value::Int(1);
    for _ in 0..=MAX_DEPTH {
        deep = Value::List(vec![deep]);
    }
    let err = to_bytes(&deep).unwrap_err();
    assert!(
        matches!(
            &err,
            PickleWriteError::Value {
                kind: PickleWriteErrorKind::TooDeep(MAX_DEPTH),
                at,
                ..
            } if at == &format!("value{}", "[0]".repeat(MAX_DEPTH))
        ),
        "{err}"
    );
}
