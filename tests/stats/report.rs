//! `gestadapt stats` and `gestadapt compare` on builds constructed with
//! known answers (windows made by hand and packed by `build::assemble`):
//! counts, quantiles, a known nearest-envelope distance, planted leaks and
//! corrupted shards, the figures, and a planted difference between builds.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

use gestadapt_dataset::build::assemble;
use gestadapt_dataset::build::recording::RecordingReport;
use gestadapt_dataset::features::FEATURE_DIM;
use gestadapt_dataset::shard::config::BuildConfig;
use gestadapt_dataset::shard::manifest::BuildJson;
use gestadapt_dataset::shard::manifest::Funnel;
use gestadapt_dataset::shard::writer::Window;
use gestadapt_dataset::shard::{AUDIO_SAMPLES, STORED};
use gestadapt_stats::compare::{compare, describe, Difference};
use gestadapt_stats::{analyse, report, Report, StatsConfig};

const ARM: f64 = 0.69;

/// Unit directions in the x-y plane whose angles vary with the window, the
/// frame and the direction, so the PCA has something to show.
fn motion(start: u32, step_m: f64) -> Vec<f32> {
    let mut out = Vec::with_capacity(STORED * FEATURE_DIM);
    for f in 0..STORED {
        for d in 0..FEATURE_DIM / 3 {
            let angle =
                0.01 * start as f64 + 0.05 * f as f64 * (1.0 + 100.0 * step_m) + 0.3 * d as f64;
            out.extend([angle.cos() as f32, angle.sin() as f32, 0.0]);
        }
    }
    out
}

/// A window whose wrists sit still at `left` and `right` (metres) except
/// that the left one moves `step_m` along +x per frame; the envelope is the wrists' box in arm lengths.
fn window(start: u32, left: [f64; 3], right: [f64; 3], step_m: f64, body_pad: f64) -> Window {
    let mut wrists = Vec::with_capacity(STORED * 6);
    for f in 0..STORED {
        let x = left[0] + step_m * f as f64;
        wrists.extend([x, left[1], left[2], right[0], right[1], right[2]].map(|v| v as f32));
    }
    // Target frames 4..34: the left wrist spans x over frames 4 and 33.
    let lx = left[0] + step_m * 4.0;
    let ux = left[0] + step_m * 33.0;
    let bounds = [
        lx.min(right[0]),
        ux.max(right[0]),
        left[1].min(right[1]),
        left[1].max(right[1]),
        left[2].min(right[2]),
        left[2].max(right[2]),
    ];
    let envelope = bounds.map(|b| (b / ARM) as f32);
    let body_envelope: [f32; 6] = std::array::from_fn(|k| {
        let sign = if k % 2 == 0 { -1.0 } else { 1.0 };
        (bounds[k] / ARM + sign * body_pad) as f32
    });
    Window {
        start_frame: start,
        motion: motion(start, step_m),
        wrists,
        envelope,
        body_envelope,
        audio: vec![0; AUDIO_SAMPLES],
    }
}

fn report_of(id: &str, split: &str, windows: u64, funnel: Funnel) -> RecordingReport {
    RecordingReport {
        id: id.into(),
        corpus: id.split('/').next().unwrap().into(),
        speaker: "s".into(),
        split: split.into(),
        motion_sha256: format!("motion-{id}"),
        audio_sha256: format!("audio-{id}"),
        stamp: "test".into(),
        frames: 15 * 3600,
        audio_samples: 16_000 * 3600,
        repaired_fps: None,
        funnel: Funnel {
            kept: windows,
            ..funnel
        },
    }
}

/// The recordings of the constructed build and their windows.
struct Fixture {
    reports: Vec<RecordingReport>,
    windows: BTreeMap<(String, String), Vec<Window>>,
}

impl Fixture {
    fn add(&mut self, report: RecordingReport, windows: Vec<Window>) {
        assert_eq!(report.funnel.kept, windows.len() as u64);
        self.windows
            .insert((report.id.clone(), report.split.clone()), windows);
        self.reports.push(report);
    }

