//! Recording-level train/test splits (paper §III-C): whole groups — a
//! recording with its `_mirror` take, or all clips of one TED video — go to
//! one side, so overlapping windows never straddle the split.
//!
//! Each corpus is split on its own: its groups are ordered by a seeded hash
//! of the group id, and taken into the test side while that brings the test
//! share closer to the target. The order of a corpus's groups depends only on
//! the seed and that corpus's ids, so adding recordings to another corpus
//! moves nothing here. With `official`, a corpus's own split is kept where
//! the scan found one (an official `val` counts as train); a group that the
//! official split cuts in two goes to test whole, with a warning.

use std::collections::BTreeMap;

use crate::spec::layout::OfficialLabel;

/// A side of the split.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    Train,
    Test,
}

/// The dataset side a corpus's own label lands on: its validation part
/// trains.
impl From<OfficialLabel> for Side {
    fn from(label: OfficialLabel) -> Side {
        match label {
            OfficialLabel::Train | OfficialLabel::Val => Side::Train,
            OfficialLabel::Test => Side::Test,
        }
    }
}

impl Side {
    /// "train" or "test", as the tables write it.
    pub fn as_str(self) -> &'static str {
        match self {
            Side::Train => "train",
            Side::Test => "test",
        }
    }
}

/// One recording as the split sees it.
#[derive(Clone, Debug, PartialEq)]
pub struct Member {
    pub corpus: String,
    /// The recording id (`corpus/relative-path`), unique.
    pub id: String,
    /// The split group (`docs/data-contract.md`): the id, except for mirrors and TED clips.
    pub group: String,
    /// The corpus's own split, where it has one.
    pub official: Option<Side>,
}

/// One row of the split table (`schemas/split-csv.json`), which the shard
/// build reads.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SplitRow {
    pub id: String,
    pub corpus: String,
    pub group: String,
    pub speaker: String,
    pub split: Side,
    /// What the corpus's own split says, as the scan found it.
    pub official_split: Option<crate::spec::layout::OfficialLabel>,
}

/// How to split.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SplitConfig {
    /// Target share of each corpus's recordings on the test side.
    pub test_fraction: f64,
    pub seed: u64,
    /// Keep each corpus's own split where it has one.
    pub official: bool,
}

impl Default for SplitConfig {
    /// The paper's split: about 5 % test (19,350 of 378,438 windows).
    fn default() -> Self {
        SplitConfig {
            test_fraction: 0.05,
            seed: 0,
            official: false,
        }
    }
}

/// The assignment of every member, in input order, and what to tell the user.
#[derive(Clone, Debug, PartialEq)]
pub struct Assignment {
    pub sides: Vec<Side>,
    pub warnings: Vec<String>,
}

/// 64-bit FNV-1a then a splitmix64 finaliser: a fixed, platform-independent
/// hash, so splits are the same on every machine and Rust version.
fn stable_hash(seed: u64, text: &str) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64 ^ seed.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    for byte in text.bytes() {
        h ^= u64::from(byte);
        h = h.wrapping_mul(0x0000_0100_0000_01B3);
    }
    h ^= h >> 30;
    h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^= h >> 27;
    h = h.wrapping_mul(0x94D0_49BB_1331_11EB);
    h ^ (h >> 31)
}

