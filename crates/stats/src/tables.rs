//! The report's per-corpus tables over per-window columns: quantiles of
//! each statistic per corpus and pooled, windows and recordings per split,
//! and the recordings found on both sides.

use std::collections::{BTreeMap, BTreeSet};

use serde::{Deserialize, Serialize};

/// The quantiles the tables give, and their names in `report.json`.
pub const QUANTILES: [(f64, &str); 5] = [
    (0.05, "p5"),
    (0.25, "p25"),
    (0.5, "p50"),
    (0.75, "p75"),
    (0.95, "p95"),
];

/// Linear-interpolation quantiles (numpy's default), `None` over no values.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Quantiles {
    pub p5: Option<f64>,
    pub p25: Option<f64>,
    pub p50: Option<f64>,
    pub p75: Option<f64>,
    pub p95: Option<f64>,
}

impl Quantiles {
    /// The [`QUANTILES`] of `values` (the `None`s left out; sorted in the
    /// total order, so a NaN sorts last), a non-finite result given as
    /// `None`.
    pub fn of(values: impl Iterator<Item = Option<f64>>) -> Quantiles {
        let mut sorted: Vec<f64> = values.flatten().collect();
        sorted.sort_unstable_by(f64::total_cmp);
        let [p5, p25, p50, p75, p95] =
            QUANTILES.map(|(q, _)| quantile(&sorted, q).filter(|v| v.is_finite()));
        Quantiles {
            p5,
            p25,
            p50,
            p75,
            p95,
        }
    }
}

/// Quantile `q` of sorted `values` by linear interpolation between the
/// ranks around h = (n − 1)·q, as numpy's default (and polars' `Linear`)
/// compute it: v[⌊h⌋] + (h − ⌊h⌋)·(v[⌊h⌋+1] − v[⌊h⌋]).
fn quantile(sorted: &[f64], q: f64) -> Option<f64> {
    let n = sorted.len();
    if n < 2 {
        return sorted.first().copied();
    }
    let h = (n - 1) as f64 * q;
    let (low, high) = ((h as usize).min(n - 1), h.ceil() as usize);
    let lower = sorted[low];
    if low == high {
        return Some(lower);
    }
    let upper = sorted[low + 1];
    if lower == upper {
        return Some(lower);
    }
    Some((h - low as f64) * (upper - lower) + lower)
}

/// Named per-window f64 columns (`None` where a value does not exist, e.g.
/// a window with no other recording to compare).
pub type Values = [(&'static str, Vec<Option<f64>>)];

/// Quantiles of every column, per corpus (sorted) and pooled (key `None`).
pub type QuantileTable = BTreeMap<Option<String>, BTreeMap<String, Quantiles>>;

/// [`QUANTILES`] of each of `values` per corpus (`corpus[i]` indexes
/// `corpora`, one row per window) and pooled.
pub fn quantiles(corpora: &[String], corpus: &[u16], values: &Values) -> QuantileTable {
    let mut table = QuantileTable::new();
    for (c, name) in corpora.iter().enumerate() {
        let rows = || {
            corpus
                .iter()
                .enumerate()
                .filter(move |(_, &k)| k as usize == c)
        };
        if rows().next().is_none() {
            continue;
        }
        let columns = values
            .iter()
            .map(|(column, v)| {
                let q = Quantiles::of(rows().map(|(i, _)| v[i]));
                (column.to_string(), q)
            })
            .collect();
        table.insert(Some(name.clone()), columns);
    }
    let pooled = values
        .iter()
        .map(|(column, v)| (column.to_string(), Quantiles::of(v.iter().copied())))
        .collect();
    table.insert(None, pooled);
    table
}

/// Windows and recordings of one split of one corpus.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SplitCount {
    pub windows: u64,
    pub recordings: u64,
}

/// A recording with windows on both sides (by the rows' `split` column or
/// the folder of the shard holding them).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Leak {
    pub recording: String,
    pub corpus: String,
    pub sides: Vec<String>,
}

/// Per (corpus, side) counts from the rows, the recordings on two sides,
/// and the rows whose `split` column disagrees with their shard's folder.
pub struct Sides {
    pub counts: BTreeMap<(String, String), SplitCount>,
    pub leaks: Vec<Leak>,
    pub misfiled: u64,
}

