//! Seeded, structure-aware mutation fuzzing of the parsers a user feeds
//! files to: BVH (the reader alone, and through the dataset's loader to the
//! unified skeleton), Python pickles, npy and npz, WAV, the corpus-spec and
//! build-config TOML files, and the scan and split CSV tables.
//!
//! Each target starts from real inputs (the licensed samples in `../shared`,
//! when present, cut to a few hundred lines) and synthetic ones (the
//! corpora `gestadapt synth` writes), and applies 1 to 4 mutations per case:
//! for binary formats bit flips, interesting bytes, inserted, deleted and
//! duplicated ranges and truncation; for text formats also numbers replaced
//! by extreme ones (`0`, `-1`, `1e300`, `nan`, …) and lines deleted,
//! duplicated or swapped. A case may fail with an error (that is the point);
//! it must not panic, take longer than the time budget, or allocate past
//! the memory budget. The case numbers and seed reproduce any finding.
//!
//! - `cargo test --bench fuzz` (so also `cargo test --workspace`, and
//!   `scripts/test`): the short run, 300 cases per target.
//! - `cargo bench --bench fuzz -- [--cases N] [--seed S]`: the long run
//!   (default 100,000 cases per target), with the figures for the README.
//!
//! Runs single-threaded, so the counting allocator's peak is the case's.

use std::alloc::{GlobalAlloc, Layout, System};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use gestadapt_dataset::rng::SplitMix64;
use gestadapt_dataset::spec::CorpusSpec;

/// Bytes any one case may hold at once beyond what was live before it.
const MEMORY_BUDGET: usize = 4 << 30;
/// Longest a case may run before it counts as a hang (and is reported).
const TIME_BUDGET: Duration = Duration::from_secs(10);
/// Longest a case may run before the watchdog ends the run, naming it.
const HANG: Duration = Duration::from_secs(60);

/// Counts live bytes and their peak; refuses an allocation past the budget
/// (the process then aborts, after the case was named on stderr).
struct Counting;

static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);
static BASE: AtomicUsize = AtomicUsize::new(usize::MAX);
static CASE: AtomicU64 = AtomicU64::new(0);
static TARGET: AtomicUsize = AtomicUsize::new(0);
static RUNNING: AtomicBool = AtomicBool::new(false);

// SAFETY: every call is forwarded to the system allocator unchanged; the
// counters are plain atomics.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let live = LIVE.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
        if live.saturating_sub(BASE.load(Ordering::Relaxed)) > MEMORY_BUDGET {
            LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
            over_budget(layout.size());
            return std::ptr::null_mut();
        }
        PEAK.fetch_max(live, Ordering::Relaxed);
        // SAFETY: the caller's contract for `alloc` is passed on.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
        // SAFETY: `ptr` came from `alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// Names the case on stderr without allocating (we are inside the allocator).
fn over_budget(bytes: usize) {
    let mut line = [0u8; 160];
    let mut at = 0;
    let mut put = |text: &[u8]| {
        let n = text.len().min(line.len() - at);
        line[at..at + n].copy_from_slice(&text[..n]);
        at += n;
    };
    let mut digits = [0u8; 20];
    let mut number = |mut v: u64| {
        let mut k = digits.len();
        loop {
            k -= 1;
            digits[k] = b'0' + (v % 10) as u8;
            v /= 10;
            if v == 0 {
                break;
            }
        }
        digits[k..].to_vec()
    };
    // `number` allocates a tiny Vec; it is under any budget because the
    // refused allocation was not made.
    put(b"fuzz: target ");
    put(&number(TARGET.load(Ordering::Relaxed) as u64));
    put(b" case ");
    put(&number(CASE.load(Ordering::Relaxed)));
    put(b" asked for ");
    put(&number(bytes as u64));
    put(b" bytes, past the memory budget\n");
    // SAFETY: writing a valid buffer to stderr's file descriptor.
    unsafe {
        libc::write(2, line.as_ptr().cast(), at);
    }
}

