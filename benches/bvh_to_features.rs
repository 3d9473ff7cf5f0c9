//! BVH → 123-D throughput on a realistic take, with peers.
//!
//! What it measures, on one thread (gestadapt does not spawn any):
//!
//! * Input: the real BEAT header (`../shared/samples/beat/…15fps.bvh`) over
//!   ten minutes of 120 fps motion (72,000 data lines made by cycling the
//!   sample's own data lines), written to a temporary directory before any
//!   timing. Nothing from the licensed samples is copied into the crate.
//! * gestadapt, min and median of 5 runs, in MB/s (10^6 bytes of BVH text per
//!   second) and source frames/s:
//!   - `full`: `source::load` with the `beat` spec, then `Take::features`
//!     (text → FK → 15 Hz unified joints → 123-D);
//!   - `parse`: `BvhReader::open` + `read_frame` until the end;
//!   - `parse+fk`: the same, plus `LocalPose::set_from_channels` and
//!     `world_positions` on every frame (the peers' work);
//!   - `read lines` (reference floor, not gestadapt code): `BufRead::read_until`
//!     over the file, no number parsing.
//! * `bvh_anim` (crates.io, dev-dependency): `from_reader` on the same file
//!   (parse only: it has no FK), and whether it reads the real samples and
//!   some harmless variants of them (frame count mismatch, `Frames: N.0`,
//!   CRLF), with the largest difference between its values and ours.
//! * Python peers (`scripts/bench_peers.py`: bvhio from PyPI, PyMO from a
//!   checkout named by `PYMO_PATH`), parse + FK of every joint on every frame,
//!   on a shorter file (60 s; `GESTADAPT_BENCH_PEER_SECONDS`), against
//!   gestadapt `parse+fk` on the same file in the same run.
//! * Peak memory (VmHWM, reset before each stage via `/proc/self/clear_refs`
//!   where the kernel allows it), machine and crate version.
//!
//! Run with
//!
//! ```text
//! PYMO_PATH=/path/to/PyMO cargo bench --bench bvh_to_features
//! ```
//!
//! Environment: `GESTADAPT_SHARED` (default `<crate>/../shared`),
//! `GESTADAPT_BENCH_PEER_SECONDS` (default 60), `GESTADAPT_BENCH_PEER_REPEAT`
//! (runs per Python peer, default 1), `PYMO_PATH`. Results also go to
//! `target/bench/bvh_to_features.json`. Without the samples it says so and
//! exits 0. The issue's target is 200 MB/s per core for `full`.

use std::fs::{self, File};
use std::hint::black_box;
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use gestadapt_dataset::source;
use gestadapt_dataset::spec::CorpusSpec;
use gestadapt_formats::bvh::{BvhReader, LocalPose, PoseScratch};
use serde_json::{json, Value};

const BEAT_SAMPLE: &str = "samples/beat/2_scott_0_1_1.bvh_rot_vis_15fps.bvh";
const ZEGGS_SAMPLE: &str = "samples/zeggs/067_Speech_2_x_1_0.unifiedgesture_tposed_30fps.bvh";
const FPS: u64 = 120;
const TAKE_SECONDS: u64 = 600;
const RUNS: usize = 5;
const TARGET_MB_S: f64 = 200.0;

