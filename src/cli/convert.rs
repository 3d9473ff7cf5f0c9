//! `gestadapt convert FILE --corpus NAME [--fps F] [--audio WAV] --out OUT.parquet`.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;
use gestadapt_dataset::alignment::{Action, Alignment};
use gestadapt_dataset::inspect::inspect;
use gestadapt_dataset::motion_file::MotionFile;
use gestadapt_dataset::resample::TARGET_FPS;
use gestadapt_dataset::source::load_segments;

use super::{audio_seconds, print_json, spec_json, AlignmentArgs, SourceArgs};

#[derive(Args, Debug)]
pub struct ConvertArgs {
    #[command(flatten)]
    source: SourceArgs,
    /// Corpus spec: a built-in name (beat, beat2, show, streamer,
    /// ted_expressive, trinity, zeggs) or a .toml path.
    #[arg(long, value_name = "NAME")]
    corpus: String,
    /// The motion file to write (Parquet). A recording that missing frames
    /// split is written as OUT.seg0.parquet, OUT.seg1.parquet, ….
    #[arg(
        long,
        value_name = "OUT.parquet",
        required_unless_present = "print_config"
    )]
    out: Option<PathBuf>,
    /// The recording's audio (a WAV): check first that motion and audio
    /// last as long as each other, as `scan` does. A recording a scan would
    /// skip is refused (exit 1); one whose frame rate it would repair is
    /// converted at the repaired rate (never when --fps is given).
    #[arg(long, value_name = "WAV")]
    audio: Option<PathBuf>,
    #[command(flatten)]
    alignment: AlignmentArgs,
    /// Print a summary as JSON on stdout.
    #[arg(long)]
    json: bool,
    /// Print the resolved configuration and exit.
    #[arg(long)]
    print_config: bool,
}

/// `OUT.parquet` → `OUT.segN.parquet` for segment N of a split recording.
fn segment_path(out: &Path, segment: usize) -> PathBuf {
    let stem = out
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let name = match out.extension() {
        Some(ext) => format!("{stem}.seg{segment}.{}", ext.to_string_lossy()),
        None => format!("{stem}.seg{segment}"),
    };
    out.with_file_name(name)
}

pub fn run(args: ConvertArgs) -> anyhow::Result<()> {
    let spec = args.source.spec(&args.corpus)?;
    if args.print_config {
        return print_json(&spec_json(&spec, args.source.fps));
    }
    let out = args
        .out
        .expect("clap requires --out without --print-config");
    let file = &args.source.file;
    let mut fps = args.source.fps()?;
    let mut alignment: Option<Alignment> = None;
    if let Some(audio) = &args.audio {
        let mut config = args.alignment.config();
        // A rate given by hand is the user's to choose: checked, not repaired.
        config.strict_fps |= fps.is_some();
        let checked = inspect(file, Some(&spec), fps)?.align(audio_seconds(audio)?, &config);
        match checked.action {
            Action::Skipped => {
                anyhow::bail!("{}: not converted: {}", file.display(), checked.reason)
            }
            Action::Repaired => {
                log::warn!("{}: {}", file.display(), checked.reason);
                fps = Some(checked.fps);
            }
            Action::Trimmed => log::info!("{}: {}", file.display(), checked.reason),
            Action::Ok => {}
        }
        alignment = Some(checked);
    }
    let takes = load_segments(file, &spec, fps)?;
    let file_name = args
        .source
        .file
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut written = Vec::new();
    // Segments of one recording share its warnings: log them once.
    for warning in &takes[0].warnings {
        log::warn!("{}: {warning}", takes[0].path.display());
    }
    for take in &takes {
        let features = take.features()?;
        let path = match take.segment {
            None => out.clone(),
            Some(n) => segment_path(&out, n),
        };
        let motion = MotionFile {
            fps: TARGET_FPS,
            corpus: spec.name.clone(),
            source_file: file_name.clone(),
            segment: take.segment.map(|n| (n, take.first_frame)),
            workspace: None,
            window_workspaces: None,
            features: features.iter().map(|f| f.map(|v| v as f32)).collect(),
        };
        motion
            .write(&path)
            .with_context(|| format!("writing {}", path.display()))?;
        log::info!(
            "{}: {} frames at 15 Hz → {}",
            take.path.display(),
            motion.features.len(),
            path.display()
        );
        written.push(serde_json::json!({
            "out": path,
            "segment": take.segment,
            "first_frame": take.first_frame,
            "frames": motion.features.len(),
        }));
    }
    if args.json {
        let first = &takes[0];
        print_json(&serde_json::json!({
            "file": first.path,
            "out": out,
            "corpus": spec.name,
            "fps": first.frame_rate,
            "source_frames": first.source_frames,
            "frames": takes.iter().map(|t| t.frames.len()).sum::<usize>(),
            "files": written,
            "alignment": alignment,
        }))?;
    }
    Ok(())
}
