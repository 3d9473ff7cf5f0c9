//! `cargo bench --bench eval [-- DEMO_DIR [RUNS]]`: `eval` on the demo's test
//! windows with its tiny model and the fast sampler (DDIM 20, G = 96), as
//! wall time per 1,000 windows split into generation (the denoiser and the
//! guidance) and metrics (onsets, wrists, BC, Jerk, Violation, the FGD
//! extractor and the Fréchet distance). The demo is made first (release
//! build) when DEMO_DIR (default `target/bench-demo`) does not hold one.
//!
//! Side by side: the metrics as a Python evaluation computes them —
//! librosa's `onset_detect` on the same number of 2.27-s windows and
//! scipy's sqrtm Fréchet distance on as many 32-D features
//! (`scripts/bench_eval_peer.py`), when python3 imports librosa.
//! Threads: `RAYON_NUM_THREADS` (default: all cores).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use gestadapt_learning::eval::{evaluate, Audio, Boxes, EvalOptions, Model};
use gestadapt_learning::sample::sampler::{Method, Settings, DEFAULT_GUIDANCE};

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let demo = args
        .first()
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("target/bench-demo"));
    let runs: usize = args
        .get(1)
        .map_or(3, |r| r.parse().expect("RUNS is a number"));
    if !demo
        .join("fgd")
        .join(gestadapt_learning::fgd::train::FILE)
        .exists()
    {
        eprintln!("making the demo in {}", demo.display());
        let status = Command::new(env!("CARGO_BIN_EXE_gestadapt"))
            .args(["-q", "demo", "--out"])
            .arg(&demo)
            .status()
            .expect("running gestadapt demo");
        assert!(status.success(), "gestadapt demo failed");
    }
    let options = EvalOptions {
        models: vec![Model {
            checkpoint: demo.join("train"),
            label: None,
        }],
        fgd: demo.join("fgd"),
        shards: demo.join("build"),
        split: "test".into(),
        runs,
        guidance: vec![DEFAULT_GUIDANCE],
        settings: Settings {
            method: Method::Ddim { steps: 20 },
            ..Settings::paper(500)
        },
        boxes: Boxes::Reference,
        audio: Audio::Own,
        lookahead_s: None,
        limit: None,
        seed: 0,
        batch: 64,
    };
    let began = Instant::now();
    let report = evaluate(&options, &mut |_| {}).expect("eval");
    let wall = began.elapsed().as_secs_f64();
    let runs_done = &report.rows[0].runs;
    let windows = (report.windows * runs_done.len()) as f64;
    let generation: f64 = runs_done.iter().map(|r| r.generation_s).sum();
    let metrics: f64 = runs_done.iter().map(|r| r.metrics_s).sum();
    let per = 1000.0 / windows;
    println!(
        "eval, demo test split: {} windows × {} runs, tiny model, DDIM 20, G = 96, threads {}",
        report.windows,
        runs_done.len(),
        rayon::current_num_threads()
    );
    println!(
        "  per 1,000 windows: generation {:.2} s, metrics {:.2} s, the rest (loading, the real windows' onsets, scores and features, once per evaluation) {:.2} s, wall {:.2} s",
        generation * per,
        metrics * per,
        (wall - generation - metrics) * per,
        wall * per
    );
    side_by_side(&root, &demo.join("build"));
    rendering(&demo);
}

