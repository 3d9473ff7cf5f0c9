//! `gestadapt stats --shards DIR --out REPORT_DIR`: the statistics report of
//! a build, and `gestadapt compare BUILD_A BUILD_B`: what differs between
//! two builds.

use std::path::{Path, PathBuf};

use clap::Args;
use gestadapt_stats::compare::{compare, describe};
use gestadapt_stats::{analyse, report, Report, StatsConfig, Step};

use super::print_json;

#[derive(Args, Debug)]
pub struct StatsArgs {
    /// The build directory (`build.json` and its `train/`, `test/` shards).
    #[arg(long, value_name = "DIR")]
    shards: PathBuf,
    /// Where to write report.md, report.json and the PNG figures.
    #[arg(long, value_name = "REPORT_DIR")]
    out: PathBuf,
    /// Worker threads (default: one per core).
    #[arg(long, value_name = "N")]
    jobs: Option<std::num::NonZeroUsize>,
    /// Print report.json on stdout instead of the summary.
    #[arg(long)]
    json: bool,
}

#[derive(Args, Debug)]
pub struct CompareArgs {
    /// The first build directory.
    a: PathBuf,
    /// The second build directory.
    b: PathBuf,
    /// Print the differences as JSON on stdout.
    #[arg(long)]
    json: bool,
}

/// The report was written but the shards failed integrity checks (exit 1).
#[derive(Debug, thiserror::Error)]
#[error("{0} integrity problems in the shards (see the report's first section)")]
pub struct IntegrityFailure(pub u64);

pub fn run(args: StatsArgs) -> anyhow::Result<()> {
    let report = write_report(&args.shards, &args.out, args.jobs.map(usize::from))?;
    if args.json {
        print_json(&report)?;
    } else {
        print_summary(&report, &args.out);
    }
    let problems = report.integrity.problems();
    if problems > 0 {
        return Err(IntegrityFailure(problems).into());
    }
    Ok(())
}

/// Analyses the build in `shards` with progress on stderr and writes the
/// report into `out`.
pub fn write_report(shards: &Path, out: &Path, jobs: Option<usize>) -> anyhow::Result<Report> {
    let bar = indicatif::ProgressBar::new(0).with_style(
        indicatif::ProgressStyle::with_template("{msg:30} {bar:30} {pos}/{len} {elapsed}")
            .expect("a valid template"),
    );
    let progress = |step: Step| match step {
        Step::Stage(name, steps) => {
            bar.set_message(name.to_string());
            bar.set_length(steps);
            bar.set_position(0);
        }
        Step::Tick => bar.inc(1),
    };
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(jobs) = jobs {
        pool = pool.num_threads(jobs);
    }
    let (mut report, views) = pool
        .build()?
        .install(|| analyse(shards, &StatsConfig::default(), &progress))?;
    report::write(out, &mut report, &views)?;
    bar.finish_and_clear();
    let problems = report.integrity.problems();
    if problems > 0 {
        log::error!("{problems} INTEGRITY PROBLEMS in {}:", shards.display());
        for line in report.integrity.lines() {
            log::error!("  {line}");
        }
    }
    Ok(report)
}

fn print_summary(report: &Report, out: &Path) {
    let t = &report.funnel_total;
    println!(
        "{} windows in {} shards: {} candidates -> {} kept; train {} windows ({} recordings), test {} ({})",
        report.windows,
        report.shards,
        t.funnel.candidates,
        t.funnel.kept,
        t.train.windows,
        t.train.recordings,
        t.test.windows,
        t.test.recordings
    );
    let cm = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.2} cm"));
    println!(
        "nearest envelope of another recording, median: wrist {}, whole upper body {}",
        cm(report.pooled.nearest_wrist_cm.p50),
        cm(report.pooled.nearest_body_cm.p50)
    );
    match report.integrity.problems() {
        0 => println!("integrity: ok"),
        n => println!("integrity: {n} PROBLEMS"),
    }
    println!("report -> {}", out.join("report.md").display());
}

pub fn run_compare(args: CompareArgs) -> anyhow::Result<()> {
    let comparison = compare(&args.a, &args.b)?;
    if args.json {
        print_json(&comparison)?;
    } else {
        print!("{}", describe(&comparison));
    }
    Ok(())
}
