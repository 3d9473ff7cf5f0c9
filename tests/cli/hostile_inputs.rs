//! Hostile and broken inputs through the binary's data commands: claims
//! outside the limits are refused (or, where the data is still usable, not
//! used and warned about) naming the file, the value and the cap; a second
//! run into one output directory is refused; a split table or spill that
//! cannot be trusted stops the build. Exit 1 for bad data, 2 for bad
//! arguments.

use std::fs::{self, File, OpenOptions};
use std::path::{Path, PathBuf};
use std::process::Output;

use crate::common::{build_args, gestadapt, prepare, s, shared, ZEGGS_SAMPLE};

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// `o` exited with `code` and said `needle` on stderr.
#[track_caller]
fn assert_refused(o: &Output, code: i32, needle: &str) {
    let text = stderr(o);
    assert_eq!(o.status.code(), Some(code), "{text}");
    assert!(text.contains(needle), "expected `{needle}` in: {text}");
    assert!(!text.contains("panicked"), "{text}");
}

/// The ZEGGS sample with its `Frame Time:` line replaced.
fn with_frame_time(sample: &Path, dir: &Path, frame_time: &str) -> PathBuf {
    let text = fs::read_to_string(sample).unwrap();
    let replaced: Vec<String> = text
        .lines()
        .map(|l| {
            if l.starts_with("Frame Time:") {
                format!("Frame Time: {frame_time}")
            } else {
                l.to_string()
            }
        })
        .collect();
    let path = dir.join(format!("time_{frame_time}.bvh"));
    fs::write(&path, replaced.join("\n") + "\n").unwrap();
    path
}

#[test]
fn frame_times_joint_counts_and_durations_outside_the_limits() {
    let Some(sample) = shared(
        "frame_times_joint_counts_and_durations_outside_the_limits",
        ZEGGS_SAMPLE,
    ) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();

    // A frame time of 1000 s (which made `convert` write 786 MB), 1e300 s
    // (which overflowed the 15 Hz schedule), 0 and a negative one: the
    // file's rate is not used, the corpus default (60 fps for ZEGGS) is, and
    // the warning says why. The motion is the sample's data lines at 60 fps.
    for frame_time in ["1000", "1e300", "0", "-0.5"] {
        let bvh = with_frame_time(&sample, d, frame_time);
        let out = d.join(format!("time_{frame_time}.parquet"));
        let o = gestadapt(&["convert", s(&bvh), "--corpus", "zeggs", "--out", s(&out)]);
        let text = stderr(&o);
        assert!(o.status.success(), "{frame_time}: {text}");
        assert!(
            text.contains("the file's own frame rate is")
                && text.contains("so it is not used; using 60 fps from the corpus default"),
            "{frame_time}: {text}"
        );
        let motion = gestadapt_dataset::motion_file::MotionFile::read(&out).unwrap();
        // 2065 data lines at 60 fps: 4 to 1, so 517 frames at 15 Hz.
        assert_eq!(motion.features.len(), 517, "{frame_time}");
    }

    // 200,000 sibling joints: refused at the cap, fast (the name check was
    // quadratic), naming the line.
    let mut text = String::from(
        "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 3 Xposition Yposition Zposition\n",
    );
    for k in 0..200_000 {
        text += &format!(
            " JOINT j{k}\n {{\n  OFFSET 0 1 0\n  End Site\n  {{\n   OFFSET 0 1 0\n  }}\n }}\n"
        );
    }
    text += "}\nMOTION\nFrames: 1\nFrame Time: 0.0166667\n0 0 0\n";
    let wide = d.join("wide.bvh");
    fs::write(&wide, text).unwrap();
    let o = gestadapt(&["inspect", s(&wide), "--corpus", "zeggs"]);
    assert_refused(
        &o,
        1,
        &format!(
            "{}:16385: the hierarchy's joint count is 4097 joints, above the limit \
             max_joints = 4096 (raise it with --limit max_joints=VALUE)",
            wide.display()
        ),
    );

    // A duration cap lowered for one run: the 68.8-s sample is refused while
    // it is read, and raising the cap again admits it.
    let o = gestadapt(&[
        "--limit",
        "max_duration_s=10",
        "inspect",
        s(&sample),
        "--corpus",
        "zeggs",
    ]);
    assert_refused(&o, 1, "above the limit max_duration_s = 10");
    assert!(stderr(&o).contains(&sample.display().to_string()));
    let o = gestadapt(&[
        "inspect",
        s(&sample),
        "--corpus",
        "zeggs",
        "--limit",
        "max_duration_s=120",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));

    // Bad arguments: an unknown cap, a rate below the cap.
    let o = gestadapt(&["--limit", "max_speed=3", "inspect", s(&sample)]);
    assert_refused(&o, 2, "`max_speed` is no limit");
    let o = gestadapt(&["inspect", s(&sample), "--corpus", "zeggs", "--fps", "1e-9"]);
    assert_refused(&o, 2, "--fps is 1e-9 fps, below the limit min_fps = 1");
}

