//! `gestadapt inspect FILE [--corpus NAME] [--fps F] [--audio WAV] [--json]`.

use clap::Args;
use gestadapt_dataset::inspect::inspect;

use super::{audio_seconds, print_json, AlignmentArgs, SourceArgs};

#[derive(Args, Debug)]
pub struct InspectArgs {
    #[command(flatten)]
    source: SourceArgs,
    /// Corpus spec: a built-in name (beat, beat2, show, streamer,
    /// ted_expressive, trinity, zeggs) or a .toml path. Guessed from the
    /// skeleton for BVH files when left out.
    #[arg(long, value_name = "NAME")]
    corpus: Option<String>,
    /// The recording's audio (a WAV): check that motion and audio last as
    /// long as each other, as `scan` does, and say what a scan would do.
    #[arg(long, value_name = "WAV")]
    audio: Option<std::path::PathBuf>,
    #[command(flatten)]
    alignment: AlignmentArgs,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(args: InspectArgs) -> anyhow::Result<()> {
    let spec = args
        .corpus
        .as_deref()
        .map(|c| args.source.spec(c))
        .transpose()?;
    let mut report = inspect(&args.source.file, spec.as_ref(), args.source.fps()?)?;
    if let Some(audio) = &args.audio {
        report.alignment = Some(report.align(audio_seconds(audio)?, &args.alignment.config()));
    }
    for warning in &report.warnings {
        log::warn!("{}: {warning}", report.file.display());
    }
    if args.json {
        return print_json(&report);
    }
    let fps = &report.fps;
    let header_fps = fps.header.map_or("none".to_string(), |h| format!("{h}"));
    println!("file        {}", report.file.display());
    println!(
        "corpus      {}{}",
        report.corpus,
        if report.corpus_guessed {
            " (guessed from the skeleton)"
        } else {
            ""
        }
    );
    println!(
        "format      {}",
        serde_json::to_value(report.format)?.as_str().unwrap_or("?")
    );
    println!(
        "fps         {} (from {:?}; header {header_fps}, corpus default {})",
        fps.effective, fps.source, fps.corpus_default
    );
    let declared = report
        .declared_frames
        .map_or(String::new(), |d| format!(" (header declares {d})"));
    println!(
        "frames      {}{declared}, {} at 15 Hz in {} segment(s)",
        report.frames, report.frames_15hz, report.segments
    );
    println!("duration    {:.2} s", report.duration_s);
    match (report.end_sites, report.channels) {
        (Some(end_sites), Some(channels)) => println!(
            "skeleton    {} joints, {end_sites} End Sites, {channels} channels, rotation order {}",
            report.source_joints,
            report.rotation_orders.join("/")
        ),
        _ => println!("skeleton    {} joints", report.source_joints),
    }
    println!(
        "unified     {} of 38 joints found",
        report.joints_found.len()
    );
    for missing in &report.joints_missing {
        println!(
            "  missing   {} (source joint `{}`)",
            missing.unified, missing.source
        );
    }
    println!("unmapped    {}", report.unmapped_source_joints.join(" "));
    if !report.text_members.is_empty() {
        let members: Vec<String> = report
            .text_members
            .iter()
            .map(|(name, value)| format!("{name}={value:?}"))
            .collect();
        println!("strings     {}", members.join(" "));
    }
    if let Some(a) = &report.alignment {
        println!(
            "audio       {:.2} s against {:.2} s of motion at {} fps: {}{}",
            a.audio_s,
            a.motion_s,
            a.fps,
            a.action.name(),
            if a.reason.is_empty() {
                String::new()
            } else {
                format!(" ({})", a.reason)
            }
        );
    }
    Ok(())
}