/// The project's seeded generator, with a draw below `n`.
struct Rng(SplitMix64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0.next_u64()
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

const INTERESTING_BYTES: [u8; 8] = [0, 1, 0x7f, 0x80, 0xff, b'\n', b' ', b'{'];
const INTERESTING_NUMBERS: [&str; 12] = [
    "0",
    "-1",
    "-0",
    "1e300",
    "-1e300",
    "1e-300",
    "nan",
    "inf",
    "4294967296",
    "99999999999999999999",
    "0.0000001",
    "3",
];

/// One mutation of `data`; `text` adds the line- and number-level ones.
fn mutate(data: &mut Vec<u8>, text: bool, rng: &mut Rng) {
    let kinds = if text { 9 } else { 6 };
    let len = data.len();
    match rng.below(kinds) {
        0 if len > 0 => {
            let i = rng.below(len);
            data[i] ^= 1 << rng.below(8);
        }
        1 if len > 0 => {
            let i = rng.below(len);
            data[i] = INTERESTING_BYTES[rng.below(INTERESTING_BYTES.len())];
        }
        2 => {
            let at = rng.below(len + 1);
            let n = 1 + rng.below(16);
            let bytes: Vec<u8> = (0..n).map(|_| rng.next() as u8).collect();
            data.splice(at..at, bytes);
        }
        3 if len > 0 => {
            let at = rng.below(len);
            let n = 1 + rng.below((len - at).min(256));
            data.drain(at..at + n);
        }
        4 if len > 0 => {
            // A range copied elsewhere: repeated structure.
            let at = rng.below(len);
            let n = 1 + rng.below((len - at).min(4096));
            let copy = data[at..at + n].to_vec();
            let to = rng.below(len + 1);
            data.splice(to..to, copy);
        }
        5 => data.truncate(rng.below(len + 1)),
        6 => replace_number(data, rng),
        7 | 8 => mutate_lines(data, rng),
        _ => {}
    }
}

fn mutate_text(data: &mut Vec<u8>, rng: &mut Rng) {
    mutate(data, true, rng);
}

fn mutate_binary(data: &mut Vec<u8>, rng: &mut Rng) {
    mutate(data, false, rng);
}

/// An npz archive rebuilt with one member mutated (a valid zip, so the
/// mutation reaches the npy reader), or, one time in four, the raw bytes.
fn mutate_member(data: &mut Vec<u8>, rng: &mut Rng) {
    let mut members = npz_entries(data);
    if members.is_empty() || rng.below(4) == 0 {
        return mutate(data, false, rng);
    }
    let k = rng.below(members.len());
    mutate(&mut members[k].1, false, rng);
    let mut out = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let options =
        zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    for (name, bytes) in &members {
        if out.start_file(name.as_str(), options).is_err()
            || std::io::Write::write_all(&mut out, bytes).is_err()
        {
            return;
        }
    }
    if let Ok(cursor) = out.finish() {
        *data = cursor.into_inner();
    }
}

/// Replaces one number token with an extreme one.
fn replace_number(data: &mut Vec<u8>, rng: &mut Rng) {
    let starts: Vec<usize> = (0..data.len())
        .filter(|&i| data[i].is_ascii_digit() && (i == 0 || !data[i - 1].is_ascii_alphanumeric()))
        .collect();
    if starts.is_empty() {
        return;
    }
    let start = starts[rng.below(starts.len())];
    let end = (start..data.len())
        .find(|&i| !matches!(data[i], b'0'..=b'9' | b'.' | b'e' | b'E' | b'-' | b'+'))
        .unwrap_or(data.len());
    let number = INTERESTING_NUMBERS[rng.below(INTERESTING_NUMBERS.len())];
    data.splice(start..end, number.bytes());
}

/// Deletes, duplicates or swaps whole lines.
fn mutate_lines(data: &mut Vec<u8>, rng: &mut Rng) {
    let mut lines: Vec<Vec<u8>> = data.split(|b| *b == b'\n').map(<[u8]>::to_vec).collect();
    let n = lines.len();
    if n < 2 {
        return;
    }
    let (a, b) = (rng.below(n), rng.below(n));
    match rng.below(3) {
        0 => {
            lines.remove(a);
        }
        1 => {
            let line = lines[a].clone();
            for _ in 0..1 + rng.below(64) {
                lines.insert(b, line.clone());
            }
        }
        _ => lines.swap(a, b),
    }
    *data = lines.join(&b'\n');
}

/// A parser under test: its name, how its inputs are mutated, its seeds,
/// and what runs one case (the mutated bytes, a scratch file path).
struct Target {
    name: &'static str,
    /// One mutation of an input.
    mutate: fn(&mut Vec<u8>, &mut Rng),
    seeds: Vec<Vec<u8>>,
    run: Case,
}

/// Runs one case on the mutated bytes and a scratch file path: `true` when
/// the input was refused with an error.
type Case = Box<dyn Fn(&[u8], &Path) -> bool>;

/// What a target's run found.
#[derive(Default)]
struct Findings {
    cases: u64,
    errors: u64,
    panics: Vec<(u64, String)>,
    slow: Vec<(u64, Duration)>,
    slowest: Duration,
    peak_bytes: usize,
    elapsed: Duration,
}

static PANIC_MESSAGE: Mutex<Option<String>> = Mutex::new(None);

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    let long = args.iter().any(|a| a == "--bench");
    let value = |flag: &str| {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1))
            .and_then(|v| v.parse::<u64>().ok())
    };
    let cases = value("--cases").unwrap_or(if long { 100_000 } else { 300 });
    let seed = value("--seed").unwrap_or(1);

    std::panic::set_hook(Box::new(|info| {
        let message = info.to_string();
        *PANIC_MESSAGE.lock().unwrap_or_else(|e| e.into_inner()) = Some(message);
    }));
    std::thread::spawn(watchdog);

    let scratch = tempfile::tempdir().expect("a temporary directory");
    let targets = targets(scratch.path());
    println!(
        "fuzz: {cases} cases per target, seed {seed}, budgets {} s and {} GiB per case",
        TIME_BUDGET.as_secs(),
        MEMORY_BUDGET >> 30
    );
    println!("| target | seeds | cases | errors | panics | slowest ms | peak MB | cases/s |");
    println!("|---|--:|--:|--:|--:|--:|--:|--:|");
    let mut failed = false;
    for (index, target) in targets.iter().enumerate() {
        TARGET.store(index, Ordering::Relaxed);
        let f = fuzz(
            target,
            cases,
            seed.wrapping_add(index as u64),
            &scratch.path().join("case"),
        );
        println!(
            "| {} | {} | {} | {} | {} | {:.1} | {:.1} | {:.0} |",
            target.name,
            target.seeds.len(),
            f.cases,
            f.errors,
            f.panics.len(),
            f.slowest.as_secs_f64() * 1e3,
            f.peak_bytes as f64 / 1e6,
            f.cases as f64 / f.elapsed.as_secs_f64().max(1e-9)
        );
        for (case, message) in f.panics.iter().take(5) {
            eprintln!(
                "fuzz: {} case {case} (seed {seed}) panicked: {message}",
                target.name
            );
        }
        for (case, time) in f.slow.iter().take(5) {
            eprintln!(
                "fuzz: {} case {case} (seed {seed}) took {time:?}",
                target.name
            );
        }
        failed |= !f.panics.is_empty() || !f.slow.is_empty();
    }
    if failed {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    }
}

