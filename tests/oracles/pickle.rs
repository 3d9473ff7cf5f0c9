//! Pickles against CPython and numpy: the real SHOW file against numpy's
//! export of it, pickles numpy and CPython write read by us, and pickles we
//! write loaded, dumped again and disassembled by CPython.

use std::path::Path;
use std::process::Command;

use gestadapt_formats::pickle::{load, parse, write, Value};
use gestadapt_testkit::{python_has, shared};

use crate::formats::pickle::{every_kind, le_bytes, same, show_like};

const SHOW_SAMPLE: &str = "samples/show/seth_demo_all.pkl";
const SHOW_NPZ: &str = "samples/show/seth_demo_all.arrays.npz";

fn f64_bytes_le(values: &[f64]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

fn shape_text(shape: &[usize]) -> String {
    shape
        .iter()
        .map(usize::to_string)
        .collect::<Vec<_>>()
        .join(",")
}

/// Every array of the SHOW pkl is bit-equal to the same key of the npz
/// that numpy wrote from it; numbers and the speaker name equal too.
#[test]
fn show_sample_matches_numpy_export() {
    const TEST: &str = "show_sample_matches_numpy_export";
    let (Some(pkl), Some(npz)) = (shared(TEST, SHOW_SAMPLE), shared(TEST, SHOW_NPZ)) else {
        return;
    };
    if !python_has(TEST, &["numpy"]) {
        return;
    }
    let v = load(&pkl).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let mut manifest = String::new();
    for (key, value) in v.as_dict().unwrap() {
        let key = key.as_str().unwrap();
        let file = dir.path().join(format!("{key}.bin"));
        let line = match value {
            Value::Array(a) => {
                std::fs::write(&file, le_bytes(&a.data)).unwrap();
                format!("{key}|array|{}|{}", a.dtype_name(), shape_text(&a.shape))
            }
            Value::Str(text) => format!("{key}|str|{text}"),
            Value::Int(_) | Value::Float(_) | Value::List(_) => {
                let numbers: Vec<f64> = match value.as_list() {
                    Some(items) => items.iter().map(|x| x.as_f64().unwrap()).collect(),
                    None => vec![value.as_f64().unwrap()],
                };
                std::fs::write(&file, f64_bytes_le(&numbers)).unwrap();
                format!("{key}|number")
            }
            _ => continue, // losses_to_log: not in the npz
        };
        manifest.push_str(&line);
        manifest.push('\n');
    }
    std::fs::write(dir.path().join("manifest"), &manifest).unwrap();
    let script = r#"
import sys, numpy as np
npz, out = sys.argv[1], sys.argv[2]
d = np.load(npz)
seen, bad = set(), []
for line in open(out + "/manifest"):
    key, kind, *rest = line.rstrip("\n").split("|")
    seen.add(key)
    a = d[key]
    if kind == "array":
        dtype, shape = rest
        want = tuple(int(x) for x in shape.split(",") if x)
        got = open(f"{out}/{key}.bin", "rb").read()
        ref = np.ascontiguousarray(a, a.dtype.newbyteorder("<")).tobytes()
        if a.dtype.name != dtype or a.shape != want or got != ref:
            bad.append(f"{key}: {a.dtype} {a.shape}")
    elif kind == "str":
        if a.item().decode("latin1") != rest[0]:
            bad.append(f"{key}: {a.item()!r}")
    else:
        got = np.frombuffer(open(f"{out}/{key}.bin", "rb").read(), "<f8")
        if not np.array_equal(a.astype("f8").ravel(), got):
            bad.append(f"{key}: {a} vs {got}")
missing = sorted(set(d.files) - seen)
print(f"compared {len(seen)} keys; mismatched {bad}; missing {missing}")
sys.exit(1 if bad or missing else 0)
"#;
    let out = Command::new("python3")
        .args(["-c", script])
        .arg(&npz)
        .arg(dir.path())
        .output()
        .unwrap();
    let report =
        String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr);
    eprintln!("{report}");
    assert!(out.status.success(), "{report}");
}

