//! The report's per-corpus tables, as polars group-bys over per-window
//! columns: quantiles of each statistic per corpus and pooled, windows and
//! recordings per split, and the recordings found on both sides.

use std::collections::BTreeMap;

use polars::prelude::*;
use serde::{Deserialize, Serialize};

use super::StatsError;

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
    fn set(&mut self, name: &str, value: Option<f64>) {
        match name {
            "p5" => self.p5 = value,
            "p25" => self.p25 = value,
            "p50" => self.p50 = value,
            "p75" => self.p75 = value,
            _ => self.p95 = value,
        }
    }
}

fn polars_error(what: &'static str) -> impl FnOnce(PolarsError) -> StatsError {
    move |source| StatsError::Polars {
        what: what.to_string(),
        source,
    }
}

/// Named per-window f64 columns (`None` where a value does not exist, e.g.
/// a window with no other recording to compare).
pub type Values = [(&'static str, Vec<Option<f64>>)];

/// Quantiles of every column, per corpus (sorted) and pooled (key `None`).
pub type QuantileTable = BTreeMap<Option<String>, BTreeMap<String, Quantiles>>;

/// [`QUANTILES`] of each of `values` per corpus (`corpus`, the labels'
/// column, one row per window) and pooled.
pub fn quantiles(corpus: &Column, values: &Values) -> Result<QuantileTable, StatsError> {
    let mut series = vec![corpus.clone()];
    for (name, values) in values {
        series.push(Column::new((*name).into(), values));
    }
    let frame = DataFrame::new_infer_height(series).map_err(polars_error("per-window table"))?;
    let aggregates: Vec<Expr> = values
        .iter()
        .flat_map(|(name, _)| {
            QUANTILES.iter().map(move |(q, label)| {
                col(*name)
                    .quantile(lit(*q), QuantileMethod::Linear)
                    .cast(DataType::Float64)
                    .alias(format!("{name}.{label}"))
            })
        })
        .collect();
    let per_corpus = frame
        .clone()
        .lazy()
        .group_by([col("corpus")])
        .agg(aggregates.clone())
        .sort(["corpus"], Default::default())
        .collect()
        .map_err(polars_error("quantiles per corpus"))?;
    let pooled = frame
        .lazy()
        .select(aggregates)
        .collect()
        .map_err(polars_error("pooled quantiles"))?;
    let mut table = QuantileTable::new();
    let corpora = per_corpus
        .column("corpus")
        .and_then(|c| c.str().cloned())
        .map_err(polars_error("corpus"))?;
    for (row, corpus) in corpora.iter().enumerate() {
        let corpus = corpus.unwrap_or_default().to_string();
        table.insert(Some(corpus), read_row(&per_corpus, row, values)?);
    }
    table.insert(None, read_row(&pooled, 0, values)?);
    Ok(table)
}

fn read_row(
    frame: &DataFrame,
    row: usize,
    values: &Values,
) -> Result<BTreeMap<String, Quantiles>, StatsError> {
    let mut out = BTreeMap::new();
    for (name, _) in values {
        let mut q = Quantiles::default();
        for (_, label) in QUANTILES {
            let value = frame
                .column(&format!("{name}.{label}"))
                .and_then(|c| c.f64().map(|a| a.get(row)))
                .map_err(polars_error("a quantile"))?;
            q.set(label, value.filter(|v| v.is_finite()));
        }
        out.insert(name.to_string(), q);
    }
    Ok(out)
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
/// and finds leaks, with polars group-bys over the label columns
/// (`corpus`, `recording`, `split`, `folder`: [`super::read::Windows::labels`]).
pub fn sides(frame: &DataFrame) -> Result<Sides, StatsError> {
    let counted = frame
        .clone()
        .lazy()
        .group_by([col("corpus"), col("folder")])
        .agg([
            len().cast(DataType::UInt64).alias("windows"),
            col("recording")
                .n_unique()
                .cast(DataType::UInt64)
                .alias("recordings"),
        ])
        .sort(["corpus", "folder"], Default::default())
        .collect()
        .map_err(polars_error("counts per split"))?;
    let text = |frame: &DataFrame, name: &'static str| -> Result<Vec<String>, StatsError> {
        Ok(frame
            .column(name)
            .and_then(|c| c.str().cloned())
            .map_err(polars_error(name))?
            .iter()
            .map(|v| v.unwrap_or_default().to_string())
            .collect())
    };
    let number = |frame: &DataFrame, name: &'static str| -> Result<Vec<u64>, StatsError> {
        Ok(frame
            .column(name)
            .and_then(|c| c.u64().cloned())
            .map_err(polars_error(name))?
            .iter()
            .map(|v| v.unwrap_or(0))
            .collect())
    };
    let mut counts = BTreeMap::new();
    let (c, f) = (text(&counted, "corpus")?, text(&counted, "folder")?);
    let (w, r) = (
        number(&counted, "windows")?,
        number(&counted, "recordings")?,
    );
    for i in 0..c.len() {
        counts.insert(
            (c[i].clone(), f[i].clone()),
            SplitCount {
                windows: w[i],
                recordings: r[i],
            },
        );
    }
    // A side is a split value or a folder: concatenate both per row.
    let both = concat(
        [
            frame.clone().lazy().select([
                col("recording"),
                col("corpus"),
                col("split").alias("side"),
            ]),
            frame.clone().lazy().select([
                col("recording"),
                col("corpus"),
                col("folder").alias("side"),
            ]),
        ],
        UnionArgs::default(),
    )
    .map_err(polars_error("sides"))?;
    let leaked = both
        .group_by([col("recording"), col("corpus")])
        .agg([
            col("side").n_unique().cast(DataType::UInt64).alias("n"),
            col("side").min().alias("first"),
            col("side").max().alias("last"),
        ])
        .filter(col("n").gt(lit(1u64)))
        .sort(["recording"], Default::default())
        .collect()
        .map_err(polars_error("leaks"))?;
    let (rec, cor) = (text(&leaked, "recording")?, text(&leaked, "corpus")?);
    let (first, last) = (text(&leaked, "first")?, text(&leaked, "last")?);
    let leaks = (0..rec.len())
        .map(|i| Leak {
            recording: rec[i].clone(),
            corpus: cor[i].clone(),
            sides: vec![first[i].clone(), last[i].clone()],
        })
        .collect();
    let misfiled = frame
        .clone()
        .lazy()
        .filter(col("split").neq(col("folder")))
        .select([len().cast(DataType::UInt64).alias("n")])
        .collect()
        .map_err(polars_error("misfiled rows"))?;
    let misfiled = number(&misfiled, "n")?.first().copied().unwrap_or(0);
    Ok(Sides {
        counts,
        leaks,
        misfiled,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_interpolate_linearly_like_numpy() {
        // numpy.quantile([1, 2, 3, 4, 5, 10], q) for q = .05 .25 .5 .75 .95
        // is 1.25, 2.25, 3.5, 4.75, 8.75 (linear, h = (n-1)q).
        let corpus = Column::new("corpus".into(), ["a", "a", "a", "a", "a", "a", "b"]);
        let values = [(
            "x",
            [1.0, 2.0, 3.0, 4.0, 5.0, 10.0, 7.0]
                .into_iter()
                .map(Some)
                .collect(),
        )];
        let table = quantiles(&corpus, &values).unwrap();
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
        let labels = DataFrame::new_infer_height(vec![
            Column::new("corpus".into(), ["a", "a", "a", "b"]),
            Column::new("recording".into(), ["a/1", "a/1", "a/2", "b/1"]),
            Column::new("split".into(), ["train", "test", "train", "test"]),
            Column::new("folder".into(), ["train", "test", "train", "train"]),
        ])
        .unwrap();
        let sides = sides(&labels).unwrap();
        assert_eq!(sides.misfiled, 1);
        let leaks: Vec<&str> = sides.leaks.iter().map(|l| l.recording.as_str()).collect();
        assert_eq!(leaks, ["a/1", "b/1"]);
        assert_eq!(sides.leaks[0].sides, ["test", "train"]);
        let a_train = sides.counts[&("a".to_string(), "train".to_string())];
        assert_eq!((a_train.windows, a_train.recordings), (2, 2));
    }
}