/// Ends the process when one case has run past [`HANG`], naming it.
fn watchdog() {
    let mut last = (usize::MAX, u64::MAX);
    let mut since = Instant::now();
    loop {
        std::thread::sleep(Duration::from_secs(1));
        let now = (TARGET.load(Ordering::Relaxed), CASE.load(Ordering::Relaxed));
        if now != last || !RUNNING.load(Ordering::Relaxed) {
            last = now;
            since = Instant::now();
        } else if since.elapsed() > HANG {
            eprintln!(
                "fuzz: target {} case {} hangs (over {HANG:?})",
                now.0, now.1
            );
            std::process::exit(2);
        }
    }
}

fn fuzz(target: &Target, cases: u64, seed: u64, scratch: &Path) -> Findings {
    let mut rng = Rng(SplitMix64::new(seed));
    let mut findings = Findings::default();
    let started = Instant::now();
    for case in 0..cases {
        let mut data = target.seeds[rng.below(target.seeds.len())].clone();
        for _ in 0..1 + rng.below(4) {
            (target.mutate)(&mut data, &mut rng);
        }
        CASE.store(case, Ordering::Relaxed);
        BASE.store(LIVE.load(Ordering::Relaxed), Ordering::Relaxed);
        PEAK.store(0, Ordering::Relaxed);
        RUNNING.store(true, Ordering::Relaxed);
        let t = Instant::now();
        let outcome = catch_unwind(AssertUnwindSafe(|| (target.run)(&data, scratch)));
        let time = t.elapsed();
        RUNNING.store(false, Ordering::Relaxed);
        let peak = PEAK
            .load(Ordering::Relaxed)
            .saturating_sub(BASE.load(Ordering::Relaxed));
        BASE.store(usize::MAX, Ordering::Relaxed);
        findings.cases += 1;
        findings.peak_bytes = findings.peak_bytes.max(peak);
        findings.slowest = findings.slowest.max(time);
        if time > TIME_BUDGET {
            findings.slow.push((case, time));
        }
        if matches!(outcome, Ok(true)) {
            findings.errors += 1;
        }
        if outcome.is_err() {
            let message = PANIC_MESSAGE
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .take()
                .unwrap_or_default();
            findings.panics.push((case, message));
        }
    }
    findings.elapsed = started.elapsed();
    findings
}