/// Splits `members`; see the module doc for the rules.
pub fn assign(members: &[Member], config: &SplitConfig) -> Assignment {
    let mut sides = vec![Side::Train; members.len()];
    let mut warnings = Vec::new();
    // corpus → group → member indices (BTreeMaps: deterministic order).
    let mut corpora: BTreeMap<&str, BTreeMap<&str, Vec<usize>>> = BTreeMap::new();
    for (i, m) in members.iter().enumerate() {
        corpora
            .entry(&m.corpus)
            .or_default()
            .entry(&m.group)
            .or_default()
            .push(i);
    }
    for (corpus, groups) in &corpora {
        let has_official = groups
            .values()
            .flatten()
            .any(|&i| members[i].official.is_some());
        if config.official && has_official {
            let mut cut = 0;
            for indices in groups.values() {
                let labels: Vec<Option<Side>> =
                    indices.iter().map(|&i| members[i].official).collect();
                let test = labels.contains(&Some(Side::Test));
                if test && labels.iter().any(|l| *l != Some(Side::Test)) {
                    cut += 1;
                }
                for &i in indices {
                    sides[i] = if test { Side::Test } else { Side::Train };
                }
            }
            if cut > 0 {
                warnings.push(format!(
                    "{corpus}: the official split puts {cut} group(s) on both sides; they go to test whole"
                ));
            }
            continue;
        }
        let total: usize = groups.values().map(Vec::len).sum();
        let target = config.test_fraction * total as f64;
        let mut order: Vec<(&str, &Vec<usize>)> = groups.iter().map(|(g, v)| (*g, v)).collect();
        order.sort_by_key(|(group, _)| (stable_hash(config.seed, group), *group));
        let mut test = 0usize;
        for (_, indices) in order {
            let with = (test + indices.len()) as f64;
            if (with - target).abs() < (test as f64 - target).abs() {
                test += indices.len();
                for &i in indices {
                    sides[i] = Side::Test;
                }
            }
        }
    }
    Assignment { sides, warnings }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn corpus(name: &str, recordings: usize, mirrored: bool) -> Vec<Member> {
        let mut out = Vec::new();
        for r in 0..recordings {
            let id = format!("{name}/take_{r:03}");
            out.push(Member {
                corpus: name.into(),
                id: id.clone(),
                group: id.clone(),
                official: None,
            });
            if mirrored {
                out.push(Member {
                    corpus: name.into(),
                    id: format!("{id}_mirror"),
                    group: id,
                    official: None,
                });
            }
        }
        out
    }

    fn test_count(members: &[Member], sides: &[Side], corpus: &str) -> usize {
        members
            .iter()
            .zip(sides)
            .filter(|(m, s)| m.corpus == corpus && **s == Side::Test)
            .count()
    }

    #[test]
    fn groups_never_straddle_and_shares_hit_the_target() {
        let mut members = corpus("beat", 203, false);
        members.extend(corpus("zeggs", 67, true));
        let config = SplitConfig {
            test_fraction: 0.05,
            seed: 7,
            official: false,
        };
        let a = assign(&members, &config);
        let mut side_of_group: BTreeMap<(&str, &str), Side> = BTreeMap::new();
        for (m, s) in members.iter().zip(&a.sides) {
            let previous = side_of_group.insert((&m.corpus, &m.group), *s);
            assert!(
                previous.is_none_or(|p| p == *s),
                "group {} on both sides",
                m.group
            );
        }
        // Within one recording of 5 %: 10.15 of 203, 6.7 of 134.
        assert!((test_count(&members, &a.sides, "beat") as f64 - 10.15).abs() <= 1.0);
        assert!((test_count(&members, &a.sides, "zeggs") as f64 - 6.7).abs() <= 1.0);
    }

    #[test]
    fn adding_a_corpus_moves_nothing_in_the_others() {
        let beat = corpus("beat", 120, false);
        let config = SplitConfig {
            seed: 3,
            ..SplitConfig::default()
        };
        let alone = assign(&beat, &config).sides;
        let mut more = beat.clone();
        more.extend(corpus("show", 500, false));
        let together = assign(&more, &config).sides;
        assert_eq!(alone, together[..beat.len()]);
        // And a different seed gives a different split.
        let other = assign(&beat, &SplitConfig { seed: 4, ..config }).sides;
        assert_ne!(alone, other);
    }

    #[test]
    fn official_split_is_kept_and_cut_groups_go_to_test_whole() {
        let mut members = corpus("zeggs", 4, true);
        members[0].official = Some(Side::Test); // take_000, but not its mirror
        members[2].official = Some(Side::Train);
        members[3].official = Some(Side::Train);
        let config = SplitConfig {
            official: true,
            ..SplitConfig::default()
        };
        let a = assign(&members, &config);
        assert_eq!(
            &a.sides[..4],
            [Side::Test, Side::Test, Side::Train, Side::Train]
        );
        assert_eq!(
            a.warnings,
            ["zeggs: the official split puts 1 group(s) on both sides; they go to test whole"]
        );
    }

    #[test]
    fn the_hash_is_pinned() {
        // Computed by an independent Python transcription of the same FNV-1a
        // + splitmix64 steps. A change here would silently reshuffle every
        // user's split, so it must be deliberate.
        let pins = [
            (0, "", 0xf52a_15e9_a9b5_e89b),
            (0, "beat/1_wayne_0_1_1", 0x32e8_24dd_4027_6dcd),
            (1, "beat/1_wayne_0_1_1", 0x3d81_ac18_536a_1ff8),
        ];
        for (seed, text, expected) in pins {
            assert_eq!(stable_hash(seed, text), expected, "{seed} {text:?}");
        }
    }
}