/// Counts windows and recordings by corpus and split side (the folder),
/// and finds leaks, over each row's labels: corpus, recording, split (the
/// row's column) and folder ([`super::read::Windows::labels`]).
pub fn sides<'a>(rows: impl Iterator<Item = [&'a str; 4]>) -> Sides {
    let mut counted: BTreeMap<(&str, &str), (u64, BTreeSet<&str>)> = BTreeMap::new();
    // A side is a split value or a folder: both count, per recording.
    let mut sides_of: BTreeMap<(&str, &str), BTreeSet<&str>> = BTreeMap::new();
    let mut misfiled = 0;
    for [corpus, recording, split, folder] in rows {
        let (windows, recordings) = counted.entry((corpus, folder)).or_default();
        *windows += 1;
        recordings.insert(recording);
        let sides = sides_of.entry((recording, corpus)).or_default();
        sides.insert(split);
        sides.insert(folder);
        misfiled += u64::from(split != folder);
    }
    let counts = counted
        .into_iter()
        .map(|((corpus, folder), (windows, recordings))| {
            let count = SplitCount {
                windows,
                recordings: recordings.len() as u64,
            };
            ((corpus.to_string(), folder.to_string()), count)
        })
        .collect();
    let leaks = sides_of
        .into_iter()
        .filter(|(_, sides)| sides.len() > 1)
        .map(|((recording, corpus), sides)| Leak {
            recording: recording.to_string(),
            corpus: corpus.to_string(),
            sides: [sides.first(), sides.last()]
                .into_iter()
                .flatten()
                .map(|s| s.to_string())
                .collect(),
        })
        .collect();
    Sides {
        counts,
        leaks,
        misfiled,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_interpolate_linearly_like_numpy() {
        // numpy.quantile([1, 2, 3, 4, 5, 10], q) for q = .05 .25 .5 .75 .95
        // is 1.25, 2.25, 3.5, 4.75, 8.75 (linear, h = (n-1)q).
        let corpora = ["a".to_string(), "b".to_string()];
        let corpus = [0, 0, 0, 0, 0, 0, 1];
        let values = [(
            "x",
            [1.0, 2.0, 3.0, 4.0, 5.0, 10.0, 7.0]
                .into_iter()
                .map(Some)
                .collect(),
        )];
        let table = quantiles(&corpora, &corpus, &values);
        let a = table[&Some("a".to_string())]["x"];
        let expected = [1.25, 2.25, 3.5, 4.75, 8.75];
        let found = [a.p5, a.p25, a.p50, a.p75, a.p95].map(|v| v.unwrap());
        for (f, e) in found.iter().zip(expected) {
            assert!((f - e).abs() < 1e-12, "{found:?}");
        }
        assert_eq!(table[&Some("b".to_string())]["x"].p50, Some(7.0));
        // Pooled: [1 2 3 4 5 7 10], median 4.
        assert_eq!(table[&None]["x"].p50, Some(4.0));
    }

    #[test]
    fn a_recording_on_both_sides_is_a_leak() {
        let labels = [
            ["a", "a/1", "train", "train"],
            ["a", "a/1", "test", "test"],
            ["a", "a/2", "train", "train"],
            ["b", "b/1", "test", "train"],
        ];
        let sides = sides(labels.into_iter());
        assert_eq!(sides.misfiled, 1);
        let leaks: Vec<&str> = sides.leaks.iter().map(|l| l.recording.as_str()).collect();
        assert_eq!(leaks, ["a/1", "b/1"]);
        assert_eq!(sides.leaks[0].sides, ["test", "train"]);
        let a_train = sides.counts[&("a".to_string(), "train".to_string())];
        assert_eq!((a_train.windows, a_train.recordings), (2, 2));
    }

    #[test]
    fn quantiles_leave_out_missing_values_and_keep_polars_order_for_nan() {
        // No values, one value, and missing ones left out.
        assert_eq!(Quantiles::of(std::iter::empty()), Quantiles::default());
        assert_eq!(Quantiles::of([None, Some(2.5)].into_iter()).p5, Some(2.5));
        let q = Quantiles::of([Some(1.0), None, Some(3.0)].into_iter());
        assert_eq!((q.p25, q.p50), (Some(1.5), Some(2.0)));
        // A NaN sorts last (total order, as polars sorts): the low quantiles
        // stay finite, the top one touches it and is reported as missing.
        let q = Quantiles::of([Some(f64::NAN), Some(0.0), Some(1.0)].into_iter());
        assert_eq!((q.p5, q.p50, q.p95), (Some(0.1), Some(1.0), None));
    }
}
