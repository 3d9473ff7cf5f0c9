//! `gestadapt synth --out DIR`: the synthetic data the demo and tests stand
//! on. Today that is the synthetic SMPL-X model (the real one is licensed and
//! cannot ship); the synthetic corpora join it with the synthesiser issue.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use gestadapt::smplx::write_synthetic_model;

use super::print_json;

/// Where `synth` puts the synthetic SMPL-X model, under `--out`.
pub const SYNTHETIC_MODEL: &str = "models/smplx/SMPLX_SYNTHETIC.npz";

#[derive(Args, Debug)]
pub struct SynthArgs {
    /// The directory to write into (created if needed).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Print what was written as JSON on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(args: SynthArgs) -> anyhow::Result<()> {
    let model = args.out.join(SYNTHETIC_MODEL);
    let dir = model.parent().expect("the model path has a directory");
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    write_synthetic_model(&model).with_context(|| format!("writing {}", model.display()))?;
    log::info!("wrote the synthetic SMPL-X model to {}", model.display());
    if args.json {
        print_json(&serde_json::json!({ "smplx_model": model }))?;
    } else {
        println!("{}", model.display());
    }
    Ok(())
}