fn main() -> Result<()> {
    let shared = std::env::var_os("GESTADAPT_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared"));
    let beat = shared.join(BEAT_SAMPLE);
    let zeggs = shared.join(ZEGGS_SAMPLE);
    if !beat.is_file() || !zeggs.is_file() {
        println!(
            "bvh_to_features: skipped: the licensed samples are not under {} \
             (need {BEAT_SAMPLE} and {ZEGGS_SAMPLE}; set GESTADAPT_SHARED)",
            shared.display()
        );
        return Ok(());
    }
    let peer_seconds: u64 = env_number("GESTADAPT_BENCH_PEER_SECONDS", 60)?;
    let peer_repeat: u64 = env_number("GESTADAPT_BENCH_PEER_REPEAT", 1)?;

    // Inputs, outside every timed loop.
    let tmp = tempfile::tempdir()?;
    let (header, data) = split_sample(&beat)?;
    let take = tmp.path().join("beat_10min_120fps.bvh");
    write_take(&take, &header, &data, FPS * TAKE_SECONDS)?;
    let peer = tmp.path().join(format!("beat_{peer_seconds}s_120fps.bvh"));
    write_take(&peer, &header, &data, FPS * peer_seconds)?;
    let take_bytes = fs::metadata(&take)?.len();
    let peer_bytes = fs::metadata(&peer)?.len();
    let spec = CorpusSpec::find("beat")?;

    let machine = machine();
    println!("gestadapt {} bvh_to_features", env!("CARGO_PKG_VERSION"));
    println!(
        "machine: {} ({} logical CPUs); single thread",
        machine["cpu"].as_str().unwrap_or("?"),
        machine["nproc"]
    );
    println!(
        "input: real BEAT header + {} frames at {FPS} fps ({TAKE_SECONDS} s), {:.1} MB; \
         peer file {} frames ({peer_seconds} s), {:.1} MB",
        FPS * TAKE_SECONDS,
        take_bytes as f64 / 1e6,
        FPS * peer_seconds,
        peer_bytes as f64 / 1e6
    );
    println!();

    // --- gestadapt and the Rust peer on the 10-minute take ---------------
    let mut rows = Vec::new();
    let mut warnings = Vec::new();
    rows.push(measure(
        "gestadapt full (load + features)",
        &take,
        take_bytes,
        RUNS,
        || {
            let loaded = source::load(&take, &spec, None)?;
            let features = loaded.features()?;
            warnings.clone_from(&loaded.warnings);
            black_box(&features);
            Ok(loaded.source_frames)
        },
    )?);
    rows.push(measure("gestadapt parse", &take, take_bytes, RUNS, || {
        parse_only(&take)
    })?);
    rows.push(measure(
        "gestadapt parse+fk",
        &take,
        take_bytes,
        RUNS,
        || parse_fk(&take),
    )?);
    rows.push(measure(
        "(ref) read lines, no parse",
        &take,
        take_bytes,
        RUNS,
        || read_lines(&take),
    )?);
    rows.push(measure(
        "bvh_anim from_reader (parse)",
        &take,
        take_bytes,
        RUNS,
        || {
            let bvh = bvh_anim_load(&take).map_err(anyhow::Error::msg)?;
            Ok(black_box(bvh).frames().len() as u64)
        },
    )?);
    print_rows("10-minute take", &rows);
    for w in &warnings {
        println!("  (load warning: {w})");
    }
    let full_min = rows[0].mb_per_s_best();
    println!(
        "  target {TARGET_MB_S} MB/s per core for full: {} (best {:.1} MB/s, median {:.1} MB/s)",
        if rows[0].mb_per_s_median() >= TARGET_MB_S {
            "MET"
        } else {
            "NOT MET"
        },
        full_min,
        rows[0].mb_per_s_median()
    );
    println!();

    // --- bvh_anim on the real samples -------------------------------------
    let correctness = bvh_anim_checks(&beat, &zeggs, tmp.path())?;
    println!();

    // --- Python peers on the shorter file ---------------------------------
    let ours_on_peer = measure("gestadapt parse+fk", &peer, peer_bytes, RUNS, || {
        parse_fk(&peer)
    })?;
    let peers = python_peers(&peer, peer_repeat, &ours_on_peer);
    println!();

    let report = json!({
        "bench": "bvh_to_features",
        "crate_version": env!("CARGO_PKG_VERSION"),
        "machine": machine,
        "threads": 1,
        "runs": RUNS,
        "target_mb_per_s": TARGET_MB_S,
        "target_met": rows[0].mb_per_s_median() >= TARGET_MB_S,
        "take": {"frames": FPS * TAKE_SECONDS, "fps": FPS, "bytes": take_bytes,
                 "header": "real BEAT header, data lines cycled from the BEAT sample"},
        "results": rows.iter().map(Row::to_json).collect::<Vec<_>>(),
        "load_warnings": warnings,
        "bvh_anim_correctness": correctness,
        "python_peers": {"frames": FPS * peer_seconds, "bytes": peer_bytes,
                         "gestadapt_parse_fk": ours_on_peer.to_json(), "peers": peers},
    });
    let out_dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/bench");
    fs::create_dir_all(&out_dir)?;
    let out = out_dir.join("bvh_to_features.json");
    fs::write(&out, serde_json::to_string_pretty(&report)? + "\n")?;
    println!("results written to {}", out.display());
    Ok(())
}

