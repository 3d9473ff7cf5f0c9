//! npy/npz against numpy: `np.save` writes the bytes we write, numpy reads
//! every dtype we write in both compressions, and we read what numpy writes
//! in Fortran order, big-endian and compressed.

use gestadapt_formats::array::{Array, ArrayData};
use gestadapt_formats::npz::{read_npy_file, write_npy_file, write_npz, Compression, NpzReader};
use gestadapt_testkit::{python, python_has};

use crate::common::f64_array;
use crate::formats::npz::{as_refs, every_dtype};

fn f64s(shape: &[usize], values: Vec<f64>) -> Array {
    f64_array(shape.to_vec(), values)
}

#[test]
fn our_npy_bytes_equal_np_save() {
    let test = "our_npy_bytes_equal_np_save";
    if !python_has(test, &["numpy"]) {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let ours = dir.path().join("ours.npy");
    let array = f64s(&[2, 3], vec![0.5, 1.0, 1.5, 2.0, 2.5, 3.0]);
    write_npy_file(&ours, &array).unwrap();
    let theirs = dir.path().join("theirs.npy");
    python(
        "import sys, numpy as np; np.save(sys.argv[1], np.arange(1, 7).reshape(2, 3) / 2)",
        &[&theirs],
    );
    assert_eq!(
        std::fs::read(&ours).unwrap(),
        std::fs::read(&theirs).unwrap()
    );
    assert_eq!(read_npy_file(&theirs).unwrap(), array);
}

/// numpy checks our archive's every array (dtype, shape, values) in both
/// compressions.
#[test]
fn numpy_reads_what_we_write() {
    let test = "numpy_reads_what_we_write";
    if !python_has(test, &["numpy"]) {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let entries = every_dtype();
    for compression in [Compression::Stored, Compression::Deflated] {
        let path = dir.path().join(format!("{compression:?}.npz"));
        write_npz(&path, &as_refs(&entries), compression).unwrap();
        let code = r#"
import sys, numpy as np
d = np.load(sys.argv[1])
want = {
 'f32': np.array([0.0, -1.5, 3.25e-8, np.finfo(np.float32).max, np.finfo(np.float32).tiny, -0.0], np.float32).reshape(2, 3),
 'f64': np.array([1/3, -2.0, 1e300, np.finfo(np.float64).tiny, 0.1, 7.0]).reshape(3, 2),
 'i8': np.array([-128, 0, 127], np.int8), 'i16': np.array([-32768, -1, 32767], np.int16),
 'i32': np.array([[-2**31, 42, 2**31 - 1]], np.int32), 'i64': np.array([[-2**63], [-42], [2**63 - 1]], np.int64),
 'u8': np.array([0, 255], np.uint8), 'u16': np.array([1, 65535], np.uint16),
 'u32': np.array([4294967295, 7], np.uint32), 'u64': np.array([2**64 - 1, 0], np.uint64),
 'bool': np.array([[True, False], [False, True]]), 'scalar': np.array(5000.0),
 'empty': np.zeros((0, 3), np.float32), 'name': np.array(b'seth'), 'names': np.array([b'ab', b'xyz']),
}
assert sorted(d.files) == sorted(want), d.files
for k, w in want.items():
    got = d[k]
    assert got.dtype == w.dtype and got.shape == w.shape and np.array_equal(got, w), (k, got, w)
print(len(want))
"#;
        assert_eq!(python(code, &[&path]).trim(), "15", "{compression:?}");
    }
}

/// numpy writes Fortran-ordered, big-endian and compressed arrays; we
/// read them in C order and native byte order.
#[test]
fn we_read_what_numpy_writes() {
    let test = "we_read_what_numpy_writes";
    if !python_has(test, &["numpy"]) {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let code = r#"
import sys, numpy as np
c = np.arange(24, dtype=np.float64).reshape(2, 3, 4) / 8
f = np.asfortranarray(c)
assert f.flags['F_CONTIGUOUS'] and not f.flags['C_CONTIGUOUS']
arrays = dict(
    fortran=f,
    fortran_i16=np.asfortranarray(np.arange(6, dtype=np.int16).reshape(2, 3)),
    big_f8=np.array([1.5, -2.25, 1e-300], dtype='>f8'),
    big_i4=np.array([[1, -2], [3, 2**31 - 1]], dtype='>i4'),
    big_u2=np.array([1, 65535], dtype='>u2'),
    big_f4_fortran=np.asfortranarray(np.arange(6, dtype='>f4').reshape(3, 2)),
    words=np.array([b'seth', b'ox'], dtype='|S4'),
    flags=np.array([True, False, True]),
)
np.savez(sys.argv[1], **arrays)
np.savez_compressed(sys.argv[2], **arrays)
for k, v in arrays.items():
    print(k, v.dtype.str, np.isfortran(v))
"#;
    let stored = dir.path().join("numpy_stored.npz");
    let deflated = dir.path().join("numpy_deflated.npz");
    let listing = python(code, &[&stored, &deflated]);
    assert!(listing.contains("fortran <f8 True"), "{listing}");
    assert!(listing.contains("big_i4 >i4 False"), "{listing}");
    for path in [&stored, &deflated] {
        let mut reader = NpzReader::open(path).unwrap();
        let expected: Vec<f64> = (0..24).map(|k| f64::from(k) / 8.0).collect();
        assert_eq!(reader.read("fortran").unwrap(), f64s(&[2, 3, 4], expected));
        assert_eq!(
            reader.read("fortran_i16").unwrap(),
            Array {
                shape: vec![2, 3],
                data: ArrayData::I16(vec![0, 1, 2, 3, 4, 5])
            }
        );
        assert_eq!(
            reader.read("big_f8").unwrap(),
            f64s(&[3], vec![1.5, -2.25, 1e-300])
        );
        assert_eq!(
            reader.read("big_i4").unwrap(),
            Array {
                shape: vec![2, 2],
                data: ArrayData::I32(vec![1, -2, 3, i32::MAX])
            }
        );
        assert_eq!(
            reader.read("big_u2").unwrap(),
            Array {
                shape: vec![2],
                data: ArrayData::U16(vec![1, 65535])
            }
        );
        assert_eq!(
            reader.read("big_f4_fortran").unwrap(),
            Array {
                shape: vec![3, 2],
                data: ArrayData::F32(vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0])
            }
        );
        assert_eq!(
            reader.read("words").unwrap(),
            Array {
                shape: vec![2],
                data: ArrayData::Bytes {
                    width: 4,
                    data: b"sethox\0\0".to_vec()
                }
            }
        );
        assert_eq!(
            reader.read("flags").unwrap(),
            Array {
                shape: vec![3],
                data: ArrayData::Bool(vec![true, false, true])
            }
        );
    }
}