    fn write(&self, out: &Path, config: &BuildConfig) -> BuildJson {
        let read = |r: &RecordingReport, offset: u64, rows: u64| {
            let all = &self.windows[&(r.id.clone(), r.split.clone())];
            Ok(all[offset as usize..(offset + rows) as usize].to_vec())
        };
        assemble(
            out,
            config,
            BTreeMap::new(),
            self.reports.clone(),
            Vec::new(),
            &read,
            Some(2),
        )
        .unwrap()
    }
}

/// Corpus `a`: two recordings, far apart (0.1 arm length in lx, so 6.9 cm);
/// corpus `b`: one recording with five windows whose left wrist starts at
/// x = 0.1·k m (k = 1..5). Shard size forces several shards per split.
fn fixture() -> Fixture {
    let mut f = Fixture {
        reports: Vec::new(),
        windows: BTreeMap::new(),
    };
    let funnel = Funnel {
        candidates: 20,
        silence: 3,
        stationary: 2,
        unstable_envelope: 1,
        ..Funnel::default()
    };
    let a1: Vec<Window> = (0..6)
        .map(|k| window(10 * k, [0.2, 0.3, 0.4], [-0.2, 0.1, 0.3], 0.0, 0.01))
        .collect();
    // a/2 is a/1 moved by -0.069 m in x (lx drops by 0.1 arm lengths; ux is
    // the right wrist's... both wrists move so every bound moves in x).
    let a2: Vec<Window> = (0..4)
        .map(|k| {
            window(
                10 * k,
                [0.2 - 0.069, 0.3, 0.4],
                [-0.2 - 0.069, 0.1, 0.3],
                0.0,
                0.01,
            )
        })
        .collect();
    let b1: Vec<Window> = (1..=5)
        .map(|k| {
            window(
                10 * k,
                [0.1 * k as f64, 0.0, 0.2],
                [-0.3, 0.0, 0.2],
                0.003,
                0.02,
            )
        })
        .collect();
    f.add(report_of("a/1", "train", 6, funnel), a1);
    f.add(report_of("a/2", "test", 4, funnel), a2);
    f.add(report_of("b/1", "train", 5, funnel), b1);
    f
}

fn small_shards() -> BuildConfig {
    BuildConfig {
        shard_mb: 0.4, // 4 windows per shard
        row_group_rows: 2,
        ..BuildConfig::default()
    }
}

fn run_stats(build: &Path) -> Report {
    let (report, _) = analyse(build, &StatsConfig::default(), &|_| {}).unwrap();
    report
}

