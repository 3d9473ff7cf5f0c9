//! `gestadapt split --scan FILE.csv ... --out FILE.csv`: the recording-level
//! train/test split of the scanned recordings (`schemas/split-csv.json`),
//! per corpus and by group, seeded or the corpora's own.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::bail;
use clap::Args;
use gestadapt_dataset::scan::{Row, Status};
use gestadapt_dataset::spec::CorpusSpec;
use gestadapt_dataset::split::{assign, Member, Side, SplitConfig, SplitRow};

use super::print_json;

#[derive(Args, Debug)]
pub struct SplitArgs {
    /// Scan tables from `gestadapt scan`, one or more (any corpora).
    #[arg(long, value_name = "FILE.csv", num_args = 1.., required = true)]
    scan: Vec<PathBuf>,
    /// The split table to write.
    #[arg(long, value_name = "FILE.csv")]
    out: PathBuf,
    /// Target share of each corpus's recordings on the test side.
    #[arg(long, value_name = "F", default_value_t = SplitConfig::default().test_fraction, value_parser = fraction)]
    test_fraction: f64,
    /// Seed of the split; the same seed and recordings give the same split.
    #[arg(long, value_name = "S", default_value_t = SplitConfig::default().seed)]
    seed: u64,
    /// Keep each corpus's own split where the scan found one (`val` counts
    /// as train); corpora without one are split by seed.
    #[arg(long)]
    official: bool,
    /// Print the summary as JSON on stdout.
    #[arg(long)]
    json: bool,
}

fn fraction(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(v) if (0.0..1.0).contains(&v) => Ok(v),
        _ => Err(format!("`{text}` is not a fraction in [0, 1)")),
    }
}

/// Recordings, hours and the test side of one corpus.
#[derive(Debug, Default, serde::Serialize)]
pub struct CorpusSplit {
    pub recordings: usize,
    pub test_recordings: usize,
    pub hours: f64,
    pub test_hours: f64,
}

pub fn run(args: SplitArgs) -> anyhow::Result<()> {
    let config = SplitConfig {
        test_fraction: args.test_fraction,
        seed: args.seed,
        official: args.official,
    };
    let split = split(&args.scan, &config)?;
    gestadapt_dataset::table::write(&split.rows, &args.out)?;
    for warning in &split.warnings {
        log::warn!("{warning}");
    }
    if args.json {
        return print_json(&serde_json::json!({
            "out": args.out,
            "corpora": split.corpora,
            "warnings": split.warnings,
        }));
    }
    print_summary(&split.corpora, &args.out);
    Ok(())
}

/// A split of scanned recordings.
pub struct Split {
    /// Sorted by id.
    pub rows: Vec<SplitRow>,
    pub corpora: BTreeMap<String, CorpusSplit>,
    pub warnings: Vec<String>,
}

/// Reads the scan tables and splits their usable recordings.
pub fn split(scans: &[PathBuf], config: &SplitConfig) -> anyhow::Result<Split> {
    let mut recordings: BTreeMap<String, (Row, &Path)> = BTreeMap::new();
    for path in scans {
        for row in gestadapt_dataset::table::read::<Row>(path)? {
            if row.status != Status::Ok {
                continue;
            }
            if let Some((_, first)) = recordings.get(&row.id) {
                bail!(
                    "recording `{}` is in two scan tables, {} and {}",
                    row.id,
                    first.display(),
                    path.display()
                );
            }
            recordings.insert(row.id.clone(), (row, path));
        }
    }
    let rows: Vec<&Row> = recordings.values().map(|(row, _)| row).collect();
    let members: Vec<Member> = rows
        .iter()
        .map(|r| Member {
            corpus: r.corpus.clone(),
            id: r.id.clone(),
            group: r.group.clone(),
            official: r.official_split.map(Side::from),
        })
        .collect();
    let assignment = assign(&members, config);
    let mut warnings = Vec::new();
    let mut summary: BTreeMap<String, CorpusSplit> = BTreeMap::new();
    for (row, side) in rows.iter().zip(&assignment.sides) {
        let corpus = summary.entry(row.corpus.clone()).or_default();
        let hours = row.duration_s.unwrap_or(0.0) / 3600.0;
        corpus.recordings += 1;
        corpus.hours += hours;
        if *side == Side::Test {
            corpus.test_recordings += 1;
            corpus.test_hours += hours;
        }
    }
    if config.official {
        for corpus in summary.keys() {
            let has_official = rows
                .iter()
                .any(|r| &r.corpus == corpus && r.official_split.is_some());
            if !has_official {
                warnings.push(format!(
                    "{corpus}: the scan found no official split, so it is split by seed"
                ));
            } else if let Some(warning) = CorpusSpec::find(corpus)
                .ok()
                .and_then(|spec| spec.layout)
                .and_then(|layout| layout.official_warning)
            {
                warnings.push(format!("{corpus}: {warning}"));
            }
        }
    }
    warnings.extend(assignment.warnings);
    let out = rows
        .iter()
        .zip(&assignment.sides)
        .map(|(r, side)| SplitRow {
            id: r.id.clone(),
            corpus: r.corpus.clone(),
            group: r.group.clone(),
            speaker: r.speaker.clone(),
            split: *side,
            official_split: r.official_split,
        })
        .collect();
    Ok(Split {
        rows: out,
        corpora: summary,
        warnings,
    })
}

pub fn print_summary(summary: &BTreeMap<String, CorpusSplit>, out: &Path) {
    println!(
        "{:<15} {:>10} {:>6} {:>8} {:>8}",
        "corpus", "recordings", "test", "hours", "test h"
    );
    for (corpus, s) in summary {
        println!(
            "{corpus:<15} {:>10} {:>6} {:>8.2} {:>8.2}",
            s.recordings, s.test_recordings, s.hours, s.test_hours
        );
    }
    println!("-> {}", out.display());
}
