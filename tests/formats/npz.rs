//! npy/npz values built to cover the format whole: one array of every
//! dtype, written and read back by us here and by numpy in `oracles::npz`.

use gestadapt_formats::array::{Array, ArrayData};
use gestadapt_formats::npz::{read_npz, write_npz, Compression};

/// One array of every dtype, with values at the edges of each range.
pub fn every_dtype() -> Vec<(String, Array)> {
    let arrays = vec![
        (
            "f32",
            vec![2, 3],
            ArrayData::F32(vec![0.0, -1.5, 3.25e-8, f32::MAX, f32::MIN_POSITIVE, -0.0]),
        ),
        (
            "f64",
            vec![3, 2],
            ArrayData::F64(vec![1.0 / 3.0, -2.0, 1e300, f64::MIN_POSITIVE, 0.1, 7.0]),
        ),
        ("i8", vec![3], ArrayData::I8(vec![i8::MIN, 0, i8::MAX])),
        ("i16", vec![3], ArrayData::I16(vec![i16::MIN, -1, i16::MAX])),
        (
            "i32",
            vec![1, 3],
            ArrayData::I32(vec![i32::MIN, 42, i32::MAX]),
        ),
        (
            "i64",
            vec![3, 1],
            ArrayData::I64(vec![i64::MIN, -42, i64::MAX]),
        ),
        ("u8", vec![2], ArrayData::U8(vec![0, 255])),
        ("u16", vec![2], ArrayData::U16(vec![1, u16::MAX])),
        ("u32", vec![2], ArrayData::U32(vec![4_294_967_295, 7])),
        ("u64", vec![2], ArrayData::U64(vec![u64::MAX, 0])),
        (
            "bool",
            vec![2, 2],
            ArrayData::Bool(vec![true, false, false, true]),
        ),
        ("scalar", vec![], ArrayData::F64(vec![5000.0])),
        ("empty", vec![0, 3], ArrayData::F32(vec![])),
        (
            "name",
            vec![],
            ArrayData::Bytes {
                width: 4,
                data: b"seth".to_vec(),
            },
        ),
        (
            "names",
            vec![2],
            ArrayData::Bytes {
                width: 3,
                data: b"ab\0xyz".to_vec(),
            },
        ),
    ];
    arrays
        .into_iter()
        .map(|(n, shape, data)| (n.to_string(), Array { shape, data }))
        .collect()
}

pub fn as_refs(entries: &[(String, Array)]) -> Vec<(&str, &Array)> {
    entries.iter().map(|(n, a)| (n.as_str(), a)).collect()
}

#[test]
fn every_dtype_round_trips_through_our_writer_and_reader() {
    let dir = tempfile::tempdir().unwrap();
    let entries = every_dtype();
    for compression in [Compression::Stored, Compression::Deflated] {
        let path = dir.path().join(format!("{compression:?}.npz"));
        write_npz(&path, &as_refs(&entries), compression).unwrap();
        assert_eq!(read_npz(&path).unwrap(), entries);
    }
}

#[test]
fn output_is_byte_identical_run_to_run() {
    let dir = tempfile::tempdir().unwrap();
    let entries = every_dtype();
    let mut files = Vec::new();
    for k in 0..2 {
        let path = dir.path().join(format!("{k}.npz"));
        write_npz(&path, &as_refs(&entries), Compression::Deflated).unwrap();
        files.push(std::fs::read(&path).unwrap());
    }
    assert_eq!(files[0], files[1]);
}