#[test]
fn stats_of_a_constructed_build_give_the_known_answers() {
    let dir = tempfile::tempdir().unwrap();
    let build = dir.path().join("build");
    let json = fixture().write(&build, &small_shards());
    assert!(json.shards.len() >= 4, "{:?}", json.shards);
    let report = run_stats(&build);
    assert_eq!(report.integrity.problems(), 0, "{:?}", report.integrity);
    assert_eq!(report.windows, 15);

    // Funnel: each recording had 20 candidates.
    let t = &report.funnel_total;
    assert_eq!(
        (t.recordings, t.funnel.candidates, t.funnel.kept),
        (3, 60, 15)
    );
    assert_eq!(
        (
            t.funnel.silence,
            t.funnel.stationary,
            t.funnel.unstable_envelope
        ),
        (9, 6, 3)
    );
    assert_eq!((t.train.windows, t.train.recordings), (11, 2));
    assert_eq!((t.test.windows, t.test.recordings), (4, 1));
    let a = &report.funnel["a"];
    assert_eq!(
        (a.train.windows, a.test.windows, a.test.recordings),
        (6, 4, 1)
    );

    // Corpus b's ux bound: left wrist x at frame 33 = 0.1k + 0.099 m, so
    // ux/0.69 for k = 1..5; median k = 3 → 0.399/0.69.
    let b = &report.corpora["b"];
    let ux = b.envelope["ux"];
    assert!((ux.p50.unwrap() - 0.399 / ARM).abs() < 1e-6, "{ux:?}");
    // Linear quantile p25 between k = 2 and 3 at h = 1: exactly k = 2.
    assert!((ux.p25.unwrap() - 0.299 / ARM).abs() < 1e-6);
    // Left wrist 0.003 m per frame = 0.045 m/s, right still: mean 0.0225.
    assert!((b.wrist_speed_m_s.p50.unwrap() - 0.0225).abs() < 1e-6);
    // Reach of window k: the left wrist at frame 33, |(0.1k + 0.099, 0, 0.2)|.
    let reach3 = (0.399f64.powi(2) + 0.04).sqrt();
    assert!((b.reach_m.p50.unwrap() - reach3).abs() < 1e-6);
    // Volume of a/1's box: 0.4 × 0.2 × 0.1 m³.
    let va = report.corpora["a"].box_volume_m3.p50.unwrap();
    assert!((va - 0.008).abs() < 1e-6, "{va}");

    // Nearest envelope of another recording: a/1 ↔ a/2 differ by 0.1 arm
    // lengths in lx and ux (6.9 cm over two bounds: 6.9·√2 cm); b is
    // farther. Body envelopes are padded alike, so they match.
    let expected = 6.9 * 2f64.sqrt();
    let near = report.corpora["a"].nearest_wrist_cm;
    assert!((near.p50.unwrap() - expected).abs() < 1e-3, "{near:?}");
    assert!((near.p5.unwrap() - expected).abs() < 1e-3);
    let body = report.corpora["a"].nearest_body_cm;
    assert!((body.p50.unwrap() - expected).abs() < 1e-3, "{body:?}");

    // Workspace shares: each corpus's support over the union, in (0, 1].
    for s in report.corpora.values() {
        assert!(s.workspace_share > 0.0 && s.workspace_share <= 1.0, "{s:?}");
    }
}

#[test]
fn a_planted_leak_and_damaged_windows_are_flagged() {
    let dir = tempfile::tempdir().unwrap();
    let build = dir.path().join("build");
    let mut f = fixture();
    let funnel = Funnel {
        candidates: 3,
        ..Funnel::default()
    };
    // a/1 again, on the test side: a split leak.
    let mut leaked: Vec<Window> = (0..3)
        .map(|k| window(100 + 10 * k, [0.2, 0.3, 0.4], [-0.2, 0.1, 0.3], 0.0, 0.01))
        .collect();
    leaked[0].motion[5] = f32::NAN;
    // Frame 7's direction 13 (a finger bone, features 39-41) made twice as long.
    leaked[1].motion[FEATURE_DIM * 7 + 39..FEATURE_DIM * 7 + 42]
        .iter_mut()
        .for_each(|v| *v *= 2.0);
    leaked[2].envelope[1] -= 0.2; // ux below the left wrist
    f.add(report_of("a/1", "test", 3, funnel), leaked);
    f.write(&build, &small_shards());
    let report = run_stats(&build);
    let i = &report.integrity;
    assert_eq!(i.leaks.len(), 1, "{i:?}");
    assert_eq!(i.leaks[0].recording, "a/1");
    assert_eq!(i.leaks[0].sides, ["test", "train"]);
    assert_eq!(i.non_finite_windows, 1);
    assert_eq!(i.non_unit_windows, 1);
    assert_eq!(i.envelope_misses, 1);
    assert!(i.shards.is_empty());
    let examples = i.examples.join("\n");
    assert!(
        examples.contains("a/1@110: frame 7: direction 13"),
        "{examples}"
    );
    assert!(
        examples.contains("a/1@120: the envelope does not hold"),
        "{examples}"
    );
}

