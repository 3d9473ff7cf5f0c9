//! Every malformed BVH gets a clear error naming the file and line, never a
//! panic (STYLE rule 13: one fixture and one exact message per failure).

use std::path::{Path, PathBuf};

use gestadapt_dataset::source::load;
use gestadapt_dataset::spec::CorpusSpec;

use crate::synthetic::{human, write_bvh};

fn good_take() -> String {
    write_bvh(&human("XYZ"), 6, 120.0, 11, "\n")
}

fn write(dir: &Path, text: impl AsRef<[u8]>) -> PathBuf {
    let path = dir.join("take.bvh");
    std::fs::write(&path, text).unwrap();
    path
}

/// The error `load` gives for this file content, with the directory removed.
fn error_for(content: impl AsRef<[u8]>) -> String {
    let dir = tempfile::tempdir().unwrap();
    let path = write(dir.path(), content);
    let err = load(&path, &CorpusSpec::find("beat").unwrap(), None).unwrap_err();
    err.to_string()
        .replace(&format!("{}/", dir.path().display()), "")
}

/// Line number (1-based) of the first data line of `good_take()`.
fn first_data_line(text: &str) -> usize {
    text.lines()
        .position(|l| l.starts_with("Frame Time"))
        .unwrap()
        + 2
}

fn replace_data_line(text: &str, k: usize, line: &str) -> String {
    let first = first_data_line(text) - 1;
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    lines[first + k] = line.to_string();
    lines.join("\n") + "\n"
}

fn data_line(text: &str, k: usize) -> String {
    text.lines()
        .nth(first_data_line(text) - 1 + k)
        .unwrap()
        .to_string()
}

#[test]
fn the_good_take_loads() {
    let dir = tempfile::tempdir().unwrap();
    let path = write(dir.path(), good_take());
    assert_eq!(
        load(&path, &CorpusSpec::find("beat").unwrap(), None)
            .unwrap()
            .frames
            .len(),
        1
    );
}

#[test]
fn truncated_file() {
    let text = good_take();
    let cut = &text[..text.find("LeftHandMiddle2").unwrap()];
    let line = cut.lines().count();
    assert_eq!(
        error_for(cut),
        format!("take.bvh:{line}: file ends inside the hierarchy")
    );
}

#[test]
fn short_data_line() {
    let text = good_take();
    let line = data_line(&text, 2);
    let short = &line[..line.rfind(' ').unwrap()];
    let n = first_data_line(&text) + 2;
    let channels = line.split(' ').count();
    assert_eq!(
        error_for(replace_data_line(&text, 2, short)),
        format!(
            "take.bvh:{n}: data line has {} values, expected {channels} (one per channel)",
            channels - 1
        )
    );
}

#[test]
fn long_data_line() {
    let text = good_take();
    let line = format!("{} 1.0", data_line(&text, 0));
    let n = first_data_line(&text);
    let channels = line.split(' ').count() - 1;
    assert_eq!(
        error_for(replace_data_line(&text, 0, &line)),
        format!(
            "take.bvh:{n}: data line has {} values, expected {channels} (one per channel)",
            channels + 1
        )
    );
}

#[test]
fn nan_and_infinity() {
    let text = good_take();
    let n = first_data_line(&text) + 1;
    for bad in ["nan", "inf", "-Infinity", "1e999"] {
        let mut values: Vec<String> = data_line(&text, 1).split(' ').map(String::from).collect();
        values[4] = bad.into();
        assert_eq!(
            error_for(replace_data_line(&text, 1, &values.join(" "))),
            format!(
                "take.bvh:{n}: value 5 (channel Hips.Yrotation) is `{bad}`: not a finite number"
            )
        );
    }
}

#[test]
fn garbage_value() {
    let text = good_take();
    let mut values: Vec<String> = data_line(&text, 0).split(' ').map(String::from).collect();
    values[6] = "1.2.3".into();
    let n = first_data_line(&text);
    assert_eq!(
        error_for(replace_data_line(&text, 0, &values.join(" "))),
        format!("take.bvh:{n}: value 7 (channel Spine3.Xrotation) is `1.2.3`: not a number")
    );
}

