//! Issue 17: what real corpus files hold that our own writers did not.
//! BEAT2's `.npz` carries `<U` string members beside the arrays; Trinity
//! and GENEA 2020 BVH write `End site`. The real BEAT and ZEGGS samples are
//! re-spelt as other exporters write (`End site`, lower-case keywords,
//! CRLF, lone CR) and must read exactly as they are.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

use gestadapt_dataset::smplx::write_synthetic_model;
use gestadapt_dataset::source::load;
use gestadapt_dataset::spec::CorpusSpec;
use gestadapt_formats::array::{Array, ArrayData};
use gestadapt_formats::bvh::BvhReader;
use gestadapt_formats::npz::{write_npz, Compression, NpzReader};
use gestadapt_synth::{synthesise_bvh_corpora, synthesise_smplx_corpora, SynthConfig};
use zip::write::SimpleFileOptions;
use zip::ZipWriter;

use crate::common::{shared, BEAT_SAMPLE, ZEGGS_SAMPLE};

fn text(s: &str) -> Array {
    Array {
        shape: vec![],
        data: ArrayData::Unicode {
            width: s.chars().count(),
            data: s.chars().map(u32::from).collect(),
        },
    }
}

/// A `.npy` entry with the given header dict and raw data, for dtypes our
/// writer does not write (object, complex).
fn raw_npy(dict: &str, data: &[u8]) -> Vec<u8> {
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    bytes.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    bytes.extend_from_slice(dict.as_bytes());
    bytes.extend_from_slice(data);
    bytes
}

/// A BEAT2 take of 4 frames at 30 fps, the left elbow bending over time,
/// with the real files' `model` and `gender` string members and, when
/// `extras`, an object member and a complex one no loader reads.
fn write_beat2(path: &Path, poses_entry: Option<Vec<u8>>, extras: bool) {
    let mut pose = vec![0.0; 4 * 165];
    for t in 0..4 {
        // SMPL-X joint 18 is the left elbow; bend it about Y.
        pose[165 * t + 3 * 18 + 1] = -0.4 * t as f64;
    }
    let arrays = [
        (
            "poses",
            Array {
                shape: vec![4, 165],
                data: ArrayData::F64(pose),
            },
        ),
        (
            "trans",
            Array {
                shape: vec![4, 3],
                data: ArrayData::F64(vec![0.0; 12]),
            },
        ),
        (
            "betas",
            Array {
                shape: vec![300],
                data: ArrayData::F64(vec![0.0; 300]),
            },
        ),
        (
            "expressions",
            Array {
                shape: vec![4, 100],
                data: ArrayData::F64(vec![0.0; 400]),
            },
        ),
        ("model", text("smplx2020")),
        ("gender", text("neutral")),
        (
            "mocap_frame_rate",
            Array {
                shape: vec![],
                data: ArrayData::I64(vec![30]),
            },
        ),
    ];
    let refs: Vec<(&str, &Array)> = arrays
        .iter()
        .filter(|(name, _)| poses_entry.is_none() || *name != "poses")
        .map(|(n, a)| (*n, a))
        .collect();
    write_npz(path, &refs, Compression::Deflated).unwrap();
    if poses_entry.is_none() && !extras {
        return;
    }
    // Append entries our writer cannot make, with the zip crate directly.
    let file = File::options().read(true).write(true).open(path).unwrap();
    let mut zip = ZipWriter::new_append(file).unwrap();
    let options = SimpleFileOptions::default();
    if let Some(bytes) = poses_entry {
        zip.start_file("poses.npy", options).unwrap();
        zip.write_all(&bytes).unwrap();
    }
    if extras {
        zip.start_file("meta.npy", options).unwrap();
        zip.write_all(&raw_npy(
            "{'descr': '|O', 'fortran_order': False, 'shape': (2,), }",
            b"\x80\x02]q\x00(K\x01K\x02e.",
        ))
        .unwrap();
        zip.start_file("spectrum.npy", options).unwrap();
        zip.write_all(&raw_npy(
            "{'descr': '<c16', 'fortran_order': False, 'shape': (1,), }",
            &[0; 16],
        ))
        .unwrap();
    }
    zip.finish().unwrap();
}

fn model_named(dir: &Path, name: &str) -> PathBuf {
    let path = dir.join(name);
    write_synthetic_model(&path).unwrap();
    path
}