#[test]
fn audio_sample_rates_outside_the_limits_are_refused() {
    let Some(sample) = shared(
        "audio_sample_rates_outside_the_limits_are_refused",
        ZEGGS_SAMPLE,
    ) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    // 400 kB of PCM16 at 1 Hz would be 55 hours, 12 GB at 16 kHz.
    let wav = dir.path().join("slow.wav");
    let samples = vec![0.1f32; 200_000];
    gestadapt_formats::wav::write_wav(
        &wav,
        1,
        1,
        gestadapt_formats::wav::SampleFormat::Pcm16,
        &samples,
        None,
    )
    .unwrap();
    let o = gestadapt(&[
        "inspect",
        s(&sample),
        "--corpus",
        "zeggs",
        "--audio",
        s(&wav),
    ]);
    assert_refused(
        &o,
        1,
        &format!(
            "{}: the sample rate is 1 Hz, below the limit min_sample_rate = 4000",
            wav.display()
        ),
    );
}

/// Holds the OS lock on `dir`'s lock file, as a running build would.
fn hold_lock(dir: &Path) -> File {
    fs::create_dir_all(dir).unwrap();
    let file = OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(false)
        .open(dir.join(".gestadapt.lock"))
        .unwrap();
    file.try_lock().unwrap();
    fs::write(
        dir.join(".gestadapt.lock"),
        "process 4242 `gestadapt build`\n",
    )
    .unwrap();
    file
}

#[test]
fn one_writer_per_directory_a_split_table_without_duplicates_and_checked_spills() {
    let dir = tempfile::tempdir().unwrap();
    let (scans, split, model) = prepare(dir.path(), "1");

    // A second run into a directory another run holds is refused before it
    // touches anything; the holder is named.
    let out = dir.path().join("build");
    let held = hold_lock(&out);
    let o = gestadapt(&build_args(&scans, &split, &model, &out));
    assert_refused(
        &o,
        2,
        "another gestadapt run (process 4242 `gestadapt build`) is writing to this directory",
    );
    assert_eq!(fs::read_dir(&out).unwrap().count(), 1, "only the lock file");
    for command in [&["train", "--preset", "tiny"][..], &["train-fgd"]] {
        let mut args = command.to_vec();
        args.extend(["--shards", s(&out), "--out", s(&out)]);
        assert_refused(&gestadapt(&args), 2, "is writing to this directory");
    }
    // The holder ends (its lock file stays, as a killed run's would): the
    // next run takes the directory over.
    drop(held);
    let o = gestadapt(&build_args(&scans, &split, &model, &out));
    assert!(o.status.success(), "{}", stderr(&o));

    // A split table that lists a recording twice, on both sides: bad data
    // (exit 1), as a side that is neither train nor test is.
    let text = fs::read_to_string(&split).unwrap();
    let first = text.lines().nth(1).unwrap().to_string();
    let id = first.split(',').next().unwrap().to_string();
    let other = if first.contains(",train") {
        first.replacen(",train", ",test", 1)
    } else {
        first.replacen(",test", ",train", 1)
    };
    let twice = dir.path().join("twice.csv");
    fs::write(&twice, format!("{text}{other}\n")).unwrap();
    let lines = text.lines().count() + 1;
    let o = gestadapt(&build_args(&scans, &twice, &model, &dir.path().join("b2")));
    assert_refused(
        &o,
        1,
        &format!("{}:{lines}: lists `{id}` again", twice.display()),
    );
    assert!(stderr(&o).contains("(line 2 has it as"), "{}", stderr(&o));

    // One flipped bit in a part's spill: the merge stops, naming the spill
    // and the record, instead of packing it into shards.
    let part = dir.path().join("part1");
    let mut args = build_args(&scans, &split, &model, &part);
    args.extend(["--part", "1/2"]);
    let o = gestadapt(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let spill = walkdir::WalkDir::new(part.join("spill"))
        .into_iter()
        .flatten()
        .map(|e| e.path().to_path_buf())
        .filter(|p| p.is_file())
        .max_by_key(|p| fs::metadata(p).unwrap().len())
        .expect("a part keeps its spills");
    let mut bytes = fs::read(&spill).unwrap();
    bytes[1000] ^= 0x04;
    fs::write(&spill, &bytes).unwrap();
    let part2 = dir.path().join("part2");
    let mut args = build_args(&scans, &split, &model, &part2);
    args.extend(["--part", "2/2"]);
    assert!(gestadapt(&args).status.success());
    let merged = dir.path().join("merged");
    let o = gestadapt(&["merge", s(&part), s(&part2), "--out", s(&merged)]);
    assert_refused(
        &o,
        1,
        "window record 0 fails its checksum: the spill is corrupt",
    );
    assert!(stderr(&o).contains(&spill.file_name().unwrap().to_string_lossy().to_string()));
    assert!(!merged.join("build.json").exists());
}