/// Rendering the demo's two sampled 8-s clips side by side with their
/// audio: drawing, and encoding the GIF.
fn rendering(demo: &Path) {
    use gestadapt_pictures::render::{render, write_gif, Clip, Layout};
    let clips: Vec<Clip> = ["guided", "unguided"]
        .iter()
        .filter_map(|name| {
            let motion = gestadapt_dataset::motion_file::MotionFile::read(
                &demo.join("sample").join(name).join("motion.parquet"),
            )
            .ok()?;
            let joints = motion
                .features
                .iter()
                .map(|f| {
                    let p = gestadapt_dataset::features::decode(&f.map(f64::from));
                    std::array::from_fn(|j| [p[j].x, p[j].y, p[j].z])
                })
                .collect();
            Some(Clip {
                label: name.to_string(),
                joints,
                workspace: motion.workspace.map(|b| b.map(f64::from)),
            })
        })
        .collect();
    if clips.len() < 2 {
        println!("  render skipped: the demo's sampled clips diverged");
        return;
    }
    let audio = vec![0.0f32; 8 * 16_000];
    let layout = Layout::default();
    let began = Instant::now();
    let frames = render(&clips, Some(&audio), 16_000, &layout).expect("render");
    let drawing = began.elapsed().as_secs_f64();
    let dir = tempfile::tempdir().expect("a temporary directory");
    let began = Instant::now();
    write_gif(&dir.path().join("clip.gif"), &frames, layout.fps).expect("GIF");
    let encoding = began.elapsed().as_secs_f64();
    println!(
        "  render, two 8-s clips side by side ({} frames of {} × {}): drawing {:.1} ms a frame, GIF {:.1} ms a frame",
        frames.len(),
        frames[0].width,
        frames[0].height,
        1e3 * drawing / frames.len() as f64,
        1e3 * encoding / frames.len() as f64
    );
}

/// Our onsets and Fréchet distance against librosa's and scipy's on the
/// same number of windows (the test split's audio; random 32-D features).
fn side_by_side(root: &Path, build: &Path) {
    let split = gestadapt_dataset::shard::reader::Split::open(build, "test").expect("test split");
    let ids: Vec<_> = split.entries.iter().map(|e| e.id).collect();
    let windows = split.read(&ids).expect("test windows");
    let audio: Vec<Vec<f32>> = windows
        .iter()
        .map(|w| w.audio.iter().map(|&v| v as f32 / 32768.0).collect())
        .collect();
    let began = Instant::now();
    let onsets: usize = audio
        .iter()
        .map(|y| gestadapt_learning::eval::onsets::onset_frames(y, 16_000).len())
        .sum();
    let ours_onsets = began.elapsed().as_secs_f64();
    let mut rng = gestadapt_dataset::rng::Rng::new(0);
    let mut set = |shift: f64| -> Vec<Vec<f64>> {
        (0..audio.len().max(64))
            .map(|_| rng.normals(32).iter().map(|&v| v as f64 + shift).collect())
            .collect()
    };
    let (a, b) = (set(0.0), set(0.2));
    let began = Instant::now();
    gestadapt_learning::fgd::frechet_distance(&a, &b).expect("FGD");
    let ours_fgd = began.elapsed().as_secs_f64();
    println!(
        "  ours on the {} test windows: onsets {:.3} s ({onsets} onsets), Fréchet distance of {} × 32 features {:.4} s",
        audio.len(),
        ours_onsets,
        a.len(),
        ours_fgd
    );
    peer(root, audio.len(), a.len(), ours_onsets, ours_fgd);
}

/// librosa's onsets on `windows` windows and scipy's distance on
/// `features` vectors, beside ours.
fn peer(root: &Path, windows: usize, features: usize, ours_onsets: f64, ours_fgd: f64) {
    let python = std::env::var("GESTADAPT_PYTHON").unwrap_or_else(|_| "python3".into());
    let out = Command::new(&python)
        .arg(root.join("scripts/bench_eval_peer.py"))
        .args([
            "--windows",
            &windows.to_string(),
            "--features",
            &features.to_string(),
        ])
        .output();
    match out {
        Ok(o) if o.status.success() => {
            let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("peer JSON");
            let (onsets, fgd) = (v["onsets_s"].as_f64().unwrap(), v["fgd_s"].as_f64().unwrap());
            println!(
                "  Python (librosa {} onset_detect, scipy {} sqrtm): onsets {onsets:.3} s ({:.1}× ours), Fréchet distance {fgd:.4} s ({:.1}× ours)",
                v["librosa"].as_str().unwrap_or("?"),
                v["scipy"].as_str().unwrap_or("?"),
                onsets / ours_onsets,
                fgd / ours_fgd
            );
        }
        _ => println!("  Python peer skipped: {python} cannot run scripts/bench_eval_peer.py (needs librosa, scipy)"),
    }
}
