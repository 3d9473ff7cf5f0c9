//! `gestadapt compare`: what differs between two builds — code and config,
//! inputs (models, recordings by checksum and split), the funnel, each
//! shard's rows and checksum as listed and as the files on disk have them,
//! and per-corpus statistics of the shards —
//! for checking a rebuild against a colleague's.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use serde::Serialize;
use serde_json::Value;

use crate::error::StatsError;
use crate::read;
use crate::tables::{self, Quantiles};
use gestadapt_dataset::shard::manifest::BuildJson;

/// One difference: where, and the two values (`null` where one side has
/// nothing).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Difference {
    /// `config`, `build`, `inputs`, `funnel`, `shards`, `files` (a shard
    /// file that does not match its build.json) or `statistics`.
    pub section: &'static str,
    /// What differs, e.g. `stride`, `beat/…/2_scott_0_1_1.motion_sha256`.
    pub key: String,
    pub a: Value,
    pub b: Value,
}

/// The comparison of two builds.
#[derive(Clone, Debug, Serialize)]
pub struct Comparison {
    pub a: PathBuf,
    pub b: PathBuf,
    pub identical: bool,
    pub differences: Vec<Difference>,
}

/// How far two statistics may be apart and still be the same: both builds
/// compute them the same way in f64, so only summation order could differ.
const RELATIVE_TOLERANCE: f64 = 1e-9;

/// Compares the builds in directories `a` and `b`.
pub fn compare(a: &Path, b: &Path) -> Result<Comparison, StatsError> {
    let (ja, jb) = (BuildJson::read(a)?, BuildJson::read(b)?);
    let mut out = Vec::new();
    let to_json = |v: &BuildJson| serde_json::to_value(v).expect("build.json serialises");
    let (va, vb) = (to_json(&ja), to_json(&jb));
    for key in ["gestadapt_version", "shard_schema", "schema"] {
        leaf(&mut out, "build", key.into(), &va[key], &vb[key]);
    }
    walk(
        &mut out,
        "config",
        String::new(),
        &va["config"],
        &vb["config"],
    );
    walk(
        &mut out,
        "inputs",
        "models".into(),
        &va["inputs"]["models"],
        &vb["inputs"]["models"],
    );
    let recordings = |j: &BuildJson| -> BTreeMap<String, Value> {
        j.inputs
            .recordings
            .iter()
            .map(|r| (r.id.clone(), serde_json::to_value(r).expect("serialises")))
            .collect()
    };
    keyed(&mut out, "inputs", &recordings(&ja), &recordings(&jb));
    let funnels = |v: &Value| -> BTreeMap<String, Value> {
        let mut m: BTreeMap<String, Value> = v["corpora"]
            .as_object()
            .map(|o| o.iter().map(|(k, v)| (k.clone(), v.clone())).collect())
            .unwrap_or_default();
        m.insert("total".into(), v["total"].clone());
        m
    };
    keyed(&mut out, "funnel", &funnels(&va), &funnels(&vb));
    let shards = |j: &BuildJson| -> BTreeMap<String, Value> {
        j.shards
            .iter()
            .map(|s| {
                let value = serde_json::json!({"rows": s.rows, "sha256": s.sha256});
                (s.path.clone(), value)
            })
            .collect()
    };
    keyed(&mut out, "shards", &shards(&ja), &shards(&jb));
    files(&mut out, (a, &ja), (b, &jb));
    let (sa, sb) = (statistics(a, &ja)?, statistics(b, &jb)?);
    keyed(&mut out, "statistics", &sa, &sb);
    Ok(Comparison {
        a: a.to_path_buf(),
        b: b.to_path_buf(),
        identical: out.is_empty(),
        differences: out,
    })
}

/// Each side's shard files against its own `build.json` (present, rows,
/// sha256, nothing unlisted): a problem on either side is a difference even
/// when both sides have the same one, since build.json then no longer
/// describes the files compared.
fn files(out: &mut Vec<Difference>, a: (&Path, &BuildJson), b: (&Path, &BuildJson)) {
    let problems = |(dir, build): (&Path, &BuildJson)| -> BTreeMap<String, String> {
        crate::integrity::check_shards(dir, &build.shards, &|| {})
            .0
            .into_iter()
            .map(|p| (p.path, p.problem))
            .collect()
    };
    let (pa, pb) = (problems(a), problems(b));
    let keys: BTreeSet<&String> = pa.keys().chain(pb.keys()).collect();
    let side = |p: &BTreeMap<String, String>, key: &String| {
        Value::String(
            p.get(key)
                .cloned()
                .unwrap_or_else(|| "as build.json lists it".into()),
        )
    };
    for key in keys {
        out.push(Difference {
            section: "files",
            key: key.clone(),
            a: side(&pa, key),
            b: side(&pb, key),
        });
    }
}