fn beat2_spec(model: &Path) -> CorpusSpec {
    let mut spec = CorpusSpec::find("beat2").unwrap();
    spec.smplx.as_mut().unwrap().model = model.to_path_buf();
    spec
}

#[test]
fn beat2_string_and_unknown_members_never_stop_a_load() {
    let dir = tempfile::tempdir().unwrap();
    let spec = beat2_spec(&model_named(dir.path(), "SMPLX_SYNTHETIC.npz"));
    let plain = dir.path().join("plain/2_scott_0_1_1.npz");
    let extra = dir.path().join("extra/2_scott_0_1_1.npz");
    for (path, extras) in [(&plain, false), (&extra, true)] {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        write_beat2(path, None, extras);
    }
    let mut npz = NpzReader::open(&extra).unwrap();
    assert_eq!(npz.header("model").unwrap().descr, "<U9");
    assert_eq!(npz.header("gender").unwrap().descr, "<U7");
    assert_eq!(npz.header("meta").unwrap().descr, "|O");
    let a = load(&plain, &spec, None).unwrap();
    let b = load(&extra, &spec, None).unwrap();
    // 4 frames at 30 fps: 15 Hz keeps frames 0 and 2.
    assert_eq!((a.source_frames, a.frames.len()), (4, 2));
    assert_eq!(a.frames, b.frames);
    assert!(a.warnings.is_empty(), "{:?}", a.warnings);
}

#[test]
fn an_object_array_where_the_pose_should_be_names_file_entry_and_dtype() {
    let dir = tempfile::tempdir().unwrap();
    let spec = beat2_spec(&model_named(dir.path(), "SMPLX_SYNTHETIC.npz"));
    let path = dir.path().join("2_scott_0_1_1.npz");
    write_beat2(
        &path,
        Some(raw_npy(
            "{'descr': '|O', 'fortran_order': False, 'shape': (4,), }",
            &[0x80; 40],
        )),
        false,
    );
    assert_eq!(
        load(&path, &spec, None).unwrap_err().to_string(),
        format!(
            "{}: entry \"poses\": unsupported dtype '|O': object arrays need pickle",
            path.display()
        )
    );
}

#[test]
fn inspect_shows_the_string_members_and_warns_when_the_gender_disagrees() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("2_scott_0_1_1.npz");
    write_beat2(&path, None, true);
    let expected_text = [
        ("gender".to_string(), "neutral".to_string()),
        ("model".to_string(), "smplx2020".to_string()),
    ];
    // Guessed corpus, spec default model (absent; its name says neutral).
    let report = gestadapt_dataset::inspect::inspect(&path, None, None).unwrap();
    assert_eq!(report.corpus, "beat2");
    assert_eq!(
        report.text_members.into_iter().collect::<Vec<_>>(),
        expected_text
    );
    assert!(report.warnings.is_empty(), "{:?}", report.warnings);
    let cases = [
        ("SMPLX_NEUTRAL_2020.npz", None),
        ("SMPLX_MALE_shape2019_exp2020.npz", Some("male")),
        ("smplx_female.npz", Some("female")),
        ("SMPLX_SYNTHETIC.npz", None),
    ];
    for (name, disagrees) in cases {
        let model = model_named(dir.path(), name);
        let report =
            gestadapt_dataset::inspect::inspect(&path, Some(&beat2_spec(&model)), None).unwrap();
        let want: Vec<String> = disagrees
            .map(|g| {
                format!(
                    "the file's `gender` is `neutral`, but the SMPL-X model {} is {g}; its rest \
                     joints differ from those the parameters were fitted with (pass \
                     --smplx-model with the neutral model)",
                    model.display()
                )
            })
            .into_iter()
            .collect();
        assert_eq!(report.warnings, want, "{name}");
    }
    // A model whose own `gender` member says female, whatever its name.
    let renamed = dir.path().join("body.npz");
    let mut entries = gestadapt_formats::npz::read_npz(model_named(dir.path(), "tmp.npz")).unwrap();
    entries.push(("gender".into(), text("female")));
    let refs: Vec<(&str, &Array)> = entries.iter().map(|(n, a)| (n.as_str(), a)).collect();
    write_npz(&renamed, &refs, Compression::Stored).unwrap();
    assert_eq!(
        gestadapt_dataset::smplx::model_gender(&renamed).as_deref(),
        Some("female")
    );
}

