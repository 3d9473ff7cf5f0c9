//! `gestadapt synth --out DIR [--seed S] [--minutes M]`: the synthetic data
//! the demo and tests stand on — the synthetic SMPL-X model (the real one is
//! licensed and cannot ship) and small BEAT, Trinity, ZEGGS, SHOW, Streamer,
//! BEAT2 and TED-Expressive corpora in their native release layouts, with
//! audio. The SMPL-X corpora load with `--smplx-model` set to the model.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use gestadapt_dataset::smplx::write_synthetic_model;
use gestadapt_synth::{synthesise_bvh_corpora, synthesise_smplx_corpora, SynthConfig};

use super::print_json;

/// Where `synth` puts the synthetic SMPL-X model, under `--out`.
pub const SYNTHETIC_MODEL: &str = "models/smplx/SMPLX_SYNTHETIC.npz";

#[derive(Args, Debug)]
pub struct SynthArgs {
    /// The directory to write into (created if needed).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Seed of every random choice: the same seed gives byte-identical files.
    #[arg(long, value_name = "S", default_value_t = SynthConfig::default().seed)]
    seed: u64,
    /// Minutes of motion for the BVH corpora, and as many again for the
    /// SMPL-X and TED corpora (mirrors and the corrupt file not counted).
    #[arg(long, value_name = "M", default_value_t = SynthConfig::default().minutes, value_parser = super::positive("number of minutes"))]
    minutes: f64,
    /// Print what was written as JSON on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(args: SynthArgs) -> anyhow::Result<()> {
    let model = args.out.join(SYNTHETIC_MODEL);
    let dir = model.parent().expect("the model path has a directory");
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    write_synthetic_model(&model).with_context(|| format!("writing {}", model.display()))?;
    let config = SynthConfig {
        seed: args.seed,
        minutes: args.minutes,
    };
    let mut report = synthesise_bvh_corpora(&args.out, &config)?;
    report
        .corpora
        .extend(synthesise_smplx_corpora(&args.out, &config)?);
    if args.json {
        return print_json(&serde_json::json!({
            "smplx_model": model,
            "corpora": report.corpora,
            "corrupt": report.corrupt,
        }));
    }
    println!("smplx model     {}", model.display());
    for corpus in &report.corpora {
        let seconds: f64 = corpus.takes.iter().map(|t| t.frames as f64 / t.fps).sum();
        println!(
            "{:<15} {} takes, {seconds:.0} s, under {}",
            corpus.corpus,
            corpus.takes.len(),
            corpus.root.display()
        );
    }
    for bad in &report.corrupt {
        println!("corrupt         {} ({})", bad.path.display(), bad.what);
    }
    Ok(())
}