/// Entries present on one side only, and the differing fields of those on
/// both.
fn keyed(
    out: &mut Vec<Difference>,
    section: &'static str,
    a: &BTreeMap<String, Value>,
    b: &BTreeMap<String, Value>,
) {
    let keys: BTreeSet<&String> = a.keys().chain(b.keys()).collect();
    for key in keys {
        match (a.get(key), b.get(key)) {
            (Some(x), Some(y)) => walk(out, section, key.clone(), x, y),
            (x, y) => out.push(Difference {
                section,
                key: key.clone(),
                a: x.cloned().unwrap_or(Value::Null),
                b: y.cloned().unwrap_or(Value::Null),
            }),
        }
    }
}

/// Recurses into objects (keys joined with `.`); arrays and scalars are
/// compared whole.
fn walk(out: &mut Vec<Difference>, section: &'static str, key: String, a: &Value, b: &Value) {
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let keys: BTreeSet<&String> = x.keys().chain(y.keys()).collect();
            for k in keys {
                let sub = if key.is_empty() {
                    k.clone()
                } else {
                    format!("{key}.{k}")
                };
                walk(
                    out,
                    section,
                    sub,
                    x.get(k).unwrap_or(&Value::Null),
                    y.get(k).unwrap_or(&Value::Null),
                );
            }
        }
        _ => leaf(out, section, key, a, b),
    }
}

fn leaf(out: &mut Vec<Difference>, section: &'static str, key: String, a: &Value, b: &Value) {
    let same = match (a.as_f64(), b.as_f64()) {
        (Some(x), Some(y)) if !(a.is_u64() && b.is_u64()) => {
            (x - y).abs() <= RELATIVE_TOLERANCE * x.abs().max(y.abs())
        }
        _ => a == b,
    };
    if !same {
        out.push(Difference {
            section,
            key,
            a: a.clone(),
            b: b.clone(),
        });
    }
}

/// Per corpus: windows and the quantiles of each envelope bound, from the
/// shards (a projected read: no motion or audio).
fn statistics(dir: &Path, build: &BuildJson) -> Result<BTreeMap<String, Value>, StatsError> {
    let shards: Vec<(PathBuf, String)> = build
        .shards
        .iter()
        .map(|s| (dir.join(&s.path), String::new()))
        .filter(|(p, _)| p.is_file())
        .collect();
    let windows = read::windows(&shards, read::Projection::Envelopes)?;
    let table = tables::quantiles(
        &windows.corpora,
        &windows.corpus,
        &windows.envelope_columns(),
    );
    let counts = windows.per_corpus();
    let mut out = BTreeMap::new();
    for (c, name) in windows.corpora.iter().enumerate() {
        let envelope: &BTreeMap<String, Quantiles> = &table[&Some(name.clone())];
        out.insert(
            name.clone(),
            serde_json::json!({"windows": counts[c], "envelope": envelope}),
        );
    }
    Ok(out)
}

/// The comparison as text, a line per difference, grouped by section.
pub fn describe(c: &Comparison) -> String {
    if c.identical {
        return format!(
            "{} and {} are the same build (config, inputs, funnel, shards, statistics)\n",
            c.a.display(),
            c.b.display()
        );
    }
    let mut text = format!(
        "{} differences between {} (a) and {} (b)\n",
        c.differences.len(),
        c.a.display(),
        c.b.display()
    );
    let mut section = "";
    for d in &c.differences {
        if d.section != section {
            section = d.section;
            text += &format!("{section}:\n");
        }
        text += &format!("  {}: a {} | b {}\n", d.key, short(&d.a), short(&d.b));
    }
    text
}

fn short(v: &Value) -> String {
    let text = match v {
        Value::Null => "(none)".to_string(),
        Value::String(s) => s.clone(),
        v => v.to_string(),
    };
    if text.chars().count() > 60 {
        text.chars().take(57).collect::<String>() + "…"
    } else {
        text
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn walk_names_nested_keys_and_tolerates_rounding() {
        let mut out = Vec::new();
        let a = json!({"stride": 10, "x": {"y": 1.0, "z": [1, 2]}, "only_a": true});
        let b = json!({"stride": 12, "x": {"y": 1.0 + 1e-12, "z": [1, 3]}});
        walk(&mut out, "config", String::new(), &a, &b);
        let keys: Vec<&str> = out.iter().map(|d| d.key.as_str()).collect();
        assert_eq!(keys, ["only_a", "stride", "x.z"]);
        assert_eq!(out[0].b, Value::Null);
    }
}
