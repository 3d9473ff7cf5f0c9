//! `gestadapt audit --scan FILE.csv... --out DIR`: what the scans decided
//! about each recording's motion and audio before a build is spent on them
//! — one entry per recording with both durations, the declared and used
//! frame rates, the action (`ok`, `trimmed`, `repaired`, `skipped`) and its
//! reason; per corpus, the totals of each action and the distribution of
//! audio/motion duration ratios. Written as `audit.md`, `audit.json`,
//! `audit-ratios.png` (the ratio histogram) and `audit-actions.png`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::error::StatsError;
use crate::report::q;
use crate::tables::Quantiles;
use gestadapt_dataset::alignment::Action;
use gestadapt_dataset::scan::{Row, Status};
use gestadapt_pictures::plot::{self, Bars};

/// The version of `audit.json`.
pub const AUDIT_SCHEMA: &str = "gestadapt.audit/1";

/// The histogram's range of log2(audio / motion): 1/16 to 16 times.
const LOG2_RANGE: f64 = 4.0;

/// One recording, as its scan row gives it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Entry {
    pub id: String,
    pub corpus: String,
    /// Motion at the rate used, and audio, in seconds (`None` when the scan
    /// could not read them).
    pub motion_s: Option<f64>,
    pub audio_s: Option<f64>,
    /// audio / motion at the file's own rate (its header's, else the rate
    /// used): the figure that decided the action.
    pub ratio: Option<f64>,
    /// audio / motion at the rate used: 1 within the tolerance for what is kept.
    pub ratio_used: Option<f64>,
    pub declared_fps: Option<f64>,
    pub fps: Option<f64>,
    pub frames: Option<u64>,
    pub declared_frames: Option<f64>,
    pub declared_s: Option<f64>,
    pub action: Action,
    pub reason: String,
}

impl Entry {
    fn of(row: &Row) -> Entry {
        let action = row.action.unwrap_or(match row.status {
            Status::Skipped => Action::Skipped,
            _ => Action::Ok,
        });
        let positive = |v: Option<f64>| v.filter(|v| *v > 0.0 && v.is_finite());
        let motion_at = |fps: Option<f64>| {
            positive(fps)
                .zip(row.frames)
                .map(|(fps, frames)| frames as f64 / fps)
        };
        let ratio = |motion: Option<f64>| {
            positive(row.audio_s)
                .zip(positive(motion))
                .map(|(a, m)| a / m)
        };
        Entry {
            id: row.id.clone(),
            corpus: row.corpus.clone(),
            motion_s: row.duration_s,
            audio_s: row.audio_s,
            ratio: ratio(motion_at(row.declared_fps.or(row.fps))),
            ratio_used: ratio(row.duration_s),
            declared_fps: row.declared_fps,
            fps: row.fps,
            frames: row.frames,
            declared_frames: row.declared_frames,
            declared_s: row.declared_s,
            action,
            reason: row.reason.clone(),
        }
    }
}

/// A corpus's totals.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct CorpusAudit {
    pub recordings: usize,
    /// Recordings by action, every action listed.
    pub actions: BTreeMap<Action, usize>,
    /// Files that are not part of any recording.
    pub stray: usize,
    /// Hours of motion the build will use (ok, trimmed and repaired, at the
    /// rate used) and of their audio.
    pub motion_h: f64,
    pub audio_h: f64,
    /// The distribution of `ratio` over the recordings that have one.
    pub ratio: Quantiles,
    pub ratio_min: Option<f64>,
    pub ratio_max: Option<f64>,
}

/// The audit of one or more scans.
#[derive(Clone, Debug, Serialize)]
pub struct Audit {
    pub schema: String,
    pub scans: Vec<PathBuf>,
    pub corpora: BTreeMap<String, CorpusAudit>,
    pub total: CorpusAudit,
    /// Every recording, by id.
    pub recordings: Vec<Entry>,
}

/// Reads the scan tables and audits their rows.
pub fn audit(scans: &[PathBuf]) -> Result<Audit, StatsError> {
    let mut recordings = Vec::new();
    let mut stray: BTreeMap<String, usize> = BTreeMap::new();
    for path in scans {
        let rows: Vec<Row> = gestadapt_dataset::table::read(path)?;
        for row in rows {
            match row.status {
                Status::Stray => *stray.entry(row.corpus.clone()).or_default() += 1,
                _ => recordings.push(Entry::of(&row)),
            }
        }
    }
    recordings.sort_by(|a, b| a.id.cmp(&b.id));
    if let Some(twice) = recordings.windows(2).find(|w| w[0].id == w[1].id) {
        return Err(StatsError::Shape(format!(
            "recording `{}` is in two scan tables",
            twice[0].id
        )));
    }
    let mut corpora: BTreeMap<String, CorpusAudit> = BTreeMap::new();
    for corpus in recordings.iter().map(|e| &e.corpus).chain(stray.keys()) {
        corpora.entry(corpus.clone()).or_default();
    }
    for (corpus, totals) in corpora.iter_mut() {
        *totals = totals_of(recordings.iter().filter(|e| &e.corpus == corpus));
        totals.stray = stray.get(corpus).copied().unwrap_or(0);
    }
    let mut total = totals_of(recordings.iter());
    total.stray = stray.values().sum();
    Ok(Audit {
        schema: AUDIT_SCHEMA.into(),
        scans: scans.to_vec(),
        corpora,
        total,
        recordings,
    })
}

