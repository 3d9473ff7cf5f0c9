//! `gestadapt render MOTION ... --out clip.gif|clip.mp4|frames/`: front and
//! side views of one or more motions side by side, each with its wrist box,
//! over the speech's waveform — to look at, or as user-study stimuli with
//! anonymised labels.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;
use gestadapt_dataset::audio::DATASET_RATE_HZ;
use gestadapt_dataset::features::decode;
use gestadapt_dataset::motion_file::MotionFile;
use gestadapt_dataset::rng::Rng;
use gestadapt_dataset::skeleton::JOINT_COUNT;
use gestadapt_dataset::workspace::NormalisedBox;
use gestadapt_pictures::render::{self, Clip, Layout};
use serde::Serialize;

use super::{print_json, UsageError};

#[derive(Args, Debug)]
pub struct RenderArgs {
    /// Motion files (from `sample`, `convert`, …), drawn side by side.
    #[arg(required = true, value_name = "MOTION")]
    pub motions: Vec<PathBuf>,
    /// Speech to draw under the views (and to put into an MP4).
    #[arg(long, value_name = "FILE.wav")]
    pub audio: Option<PathBuf>,
    /// The box to draw for every motion (default: each motion file's own).
    #[arg(long, value_name = "B", allow_hyphen_values = true)]
    pub workspace: Option<String>,
    /// Labels instead of the file names, one per motion.
    #[arg(long, value_name = "NAME", num_args = 1..)]
    pub label: Vec<String>,
    /// Label the motions A, B, C… in a seeded random order (user-study
    /// stimuli), and write which is which to OUT.key.json.
    #[arg(long)]
    pub anonymise: bool,
    /// Seed of the anonymised order.
    #[arg(long, value_name = "S", default_value_t = 0)]
    pub seed: u64,
    /// Draw only the first SECONDS.
    #[arg(long, value_name = "SECONDS", value_parser = super::positive("duration"))]
    pub duration: Option<f64>,
    /// Side of one view in pixels, 32 to 4096.
    #[arg(long, value_name = "PX", default_value_t = Layout::default().panel_px,
          value_parser = clap::value_parser!(u32).range(32..=4096))]
    pub size: u32,
    /// Print a summary as JSON on stdout.
    #[arg(long)]
    pub json: bool,
    /// clip.gif (animated GIF), clip.mp4 (through ffmpeg) or a directory
    /// for one PNG per frame.
    #[arg(long, value_name = "OUT")]
    pub out: PathBuf,
}

#[derive(Debug, Serialize)]
pub struct Summary {
    out: String,
    frames: usize,
    seconds: f64,
    width: u32,
    height: u32,
    /// Label → motion file, in drawing order.
    clips: Vec<(String, String)>,
    key: Option<String>,
}

fn usage(message: String) -> anyhow::Error {
    UsageError(message).into()
}

/// The drawing order and labels: as given, or shuffled and lettered.
fn labelled(args: &RenderArgs) -> anyhow::Result<Vec<(String, PathBuf)>> {
    if !args.label.is_empty() && args.label.len() != args.motions.len() {
        return Err(usage(format!(
            "{} labels for {} motions: give one per motion or none",
            args.label.len(),
            args.motions.len()
        )));
    }
    if args.anonymise {
        if args.motions.len() > 26 {
            return Err(usage("--anonymise letters at most 26 motions".into()));
        }
        let order = Rng::new(args.seed).permutation(args.motions.len());
        return Ok(order
            .iter()
            .enumerate()
            .map(|(k, &i)| {
                (
                    ((b'A' + k as u8) as char).to_string(),
                    args.motions[i].clone(),
                )
            })
            .collect());
    }
    Ok(args
        .motions
        .iter()
        .enumerate()
        .map(|(i, path)| {
            let label = args.label.get(i).cloned().unwrap_or_else(|| {
                path.file_stem().map_or_else(
                    || path.display().to_string(),
                    |s| s.to_string_lossy().into(),
                )
            });
            (label, path.clone())
        })
        .collect())
}