fn env_number(name: &str, default: u64) -> Result<u64> {
    match std::env::var(name) {
        Ok(s) => s
            .parse()
            .ok()
            .filter(|&n| n > 0)
            .with_context(|| format!("{name}={s:?} is not a positive whole number")),
        Err(_) => Ok(default),
    }
}

// ---------------------------------------------------------------------------
// Inputs

/// The sample's header (through `Frame Time:`, `Frames:` line blanked for
/// rewriting) and its non-blank data lines.
fn split_sample(path: &Path) -> Result<(Vec<String>, Vec<String>)> {
    let text = fs::read_to_string(path).with_context(|| path.display().to_string())?;
    let lines: Vec<&str> = text.lines().collect();
    let end = lines
        .iter()
        .position(|l| l.trim_start().starts_with("Frame Time"))
        .context("sample has no `Frame Time:` line")?;
    let header = lines[..=end].iter().map(|l| l.to_string()).collect();
    let data: Vec<String> = lines[end + 1..]
        .iter()
        .filter(|l| !l.trim().is_empty())
        .map(|l| l.to_string())
        .collect();
    if data.is_empty() {
        bail!("{}: no data lines", path.display());
    }
    Ok((header, data))
}

/// Writes the header with `Frames: frames` and a 120 fps frame time, then
/// `frames` data lines cycling through `data`.
fn write_take(path: &Path, header: &[String], data: &[String], frames: u64) -> Result<()> {
    let mut out = BufWriter::new(File::create(path)?);
    for line in header {
        let trimmed = line.trim_start();
        if trimmed.starts_with("Frames") {
            writeln!(out, "Frames: {frames}")?;
        } else if trimmed.starts_with("Frame Time") {
            writeln!(out, "Frame Time: 0.008333")?;
        } else {
            writeln!(out, "{line}")?;
        }
    }
    for line in data.iter().cycle().take(frames as usize) {
        writeln!(out, "{line}")?;
    }
    out.into_inner()?.sync_all()?;
    Ok(())
}

// ---------------------------------------------------------------------------
// The timed work

fn parse_only(path: &Path) -> Result<u64> {
    let mut reader = BvhReader::open(path)?;
    let mut values = vec![0.0; reader.header().channel_count];
    while reader.read_frame(&mut values)? {
        black_box(&values);
    }
    Ok(reader.frames_read())
}

/// Parse and world positions of every joint on every frame.
fn parse_fk(path: &Path) -> Result<u64> {
    let mut reader = BvhReader::open(path)?;
    let header = reader.header().clone();
    let mut values = vec![0.0; header.channel_count];
    let mut pose = LocalPose::rest(&header);
    let mut scratch = PoseScratch::default();
    let mut world = Vec::with_capacity(header.joints.len());
    while reader.read_frame(&mut values)? {
        pose.set_from_channels(&header, &values);
        pose.world_positions(&header, &mut scratch, &mut world);
        black_box(&world);
    }
    Ok(reader.frames_read())
}

