//! `gestadapt build` and `merge` through the binary, on the synthetic
//! corpora: byte-identical shards whatever the thread count, resuming after
//! SIGKILL, parts merged, bad recordings reported, audio alignment, windows
//! only where the audio lasts, and the shards read back by pyarrow.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use gestadapt_dataset::features::FEATURE_DIM;
use gestadapt_dataset::shard::manifest::{BuildJson, CorpusSummary, SkipReason};
use gestadapt_dataset::shard::reader::{int32s, read_columns, strings};
use gestadapt_dataset::shard::{audio_start, column, AUDIO_SAMPLES, STORED};
use gestadapt_formats::wav::{read_wav, write_wav, SampleFormat};

use crate::common::{build_args, gestadapt, json, prepare, python_has, s};

fn run_build(scans: &[PathBuf], split: &Path, model: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args = build_args(scans, split, model, out);
    args.extend(extra);
    gestadapt(&args)
}

pub fn build_json(out: &Path) -> BuildJson {
    serde_json::from_str(&std::fs::read_to_string(out.join("build.json")).unwrap()).unwrap()
}

/// Every file of a build that must be byte-identical: build.json and shards.
fn outputs(out: &Path) -> Vec<(String, Vec<u8>)> {
    let mut files = vec![(
        "build.json".to_string(),
        std::fs::read(out.join("build.json")).unwrap(),
    )];
    for shard in build_json(out).shards {
        files.push((
            shard.path.clone(),
            std::fs::read(out.join(&shard.path)).unwrap(),
        ));
    }
    files
}

pub fn assert_same(a: &Path, b: &Path) {
    let (x, y) = (outputs(a), outputs(b));
    assert_eq!(x.len(), y.len());
    for ((name, p), (_, q)) in x.iter().zip(&y) {
        assert!(
            p == q,
            "{name} differs between {} and {}",
            a.display(),
            b.display()
        );
    }
}

fn leftovers(dir: &Path) -> Vec<PathBuf> {
    walkdir::WalkDir::new(dir)
        .into_iter()
        .flatten()
        .filter(|e| {
            e.file_name()
                .to_string_lossy()
                .starts_with(".gestadapt-partial-")
        })
        .map(|e| e.path().to_path_buf())
        .collect()
}