#[test]
fn corrupted_and_miscounted_shards_are_flagged_and_the_rest_analysed() {
    let dir = tempfile::tempdir().unwrap();
    let build = dir.path().join("build");
    let json = fixture().write(&build, &small_shards());
    // Flip bytes inside the first train shard, and claim a wrong row count
    // for the second one in build.json.
    let first = build.join("train/shard-00000.parquet");
    let mut bytes = std::fs::read(&first).unwrap();
    let middle = bytes.len() / 2;
    bytes[middle..middle + 64]
        .iter_mut()
        .for_each(|b| *b ^= 0x5a);
    std::fs::write(&first, bytes).unwrap();
    let mut edited = json.clone();
    edited.shards[json.shards.len() - 1].rows += 1;
    std::fs::write(
        build.join("build.json"),
        serde_json::to_string_pretty(&edited).unwrap(),
    )
    .unwrap();
    // And an unlisted shard beside them.
    std::fs::copy(
        build.join("test/shard-00000.parquet"),
        build.join("test/shard-00099.parquet"),
    )
    .unwrap();

    let report = run_stats(&build);
    let problems: Vec<String> = report
        .integrity
        .shards
        .iter()
        .map(|s| format!("{}: {}", s.path, s.problem))
        .collect();
    let text = problems.join("\n");
    assert_eq!(problems.len(), 3, "{text}");
    assert!(text.contains("train/shard-00000.parquet: sha256"), "{text}");
    let last = &edited.shards[json.shards.len() - 1];
    assert!(
        text.contains(&format!(
            "{}: {} rows, build.json says {}",
            last.path,
            last.rows - 1,
            last.rows
        )),
        "{text}"
    );
    assert!(text.contains("test/shard-00099.parquet: not listed in build.json"));
    // The damaged shard's windows are left out, and the count says so.
    assert!(report.windows < 15);
    assert!(!report.integrity.count_mismatches.is_empty());
}

#[test]
fn the_report_files_and_figures_are_written_and_show_the_data() {
    let dir = tempfile::tempdir().unwrap();
    let build = dir.path().join("build");
    fixture().write(&build, &small_shards());
    let (mut r, views) = analyse(&build, &StatsConfig::default(), &|_| {}).unwrap();
    let out = dir.path().join("report");
    report::write(&out, &mut r, &views).unwrap();
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(json["schema"], "gestadapt.stats/1");
    assert_eq!(json["funnel_total"]["kept"], 15);
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("**Integrity: OK.**"), "{md}");
    assert!(md.contains("| **total** | 3 |"), "{md}");
    assert_eq!(
        r.figures,
        [
            "funnel.png",
            "pca.png",
            "front.png",
            "side.png",
            "top.png",
            "nearest.png"
        ]
    );
    for figure in &r.figures {
        let file = std::fs::File::open(out.join(figure)).unwrap();
        let mut reader = png::Decoder::new(std::io::BufReader::new(file))
            .read_info()
            .unwrap();
        let mut pixels = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut pixels).unwrap();
        assert!(info.width >= 600 && info.height >= 500, "{figure}");
        // Colour (not grey/white) appears: the data, in palette or colour map.
        let coloured = pixels
            .chunks_exact(info.color_type.samples())
            .filter(|p| {
                let (mx, mn) = (p[..3].iter().max().unwrap(), p[..3].iter().min().unwrap());
                mx - mn > 60
            })
            .count();
        assert!(coloured > 200, "{figure}: {coloured} coloured pixels");
    }
    assert!(md.contains("![front.png](front.png)"));
}