fn totals_of<'a>(entries: impl Iterator<Item = &'a Entry> + Clone) -> CorpusAudit {
    let mut actions: BTreeMap<Action, usize> = Action::ALL.iter().map(|a| (*a, 0)).collect();
    let (mut motion_s, mut audio_s) = (0.0, 0.0);
    for e in entries.clone() {
        *actions.entry(e.action).or_default() += 1;
        if e.action != Action::Skipped {
            motion_s += e.motion_s.unwrap_or(0.0);
            audio_s += e.audio_s.unwrap_or(0.0);
        }
    }
    let ratios = entries.clone().filter_map(|e| e.ratio);
    CorpusAudit {
        recordings: entries.clone().count(),
        actions,
        stray: 0,
        motion_h: motion_s / 3600.0,
        audio_h: audio_s / 3600.0,
        ratio: Quantiles::of(ratios.clone().map(Some)),
        ratio_min: ratios.clone().reduce(f64::min),
        ratio_max: ratios.reduce(f64::max),
    }
}

/// Writes `audit.json`, `audit.md` and the two figures into `out`.
pub fn write(audit: &Audit, out: &Path) -> Result<(), StatsError> {
    std::fs::create_dir_all(out).map_err(|source| StatsError::Io {
        path: out.to_path_buf(),
        source,
    })?;
    let write_text = |name: &str, text: String| {
        let path = out.join(name);
        gestadapt_formats::atomic::write(&path, text.as_bytes())
            .map_err(|source| StatsError::Io { path, source })
    };
    let json = serde_json::to_string_pretty(audit).map_err(|e| StatsError::Shape(e.to_string()))?;
    write_text("audit.json", json + "\n")?;
    write_text("audit.md", markdown(audit))?;

    let samples: Vec<(String, Vec<f64>)> = audit
        .corpora
        .keys()
        .map(|corpus| {
            let values = audit
                .recordings
                .iter()
                .filter(|e| &e.corpus == corpus)
                .filter_map(|e| e.ratio)
                .map(clamped_log2)
                .collect();
            (corpus.clone(), values)
        })
        .collect();
    plot::histograms(
        &out.join("audit-ratios.png"),
        "Audio / motion duration per recording, at the file's own frame rate",
        "log2(audio / motion); 0 is a match, 3 is audio 8x longer (clamped to +-4)",
        &samples,
        (-LOG2_RANGE, LOG2_RANGE),
        80,
    )?;
    let bars = Bars {
        categories: audit.corpora.keys().cloned().collect(),
        segments: Action::ALL.iter().map(|a| a.name().to_string()).collect(),
        values: audit
            .corpora
            .values()
            .map(|c| Action::ALL.iter().map(|a| c.actions[a] as f64).collect())
            .collect(),
    };
    plot::stacked_bars(
        &out.join("audit-actions.png"),
        "Recordings per corpus by what the alignment check decided",
        "recordings",
        &bars,
    )?;
    Ok(())
}

/// log2 of a ratio, held inside the histogram's range so no recording
/// falls off it.
fn clamped_log2(ratio: f64) -> f64 {
    ratio.log2().clamp(-LOG2_RANGE, LOG2_RANGE)
}