/// Whether a case was refused with an error (a clean refusal: the harness
/// looks for panics, hangs and memory, and counts the refusals).
fn refused<T, E>(result: Result<T, E>) -> bool {
    result.is_err()
}

fn write(path: &Path, data: &[u8]) {
    std::fs::write(path, data).expect("the scratch file is writable");
}

/// The first `lines` lines of a file (all of a short one).
fn head(path: &Path, lines: usize) -> Option<Vec<u8>> {
    let text = std::fs::read(path).ok()?;
    let end = text
        .iter()
        .enumerate()
        .filter(|(_, b)| **b == b'\n')
        .nth(lines)
        .map_or(text.len(), |(i, _)| i + 1);
    Some(text[..end].to_vec())
}

fn files(dir: &Path, extension: &str) -> Vec<PathBuf> {
    let mut found: Vec<PathBuf> = walk(dir)
        .into_iter()
        .filter(|p| p.extension().is_some_and(|e| e == extension))
        .collect();
    found.sort();
    found
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return out;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        if path.is_dir() {
            out.extend(walk(&path));
        } else {
            out.push(path);
        }
    }
    out
}

/// The seeds: synthetic corpora, their scan and split tables, and the real
/// samples when `../shared` is present.
fn targets(scratch: &Path) -> Vec<Target> {
    let corpora = scratch.join("corpora");
    let binary = env!("CARGO_BIN_EXE_gestadapt");
    let run = |args: &[&str]| {
        let status = Command::new(binary)
            .args(args)
            .stdout(std::process::Stdio::null())
            .status()
            .expect("gestadapt runs");
        assert!(status.success(), "gestadapt {args:?} failed");
    };
    let c = corpora.to_str().expect("a UTF-8 path");
    run(&["-q", "synth", "--out", c, "--minutes", "0.5"]);
    let scan = scratch.join("zeggs.csv");
    let split = scratch.join("split.csv");
    let zeggs = corpora.join("zeggs");
    run(&[
        "-q",
        "scan",
        "--corpus",
        "zeggs",
        "--root",
        zeggs.to_str().unwrap(),
        "--out",
        scan.to_str().unwrap(),
    ]);
    run(&[
        "-q",
        "split",
        "--scan",
        scan.to_str().unwrap(),
        "--out",
        split.to_str().unwrap(),
    ]);
    let samples = gestadapt_testkit::shared("fuzz", "samples");

    let mut bvh: Vec<Vec<u8>> = files(&corpora, "bvh")
        .iter()
        .filter_map(|p| head(p, 600))
        .collect();
    let mut pickles: Vec<Vec<u8>> = files(&corpora, "pkl")
        .iter()
        .filter_map(|p| std::fs::read(p).ok())
        .collect();
    let mut npz: Vec<Vec<u8>> = files(&corpora.join("beat2"), "npz")
        .iter()
        .chain(&files(&corpora.join("ted_expressive"), "npz"))
        .filter_map(|p| std::fs::read(p).ok())
        .collect();
    if let Some(samples) = &samples {
        bvh.extend(files(samples, "bvh").iter().filter_map(|p| head(p, 600)));
        pickles.extend(
            files(samples, "pkl")
                .iter()
                .filter_map(|p| std::fs::read(p).ok()),
        );
        npz.extend(
            files(samples, "npz")
                .iter()
                .filter_map(|p| std::fs::read(p).ok()),
        );
    }
    let npy: Vec<Vec<u8>> = npz
        .iter()
        .flat_map(|archive| npz_entries(archive).into_iter().map(|(_, bytes)| bytes))
        .collect();
    let wav = wav_seeds(scratch);
    let specs: Vec<Vec<u8>> = files(&gestadapt_testkit::root().join("loaders"), "toml")
        .iter()
        .filter_map(|p| std::fs::read(p).ok())
        .collect();
    let configs: Vec<Vec<u8>> = files(&gestadapt_testkit::root().join("configs"), "toml")
        .iter()
        .filter(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with("build"))
        })
        .filter_map(|p| std::fs::read(p).ok())
        .collect();
    let zeggs_spec = CorpusSpec::find("zeggs").expect("the built-in spec");

    vec![
        Target {
            name: "bvh reader",
            mutate: mutate_text,
            seeds: bvh.clone(),
            run: Box::new(|data, _| {
                let path = Path::new("case.bvh");
                let Ok(mut reader) = gestadapt_formats::bvh::BvhReader::new(data, path) else {
                    return true;
                };
                let mut values = vec![0.0; reader.header().channel_count];
                loop {
                    match reader.read_frame(&mut values) {
                        Ok(true) => {}
                        Ok(false) => return false,
                        Err(_) => return true,
                    }
                }
            }),
        },
        Target {
            name: "bvh -> unified skeleton",
            mutate: mutate_text,
            seeds: bvh,
            run: Box::new(move |data, scratch| {
                let path = scratch.with_extension("bvh");
                write(&path, data);
                refused(gestadapt_dataset::source::load_segments(
                    &path,
                    &zeggs_spec,
                    None,
                ))
            }),
        },
        Target {
            name: "pickle",
            mutate: mutate_binary,
            seeds: pickles,
            run: Box::new(|data, _| refused(gestadapt_formats::pickle::parse(data))),
        },
        Target {
            name: "npy",
            mutate: mutate_binary,
            seeds: npy,
            run: Box::new(|data, _| refused(gestadapt_formats::npz::read_npy(&mut &data[..]))),
        },
        Target {
            name: "npz",
            mutate: mutate_member,
            seeds: npz,
            run: Box::new(|data, scratch| {
                let path = scratch.with_extension("npz");
                write(&path, data);
                let Ok(mut reader) = gestadapt_formats::npz::NpzReader::open(&path) else {
                    return true;
                };
                // Every member is read, whether or not an earlier one failed.
                let mut any = false;
                for name in reader.names().to_vec() {
                    any |= refused(reader.read(&name));
                }
                any
            }),
        },
        Target {
            name: "wav",
            mutate: mutate_binary,
            seeds: wav,
            run: Box::new(|data, scratch| {
                let path = scratch.with_extension("wav");
                write(&path, data);
                let header = refused(gestadapt_formats::wav::wav_info(&path));
                refused(gestadapt_formats::wav::read_wav(&path)) || header
            }),
        },
        Target {
            name: "corpus spec (toml)",
            mutate: mutate_text,
            seeds: specs,
            run: Box::new(|data, scratch| {
                let path = scratch.with_extension("toml");
                write(&path, data);
                refused(CorpusSpec::from_file(&path))
            }),
        },
        Target {
            name: "build config (toml)",
            mutate: mutate_text,
            seeds: configs,
            run: Box::new(|data, scratch| {
                let path = scratch.with_extension("toml");
                write(&path, data);
                refused(gestadapt_dataset::shard::config::BuildConfig::from_file(
                    &path,
                ))
            }),
        },
        Target {
            name: "scan table (csv)",
            mutate: mutate_text,
            seeds: vec![std::fs::read(&scan).expect("the scan table")],
            run: Box::new(|data, scratch| {
                let path = scratch.with_extension("csv");
                write(&path, data);
                refused(gestadapt_dataset::table::read::<gestadapt_dataset::scan::Row>(&path))
            }),
        },
        Target {
            name: "split table (csv)",
            mutate: mutate_text,
            seeds: vec![std::fs::read(&split).expect("the split table")],
            run: Box::new(|data, scratch| {
                let path = scratch.with_extension("csv");
                write(&path, data);
                refused(gestadapt_dataset::table::read::<
                    gestadapt_dataset::split::SplitRow,
                >(&path))
            }),
        },
    ]
}

