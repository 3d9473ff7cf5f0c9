//! `gestadapt check-representation FILE --corpus NAME [--fps F] [--json]`.

use clap::Args;
use gestadapt_dataset::check::check_representation;
use gestadapt_dataset::source::{load_segments, LoadError};

use super::{print_json, SourceArgs};

#[derive(Args, Debug)]
pub struct CheckArgs {
    #[command(flatten)]
    source: SourceArgs,
    /// Corpus spec: a built-in name (beat, beat2, show, streamer,
    /// ted_expressive, trinity, zeggs) or a .toml path.
    #[arg(long, value_name = "NAME")]
    corpus: String,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(args: CheckArgs) -> anyhow::Result<()> {
    let spec = args.source.spec(&args.corpus)?;
    let takes = load_segments(&args.source.file, &spec, args.source.fps()?)?;
    let take = &takes[0];
    for warning in &take.warnings {
        log::warn!("{}: {warning}", take.path.display());
    }
    // Each segment is in its own recording frame; the errors are per frame,
    // so the segments are measured together.
    let frames: Vec<_> = takes.iter().flat_map(|t| t.recording_frames()).collect();
    let report = check_representation(&frames).map_err(|(frame, source)| LoadError::Encode {
        path: take.path.clone(),
        frame,
        source,
    })?;
    if args.json {
        let row = |name: &str, s: gestadapt_dataset::check::Summary| {
            [
                (format!("{name}_mean"), s.mean),
                (format!("{name}_max"), s.max),
            ]
        };
        let mut map = serde_json::Map::new();
        map.insert("file".into(), take.path.display().to_string().into());
        map.insert("corpus".into(), spec.name.clone().into());
        map.insert("fps".into(), take.frame_rate.effective.into());
        map.insert("frames".into(), report.frames.into());
        for (key, value) in [
            row(
                "palm_orientation_error_deg",
                report.palm_orientation_error_deg,
            ),
            row(
                "wrist_error_source_lengths_cm",
                report.wrist_error_source_lengths_cm,
            ),
            row("arm_direction_error_deg", report.arm_direction_error_deg),
            row(
                "finger_direction_error_deg",
                report.finger_direction_error_deg,
            ),
        ]
        .into_iter()
        .flatten()
        {
            map.insert(key, value.into());
        }
        return print_json(&map);
    }
    println!("file                         {}", take.path.display());
    println!("frames (15 Hz)               {}", report.frames);
    println!("                             mean          max");
    for (name, s) in [
        (
            "palm orientation error (deg)",
            report.palm_orientation_error_deg,
        ),
        (
            "wrist error, source lengths (cm)",
            report.wrist_error_source_lengths_cm,
        ),
        ("arm direction error (deg)", report.arm_direction_error_deg),
        (
            "finger direction error (deg)",
            report.finger_direction_error_deg,
        ),
    ] {
        println!("{name:<29}{:<14.6}{:.6}", s.mean, s.max);
    }
    Ok(())
}
