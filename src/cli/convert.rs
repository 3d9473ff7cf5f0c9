//! `gestadapt convert FILE --corpus NAME [--fps F] --out OUT.parquet`.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use gestadapt::load::load;
use gestadapt::motion_file::MotionFile;
use gestadapt::resample::TARGET_FPS;

use super::{find_spec, print_json, spec_json, SourceArgs};

#[derive(Args, Debug)]
pub struct ConvertArgs {
    #[command(flatten)]
    source: SourceArgs,
    /// Corpus spec: a built-in name (beat, trinity, zeggs) or a .toml path.
    #[arg(long, value_name = "NAME")]
    corpus: String,
    /// The motion file to write (Parquet).
    #[arg(
        long,
        value_name = "OUT.parquet",
        required_unless_present = "print_config"
    )]
    out: Option<PathBuf>,
    /// Print a summary as JSON on stdout.
    #[arg(long)]
    json: bool,
    /// Print the resolved configuration and exit.
    #[arg(long)]
    print_config: bool,
}

pub fn run(args: ConvertArgs) -> anyhow::Result<()> {
    let spec = find_spec(&args.corpus)?;
    if args.print_config {
        return print_json(&spec_json(&spec, args.source.fps));
    }
    let out = args
        .out
        .expect("clap requires --out without --print-config");
    let take = load(&args.source.file, &spec, args.source.fps)?;
    for warning in &take.warnings {
        log::warn!("{}: {warning}", take.path.display());
    }
    let features = take.features()?;
    let file_name = args
        .source
        .file
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let motion = MotionFile {
        fps: TARGET_FPS,
        corpus: spec.name.clone(),
        source_file: file_name,
        workspace: None,
        features: features.iter().map(|f| f.map(|v| v as f32)).collect(),
    };
    motion
        .write(&out)
        .with_context(|| format!("writing {}", out.display()))?;
    log::info!(
        "{}: {} frames at 15 Hz → {}",
        take.path.display(),
        motion.features.len(),
        out.display()
    );
    if args.json {
        print_json(&serde_json::json!({
            "file": take.path,
            "out": out,
            "corpus": spec.name,
            "fps": take.frame_rate,
            "source_frames": take.source_frames,
            "frames": motion.features.len(),
        }))?;
    }
    Ok(())
}