/// Each member of an npz archive: its name and its npy bytes.
fn npz_entries(archive: &[u8]) -> Vec<(String, Vec<u8>)> {
    let Ok(mut zip) = zip::ZipArchive::new(std::io::Cursor::new(archive)) else {
        return Vec::new();
    };
    (0..zip.len())
        .filter_map(|i| {
            let mut entry = zip.by_index(i).ok()?;
            let mut bytes = Vec::new();
            std::io::Read::read_to_end(&mut entry, &mut bytes).ok()?;
            Some((entry.name().to_string(), bytes))
        })
        .collect()
}

/// Short WAVs in each sample format, mono and stereo, one with a LIST chunk.
fn wav_seeds(scratch: &Path) -> Vec<Vec<u8>> {
    use gestadapt_formats::wav::{write_wav, SampleFormat};
    let path = scratch.join("seed.wav");
    let signal: Vec<f32> = (0..800).map(|i| (i as f32 * 0.05).sin() * 0.5).collect();
    let mut seeds = Vec::new();
    for format in [
        SampleFormat::Pcm16,
        SampleFormat::Pcm24,
        SampleFormat::Pcm32,
        SampleFormat::Float32,
    ] {
        for channels in [1u16, 2] {
            let list: &[(&str, &str)] = &[("ISFT", "fuzz")];
            let list = (channels == 2).then_some(list);
            write_wav(&path, 16_000, channels, format, &signal, list).expect("a seed WAV");
            seeds.push(std::fs::read(&path).expect("the seed WAV"));
        }
    }
    seeds
}