fn clip(
    label: &str,
    path: &Path,
    workspace: Option<[f64; 6]>,
    frames: Option<usize>,
) -> anyhow::Result<Clip> {
    let motion = MotionFile::read(path).with_context(|| format!("reading {}", path.display()))?;
    let keep = frames
        .unwrap_or(motion.features.len())
        .min(motion.features.len());
    let joints = motion.features[..keep]
        .iter()
        .map(|f| {
            let positions = decode(&f.map(f64::from));
            std::array::from_fn::<[f64; 3], JOINT_COUNT, _>(|j| {
                [positions[j].x, positions[j].y, positions[j].z]
            })
        })
        .collect();
    Ok(Clip {
        label: label.to_string(),
        joints,
        workspace: workspace.or(motion.workspace.map(|b| b.map(f64::from))),
    })
}

pub fn run(args: RenderArgs) -> anyhow::Result<()> {
    let summary = render_motions(&args)?;
    if args.json {
        return print_json(&summary);
    }
    println!(
        "rendered {} ({} frames, {:.1} s, {} × {} px)",
        summary.out, summary.frames, summary.seconds, summary.width, summary.height
    );
    if let Some(key) = &summary.key {
        println!("key {key}");
    }
    Ok(())
}

/// Renders and writes; the summary says what was written.
pub fn render_motions(args: &RenderArgs) -> anyhow::Result<Summary> {
    let workspace = match &args.workspace {
        Some(text) => {
            let b = text
                .parse::<NormalisedBox>()
                .map_err(|e| usage(e.to_string()))?;
            Some(b.bounds())
        }
        None => None,
    };
    let layout = Layout {
        panel_px: args.size,
        ..Layout::default()
    };
    let frames = args.duration.map(|s| (s * layout.fps).round() as usize);
    let order = labelled(args)?;
    let clips = order
        .iter()
        .map(|(label, path)| clip(label, path, workspace, frames))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let mut audio = match &args.audio {
        Some(path) => Some(
            gestadapt_dataset::audio::load_16k(path)
                .with_context(|| format!("reading {}", path.display()))?
                .samples,
        ),
        None => None,
    };
    if let (Some(samples), Some(seconds)) = (audio.as_mut(), args.duration) {
        samples.truncate((seconds * f64::from(DATASET_RATE_HZ)).round() as usize);
    }
    let images = render::render(&clips, audio.as_deref(), DATASET_RATE_HZ, &layout)?;
    let out = &args.out;
    let extension = out.extension().map(|e| e.to_string_lossy().to_lowercase());
    match extension.as_deref() {
        Some("gif") => render::write_gif(out, &images, layout.fps)?,
        Some("mp4") => render::write_mp4(
            out,
            &images,
            layout.fps,
            audio.as_deref().map(|a| (a, DATASET_RATE_HZ)),
        )?,
        _ => render::write_frames(out, &images)?,
    }
    let key = if args.anonymise {
        let path = PathBuf::from(format!("{}.key.json", out.display()));
        let map: serde_json::Map<String, serde_json::Value> = order
            .iter()
            .map(|(label, file)| (label.clone(), file.display().to_string().into()))
            .collect();
        let text = serde_json::to_string_pretty(&map)? + "\n";
        gestadapt_formats::atomic::write(&path, text.as_bytes())
            .with_context(|| format!("writing {}", path.display()))?;
        Some(path.display().to_string())
    } else {
        None
    };
    let (width, height) = images.first().map_or((0, 0), |i| (i.width, i.height));
    Ok(Summary {
        out: out.display().to_string(),
        frames: images.len(),
        seconds: images.len() as f64 / layout.fps,
        width,
        height,
        clips: order
            .iter()
            .map(|(l, p)| (l.clone(), p.display().to_string()))
            .collect(),
        key,
    })
}
