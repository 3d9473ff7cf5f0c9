//! An evaluation as the paper's tables: mean ± standard deviation over
//! runs (the sample standard deviation, n − 1; 0 for one run) of FGD, BC,
//! Jerk and Violation, one row per model and guidance strength, with the
//! real motion as a reference row. A row with any diverged window reads
//! "Diverged", as the paper's G = 128 does; its numbers stay in the JSON.

use super::{Report, Row, RunMetrics};

/// Mean and spread of one metric over the runs that have it.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Spread {
    pub mean: f64,
    pub std: f64,
    /// Runs that had a value.
    pub runs: usize,
}

/// Mean ± std of `values`, skipping runs without one.
pub fn spread(values: impl Iterator<Item = Option<f64>>) -> Option<Spread> {
    let values: Vec<f64> = values.flatten().collect();
    let n = values.len();
    if n == 0 {
        return None;
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    let std = if n > 1 {
        (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
    } else {
        0.0
    };
    Some(Spread { mean, std, runs: n })
}

/// A row's metrics over its runs.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Summary {
    pub fgd: Option<Spread>,
    pub bc: Option<Spread>,
    pub jerk_cm_s3: Option<Spread>,
    pub violation_cm: Option<Spread>,
    /// Runs in which at least one window diverged.
    pub diverged_runs: usize,
}

pub fn summarise(runs: &[RunMetrics]) -> Summary {
    Summary {
        fgd: spread(runs.iter().map(|r| r.fgd)),
        bc: spread(runs.iter().map(|r| r.bc)),
        jerk_cm_s3: spread(runs.iter().map(|r| r.jerk_cm_s3)),
        violation_cm: spread(runs.iter().map(|r| r.violation_cm)),
        diverged_runs: runs.iter().filter(|r| r.diverged_windows > 0).count(),
    }
}

fn cell(value: Option<Spread>, decimals: usize) -> String {
    match value {
        Some(s) => format!("{:.*} ± {:.*}", decimals, s.mean, decimals, s.std),
        None => "—".to_string(),
    }
}

fn single(value: Option<f64>, decimals: usize) -> String {
    value.map_or("—".to_string(), |v| format!("{v:.decimals$}"))
}

/// The cells of one row: FGD (3 decimals, as the paper), BC (4), Jerk
/// (cm/s³, whole numbers) and Violation (cm, 3).
fn cells(row: &Row) -> [String; 4] {
    let s = summarise(&row.runs);
    if s.diverged_runs > 0 {
        return std::array::from_fn(|_| "Diverged".to_string());
    }
    [
        cell(s.fgd, 3),
        cell(s.bc, 4),
        cell(s.jerk_cm_s3, 0),
        cell(s.violation_cm, 3),
    ]
}

/// The report as Markdown: a line saying what was evaluated, then the
/// table; rows of several models at several guidance strengths are
/// grouped under each model.
pub fn markdown(report: &Report) -> String {
    let runs = report.rows.first().map_or(0, |r| r.runs.len());
    let mut out = format!(
        "Evaluation over {runs} run{} of {} {} windows ({} boxes, {} audio{}), sampler {}; BC over the {} windows with speech onsets; FGD extractor sha256 {}.\n\n",
        if runs == 1 { "" } else { "s" },
        report.windows,
        report.split,
        match report.boxes {
            super::Boxes::Reference => "their own",
            super::Boxes::Swap => "swapped",
        },
        match report.audio {
            super::Audio::Own => "their own",
            super::Audio::Swap => "swapped",
        },
        match report.lookahead_s {
            Some(s) => format!(", heard up to {s} s into each window"),
            None => String::new(),
        },
        report.sampler,
        report.windows_with_onsets,
        &report.fgd_extractor_sha256[..12.min(report.fgd_extractor_sha256.len())],
    );
    out.push_str("| Method | FGD ↓ | BC ↑ | Jerk ↓ (cm/s³) | Violation ↓ (cm) |\n");
    out.push_str("|---|---|---|---|---|\n");
    let r = &report.reference;
    out.push_str(&format!(
        "| Reference motion | — | {} | {} | {} |\n",
        single(r.bc, 4),
        single(r.jerk_cm_s3, 0),
        single(r.violation_cm, 3)
    ));
    let mut checkpoints: Vec<&str> = report.rows.iter().map(|r| r.checkpoint.as_str()).collect();
    checkpoints.dedup();
    let grouped = checkpoints.len() > 1 && report.rows.len() > checkpoints.len();
    let mut last = None;
    for row in &report.rows {
        let label = if grouped {
            if last != Some(row.checkpoint.as_str()) {
                let title = row.label.split(", G = ").next().unwrap_or(&row.label);
                out.push_str(&format!("| *{title}* | | | | |\n"));
                last = Some(row.checkpoint.as_str());
            }
            format!("G = {}", row.guidance)
        } else {
            row.label.clone()
        };
        let [fgd, bc, jerk, violation] = cells(row);
        out.push_str(&format!(
            "| {label} | {fgd} | {bc} | {jerk} | {violation} |\n"
        ));
    }
    let diverged: Vec<String> = report
        .rows
        .iter()
        .filter(|r| summarise(&r.runs).diverged_runs > 0)
        .map(|r| {
            let windows: usize = r.runs.iter().map(|m| m.diverged_windows).sum();
            let of: usize = r.runs.iter().map(|m| m.windows).sum();
            let s = summarise(&r.runs);
            format!(
                "{} ({windows} of {of} windows over its runs; the others: FGD {}, BC {}, Jerk {}, Violation {})",
                r.label,
                cell(s.fgd, 3),
                cell(s.bc, 4),
                cell(s.jerk_cm_s3, 0),
                cell(s.violation_cm, 3)
            )
        })
        .collect();
    if !diverged.is_empty() {
        out.push_str(&format!("\nDiverged: {}.\n", diverged.join("; ")));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spread_is_the_mean_and_sample_standard_deviation() {
        let s = spread([Some(1.0), Some(2.0), None, Some(4.0)].into_iter()).unwrap();
        assert_eq!(s.runs, 3);
        assert!((s.mean - 7.0 / 3.0).abs() < 1e-12);
        // Σ(v − m)² = 16/9 + 1/9 + 25/9 = 42/9, over n − 1 = 2.
        assert!((s.std - (21.0f64 / 9.0).sqrt()).abs() < 1e-12);
        assert_eq!(spread([Some(5.0)].into_iter()).unwrap().std, 0.0);
        assert!(spread([None, None].into_iter()).is_none());
    }
}