/// Runs `script` with a fresh directory as its argument; `None` after a
/// loud skip when python3 or a module is missing.
fn python_cases(test: &str, modules: &[&str], script: &str) -> Option<tempfile::TempDir> {
    if !python_has(test, modules) {
        return None;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new("python3")
        .args(["-c", script])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    Some(dir)
}

/// numpy arrays and scalars of every supported dtype, both byte orders
/// and both memory orders, at protocols 2, 4 and 5 (`_reconstruct`,
/// `scalar`, `_frombuffer`), compared with numpy's own bytes.
#[test]
fn numpy_written_arrays_match_numpy_bytes() {
    const SCRIPT: &str = r#"
import pickle, sys, numpy as np
out = sys.argv[1]
rng = np.random.default_rng(5)
dtypes = ["<f4", ">f4", "<f8", ">f8", "i1", "<i2", ">i2", "<i4", ">i4", "<i8", ">i8",
          "u1", "<u2", ">u2", "<u4", ">u4", "<u8", ">u8", "?", "S3"]
def label(dt):
    return f"|S{dt.itemsize}" if dt.kind == "S" else dt.name
lines, i = [], 0
for proto in (2, 4, 5):
    for name in dtypes:
        dt = np.dtype(name)
        for shape, order in [((2, 3, 4), "C"), ((2, 3, 4), "F"), ((5,), "C"), ((0, 3), "C"), ((3, 1, 2), "F"), ((), "C"), ("scalar", "C")]:
            dims = () if shape == "scalar" else shape
            if dt.kind == "S":
                a = rng.integers(97, 123, size=dims + (3,), dtype=np.uint8).view("S3").reshape(dims)
            else:
                a = (rng.standard_normal(dims) * 100).astype(dt)
            a = np.asfortranarray(a) if order == "F" else np.ascontiguousarray(a)
            obj = a[()] if shape == "scalar" else a
            open(f"{out}/{i}.pkl", "wb").write(pickle.dumps(obj, protocol=proto))
            open(f"{out}/{i}.raw", "wb").write(np.ascontiguousarray(a, dt.newbyteorder("<")).tobytes())
            lines.append(f"{i}\t{label(dt)}\t{','.join(map(str, a.shape))}\t{proto} {name} {shape} {order}")
            i += 1
open(f"{out}/{i}.pkl", "wb").write(pickle.dumps(np.array([1, "a"], dtype=object), protocol=2))
lines.append(f"{i}\tERROR\tunsupported numpy dtype `|O8`\tobject array")
open(f"{out}/manifest", "w").write("\n".join(lines))
"#;
    let Some(dir) = python_cases("numpy_written_arrays_match_numpy_bytes", &["numpy"], SCRIPT)
    else {
        return;
    };
    let manifest = std::fs::read_to_string(dir.path().join("manifest")).unwrap();
    let mut count = 0;
    for line in manifest.lines() {
        let [i, dtype, shape, what] = line.split('\t').collect::<Vec<_>>()[..] else {
            panic!("bad manifest line {line}");
        };
        let bytes = std::fs::read(dir.path().join(format!("{i}.pkl"))).unwrap();
        if dtype == "ERROR" {
            let err = parse(&bytes).unwrap_err();
            assert!(err.to_string().contains(shape), "{what}: {err}");
            continue;
        }
        let v = parse(&bytes).unwrap_or_else(|e| panic!("{what}: {e}"));
        let a = v.as_array().unwrap_or_else(|| panic!("{what}: {v:?}"));
        let raw = std::fs::read(dir.path().join(format!("{i}.raw"))).unwrap();
        assert_eq!(
            (a.dtype_name().as_str(), shape_text(&a.shape).as_str()),
            (dtype, shape),
            "{what}"
        );
        assert!(le_bytes(&a.data) == raw, "{what}: data differs");
        count += 1;
    }
    eprintln!("{count} numpy pickles matched");
    assert!(count > 400);
}

/// A canonical text of a value, written the same way by the Python
/// script below.
fn canon(v: &Value) -> String {
    let hex = |b: &[u8]| b.iter().map(|x| format!("{x:02x}")).collect::<String>();
    let join = |items: &[Value]| items.iter().map(canon).collect::<Vec<_>>().join(",");
    match v {
        Value::None => "N".into(),
        Value::Bool(b) => if *b { "T" } else { "F" }.into(),
        Value::Int(i) => format!("i{i}"),
        Value::Float(f) => format!("f{}", f.to_bits()),
        Value::Str(s) => format!("s{}", hex(s.as_bytes())),
        Value::Bytes(b) => format!("b{}", hex(b)),
        Value::List(items) => format!("[{}]", join(items)),
        Value::Tuple(items) => format!("({})", join(items)),
        Value::Set(items) => format!("<{}>", join(items)),
        Value::Dict(pairs) => {
            let pairs: Vec<String> = pairs
                .iter()
                .map(|(k, v)| format!("{}:{}", canon(k), canon(v)))
                .collect();
            format!("{{{}}}", pairs.join(","))
        }
        Value::Array(_) => "A".into(),
        Value::Opaque { module, name } => format!("O{module}.{name}"),
    }
}

/// Seeded random nested values (shared sublists, every int width,
/// odd floats, long strings and bytes, sets) pickled by Python at
/// protocols 2 to 5 read back equal.
#[test]
fn python_written_random_values_read_back_equal() {
    const SCRIPT: &str = r#"
import pickle, random, struct, sys
out = sys.argv[1]
def canon(x):
    if x is None: return "N"
    if isinstance(x, bool): return "T" if x else "F"
    if isinstance(x, int): return f"i{x}"
    if isinstance(x, float): return f"f{struct.unpack('<Q', struct.pack('<d', x))[0]}"
    if isinstance(x, str): return "s" + x.encode("utf-8").hex()
    if isinstance(x, bytes): return "b" + x.hex()
    if isinstance(x, list): return "[" + ",".join(map(canon, x)) + "]"
    if isinstance(x, tuple): return "(" + ",".join(map(canon, x)) + ")"
    if isinstance(x, (set, frozenset)): return "<" + ",".join(map(canon, x)) + ">"
    if isinstance(x, dict): return "{" + ",".join(canon(k) + ":" + canon(v) for k, v in x.items()) + "}"
    raise TypeError(x)
INTS = [0, 1, 255, 256, 65535, 65536, -1, -256, 2**31 - 1, -2**31, 2**31, 2**40, -2**40, 2**63 - 1, -2**63]
def key(r):
    return r.choice([r.choice(INTS), "k%d" % r.randrange(50), bytes([r.randrange(256)]), (1, "t")])
def gen(r, depth, pool):
    k = r.randrange(12 if depth < 4 else 7)
    if k == 0: return None
    if k == 1: return r.random() < 0.5
    if k == 2: return r.choice(INTS + [r.randrange(-2**63, 2**63)])
    if k == 3: return r.choice([0.0, -0.0, 1.5, float("inf"), float("-inf"), float("nan"), r.uniform(-1e300, 1e300)])
    if k == 4: return "".join(r.choice("ab é€😀\n\0") for _ in range(r.choice([0, 1, 5, 255, 256, 300])))
    if k == 5: return bytes(r.randrange(256) for _ in range(r.choice([0, 1, 5, 255, 256, 300])))
    if k == 6: return r.choice(pool)
    if k == 7: return [gen(r, depth + 1, pool) for _ in range(r.randrange(0, 6))]
    if k == 8: return tuple(gen(r, depth + 1, pool) for _ in range(r.randrange(0, 6)))
    if k == 9: return {key(r): gen(r, depth + 1, pool) for _ in range(r.randrange(0, 6))}
    if k == 10: return set(key(r) for _ in range(r.randrange(0, 4)))
    return frozenset(key(r) for _ in range(r.randrange(0, 4)))
n = 0
for seed in range(60):
    r = random.Random(seed)
    pool = [[1, 2], "shared text", (3, [4])]
    top = {"k%d" % j: gen(r, 0, pool) for j in range(1, 7)}
    for proto in (2, 3, 4, 5):
        open(f"{out}/{n}.pkl", "wb").write(pickle.dumps(top, protocol=proto))
        open(f"{out}/{n}.txt", "w").write(canon(top))
        n += 1
open(f"{out}/count", "w").write(str(n))
"#;
    let Some(dir) = python_cases(
        "python_written_random_values_read_back_equal",
        &["pickle"],
        SCRIPT,
    ) else {
        return;
    };
    let count: usize = std::fs::read_to_string(dir.path().join("count"))
        .unwrap()
        .parse()
        .unwrap();
    for n in 0..count {
        let bytes = std::fs::read(dir.path().join(format!("{n}.pkl"))).unwrap();
        let want = std::fs::read_to_string(dir.path().join(format!("{n}.txt"))).unwrap();
        let v = parse(&bytes).unwrap_or_else(|e| panic!("case {n}: {e}"));
        assert_eq!(canon(&v), want, "case {n}");
    }
    eprintln!("{count} Python pickles read back equal");
}

/// Runs a Python script on `args` with warnings (numpy's deprecations
/// among them) as errors; its stdout, or a panic with its stderr.
fn run_python(script: &str, args: &[&Path]) -> String {
    let out = Command::new("python3")
        .args(["-W", "error", "-W", "ignore::ResourceWarning", "-c", script])
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "python failed:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// CPython with numpy loads a SHOW-like file we wrote into the dicts,
/// arrays (dtype, shape, bytes), str and int we meant; `pickletools`
/// disassembles it and finds only protocol-2 opcodes. Warnings are
/// errors, so numpy 2 reading `numpy.core` must not warn.
#[test]
fn cpython_reads_a_show_like_file() {
    const TEST: &str = "cpython_reads_a_show_like_file";
    if !python_has(TEST, &["numpy", "pickletools"]) {
        return;
    }
    const SCRIPT: &str = r#"
import io, json, pickle, pickletools, sys
import numpy as np
data = open(sys.argv[1], "rb").read()
pickletools.dis(data, out=io.StringIO())
print(json.dumps({"proto": max(op.proto for op, _, _ in pickletools.genops(data))}))
with open(sys.argv[1], "rb") as f:
    d = pickle.load(f)
assert type(d) is dict, type(d)
print(json.dumps({"keys": list(d)}))
for k, v in d.items():
    if isinstance(v, np.ndarray):
        assert type(v) is np.ndarray and v.flags.c_contiguous
        print(json.dumps({"key": k, "dtype": v.dtype.str, "shape": list(v.shape), "hex": v.tobytes().hex()}))
    else:
        print(json.dumps({"key": k, "type": type(v).__name__, "value": v}))
"#;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("show_like.pkl");
    let t = 9;
    let v = show_like(t);
    write(&path, &v).unwrap();
    let out = run_python(SCRIPT, &[&path]);
    let lines: Vec<serde_json::Value> = out
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines[0]["proto"], 2, "{out}");
    let keys: Vec<&str> = v
        .as_dict()
        .unwrap()
        .iter()
        .map(|(k, _)| k.as_str().unwrap())
        .collect();
    assert_eq!(lines[1]["keys"], serde_json::json!(keys));
    for ((key, value), line) in v.as_dict().unwrap().iter().zip(&lines[2..]) {
        assert_eq!(line["key"], key.as_str().unwrap());
        match value {
            Value::Array(a) => {
                assert_eq!(line["dtype"], "<f4", "{line}");
                assert_eq!(line["shape"], serde_json::json!(a.shape), "{line}");
                assert_eq!(
                    line["hex"],
                    hex(&le_bytes(&a.data)),
                    "{key:?}: data differs"
                );
            }
            Value::Str(text) => {
                assert_eq!(
                    (&line["type"], &line["value"]),
                    (&"str".into(), &text.as_str().into())
                )
            }
            Value::Int(i) => {
                assert_eq!(
                    (&line["type"], &line["value"]),
                    (&"int".into(), &(*i).into())
                )
            }
            other => panic!("unexpected {other:?}"),
        }
    }
    assert_eq!(lines.len(), 2 + keys.len());
    let shapes: Vec<&serde_json::Value> = lines[2..7].iter().map(|l| &l["shape"]).collect();
    assert_eq!(
        shapes,
        [
            &serde_json::json!([t, 3]),
            &serde_json::json!([t, 1, 3]),
            &serde_json::json!([t, 63]),
            &serde_json::json!([t, 12]),
            &serde_json::json!([1, 300]),
        ]
    );
}

/// CPython loads what we wrote and dumps it again, each array rebuilt
/// afresh with a canonical dtype (numpy echoes some dtype state it
/// read): at protocol 2 its bytes equal ours once
/// `pickletools.optimize` has dropped unused memo entries on both
/// (numpy 2's `numpy._core` module name put back to `numpy.core`); at
/// protocols 2, 4 and 5 the reader reads its dumps
/// back as the value we started from. Also checks 0-d arrays come back
/// as 0-d ndarrays and byte strings as `bytes`.
#[test]
fn cpython_dumps_what_it_reads_from_us_as_we_wrote_it() {
    const TEST: &str = "cpython_dumps_what_it_reads_from_us_as_we_wrote_it";
    if !python_has(TEST, &["numpy", "pickletools"]) {
        return;
    }
    const SCRIPT: &str = r#"
import pickle, pickletools, sys
import numpy as np
out = sys.argv[1]
for name in sys.argv[2:]:
    ours = open(f"{out}/{name}.pkl", "rb").read()
    v = pickle.loads(ours)
    if name == "every_kind":
        assert type(v["i64_0d"]) is np.ndarray and v["i64_0d"].shape == (), repr(v["i64_0d"])
        assert v["s4"].dtype.str == "|S4" and v["u8_one"].tobytes() == b"b"
        assert type(v["all_bytes"]) is bytes and v["all_bytes"] == bytes(range(256))
        assert type(v["empty_bytes"]) is bytes and v["empty_bytes"] == b""
        assert v[(1, "tuple key")] == {3} and v["empty_set"] == set()
        assert v["text"] == "héllo wörld € 😀 \n\0 ÿ"
        assert v["ints"][-2:] == [2**63 - 1, -2**63]
    # Fresh arrays of canonical dtypes (one per type string, as ours
    # share one), so that numpy writes its own state, not what it read.
    dtypes = {}
    def fresh(x):
        if isinstance(x, np.ndarray):
            y = np.empty(x.shape, dtype=dtypes.setdefault(x.dtype.str, np.dtype(x.dtype.str)))
            y[...] = x
            return y
        if isinstance(x, dict):
            return {k: fresh(y) for k, y in x.items()}
        if isinstance(x, (list, tuple)):
            return type(x)(fresh(y) for y in x)
        return x
    theirs = pickle.dumps(fresh(v), protocol=2).replace(b"cnumpy._core.multiarray\n", b"cnumpy.core.multiarray\n")
    a, b = pickletools.optimize(ours), pickletools.optimize(theirs)
    if a != b:
        at = next((i for i, (x, y) in enumerate(zip(a, b)) if x != y), min(len(a), len(b)))
        sys.exit(f"{name}: CPython's optimized dump differs from ours at byte {at} of {len(a)}/{len(b)}: ours {a[max(0, at - 40):at + 40]!r} theirs {b[max(0, at - 40):at + 40]!r}")
    for proto in (2, 4, 5):
        open(f"{out}/{name}.{proto}.pkl", "wb").write(pickle.dumps(v, protocol=proto))
    print(f"{name}: {len(ours)} bytes, CPython's dump equal after optimize ({len(a)} bytes)")
"#;
    let dir = tempfile::tempdir().unwrap();
    let values = [("every_kind", every_kind()), ("show_like", show_like(30))];
    for (name, v) in &values {
        write(&dir.path().join(format!("{name}.pkl")), v).unwrap();
    }
    let names: Vec<&Path> = values.iter().map(|(n, _)| Path::new(*n)).collect();
    let args: Vec<&Path> = std::iter::once(dir.path()).chain(names).collect();
    eprint!("{}", run_python(SCRIPT, &args));
    for (name, v) in &values {
        for proto in [2, 4, 5] {
            let back = load(&dir.path().join(format!("{name}.{proto}.pkl"))).unwrap();
            assert!(
                same(&back, v),
                "{name} at protocol {proto} read back differently"
            );
        }
    }
}

/// The real SHOW file, less its torch losses, written again: our reader
/// and numpy both find the same values as in the original.
#[test]
fn show_sample_rewritten_reads_back_the_same() {
    const TEST: &str = "show_sample_rewritten_reads_back_the_same";
    let Some(pkl) = shared(TEST, SHOW_SAMPLE) else {
        return;
    };
    let Value::Dict(pairs) = load(&pkl).unwrap() else {
        panic!("the SHOW sample is not a dict");
    };
    let data = Value::Dict(
        pairs
            .into_iter()
            .filter(|(k, _)| k.as_str() != Some("losses_to_log"))
            .collect(),
    );
    let dir = tempfile::tempdir().unwrap();
    let ours = dir.path().join("rewritten.pkl");
    write(&ours, &data).unwrap();
    assert!(same(&load(&ours).unwrap(), &data));
    if !python_has(TEST, &["numpy"]) {
        return;
    }
    const SCRIPT: &str = r#"
import pickle, sys
import numpy as np
class NoTorch(pickle.Unpickler):
    """Reads the original's torch losses as None, without torch."""
    def find_class(self, module, name):
        if module.split(".")[0] == "torch":
            return lambda *args: None
        return super().find_class(module, name)
orig = NoTorch(open(sys.argv[1], "rb")).load()
ours = pickle.load(open(sys.argv[2], "rb"))
del orig["losses_to_log"]
assert list(orig) == list(ours), (list(orig), list(ours))
for k, a in orig.items():
    b = ours[k]
    assert type(a) is type(b), k
    if isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), k
    else:
        assert a == b, k
print(f"numpy finds all {len(orig)} values equal")
"#;
    eprintln!("{}", run_python(SCRIPT, &[&pkl, &ours]));
}