#[test]
fn shards_are_byte_identical_across_thread_counts_runs_and_parts() {
    let dir = tempfile::tempdir().unwrap();
    let (scans, split, model) = prepare(dir.path(), "2");
    let (one, two) = (dir.path().join("jobs1"), dir.path().join("jobs2"));
    assert!(run_build(&scans, &split, &model, &one, &["--jobs", "1"])
        .status
        .success());
    let o = run_build(&scans, &split, &model, &two, &["--jobs", "2"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_same(&one, &two);

    let build = build_json(&two);
    assert!(build.total.windows > 200, "{}", build.total.windows);
    assert_eq!(
        build.total.windows,
        build.total.train_windows + build.total.test_windows
    );
    let shard_rows: u64 = build.shards.iter().map(|s| s.rows).sum();
    assert_eq!(shard_rows, build.total.windows);
    let f = build.total.funnel;
    assert_eq!(
        f.candidates,
        f.no_extension
            + f.audio_ended
            + f.missing_frames
            + f.unstable_envelope
            + f.stationary
            + f.silence
            + f.kept
    );
    // TED's undetected frames are dropped as missing; nothing else misses frames.
    assert_eq!(
        f.missing_frames,
        build.corpora["ted_expressive"].funnel.missing_frames
    );
    assert!(f.missing_frames > 0);
    // build.json holds no absolute path and no run facts.
    let text = std::fs::read_to_string(two.join("build.json")).unwrap();
    assert!(
        !text.contains(s(dir.path())),
        "an absolute path in build.json"
    );
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(two.join("run.json")).unwrap()).unwrap();
    assert_eq!(run["threads"], 2);

    // The spills are gone once the shards hold the windows.
    let spills = std::fs::read_dir(two.join("spill")).map_or(0, |d| d.count());
    assert_eq!(spills, 0);

    // A rerun over a finished build finds it up to date and changes nothing.
    let o = run_build(&scans, &split, &model, &two, &["--json"]);
    let summary = json(&o);
    assert_eq!(summary["built"], 0);
    assert_eq!(
        summary["reused"].as_u64().unwrap(),
        build.inputs.recordings.len() as u64
    );
    assert_same(&one, &two);

    // Two parts, merged, are the single build.
    let parts: Vec<PathBuf> = (1..=2)
        .map(|i| dir.path().join(format!("part{i}")))
        .collect();
    for (i, part) in parts.iter().enumerate() {
        let spec = format!("{}/2", i + 1);
        let o = run_build(&scans, &split, &model, part, &["--part", &spec]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(part.join("part.json").is_file() && !part.join("build.json").exists());
    }
    // A spill whose record did not reach the disk (spills are not synced)
    // is rebuilt on a rerun, not reused; the others are.
    let spills: Vec<PathBuf> = std::fs::read_dir(parts[0].join("spill"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "spill"))
        .collect();
    let mut bytes = std::fs::read(&spills[0]).unwrap();
    bytes[1000] ^= 0x40;
    std::fs::write(&spills[0], &bytes).unwrap();
    let o = run_build(
        &scans,
        &split,
        &model,
        &parts[0],
        &["--part", "1/2", "--json"],
    );
    let summary = json(&o);
    assert_eq!(summary["built"], 1, "{summary}");
    assert_eq!(
        summary["reused"].as_u64(),
        Some(spills.len() as u64 - 1),
        "{summary}"
    );
    let merged = dir.path().join("merged");
    let o = gestadapt(&[
        "-q",
        "merge",
        s(&parts[0]),
        s(&parts[1]),
        "--out",
        s(&merged),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_same(&one, &merged);
    // A missing part is a usage error naming it.
    let o = gestadapt(&["merge", s(&parts[0]), "--out", s(&dir.path().join("m2"))]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("parts missing: 2/2"));
}

#[test]
fn a_build_killed_part_way_resumes_to_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let (scans, split, model) = prepare(dir.path(), "6");
    let whole = dir.path().join("whole");
    assert!(run_build(&scans, &split, &model, &whole, &["--jobs", "1"])
        .status
        .success());

    let killed = dir.path().join("killed");
    let mut child = Command::new(env!("CARGO_BIN_EXE_gestadapt"))
        .args(build_args(&scans, &split, &model, &killed))
        .args(["--jobs", "1"])
        .spawn()
        .unwrap();
    // Kill it once a first recording is spilled, and before it is done.
    let spill = killed.join("spill");
    let started = std::time::Instant::now();
    loop {
        let spilled = std::fs::read_dir(&spill)
            .map(|d| {
                d.flatten()
                    .filter(|e| {
                        e.file_name().to_string_lossy().ends_with(".spill")
                            && !e.file_name().to_string_lossy().starts_with('.')
                    })
                    .count()
            })
            .unwrap_or(0);
        if spilled >= 1 {
            break;
        }
        assert!(
            child.try_wait().unwrap().is_none(),
            "the build ended before a spill was seen"
        );
        assert!(started.elapsed().as_secs() < 120);
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    assert!(!killed.join("build.json").exists(), "killed before the end");

    let o = run_build(&scans, &split, &model, &killed, &["--jobs", "2", "--json"]);
    let summary = json(&o);
    assert!(summary["reused"].as_u64().unwrap() >= 1, "{summary}");
    assert_same(&whole, &killed);
    assert_eq!(leftovers(&killed), Vec::<PathBuf>::new());
}

#[test]
fn bad_recordings_are_reported_and_the_rest_is_built() {
    let dir = tempfile::tempdir().unwrap();
    let (scans, split, model) = prepare(dir.path(), "1");
    // Broken after the scan: a ZEGGS take's motion becomes garbage.
    let take = dir
        .path()
        .join("corpora/zeggs/clean/001_Neutral_0_mirror_x_1_0.bvh");
    std::fs::write(&take, "HIERARCHY\nROOT Hips\n{\n").unwrap();
    let out = dir.path().join("build");
    let o = run_build(&scans, &split, &model, &out, &[]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let build = build_json(&out);
    let skipped: Vec<(&str, &str)> = build
        .total
        .skipped
        .iter()
        .map(|k| (k.id.as_str(), k.detail.as_str()))
        .collect();
    let reasons: Vec<SkipReason> = build.total.skipped.iter().map(|k| k.reason).collect();
    assert_eq!(reasons, [SkipReason::Scan, SkipReason::Motion]);
    let counted = |summary: &CorpusSummary| summary.skipped_by_reason.clone();
    assert_eq!(
        counted(&build.total),
        [(SkipReason::Scan, 1), (SkipReason::Motion, 1)].into()
    );
    assert_eq!(
        counted(&build.corpora["zeggs"]),
        [(SkipReason::Motion, 1)].into()
    );
    assert_eq!(skipped.len(), 2, "{skipped:?}");
    // The scan's corrupt BEAT take, and the one broken since.
    assert_eq!(skipped[0].0, "beat/beat_english_v0.2.1/2/2_scott_0_3_3");
    assert!(
        skipped[0]
            .1
            .starts_with("2_scott_0_3_3.bvh:611: data line has 226 values"),
        "{}",
        skipped[0].1
    );
    assert_eq!(skipped[1].0, "zeggs/clean/001_Neutral_0_mirror_x_1_0");
    assert!(
        skipped[1].1.starts_with("001_Neutral_0_mirror_x_1_0.bvh"),
        "{}",
        skipped[1].1
    );
    assert_eq!(
        build.corpora["zeggs"].recordings, 1,
        "the original is still built"
    );
    assert!(build.corpora["zeggs"].windows > 0);

    let o = run_build(&scans, &split, &model, &out, &["--strict"]);
    assert_eq!(o.status.code(), Some(3));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("error: 2 recording(s) skipped, and --strict"),
        "{stderr}"
    );
    // A split table that does not fit the scans is a usage error.
    let o = run_build(&scans[..1], &split, &model, &out, &[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("which no scan table has as ok"));
}

#[test]
fn a_click_lands_at_its_sample_in_every_window_that_hears_it() {
    let dir = tempfile::tempdir().unwrap();
    let (scans, split, model) = prepare(dir.path(), "1");
    // The ZEGGS original's audio becomes a 16 kHz tone with one click at
    // 5.0 s (sample 80,000), as long as its motion.
    let clean = dir.path().join("corpora/zeggs/clean");
    let seconds = 12.0;
    let mut samples: Vec<f32> = (0..(seconds * 16_000.0) as usize)
        .map(|i| (0.05 * (std::f64::consts::TAU * 200.0 * i as f64 / 16_000.0).sin()) as f32)
        .collect();
    samples[80_000] = 0.9;
    for name in ["001_Neutral_0_x_1_0.wav", "001_Neutral_0_mirror_x_1_0.wav"] {
        write_wav(
            &clean.join(name),
            16_000,
            1,
            SampleFormat::Pcm16,
            &samples,
            None,
        )
        .unwrap();
    }
    let out = dir.path().join("build");
    assert!(run_build(&scans, &split, &model, &out, &[])
        .status
        .success());
    if !python_has(
        "a_click_lands_at_its_sample_in_every_window_that_hears_it",
        &["pyarrow"],
    ) {
        return;
    }
    let code = r#"
import sys, glob, numpy as np, pyarrow.parquet as pq
for f in sorted(glob.glob(sys.argv[1] + '/*/shard-*.parquet')):
    t = pq.read_table(f, columns=['recording', 'start_frame', 'audio']).to_pydict()
    for rec, start, audio in zip(t['recording'], t['start_frame'], t['audio']):
        if rec.startswith('zeggs/'):
            a = np.abs(np.asarray(audio, dtype=np.int32))
            print(rec, start, int(a.argmax()), int(a.max()))
"#;
    let o = Command::new("python3")
        .args(["-c", code, s(&out)])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut hearing = 0;
    for line in String::from_utf8(o.stdout).unwrap().lines() {
        let v: Vec<&str> = line.split_whitespace().collect();
        let (start, argmax, max): (usize, usize, i32) = (
            v[1].parse().unwrap(),
            v[2].parse().unwrap(),
            v[3].parse().unwrap(),
        );
        let first = start * 16_000 / 15;
        if (first..first + AUDIO_SAMPLES).contains(&80_000) {
            hearing += 1;
            assert_eq!((argmax, max), (80_000 - first, 29_491), "{line}");
        } else {
            assert!(max < 2000, "{line}: no click here");
        }
    }
    assert!(hearing >= 2, "{hearing} windows hear the click");
}

/// The start frames of each recording's windows, over both splits.
pub fn starts(out: &Path) -> std::collections::BTreeMap<String, Vec<i32>> {
    let mut starts = std::collections::BTreeMap::<String, Vec<i32>>::new();
    for entry in build_json(out).shards {
        let path = out.join(&entry.path);
        for batch in read_columns(&path, &[column::RECORDING, column::START_FRAME]).unwrap() {
            let recordings = strings(&path, &batch, column::RECORDING).unwrap();
            let frames = int32s(&path, &batch, column::START_FRAME).unwrap();
            for (recording, frame) in recordings.iter().zip(frames.iter()) {
                starts
                    .entry(recording.unwrap().to_string())
                    .or_default()
                    .push(frame.unwrap());
            }
        }
    }
    starts
}

/// A WAV 10 % shorter than its motion keeps its recording: windows are cut
/// only where the audio lasts (no zero-padded speech), the dropped
/// candidates are counted as `audio_ended`, and build.json gives the
/// motion, audio, overlap and trimmed seconds.
#[test]
fn a_short_wav_gives_windows_only_where_its_audio_lasts() {
    let dir = tempfile::tempdir().unwrap();
    let (scans, split, model) = prepare(dir.path(), "1");
    let whole = dir.path().join("whole");
    assert!(run_build(&scans, &split, &model, &whole, &[])
        .status
        .success());

    let id = "zeggs/clean/001_Neutral_0_x_1_0";
    let wav_path = dir
        .path()
        .join("corpora/zeggs/clean/001_Neutral_0_x_1_0.wav");
    let wav = read_wav(&wav_path).unwrap();
    let kept_frames = wav.frames * 90 / 100;
    write_wav(
        &wav_path,
        wav.rate_hz,
        1,
        SampleFormat::Float32,
        &wav.mono[..kept_frames],
        None,
    )
    .unwrap();
    let short = dir.path().join("short");
    assert!(run_build(&scans, &split, &model, &short, &[])
        .status
        .success());

    let recording = |out: &Path| {
        build_json(out)
            .inputs
            .recordings
            .into_iter()
            .find(|r| r.id == id)
            .unwrap()
    };
    let (before, after) = (recording(&whole), recording(&short));
    // The resampled audio is round(n·16000/rate) samples.
    let audio_samples =
        ((kept_frames as u64 * 16_000 + wav.rate_hz as u64 / 2) / wav.rate_hz as u64) as i64;
    assert_eq!(after.audio_s, audio_samples as f64 / 16_000.0);
    assert_eq!(after.motion_s, before.motion_s);
    assert!(
        (after.audio_s / before.audio_s - 0.9).abs() < 1e-4,
        "{} s of {} s",
        after.audio_s,
        before.audio_s
    );
    assert_eq!(
        before.trimmed_s,
        (before.motion_s - before.audio_s).max(0.0)
    );
    assert_eq!(after.overlap_s, after.motion_s.min(after.audio_s));
    assert_eq!(after.trimmed_s, after.motion_s - after.audio_s);
    assert!(after.trimmed_s > 0.5, "{} s trimmed", after.trimmed_s);

    // The same windows as before, less those whose audio passes the end.
    let (all, fewer) = (starts(&whole), starts(&short));
    let expected: Vec<i32> = all[id]
        .iter()
        .copied()
        .filter(|&start| audio_start(start as i64) + AUDIO_SAMPLES as i64 <= audio_samples)
        .collect();
    assert!(expected.len() < all[id].len(), "no window lost its audio");
    assert_eq!(fewer[id], expected);
    assert_eq!(after.windows, expected.len() as u64);
    let funnel = build_json(&short).corpora["zeggs"].funnel;
    assert!(funnel.audio_ended >= 1, "{funnel:?}");
    assert_eq!(build_json(&whole).corpora["zeggs"].funnel.audio_ended, 0);
    // The other recordings are untouched.
    for (recording, windows) in &all {
        if recording != id {
            assert_eq!(&fewer[recording], windows, "{recording}");
        }
    }
}

#[test]
fn shards_read_back_with_pyarrow_as_documented() {
    let dir = tempfile::tempdir().unwrap();
    let (scans, split, model) = prepare(dir.path(), "1");
    let out = dir.path().join("build");
    assert!(run_build(&scans, &split, &model, &out, &[])
        .status
        .success());
    let build = build_json(&out);
    let first = &build.shards[0];
    let path = out.join(&first.path);
    let split_name = first.path.split('/').next().unwrap();

    // pyarrow: the columns in order, their types and list widths, the
    // split column, the schema's metadata, and a sha256 of the file equal
    // to build.json's.
    if !python_has(
        "shards_read_back_with_pyarrow_as_documented",
        &["pyarrow", "hashlib"],
    ) {
        return;
    }
    let code = r#"
import sys, hashlib, json, pyarrow.parquet as pq
path = sys.argv[1]
t = pq.read_table(path)
m = {k.decode(): v.decode() for k, v in t.schema.metadata.items()}
print(json.dumps({
    "rows": t.num_rows,
    "types": {f.name: str(f.type) for f in t.schema},
    "schema": m["gestadapt.schema"], "motion_shape": m["motion_shape"], "audio_shape": m["audio_shape"],
    "config_sha256": m["build_config_sha256"], "split": m["split"],
    "sha256": hashlib.sha256(open(path, 'rb').read()).hexdigest(),
    "row_groups": pq.ParquetFile(path).metadata.num_row_groups,
    "names": t.schema.names,
    "splits": sorted(set(t.column("split").to_pylist())),
}))
"#;
    let o = Command::new("python3")
        .args(["-c", code, s(&path)])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["rows"].as_u64(), Some(first.rows));
    assert_eq!(v["sha256"].as_str(), Some(first.sha256.as_str()));
    assert_eq!(v["schema"], "gestadapt.shard/1");
    assert_eq!(v["config_sha256"].as_str().map(str::len), Some(64));
    assert_eq!(v["split"].as_str(), Some(split_name));
    assert_eq!(v["motion_shape"], "[34, 123]");
    assert_eq!(v["audio_shape"], "[36266]");
    assert_eq!(v["types"]["start_frame"], "int32");
    assert_eq!(v["row_groups"].as_u64(), Some(first.rows.div_ceil(128)));
    let names = [
        "corpus",
        "recording",
        "speaker",
        "split",
        "start_frame",
        "motion",
        "wrists",
        "envelope",
        "body_envelope",
        "audio",
    ];
    assert_eq!(v["names"], serde_json::json!(names));
    let widths = [
        ("motion", "float", STORED * FEATURE_DIM),
        ("wrists", "float", STORED * 6),
        ("envelope", "float", 6),
        ("body_envelope", "float", 6),
        ("audio", "int16", AUDIO_SAMPLES),
    ];
    for (name, item, width) in widths {
        let expected = format!("fixed_size_list<item: {item} not null>[{width}]");
        assert_eq!(v["types"][name].as_str(), Some(expected.as_str()), "{name}");
    }
    assert_eq!(v["splits"], serde_json::json!([split_name]));
}
