//! `cargo bench --bench sample [-- REPEATS] [PRESET ...]`: the time to
//! sample one 30-frame window (2 s of motion) at batch 1, for the `paper`
//! and `tiny` presets (untrained weights: the time does not depend on
//! them), with the paper's guidance (G = 96): the 500-step DDPM and the
//! DDIM sampler at 10, 20 and 50 steps, each with its real-time factor
//! (sampling time / 2 s). Median of REPEATS after one warm-up window.
//!
//! Side by side in the same run: the same architecture in PyTorch
//! (`scripts/bench_train_peer.py --inference`), seconds per denoiser call at
//! batch 1, as a PyTorch sampler makes them; the peer runs when python3 (or
//! `$GESTADAPT_TORCH_PYTHON`) imports torch. Threads: `RAYON_NUM_THREADS`
//! (default: all cores) on both sides.

use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

use candle_core::Device;
use gestadapt_dataset::rng::Rng;
use gestadapt_dataset::shard::{AUDIO_SAMPLES, HISTORY};
use gestadapt_learning::model::config::Config;
use gestadapt_learning::sample::sampler::{Method, Request, Sampler, Settings};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn sampler(config: &Config) -> Sampler {
    Sampler::untrained(config, 0, &Device::Cpu).unwrap()
}

/// Median seconds to sample one window with `settings`, and the denoiser
/// calls it made.
fn window(sampler: &Sampler, settings: &Settings, repeats: usize) -> (f64, usize) {
    let dim = sampler.dim();
    let mut rng = Rng::new(1);
    let mut times = Vec::new();
    let mut calls = 0;
    for repeat in 0..=repeats {
        let history: Vec<f32> = rng.normals(HISTORY * dim).iter().map(|v| 0.5 * v).collect();
        let audio: Vec<i16> = rng
            .normals(AUDIO_SAMPLES)
            .iter()
            .map(|v| (3000.0 * v) as i16)
            .collect();
        let request = Request {
            history,
            audio,
            // A box the untrained model's wrists leave: the guidance runs.
            workspace: [-0.1, 0.1, -0.3, -0.1, 0.2, 0.4],
            rng: rng.fork(repeat as u64),
        };
        calls = 0;
        let t0 = Instant::now();
        let out = sampler
            .sample(vec![request], settings, || calls += 1)
            .unwrap();
        let seconds = t0.elapsed().as_secs_f64();
        assert_eq!(out.len(), 1);
        if repeat > 0 {
            times.push(seconds);
        }
    }
    (median(times), calls)
}

/// The PyTorch peer's seconds per call, or why it did not run.
fn peer(preset: &str, repeats: usize, threads: usize) -> Result<f64, String> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let python = std::env::var("GESTADAPT_TORCH_PYTHON").unwrap_or_else(|_| "python3".into());
    let out = Command::new(&python)
        .arg(root.join("scripts/bench_train_peer.py"))
        .arg("--config")
        .arg(root.join(format!("configs/{preset}.toml")))
        .args([
            "--inference",
            "20",
            "--repeats",
            &repeats.max(1).to_string(),
        ])
        .args(["--threads", &threads.to_string()])
        .output()
        .map_err(|e| format!("{python}: {e}"))?;
    if !out.status.success() {
        let stderr = String::from_utf8_lossy(&out.stderr);
        return Err(stderr.lines().last().unwrap_or("failed").to_string());
    }
    let value: serde_json::Value =
        serde_json::from_slice(&out.stdout).map_err(|e| e.to_string())?;
    value["seconds_per_call"]
        .as_f64()
        .ok_or_else(|| "no seconds_per_call".into())
}

fn main() {
    // One pool for the products and the kernels, as the CLI runs them.
    gestadapt_learning::threads::configure(None).expect("threads");
    let mut args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    let repeats = match args.first().and_then(|a| a.parse().ok()) {
        Some(n) => {
            args.remove(0);
            n
        }
        None => 3,
    };
    let presets = if args.is_empty() {
        vec!["tiny".to_string(), "paper".to_string()]
    } else {
        args
    };
    let threads = rayon::current_num_threads();
    println!("sampling one 30-frame window (2 s of motion), batch 1, G = 96, {threads} threads, median of {repeats}");
    for preset in &presets {
        let config = Config::preset(preset).unwrap();
        let sampler = sampler(&config);
        let steps = config.diffusion.steps;
        println!("\n{preset}:");
        let mut per_call = None;
        for method in [
            Method::Ddim { steps: 10 },
            Method::Ddim { steps: 20 },
            Method::Ddim { steps: 50 },
            Method::Ddpm,
        ] {
            let settings = Settings {
                method,
                ..Settings::paper(steps)
            };
            // The 500-step DDPM of `paper` takes half a minute a window.
            let repeats = if method == Method::Ddpm && preset == "paper" {
                1
            } else {
                repeats
            };
            let (seconds, calls) = window(&sampler, &settings, repeats);
            per_call.get_or_insert(seconds / calls as f64);
            let name = match method {
                Method::Ddpm => format!("DDPM {calls}"),
                Method::Ddim { steps } => format!("DDIM {steps}"),
            };
            println!(
                "  {name:>9}: {seconds:8.3} s per window ({:.1} ms per step), real-time factor {:.3}",
                1e3 * seconds / calls as f64,
                seconds / 2.0
            );
        }
        match peer(preset, repeats, threads) {
            Ok(theirs) => {
                let ours = per_call.unwrap();
                println!(
                    "  PyTorch {:.1} ms per denoiser call (whole network each step); ours {:.1} ms per DDIM-10 step: {:.2}×",
                    1e3 * theirs,
                    1e3 * ours,
                    ours / theirs
                );
            }
            Err(why) => println!("  PyTorch peer did not run: {why}"),
        }
    }
}
