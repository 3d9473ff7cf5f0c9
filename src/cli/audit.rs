//! `gestadapt audit --scan FILE.csv... --out DIR [--json]`: what the scans
//! decided about each recording's motion and audio (`audit.md`,
//! `audit.json`, two PNG figures), to read before spending a build.

use std::path::PathBuf;

use clap::Args;
use gestadapt_dataset::alignment::Action;
use gestadapt_stats::audit::{audit, write, Audit};

use super::print_json;

#[derive(Args, Debug)]
pub struct AuditArgs {
    /// Scan tables (`gestadapt scan --out`), one per corpus.
    #[arg(long = "scan", value_name = "FILE.csv", required = true, num_args = 1..)]
    scans: Vec<PathBuf>,
    /// Where to write audit.md, audit.json, audit-ratios.png and audit-actions.png.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Print audit.json on stdout instead of the summary.
    #[arg(long)]
    json: bool,
}

pub fn run(args: AuditArgs) -> anyhow::Result<()> {
    let found = audit(&args.scans)?;
    write(&found, &args.out)?;
    if args.json {
        return print_json(&found);
    }
    print_summary(&found, &args.out);
    Ok(())
}

fn print_summary(found: &Audit, out: &std::path::Path) {
    println!(
        "{:<16} {:>10} {:>6} {:>8} {:>9} {:>8}",
        "corpus", "recordings", "ok", "trimmed", "repaired", "skipped"
    );
    let rows = found
        .corpora
        .iter()
        .map(|(name, c)| (name.as_str(), c))
        .chain([("total", &found.total)]);
    for (name, c) in rows {
        let n = |a: Action| c.actions[&a];
        println!(
            "{name:<16} {:>10} {:>6} {:>8} {:>9} {:>8}",
            c.recordings,
            n(Action::Ok),
            n(Action::Trimmed),
            n(Action::Repaired),
            n(Action::Skipped)
        );
    }
    for e in &found.recordings {
        if matches!(e.action, Action::Repaired | Action::Skipped) {
            println!("  {:<8} {}: {}", e.action.name(), e.id, e.reason);
        }
    }
    println!("-> {}", out.join("audit.md").display());
}
