//! Motion against audio through `scan`, `build`, `audit`, `inspect` and
//! `convert`: the BEAT sample, whose header claims 120 fps over 15 fps data,
//! repaired with its own WAV; a real ZEGGS take whose WAV is 3 % short,
//! trimmed to the overlap; and each native format's own claims (a BVH
//! header's frame time, SMPL-X pickle and npz rates, a TED clip's start and
//! end times) read into the check.

use std::path::{Path, PathBuf};

use gestadapt_dataset::alignment::Action;
use gestadapt_dataset::scan::{Row, Status};
use gestadapt_dataset::shard::{audio_start, AUDIO_SAMPLES};
use gestadapt_formats::wav::{read_wav, wav_info, write_wav, SampleFormat};

use super::build::{build_json, starts};
use crate::common::{gestadapt, json, s, shared};

/// `gestadapt scan` of one corpus root into `out`, with `extra` flags.
fn scan(corpus: &str, root: &Path, out: &Path, extra: &[&str]) -> Vec<Row> {
    let mut args = vec![
        "-q",
        "scan",
        "--corpus",
        corpus,
        "--root",
        s(root),
        "--out",
        s(out),
    ];
    args.extend(extra);
    let o = gestadapt(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    gestadapt_dataset::table::read(out).unwrap()
}

/// Splits `scans` (none on the test side) and builds them into `out`.
fn split_and_build(scans: &[&Path], dir: &Path, out: &Path) {
    let split = dir.join("split.csv");
    let mut args = vec![
        "-q",
        "split",
        "--out",
        s(&split),
        "--test-fraction",
        "0",
        "--scan",
    ];
    args.extend(scans.iter().map(|p| s(p)));
    let o = gestadapt(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut args = vec![
        "-q",
        "build",
        "--split",
        s(&split),
        "--out",
        s(out),
        "--scan",
    ];
    args.extend(scans.iter().map(|p| s(p)));
    let o = gestadapt(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// A header line's value, read from the file's text: `Frames:` or `Frame Time:`.
fn header_value(bvh: &Path, key: &str) -> f64 {
    let text = std::fs::read_to_string(bvh).unwrap();
    let line = text.lines().find(|l| l.starts_with(key)).unwrap();
    line[key.len()..].trim().parse().unwrap()
}

/// A voiced stand-in for speech: a 120 Hz buzz whose loudness swings at a
/// syllable rate, never silent.
fn buzz(seconds: f64, rate_hz: u32) -> Vec<f32> {
    let n = (seconds * rate_hz as f64).round() as usize;
    (0..n)
        .map(|i| {
            let t = i as f64 / rate_hz as f64;
            let envelope = 0.6 + 0.4 * (2.0 * std::f64::consts::PI * 4.0 * t).sin();
            let tone: f64 = (1..6)
                .map(|k| (2.0 * std::f64::consts::PI * 120.0 * k as f64 * t).sin() / k as f64)
                .sum();
            (0.2 * envelope * tone) as f32
        })
        .collect()
}

#[test]
fn the_beat_sample_with_its_wav_is_repaired_to_15_fps_and_built() {
    let test = "the_beat_sample_with_its_wav_is_repaired_to_15_fps_and_built";
    let (Some(bvh), Some(wav)) = (
        shared(test, crate::common::BEAT_SAMPLE),
        shared(test, "samples/beat/2_scott_0_1_1.wav"),
    ) else {
        return;
    };
    // Linked into the release layout under the release's own name, so the
    // file name's `15fps` is no evidence here.
    let dir = tempfile::tempdir().unwrap();
    let takes = dir.path().join("beat/beat_english_v0.2.1/2");
    std::fs::create_dir_all(&takes).unwrap();
    std::os::unix::fs::symlink(&bvh, takes.join("2_scott_0_1_1.bvh")).unwrap();
    std::os::unix::fs::symlink(&wav, takes.join("2_scott_0_1_1.wav")).unwrap();
    let table = dir.path().join("beat.csv");
    let rows = scan("beat", &dir.path().join("beat"), &table, &[]);
    let row = &rows[0];

    let (declared_frames, frame_time) = (
        header_value(&bvh, "Frames:"),
        header_value(&bvh, "Frame Time:"),
    );
    let lines = std::fs::read_to_string(&bvh)
        .unwrap()
        .lines()
        .skip_while(|l| !l.starts_with("Frame Time:"))
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .count() as u64;
    let audio_s = wav_info(&wav).unwrap().duration_s();
    assert_eq!(
        (declared_frames, lines),
        (7669.0, 957),
        "the sample's known faults"
    );
    assert_eq!(
        (row.status, row.action),
        (Status::Ok, Some(Action::Repaired)),
        "{}",
        row.reason
    );
    assert_eq!((row.fps, row.declared_fps), (Some(15.0), Some(120.0)));
    assert_eq!(
        (row.frames, row.declared_frames),
        (Some(lines), Some(declared_frames))
    );
    assert_eq!(row.duration_s, Some(lines as f64 / 15.0));
    assert_eq!(row.declared_s, Some(declared_frames * frame_time));
    assert_eq!(row.audio_s, Some(audio_s));
    let durations = format!(
        "{audio_s:.2} s of audio against {:.2} s of motion ({lines} data lines at 120 fps)",
        lines as f64 / 120.0
    );
    assert!(
        row.reason
            .starts_with(&format!("{durations}: repaired to 15 fps")),
        "{}",
        row.reason
    );
    assert!(
        row.reason.contains(&format!(
            "the file's own duration ({:.2} s) matches the audio",
            declared_frames * frame_time
        )),
        "{}",
        row.reason
    );

    // --strict-fps skips it, naming both durations.
    let strict = dir.path().join("strict.csv");
    let rows = scan("beat", &dir.path().join("beat"), &strict, &["--strict-fps"]);
    assert_eq!(
        (rows[0].status, rows[0].action),
        (Status::Skipped, Some(Action::Skipped))
    );
    assert!(rows[0].reason.starts_with(&durations), "{}", rows[0].reason);
    assert!(
        rows[0].reason.contains("--strict-fps: not repaired"),
        "{}",
        rows[0].reason
    );

    // The build reads it at 15 fps: all 957 lines are 15 Hz frames, and the
    // windows run over the 63.8 s the motion and audio share.
    let out = dir.path().join("build");
    split_and_build(&[&table], dir.path(), &out);
    let built = build_json(&out);
    let recording = &built.inputs.recordings[0];
    assert_eq!(recording.repaired_fps, Some(15.0));
    assert_eq!(recording.motion_s, lines as f64 / 15.0);
    assert_eq!(
        recording.overlap_s,
        recording.motion_s.min(recording.audio_s)
    );
    let funnel = built.total.funnel;
    // At the header's 120 fps the take would give 120 frames at 15 Hz: at
    // most 8 candidate windows of 34 frames with stride 10.
    assert!(
        funnel.candidates > 80 && recording.windows > 40,
        "{funnel:?}"
    );

    // The audit gives the same figures.
    let audit_dir = dir.path().join("audit");
    let o = gestadapt(&[
        "audit",
        "--scan",
        s(&table),
        "--out",
        s(&audit_dir),
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let audit = json(&o);
    let entry = &audit["recordings"][0];
    assert_eq!(entry["action"], "repaired");
    assert_eq!(
        entry["ratio"].as_f64(),
        Some(audio_s / (lines as f64 / 120.0))
    );
    assert_eq!(
        entry["ratio_used"].as_f64(),
        Some(audio_s / (lines as f64 / 15.0))
    );
    assert_eq!(audit["corpora"]["beat"]["actions"]["repaired"], 1);
    for file in [
        "audit.md",
        "audit.json",
        "audit-ratios.png",
        "audit-actions.png",
    ] {
        assert!(audit_dir.join(file).is_file(), "{file}");
    }

    // inspect and convert with --audio make the same check on the file.
    let o = gestadapt(&[
        "inspect",
        s(&bvh),
        "--corpus",
        "beat",
        "--audio",
        s(&wav),
        "--json",
    ]);
    let inspection = json(&o);
    assert_eq!(inspection["alignment"]["action"], "repaired");
    assert_eq!(inspection["alignment"]["fps"], 15.0);
    // Under its own name the file name is a second line of evidence.
    assert!(inspection["alignment"]["reason"]
        .as_str()
        .unwrap()
        .contains("the file name says 15 fps"));
    let parquet = dir.path().join("take.parquet");
    let o = gestadapt(&[
        "convert",
        s(&bvh),
        "--corpus",
        "beat",
        "--audio",
        s(&wav),
        "--out",
        s(&parquet),
        "--json",
    ]);
    assert_eq!(json(&o)["frames"], lines);
    let o = gestadapt(&[
        "convert",
        s(&bvh),
        "--corpus",
        "beat",
        "--audio",
        s(&wav),
        "--strict-fps",
        "--out",
        s(&parquet),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("not converted"));
}

#[test]
fn a_zeggs_take_whose_wav_is_3_percent_short_is_trimmed_to_the_overlap() {
    let test = "a_zeggs_take_whose_wav_is_3_percent_short_is_trimmed_to_the_overlap";
    let Some(bvh) = shared(test, crate::common::ZEGGS_SAMPLE) else {
        return;
    };
    // The sample ships no WAV: a voiced one 97 % as long as the motion stands in.
    let dir = tempfile::tempdir().unwrap();
    let clean = dir.path().join("zeggs/clean");
    std::fs::create_dir_all(&clean).unwrap();
    std::os::unix::fs::symlink(&bvh, clean.join("067_Speech_2_x_1_0.bvh")).unwrap();
    let motion_s = header_value(&bvh, "Frames:") * header_value(&bvh, "Frame Time:");
    let wav = clean.join("067_Speech_2_x_1_0.wav");
    write_wav(
        &wav,
        48_000,
        1,
        SampleFormat::Pcm16,
        &buzz(0.97 * motion_s, 48_000),
        None,
    )
    .unwrap();
    let audio_s = wav_info(&wav).unwrap().duration_s();

    let table = dir.path().join("zeggs.csv");
    let rows = scan("zeggs", &dir.path().join("zeggs"), &table, &[]);
    let row = &rows[0];
    assert_eq!(
        (row.status, row.action),
        (Status::Ok, Some(Action::Trimmed)),
        "{}",
        row.reason
    );
    assert_eq!((row.fps, row.declared_fps), (Some(30.0), Some(30.0)));
    assert!((row.duration_s.unwrap() - motion_s).abs() < 1e-9);
    assert!(
        row.reason.contains(&format!(
            "the motion runs {:.2} s ({:.1} %) past the audio; windows only over the {audio_s:.2} s overlap",
            motion_s - audio_s,
            100.0 * (motion_s - audio_s) / audio_s
        )),
        "{}",
        row.reason
    );

    let out = dir.path().join("build");
    split_and_build(&[&table], dir.path(), &out);
    let built = build_json(&out);
    let recording = &built.inputs.recordings[0];
    // The resampled audio is round(n·16000/rate) samples.
    let frames = read_wav(&wav).unwrap().frames as i64;
    let samples = (frames * 16_000 + 24_000) / 48_000;
    assert_eq!(recording.audio_s, samples as f64 / 16_000.0);
    assert_eq!(recording.overlap_s, recording.audio_s);
    assert!(recording.trimmed_s > 1.5, "{recording:?}");
    let windows = &starts(&out)[&row.id];
    assert!(!windows.is_empty());
    assert!(
        windows
            .iter()
            .all(|&w| audio_start(w as i64) + AUDIO_SAMPLES as i64 <= samples),
        "a window hears past the audio"
    );
    assert!(
        built.total.funnel.audio_ended >= 1,
        "{:?}",
        built.total.funnel
    );
}

/// Rewrites `path` (a WAV) to `share` of its length.
fn cut_wav(path: &Path, share: f64) {
    let wav = read_wav(path).unwrap();
    let kept = (wav.frames as f64 * share) as usize;
    write_wav(
        path,
        wav.rate_hz,
        1,
        SampleFormat::Pcm16,
        &wav.mono[..kept],
        None,
    )
    .unwrap();
}

fn row_of<'a>(rows: &'a [Row], motion: &Path) -> &'a Row {
    rows.iter().find(|r| r.motion == motion).unwrap()
}

#[test]
fn each_native_format_gives_its_claims_to_the_check() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("corpora");
    let report = json(&gestadapt(&["synth", "--out", s(&root), "--json"]));
    let takes = |corpus: &str| -> Vec<PathBuf> {
        let c = report["corpora"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["corpus"] == corpus)
            .unwrap();
        c["takes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| PathBuf::from(t["motion"].as_str().unwrap()))
            .collect()
    };
    let audio_of = |rows: &[Row], motion: &Path| row_of(rows, motion).audio.clone().unwrap();
    let table = dir.path().join("t.csv");

    // BVH: a header whose frame time claims 24 fps over BEAT's 120 fps data
    // plays 5x slow against its audio; the corpus's rate repairs it.
    let bvh = takes("beat")
        .into_iter()
        .find(|p| p.ends_with("2_scott_0_2_2.bvh"))
        .unwrap();
    let text = std::fs::read_to_string(&bvh).unwrap();
    let frame_time = text
        .lines()
        .find(|l| l.starts_with("Frame Time:"))
        .unwrap()
        .to_string();
    std::fs::write(&bvh, text.replacen(&frame_time, "Frame Time: 0.0416667", 1)).unwrap();
    let rows = scan("beat", &root.join("beat"), &table, &[]);
    let row = row_of(&rows, &bvh);
    assert_eq!(
        (row.action, row.fps, row.declared_fps),
        (Some(Action::Repaired), Some(120.0), Some(24.0)),
        "{}",
        row.reason
    );
    assert!(
        row.reason.contains("the corpus's frame rate is 120 fps"),
        "{}",
        row.reason
    );
    // An exact take of the same corpus is ok, with nothing to say.
    let exact = row_of(
        &rows,
        &takes("beat")
            .into_iter()
            .find(|p| p.ends_with("1_wayne_0_1_1.bvh"))
            .unwrap(),
    );
    assert_eq!(
        (exact.action, exact.reason.as_str()),
        (Some(Action::Ok), "")
    );

    // SMPL-X pickle (SHOW, no rate in the file: the corpus's 30 fps): audio
    // cut to 97 % is trimmed, to 50 % skipped.
    let show = takes("show");
    let rows = scan("show", &root.join("show"), &table, &[]);
    let (first, second) = (audio_of(&rows, &show[0]), audio_of(&rows, &show[1]));
    cut_wav(&first, 0.97);
    cut_wav(&second, 0.5);
    let rows = scan("show", &root.join("show"), &table, &[]);
    let (a, b) = (row_of(&rows, &show[0]), row_of(&rows, &show[1]));
    assert_eq!(
        (a.action, a.declared_fps),
        (Some(Action::Trimmed), None),
        "{}",
        a.reason
    );
    assert_eq!(b.action, Some(Action::Skipped), "{}", b.reason);
    assert!(
        b.reason.contains("beyond the 10 % tolerance"),
        "{}",
        b.reason
    );
    // A looser tolerance keeps the half-length one, trimmed.
    let rows = scan(
        "show",
        &root.join("show"),
        &table,
        &["--duration-tolerance", "0.6"],
    );
    assert_eq!(row_of(&rows, &show[1]).action, Some(Action::Trimmed));

    // SMPL-X npz (BEAT2, `mocap_frame_rate` in the file): the file's rate is
    // read as its claim, and motion 5 % longer than the audio is trimmed.
    let beat2 = takes("beat2");
    let rows = scan("beat2", &root.join("beat2"), &table, &[]);
    let audio = audio_of(&rows, &beat2[0]);
    cut_wav(&audio, 1.0 / 1.05);
    let rows = scan("beat2", &root.join("beat2"), &table, &[]);
    let row = row_of(&rows, &beat2[0]);
    assert_eq!(
        (row.action, row.declared_fps),
        (Some(Action::Trimmed), Some(30.0)),
        "{}",
        row.reason
    );
    assert!(row.reason.contains("the motion runs"), "{}", row.reason);

    // TED export: the clip's end − start time is the declared duration, and
    // its embedded audio matches the motion.
    let ted = takes("ted_expressive");
    let rows = scan("ted_expressive", &root.join("ted_expressive"), &table, &[]);
    let row = row_of(&rows, &ted[0]);
    let index = std::fs::read_to_string(root.join("ted_expressive/index.csv")).unwrap();
    let clip: Vec<&str> = index.lines().nth(1).unwrap().split(',').collect();
    let (start, end): (f64, f64) = (clip[6].parse().unwrap(), clip[7].parse().unwrap());
    let declared = rows
        .iter()
        .find_map(|r| r.declared_s.filter(|d| (d - (end - start)).abs() < 1e-12));
    assert!(declared.is_some(), "no clip declares {} s", end - start);
    assert_eq!(row.action, Some(Action::Ok), "{}", row.reason);
    assert!(
        (row.declared_s.unwrap() - row.duration_s.unwrap()).abs() < 1e-9,
        "{row:?}"
    );
}