/// The floor: read and split the lines, parse nothing. Counts all lines.
fn read_lines(path: &Path) -> Result<u64> {
    let mut reader = BufReader::with_capacity(1 << 20, File::open(path)?);
    let mut line = Vec::new();
    let mut lines = 0;
    while reader.read_until(b'\n', &mut line)? > 0 {
        black_box(&line);
        line.clear();
        lines += 1;
    }
    Ok(lines)
}

fn bvh_anim_load(path: &Path) -> std::result::Result<bvh_anim::Bvh, String> {
    let file = File::open(path).map_err(|e| e.to_string())?;
    bvh_anim::from_reader(BufReader::with_capacity(1 << 20, file)).map_err(|e| e.to_string())
}

// ---------------------------------------------------------------------------
// Measuring

struct Row {
    name: String,
    bytes: u64,
    frames: u64,
    /// Seconds per run, sorted.
    seconds: Vec<f64>,
    peak_rss_kib: Option<u64>,
}

impl Row {
    fn best(&self) -> f64 {
        self.seconds[0]
    }
    fn median(&self) -> f64 {
        self.seconds[self.seconds.len() / 2]
    }
    fn mb_per_s_best(&self) -> f64 {
        self.bytes as f64 / 1e6 / self.best()
    }
    fn mb_per_s_median(&self) -> f64 {
        self.bytes as f64 / 1e6 / self.median()
    }
    fn to_json(&self) -> Value {
        json!({
            "name": self.name,
            "bytes": self.bytes,
            "frames": self.frames,
            "seconds": self.seconds,
            "seconds_min": self.best(),
            "seconds_median": self.median(),
            "mb_per_s_min_time": self.mb_per_s_best(),
            "mb_per_s_median_time": self.mb_per_s_median(),
            "frames_per_s_min_time": self.frames as f64 / self.best(),
            "frames_per_s_median_time": self.frames as f64 / self.median(),
            "peak_rss_kib": self.peak_rss_kib,
        })
    }
}

/// Runs `work` once untimed (warm-up, page cache), then `runs` times timed.
/// `work` returns the frames it read; all runs must agree.
fn measure(
    name: &str,
    path: &Path,
    bytes: u64,
    runs: usize,
    mut work: impl FnMut() -> Result<u64>,
) -> Result<Row> {
    let reset = reset_peak_rss();
    let frames = work().with_context(|| format!("{name} on {}", path.display()))?;
    let mut seconds = Vec::with_capacity(runs);
    for _ in 0..runs {
        let start = Instant::now();
        let got = work()?;
        seconds.push(start.elapsed().as_secs_f64());
        if got != frames {
            bail!("{name}: read {got} frames, then {frames}");
        }
    }
    seconds.sort_by(f64::total_cmp);
    // Without a reset the high-water mark is the process's so far.
    let peak_rss_kib = if reset { peak_rss_kib() } else { None };
    Ok(Row {
        name: name.to_string(),
        bytes,
        frames,
        seconds,
        peak_rss_kib,
    })
}

fn print_rows(title: &str, rows: &[Row]) {
    println!("{title}: {RUNS} runs each (after a warm-up run); MB = 10^6 bytes");
    println!(
        "  {:<34} {:>9} {:>9} {:>12} {:>12} {:>10}",
        "", "MB/s best", "MB/s med", "frames/s best", "frames/s med", "peak RSS"
    );
    for r in rows {
        println!(
            "  {:<34} {:>9.1} {:>9.1} {:>12.0} {:>12.0} {:>10}",
            r.name,
            r.mb_per_s_best(),
            r.mb_per_s_median(),
            r.frames as f64 / r.best(),
            r.frames as f64 / r.median(),
            r.peak_rss_kib
                .map(|k| format!("{:.1} MiB", k as f64 / 1024.0))
                .unwrap_or_else(|| "?".into())
        );
    }
}

/// Resets the kernel's peak-RSS counter (VmHWM) for this process.
fn reset_peak_rss() -> bool {
    fs::write("/proc/self/clear_refs", "5").is_ok()
}