/// `audit.md`: the totals, then every recording not plainly ok.
pub fn markdown(audit: &Audit) -> String {
    let mut md = String::from("# Corpus audit\n\n");
    md.push_str(&format!(
        "From {} scan table(s): {}.\n\n",
        audit.scans.len(),
        audit
            .scans
            .iter()
            .map(|p| format!("`{}`", p.display()))
            .collect::<Vec<_>>()
            .join(", ")
    ));
    md.push_str("| corpus | recordings | ok | trimmed | repaired | skipped | stray files | motion h kept | audio/motion p5 | p50 | p95 | min | max |\n");
    md.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    let line = |name: &str, c: &CorpusAudit| {
        let n = |a: Action| c.actions[&a];
        format!(
            "| {name} | {} | {} | {} | {} | {} | {} | {:.3} | {} | {} | {} | {} | {} |\n",
            c.recordings,
            n(Action::Ok),
            n(Action::Trimmed),
            n(Action::Repaired),
            n(Action::Skipped),
            c.stray,
            c.motion_h,
            q(c.ratio.p5, 3),
            q(c.ratio.p50, 3),
            q(c.ratio.p95, 3),
            q(c.ratio_min, 3),
            q(c.ratio_max, 3),
        )
    };
    for (name, c) in &audit.corpora {
        md.push_str(&line(name, c));
    }
    md.push_str(&line("**total**", &audit.total));
    md.push_str(
        "\nThe ratio is audio / motion at the file's own frame rate (its header's, else the \
         rate used). `audit-ratios.png` shows its distribution per corpus, `audit-actions.png` \
         the actions.\n",
    );
    for action in [Action::Repaired, Action::Skipped, Action::Trimmed] {
        let entries: Vec<&Entry> = audit
            .recordings
            .iter()
            .filter(|e| e.action == action)
            .collect();
        if entries.is_empty() {
            continue;
        }
        md.push_str(&format!("\n## {} ({})\n\n", action.name(), entries.len()));
        md.push_str("| id | motion s | audio s | ratio | declared fps | fps used | reason |\n");
        md.push_str("|---|---|---|---|---|---|---|\n");
        for e in entries {
            md.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} | {} |\n",
                e.id,
                q(e.motion_s, 2),
                q(e.audio_s, 2),
                q(e.ratio, 3),
                q(e.declared_fps, 3),
                q(e.fps, 3),
                e.reason.replace('|', "\\|")
            ));
        }
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(
        id: &str,
        frames: u64,
        declared_fps: f64,
        fps: f64,
        audio_s: f64,
        action: Action,
    ) -> Row {
        Row {
            action: Some(action),
            fps: Some(fps),
            declared_fps: Some(declared_fps),
            frames: Some(frames),
            duration_s: Some(frames as f64 / fps),
            audio_s: Some(audio_s),
            status: if action == Action::Skipped {
                Status::Skipped
            } else {
                Status::Ok
            },
            ..Row::new(id.into(), "beat", Status::Ok, "m.bvh".into())
        }
    }

    #[test]
    fn entries_and_totals_follow_the_rows() {
        let dir = tempfile::tempdir().unwrap();
        let scan = dir.path().join("beat.csv");
        let rows = vec![
            row("beat/a", 957, 120.0, 15.0, 64.1, Action::Repaired),
            row("beat/b", 7200, 120.0, 120.0, 58.2, Action::Trimmed),
            row("beat/c", 7200, 120.0, 120.0, 60.0, Action::Ok),
            row("beat/d", 7200, 120.0, 120.0, 30.0, Action::Skipped),
            Row::new("beat/x.txt".into(), "beat", Status::Stray, "x.txt".into()),
        ];
        gestadapt_dataset::table::write(&rows, &scan).unwrap();
        let audit = audit(&[scan]).unwrap();
        assert_eq!(audit.recordings.len(), 4);
        let a = &audit.recordings[0];
        assert_eq!(a.ratio, Some(64.1 / (957.0 / 120.0)));
        assert_eq!(a.ratio_used, Some(64.1 / (957.0 / 15.0)));
        let beat = &audit.corpora["beat"];
        assert_eq!((beat.recordings, beat.stray), (4, 1));
        let counts: Vec<usize> = Action::ALL.iter().map(|a| beat.actions[a]).collect();
        assert_eq!(counts, [1, 1, 1, 1]);
        // Hours kept: the skipped one is left out.
        let kept_s = 957.0 / 15.0 + 60.0 + 60.0;
        assert!((beat.motion_h - kept_s / 3600.0).abs() < 1e-12);
        assert_eq!(beat.ratio_min, Some(0.5));
        assert_eq!(beat.ratio_max, a.ratio);
        // The figures and the tables land.
        let out = dir.path().join("audit");
        write(&audit, &out).unwrap();
        let md = std::fs::read_to_string(out.join("audit.md")).unwrap();
        assert!(md.contains("| beat | 4 | 1 | 1 | 1 | 1 | 1 |"), "{md}");
        assert!(
            md.contains("## repaired (1)") && md.contains("## skipped (1)"),
            "{md}"
        );
        for png in ["audit-ratios.png", "audit-actions.png"] {
            assert!(
                std::fs::metadata(out.join(png)).unwrap().len() > 1000,
                "{png}"
            );
        }
        let json: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("audit.json")).unwrap()).unwrap();
        assert_eq!(json["total"]["actions"]["repaired"], 1);
        assert_eq!(json["recordings"][0]["action"], "repaired");
    }

    #[test]
    fn ratios_past_the_range_stay_on_the_histogram() {
        assert_eq!(clamped_log2(8.0), 3.0);
        assert_eq!(clamped_log2(100.0), LOG2_RANGE);
        assert_eq!(clamped_log2(1e-3), -LOG2_RANGE);
    }
}
