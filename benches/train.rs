//! `cargo bench --bench train [-- REPEATS] [PRESET ...]`: one training update of the
//! denoiser at batch 16, timed as forward (to the loss), backward and the
//! optimiser (clipping + AdamW), median of REPEATS after one warm-up, for
//! the `paper` and `tiny` presets on random data of the real shapes; side
//! by side in the same run with the same architecture in PyTorch
//! (`scripts/bench_train_peer.py`, same parameter count) at the same thread
//! count. Threads: `RAYON_NUM_THREADS` (default: all cores) on both sides.
//! The peer runs when python3 (or `$GESTADAPT_TORCH_PYTHON`) imports torch.

use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

use candle_core::{DType, Device, Tensor};
use gestadapt_dataset::rng::Rng;
use gestadapt_dataset::shard::{AUDIO_SAMPLES, HISTORY, TARGET};
use gestadapt_learning::model::config::Config;
use gestadapt_learning::model::diffusion;
use gestadapt_learning::model::network::{Denoiser, Inputs};
use gestadapt_learning::model::params::Params;
use gestadapt_learning::optimizer::AdamW;

const BATCH: usize = 16;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn tensor(rng: &mut Rng, shape: &[usize], scale: f32) -> Tensor {
    let n = shape.iter().product();
    let v: Vec<f32> = rng.normals(n).into_iter().map(|x| x * scale).collect();
    Tensor::from_vec(v, shape, &Device::Cpu).unwrap()
}

/// Median seconds of (forward, backward, optimiser) and the parameter count.
fn ours(config: &Config, repeats: usize) -> ([f64; 3], usize) {
    let mut params = Params::fresh(Rng::new(0), DType::F32, &Device::Cpu);
    let model = Denoiser::new(&mut params, &config.model).unwrap();
    let mut adam = AdamW::new(params.vars(), &config.train);
    let f = config.model.representation.dim();
    let mut rng = Rng::new(1);
    let mut phases = [Vec::new(), Vec::new(), Vec::new()];
    for repeat in 0..=repeats {
        let noisy = tensor(&mut rng, &[BATCH, TARGET, f], 1.0);
        let history = tensor(&mut rng, &[BATCH, HISTORY, f], 1.0);
        let audio = tensor(&mut rng, &[BATCH, AUDIO_SAMPLES], 0.1);
        let workspace = tensor(&mut rng, &[BATCH, 6], 1.0);
        let noise = tensor(&mut rng, &[BATCH, TARGET, f], 1.0);
        let steps: Vec<usize> = (0..BATCH).map(|_| 1 + rng.below(500) as usize).collect();
        let t0 = Instant::now();
        let inputs = Inputs {
            noisy: &noisy,
            history: &history,
            audio: &audio,
            workspace: &workspace,
            steps: &steps,
        };
        let loss = diffusion::loss(&model.forward(&inputs).unwrap(), &noise).unwrap();
        let _ = loss.to_scalar::<f32>().unwrap();
        let t1 = Instant::now();
        let grads = loss.backward().unwrap();
        let t2 = Instant::now();
        adam.update(params.vars(), &grads, config.train.lr).unwrap();
        let t3 = Instant::now();
        if repeat > 0 {
            for (p, s) in phases.iter_mut().zip([t1 - t0, t2 - t1, t3 - t2]) {
                p.push(s.as_secs_f64());
            }
        }
    }
    (phases.map(median), params.count())
}

/// The PyTorch peer's JSON, or why it did not run.
fn peer(preset: &str, repeats: usize, threads: usize) -> Result<serde_json::Value, String> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let python = std::env::var("GESTADAPT_TORCH_PYTHON").unwrap_or_else(|_| "python3".into());
    let out = Command::new(&python)
        .arg(root.join("scripts/bench_train_peer.py"))
        .args([
            "--config",
            root.join(format!("configs/{preset}.toml"))
                .to_str()
                .unwrap(),
        ])
        .args([
            "--batch",
            &BATCH.to_string(),
            "--repeats",
            &repeats.to_string(),
            "--threads",
            &threads.to_string(),
        ])
        .output()
        .map_err(|e| format!("{python}: {e}"))?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        return Err(err.lines().last().unwrap_or("failed").to_string());
    }
    serde_json::from_slice(&out.stdout).map_err(|e| e.to_string())
}

fn main() {
    // One pool for the products and the kernels, as the CLI runs them.
    gestadapt_learning::threads::configure(None).expect("threads");
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    let repeats: usize = args.iter().find_map(|a| a.parse().ok()).unwrap_or(3);
    let mut presets: Vec<&str> = args
        .iter()
        .filter(|a| a.parse::<usize>().is_err())
        .map(|a| a.as_str())
        .collect();
    if presets.is_empty() {
        presets = vec!["tiny", "paper"];
    }
    // As `gestadapt train` does.
    gestadapt_learning::train::keep_freed_memory();
    let threads = candle_core::utils::get_num_threads();
    println!(
        "train bench: one update at batch {BATCH}, median of {repeats} after a warm-up, {threads} threads, gestadapt {}",
        env!("CARGO_PKG_VERSION")
    );
    println!(
        "{:<6} {:>10} | {:>8} {:>8} {:>8} {:>8} | {:>8} {:>8} {:>8} {:>8} | {:>6}",
        "preset",
        "params",
        "fwd s",
        "bwd s",
        "opt s",
        "step s",
        "torch f",
        "torch b",
        "torch o",
        "torch s",
        "ratio"
    );
    for preset in presets {
        let config = Config::preset(preset).unwrap();
        let ([f, b, o], count) = ours(&config, repeats);
        let step = f + b + o;
        let theirs = match peer(preset, repeats, threads) {
            Ok(v) => {
                assert_eq!(
                    v["parameters"].as_u64(),
                    Some(count as u64),
                    "the peer is not the same architecture"
                );
                let t: Vec<f64> = ["forward", "backward", "optimiser"]
                    .iter()
                    .map(|k| v[k].as_f64().unwrap())
                    .collect();
                let total: f64 = t.iter().sum();
                format!(
                    "{:>8.3} {:>8.3} {:>8.3} {:>8.3} | {:>5.2}×  (torch {})",
                    t[0],
                    t[1],
                    t[2],
                    total,
                    step / total,
                    v["torch"].as_str().unwrap_or("?")
                )
            }
            Err(why) => format!("peer did not run: {why}"),
        };
        println!("{preset:<6} {count:>10} | {f:>8.3} {b:>8.3} {o:>8.3} {step:>8.3} | {theirs}");
    }
    println!("ratio = our step time / PyTorch's (above 1: we are slower)");
}
