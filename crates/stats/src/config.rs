//! The analyses' settings.

use serde::{Deserialize, Serialize};

/// The analyses' settings (the report prints them).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StatsConfig {
    /// Cell size of the 3-D workspace grid, metres.
    pub cell_3d_m: f64,
    /// Cell size of the front, side and top heatmaps, metres.
    pub cell_2d_m: f64,
    /// A corpus's support: the cells covered by at least this share of its
    /// envelopes (1 % keeps a few stray windows from claiming space).
    pub support_share: f64,
    /// Windows per corpus sampled for the PCA (three frames each), evenly
    /// spaced in build order.
    pub pca_windows_per_corpus: usize,
}

impl Default for StatsConfig {
    fn default() -> StatsConfig {
        StatsConfig {
            cell_3d_m: 0.02,
            cell_2d_m: 0.01,
            support_share: 0.01,
            pca_windows_per_corpus: 400,
        }
    }
}
