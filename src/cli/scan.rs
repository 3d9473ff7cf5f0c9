//! `gestadapt scan --corpus NAME --root DIR --out FILE.csv`: lists a native
//! release tree, one row per recording and per file that is not part of one
//! (`schemas/scan-csv.json`), and prints a summary.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use gestadapt_dataset::alignment::Action;
use gestadapt_dataset::scan::{scan, Scan, ScanConfig, Status};

use super::{find_spec, print_json, AlignmentArgs};

#[derive(Args, Debug)]
pub struct ScanArgs {
    /// The corpus spec: a built-in name (beat, beat2, show, streamer,
    /// ted_expressive, trinity, zeggs) or a spec file.
    #[arg(long, value_name = "NAME")]
    corpus: String,
    /// The corpus's release tree, as unpacked.
    #[arg(long, value_name = "DIR")]
    root: PathBuf,
    /// The scan table to write.
    #[arg(long, value_name = "FILE.csv")]
    out: PathBuf,
    #[command(flatten)]
    alignment: AlignmentArgs,
    /// Print the summary as JSON on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(args: ScanArgs) -> anyhow::Result<()> {
    let spec = find_spec(&args.corpus)?;
    let config = ScanConfig {
        alignment: args.alignment.config(),
    };
    let found = run_scan(&spec, &args.root, &config)?;
    gestadapt_dataset::table::write(&found.rows, &args.out)?;
    for warning in &found.warnings {
        log::warn!("{warning}");
    }
    let summary = summary(&spec.name, &found);
    if args.json {
        return print_json(&summary);
    }
    print_summary(&found, &args.out);
    Ok(())
}

/// Scans with a progress bar on stderr (hidden when it is not a terminal).
pub fn run_scan(
    spec: &gestadapt_dataset::spec::CorpusSpec,
    root: &std::path::Path,
    config: &ScanConfig,
) -> anyhow::Result<Scan> {
    let bar = indicatif::ProgressBar::new_spinner().with_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} {prefix}: {pos} recordings read, {elapsed}",
        )
        .expect("a valid template"),
    );
    bar.set_prefix(spec.name.clone());
    let found = scan(spec, root, config, &|| bar.inc(1))
        .with_context(|| format!("scanning {} under {}", spec.name, root.display()))?;
    bar.finish_and_clear();
    Ok(found)
}

/// Hours of motion of the usable recordings.
fn ok_hours(found: &Scan) -> f64 {
    let seconds: f64 = found
        .rows
        .iter()
        .filter(|r| r.status == Status::Ok)
        .filter_map(|r| r.duration_s)
        .fold(0.0, |sum, s| sum + s);
    seconds / 3600.0
}

/// Counts, hours and the reasons for everything not ok, for `--json`.
pub fn summary(corpus: &str, found: &Scan) -> serde_json::Value {
    let hours = ok_hours(found);
    let listed: Vec<_> = found
        .rows
        .iter()
        .filter(|r| r.status != Status::Ok)
        .map(|r| serde_json::json!({"id": r.id, "status": r.status, "reason": r.reason}))
        .collect();
    let actions: serde_json::Map<String, serde_json::Value> = Action::ALL
        .iter()
        .map(|a| (a.name().to_string(), actions(found, *a).into()))
        .collect();
    let repaired: Vec<_> = found
        .rows
        .iter()
        .filter(|r| r.action == Some(Action::Repaired))
        .map(|r| serde_json::json!({"id": r.id, "fps": r.fps, "declared_fps": r.declared_fps, "reason": r.reason}))
        .collect();
    serde_json::json!({
        "corpus": corpus,
        "ok": found.count(Status::Ok),
        "actions": actions,
        "repaired": repaired,
        "skipped": found.count(Status::Skipped),
        "stray": found.count(Status::Stray),
        "hours": hours,
        "not_ok": listed,
        "warnings": found.warnings,
    })
}

/// Recordings the alignment check gave `action`.
fn actions(found: &Scan, action: Action) -> usize {
    found
        .rows
        .iter()
        .filter(|r| r.action == Some(action))
        .count()
}

pub fn print_summary(found: &Scan, out: &std::path::Path) {
    let hours = ok_hours(found);
    println!(
        "{} recordings ok ({hours:.2} h; {} trimmed to their audio, {} repaired), {} skipped, {} stray files -> {}",
        found.count(Status::Ok),
        actions(found, Action::Trimmed),
        actions(found, Action::Repaired),
        found.count(Status::Skipped),
        found.count(Status::Stray),
        out.display()
    );
    for row in found
        .rows
        .iter()
        .filter(|r| r.action == Some(Action::Repaired))
    {
        println!("  repaired {}: {}", row.id, row.reason);
    }
    for row in found.rows.iter().filter(|r| r.status != Status::Ok) {
        let status = if row.status == Status::Skipped {
            "skipped"
        } else {
            "stray"
        };
        println!("  {status:<7} {}: {}", row.id, row.reason);
    }
}