/// The synthesiser writes what the real releases hold: BEAT2's string
/// members as `<U`, Trinity's `End site`, a BEAT `Frames: N.0`.
#[test]
fn synthetic_corpora_carry_the_real_format_quirks() {
    let dir = tempfile::tempdir().unwrap();
    let config = SynthConfig {
        seed: 0,
        minutes: 0.2,
    };
    let smplx = synthesise_smplx_corpora(dir.path(), &config).unwrap();
    let beat2 = smplx.iter().find(|c| c.corpus == "beat2").unwrap();
    let mut npz = NpzReader::open(&beat2.takes[0].motion).unwrap();
    assert_eq!(npz.header("model").unwrap().descr, "<U9");
    assert_eq!(npz.read("gender").unwrap().strings().unwrap(), ["neutral"]);
    let bvh = synthesise_bvh_corpora(dir.path(), &config).unwrap();
    let takes = |name: &str| {
        bvh.corpora
            .iter()
            .find(|c| c.corpus == name)
            .unwrap()
            .takes
            .clone()
    };
    let trinity = std::fs::read_to_string(&takes("trinity")[0].motion).unwrap();
    assert_eq!(trinity.lines().nth(33).unwrap().trim(), "End site");
    assert_eq!(trinity.matches("End site").count(), 14);
    let beat = std::fs::read_to_string(&takes("beat")[1].motion).unwrap();
    let frames = takes("beat")[1].frames;
    assert!(
        beat.contains(&format!("\nFrames: {frames}.0\n")),
        "{frames}"
    );
    let take = load(
        &takes("trinity")[0].motion,
        &CorpusSpec::find("trinity").unwrap(),
        None,
    )
    .unwrap();
    assert!(take.frames.len() > 10);
}

/// Every frame of a BVH file, and its header.
fn read_bvh(path: &Path) -> (gestadapt_formats::bvh::Header, Vec<Vec<f64>>) {
    let mut reader = BvhReader::open(path).unwrap_or_else(|e| panic!("{e}"));
    let mut frames = Vec::new();
    let mut values = vec![0.0; reader.header().channel_count];
    while reader.read_frame(&mut values).unwrap() {
        frames.push(values.clone());
    }
    (reader.header().clone(), frames)
}

/// Rewrites the real sample as other exporters spell BVH and checks that
/// every joint, offset, channel and value reads the same.
fn respelt_sample_reads_the_same(test: &str, sample: &str) {
    let Some(path) = shared(test, sample) else {
        return;
    };
    let original = std::fs::read_to_string(&path).unwrap();
    let (header, frames) = read_bvh(&path);
    assert!(frames.len() > 900, "{}", frames.len());
    let dir = tempfile::tempdir().unwrap();
    let variants: [(&str, String); 4] = [
        ("end_site_lower", original.replace("End Site", "End site")),
        (
            "keywords_lower",
            original
                .replace("HIERARCHY", "hierarchy")
                .replace("ROOT", "root")
                .replace("JOINT", "Joint")
                .replace("End Site", "end site")
                .replace("Frame Time", "Frame time")
                .replace("MOTION", "motion"),
        ),
        ("crlf", original.replace('\n', "\r\n")),
        ("lone_cr", original.replace('\n', "\r")),
    ];
    for (name, text) in variants {
        let variant = dir.path().join(format!("{name}.bvh"));
        std::fs::write(&variant, &text).unwrap();
        let (h, f) = read_bvh(&variant);
        assert_eq!(h.joints, header.joints, "{name}");
        assert_eq!(
            (
                h.channel_count,
                h.frame_time_s,
                h.declared_frames,
                h.motion_line
            ),
            (
                header.channel_count,
                header.frame_time_s,
                header.declared_frames,
                header.motion_line
            ),
            "{name}"
        );
        assert!(f == frames, "{name}: frames differ");
    }
}

#[test]
fn real_beat_sample_respelt_reads_the_same() {
    respelt_sample_reads_the_same("real_beat_sample_respelt_reads_the_same", BEAT_SAMPLE);
}

#[test]
fn real_zeggs_sample_respelt_reads_the_same() {
    respelt_sample_reads_the_same("real_zeggs_sample_respelt_reads_the_same", ZEGGS_SAMPLE);
}