#[test]
fn unknown_channel_name() {
    let text = good_take().replacen(
        "CHANNELS 3 Xrotation Yrotation Zrotation",
        "CHANNELS 3 Xrotation Yrotation Qrotation",
        1,
    );
    let line = text.lines().position(|l| l.contains("Qrotation")).unwrap() + 1;
    assert_eq!(
        error_for(&text),
        format!("take.bvh:{line}: unknown channel name `Qrotation` (expected X/Y/Z position or rotation)")
    );
}

#[test]
fn empty_motion_section() {
    let text = good_take();
    let header = &text[..text.find("Frame Time").unwrap()];
    let text = format!("{header}Frame Time: 0.00833333\n\n");
    let line = text.lines().position(|l| l == "MOTION").unwrap() + 1;
    assert_eq!(
        error_for(text),
        format!("take.bvh:{line}: MOTION section has no data lines")
    );
}

#[test]
fn binary_file() {
    let mut png = vec![0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1a, b'\n'];
    png.extend((0..4096u32).map(|i| (i * 7919 % 251) as u8));
    assert_eq!(
        error_for(&png),
        "take.bvh:1: not a text BVH file (binary data)"
    );
}

#[test]
fn not_a_bvh_text_file() {
    assert_eq!(
        error_for("name,value\na,1\n"),
        "take.bvh:1: expected `HIERARCHY`, found `name,value`"
    );
}

#[test]
fn required_joint_missing() {
    let text = good_take().replace("LeftHandThumb3", "LeftHandThumbTip");
    assert_eq!(
        error_for(text),
        "take.bvh: lacks joint required by corpus `beat`: LeftHandThumb3 (unified left_thumb3)"
    );
}

#[test]
fn frames_written_as_a_float_and_miscounted_are_accepted() {
    let text = good_take().replace("Frames: 6", "Frames: 6.0");
    let dir = tempfile::tempdir().unwrap();
    let path = write(dir.path(), text.replace("Frames: 6.0", "Frames: 9.0"));
    let take = load(&path, &CorpusSpec::find("beat").unwrap(), None).unwrap();
    assert_eq!(take.source_frames, 6);
    assert_eq!(
        take.warnings,
        ["header declares 9 frames, the file has 6 data lines; using the data lines"]
    );
}

/// A seeded stand-in for fuzzing: thousands of byte flips, insertions and
/// truncations of a good take all end in `Ok` or an error naming the file,
/// never a panic.
#[test]
fn random_corruptions_never_panic() {
    let good = good_take().into_bytes();
    let dir = tempfile::tempdir().unwrap();
    let spec = CorpusSpec::find("beat").unwrap();
    let mut state = 0x0005_DEEC_E66D_u64;
    let mut next = move |bound: usize| {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state % bound as u64) as usize
    };
    let alphabet = b" \t\r\n{}-.e0123456789xX\0\xff:JOINTEnd";
    let (mut ok, mut failed) = (0, 0);
    for _ in 0..3000 {
        let mut bytes = good.clone();
        for _ in 0..1 + next(4) {
            let at = next(bytes.len());
            match next(3) {
                0 => bytes[at] = alphabet[next(alphabet.len())],
                1 => bytes.insert(at, alphabet[next(alphabet.len())]),
                _ => bytes.truncate(at.max(1)),
            }
        }
        let path = write(dir.path(), &bytes);
        match load(&path, &spec, None) {
            Ok(_) => ok += 1,
            Err(e) => {
                assert!(e.to_string().contains("take.bvh"), "{e}");
                failed += 1;
            }
        }
    }
    // Both outcomes occur, so the mutations neither all miss nor all break.
    assert!(ok > 100 && failed > 100, "ok {ok}, failed {failed}");
}

#[test]
fn inspect_reports_a_missing_joint_instead_of_failing() {
    let dir = tempfile::tempdir().unwrap();
    let path = write(
        dir.path(),
        good_take().replace("LeftHandThumb3", "LeftHandThumbTip"),
    );
    let report =
        gestadapt_dataset::inspect::inspect(&path, Some(&CorpusSpec::find("beat").unwrap()), None)
            .unwrap();
    assert_eq!(report.joints_found.len(), 37);
    assert_eq!(report.joints_missing.len(), 1);
    assert_eq!(
        (
            report.joints_missing[0].unified,
            report.joints_missing[0].source.as_str()
        ),
        ("left_thumb3", "LeftHandThumb3")
    );
    assert!(report
        .unmapped_source_joints
        .contains(&"LeftHandThumbTip".to_string()));
}