fn peak_rss_kib() -> Option<u64> {
    let status = fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

fn machine() -> Value {
    let cpuinfo = fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let cpu = cpuinfo
        .lines()
        .find(|l| l.starts_with("model name"))
        .and_then(|l| l.split_once(':'))
        .map(|(_, v)| v.trim().to_string())
        .unwrap_or_else(|| "unknown".into());
    let nproc = std::thread::available_parallelism().map_or(0, |n| n.get());
    json!({"cpu": cpu, "nproc": nproc, "os": std::env::consts::OS,
           "arch": std::env::consts::ARCH})
}

// ---------------------------------------------------------------------------
// bvh_anim on the real samples

/// Loads the samples and variants of them with bvh_anim and prints what
/// happens; compares its values with ours on ZEGGS.
fn bvh_anim_checks(beat: &Path, zeggs: &Path, tmp: &Path) -> Result<Value> {
    println!("bvh_anim 0.4 on the real samples (ok = loaded; frames = its frame count):");
    let beat_text = fs::read_to_string(beat)?;
    let zeggs_text = fs::read_to_string(zeggs)?;
    let beat_lines = count_data_lines(beat)?;
    let with_frames = |text: &str, frames: &str| -> String {
        text.lines()
            .map(|l| {
                if l.trim_start().starts_with("Frames") {
                    format!("Frames: {frames}")
                } else {
                    l.to_string()
                }
            })
            .collect::<Vec<_>>()
            .join("\n")
            + "\n"
    };
    let beat_fixed = with_frames(&beat_text, &beat_lines.to_string());
    let cases: Vec<(&str, PathBuf)> = vec![
        (
            "BEAT sample as is (Frames: 7669 over 957 lines)",
            beat.to_path_buf(),
        ),
        (
            "BEAT copy, Frames: <data lines>",
            write_tmp(tmp, "beat_fixed.bvh", &beat_fixed)?,
        ),
        (
            "BEAT copy, Frames: <data lines>.0",
            write_tmp(
                tmp,
                "beat_float.bvh",
                &with_frames(&beat_text, &format!("{beat_lines}.0")),
            )?,
        ),
        (
            "BEAT copy, Frames fixed, CRLF",
            write_tmp(tmp, "beat_crlf.bvh", &beat_fixed.replace('\n', "\r\n"))?,
        ),
        ("ZEGGS sample as is", zeggs.to_path_buf()),
        (
            "ZEGGS copy, CRLF",
            write_tmp(tmp, "zeggs_crlf.bvh", &zeggs_text.replace('\n', "\r\n"))?,
        ),
    ];
    let mut results = Vec::new();
    for (label, path) in &cases {
        let ours = count_data_lines(path)?;
        let (ok, detail) = match bvh_anim_load(path) {
            Ok(bvh) => {
                let n = bvh.frames().len() as u64;
                let note = if n == ours {
                    ""
                } else {
                    " (file has a different number of data lines)"
                };
                (true, format!("ok, {n} frames{note}"))
            }
            Err(e) => (false, format!("error: {e}")),
        };
        println!("  {label:<48} {detail}");
        results.push(json!({"case": label, "ok": ok, "result": detail, "data_lines": ours}));
    }
    let diff = compare_values(zeggs)?;
    println!("  ZEGGS values, bvh_anim (f32) vs gestadapt (f64): {diff}");
    Ok(json!({"cases": results, "zeggs_values": diff}))
}

fn write_tmp(dir: &Path, name: &str, text: &str) -> Result<PathBuf> {
    let path = dir.join(name);
    fs::write(&path, text)?;
    Ok(path)
}

fn count_data_lines(path: &Path) -> Result<u64> {
    let mut reader = BvhReader::open(path)?;
    let mut values = vec![0.0; reader.header().channel_count];
    while reader.read_frame(&mut values)? {}
    Ok(reader.frames_read())
}

/// Largest |bvh_anim − ours| over all values, and the same against our
/// values rounded to f32 (0 when bvh_anim parses to the nearest f32).
fn compare_values(path: &Path) -> Result<Value> {
    let bvh = match bvh_anim_load(path) {
        Ok(bvh) => bvh,
        Err(e) => return Ok(json!({"compared": false, "reason": e})),
    };
    let mut reader = BvhReader::open(path)?;
    let mut values = vec![0.0; reader.header().channel_count];
    let (mut max_abs, mut max_vs_f32, mut count, mut frames) = (0f64, 0f64, 0u64, 0u64);
    let mut theirs = bvh.frames();
    while reader.read_frame(&mut values)? {
        let Some(frame) = theirs.next() else { break };
        let frame = frame.as_slice();
        if frame.len() != values.len() {
            return Ok(json!({"compared": false,
                "reason": format!("bvh_anim has {} channels, we have {}", frame.len(), values.len())}));
        }
        for (&t, &o) in frame.iter().zip(&values) {
            max_abs = max_abs.max((t as f64 - o).abs());
            max_vs_f32 = max_vs_f32.max((t - o as f32).abs() as f64);
            count += 1;
        }
        frames += 1;
    }
    Ok(json!({"compared": true, "frames": frames, "values": count,
              "max_abs_diff": max_abs, "max_abs_diff_vs_ours_as_f32": max_vs_f32}))
}

// ---------------------------------------------------------------------------
// Python peers

/// Runs `scripts/bench_peers.py` on `path` and prints gestadapt/peer ratios.
fn python_peers(path: &Path, repeat: u64, ours: &Row) -> Value {
    println!(
        "Python peers, parse + FK of every joint on every frame, {} frames ({:.1} MB):",
        ours.frames,
        ours.bytes as f64 / 1e6
    );
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/bench_peers.py");
    let output = Command::new("python3")
        .arg(&script)
        .arg(path)
        .args(["--repeat", &repeat.to_string(), "--json"])
        .stdin(Stdio::null())
        .stderr(Stdio::inherit())
        .output();
    let parsed: std::result::Result<Value, String> = match output {
        Err(e) => Err(format!("cannot run python3: {e}")),
        Ok(o) if !o.status.success() => Err(format!("bench_peers.py failed ({})", o.status)),
        Ok(o) => serde_json::from_slice(&o.stdout)
            .map_err(|e| format!("bench_peers.py printed no JSON: {e}")),
    };
    let ours_mb_s = ours.mb_per_s_best();
    println!(
        "  {:<34} {:>9.2} MB/s {:>10.0} frames/s  (min of {RUNS})",
        "gestadapt parse+fk",
        ours_mb_s,
        ours.frames as f64 / ours.best()
    );
    let mut report = match parsed {
        Err(reason) => {
            println!("  peers unavailable: {reason}");
            return json!({"available": false, "reason": reason});
        }
        Ok(v) => v,
    };
    let peers = report["peers"].as_object_mut().cloned().unwrap_or_default();
    for (name, mut r) in peers {
        if r["available"].as_bool() == Some(true) {
            let mb_s = r["mb_per_s"].as_f64().unwrap_or(f64::NAN);
            let ratio = ours_mb_s / mb_s;
            println!(
                "  {:<34} {:>9.2} MB/s {:>10.0} frames/s  gestadapt/{name} = {ratio:.0}x  ({}, min of {repeat})",
                name,
                mb_s,
                r["frames_per_s"].as_f64().unwrap_or(f64::NAN),
                r["version"].as_str().unwrap_or("?")
            );
            r["ratio_gestadapt_over_peer"] = json!(ratio);
        } else {
            println!(
                "  {name:<34} unavailable: {}",
                r["reason"].as_str().unwrap_or("?")
            );
        }
        report["peers"][&name] = r;
    }
    report
}