#[test]
fn compare_finds_a_planted_difference_and_nothing_else() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    fixture().write(&a, &small_shards());
    let mut f = fixture();
    f.reports[1].motion_sha256 = "changed".into();
    f.write(&b, &small_shards());
    let same = compare(&a, &a).unwrap();
    assert!(same.identical && same.differences.is_empty());
    let c = compare(&a, &b).unwrap();
    let found: Vec<(String, String)> = c
        .differences
        .iter()
        .map(|d| (d.section.to_string(), d.key.clone()))
        .collect();
    assert_eq!(
        found,
        [("inputs".to_string(), "a/2.motion_sha256".to_string())]
    );

    // One window moved: its shard's checksum and corpus b's statistics.
    let mut f = fixture();
    let moved = &mut f
        .windows
        .get_mut(&("b/1".to_string(), "train".to_string()))
        .unwrap()[4];
    moved.envelope[1] += 0.5;
    let c2 = dir.path().join("c");
    f.write(&c2, &small_shards());
    let c = compare(&a, &c2).unwrap();
    let sections: Vec<&str> = c.differences.iter().map(|d| d.section).collect();
    assert!(
        sections.contains(&"shards") && sections.contains(&"statistics"),
        "{c:?}"
    );
    assert!(
        c.differences
            .iter()
            .all(|d| d.section == "shards" || d.key.starts_with("b.envelope.ux")),
        "{c:?}"
    );

    // A's build.json over a shard file that is not the one it lists (here
    // c's, a valid Parquet file of other content): not the same build,
    // though both build.json files are.
    let a2 = dir.path().join("a2");
    fixture().write(&a2, &small_shards());
    let moved_shard = c
        .differences
        .iter()
        .find(|d| d.section == "shards")
        .map(|d| d.key.trim_end_matches(".sha256").to_string())
        .unwrap();
    std::fs::copy(c2.join(&moved_shard), a2.join(&moved_shard)).unwrap();
    let c = compare(&a, &a2).unwrap();
    assert!(!c.identical);
    let files: Vec<&Difference> = c
        .differences
        .iter()
        .filter(|d| d.section == "files")
        .collect();
    assert_eq!(files.len(), 1, "{c:?}");
    assert_eq!(files[0].key, moved_shard);
    assert_eq!(files[0].a, "as build.json lists it");
    assert!(
        files[0].b.as_str().unwrap().contains("build.json says"),
        "{:?}",
        files[0].b
    );
    assert!(describe(&c).contains(&format!(
        "files:\n  {moved_shard}: a as build.json lists it | b sha256 "
    )));
}

#[test]
fn stats_cli_exits_1_on_a_leak_and_prints_the_report_path() {
    let dir = tempfile::tempdir().unwrap();
    let build = dir.path().join("build");
    let mut f = fixture();
    let leaked = vec![window(100, [0.2, 0.3, 0.4], [-0.2, 0.1, 0.3], 0.0, 0.01)];
    f.add(report_of("b/1", "test", 1, Funnel::default()), leaked);
    f.write(&build, &small_shards());
    let out = dir.path().join("report");
    let run = Command::new(env!("CARGO_BIN_EXE_gestadapt"))
        .args(["stats", "--shards"])
        .arg(&build)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert_eq!(run.status.code(), Some(1), "{stdout}\n{stderr}");
    assert!(
        stderr.contains("split leak: `b/1` (b) has windows on test and train"),
        "{stderr}"
    );
    assert!(stdout.contains("integrity: 1 PROBLEMS"), "{stdout}");
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("INTEGRITY: 1 PROBLEMS"), "{md}");
    assert!(md.contains("split leak: `b/1` (b) has windows on test and train"));
}

#[test]
fn the_torch_dataset_script_reads_the_demo_build_without_torch() {
    let test = "the_torch_dataset_script_reads_the_demo_build_without_torch";
    if !crate::common::python_has(test, &["numpy", "pyarrow"]) {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo");
    // Only the demo's build is read: a short training run will do.
    let demo = Command::new(env!("CARGO_BIN_EXE_gestadapt"))
        .args(["demo", "--train-steps", "60", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        demo.status.success(),
        "{}",
        String::from_utf8_lossy(&demo.stderr)
    );
    let run = Command::new("python3")
        .arg(crate::common::root().join("scripts/test_torch_dataset.py"))
        .arg(out.join("build"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(stdout.contains("15 passed, 0 failed"), "{stdout}");
}
