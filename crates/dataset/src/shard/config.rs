//! The build's configuration (`configs/build.toml`): window stride, filter
//! thresholds and shard sizes, with documented defaults. Everything here
//! goes into `build.json`, so the same inputs and config give the same
//! shards.

use std::path::Path;

use serde::{Deserialize, Serialize};

/// How to cut, filter and pack windows.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BuildConfig {
    /// Frames (15 Hz) between candidate starts. 10, HA2G's
    /// `subdivision_stride` for the same 34-frame windows.
    pub stride: usize,
    /// `unstable_envelope`: a bound of the envelope that moves by more than
    /// this (in arm lengths, 0.69 m) when the 4 extension frames are added.
    /// 0.05 = 3.45 cm.
    pub max_envelope_shift: f64,
    /// `stationary`: both wrists stay inside a box whose largest side is
    /// below this (metres) over the 30 target frames. 0.03 m.
    pub min_wrist_travel_m: f64,
    /// `silence`: fewer than this share of the window's 20 ms audio frames
    /// are voiced. 0.1.
    pub min_voiced_share: f64,
    /// RMS level (dBFS) above which a 20 ms audio frame is voiced. -40.
    pub voiced_threshold_dbfs: f32,
    /// Target shard size in MB (10⁶ bytes) of uncompressed window data; a
    /// window is 90,800 bytes, so 256 MB is 2,819 windows a shard.
    pub shard_mb: f64,
    /// Windows per Parquet row group (what a streaming reader holds at once).
    pub row_group_rows: usize,
    /// zstd level of the shards (1-22). 1: level 3 made shards 6 % smaller
    /// and the whole build 20 % slower (measured on the synthetic corpora).
    pub zstd_level: i32,
}

impl Default for BuildConfig {
    fn default() -> Self {
        BuildConfig {
            stride: 10,
            max_envelope_shift: 0.05,
            min_wrist_travel_m: 0.03,
            min_voiced_share: 0.1,
            voiced_threshold_dbfs: crate::audio::VOICED_THRESHOLD_DBFS,
            shard_mb: 256.0,
            row_group_rows: 128,
            zstd_level: 1,
        }
    }
}

/// A configuration that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{}: {source}", path.display())]
    Io {
        path: std::path::PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: {message}", path.display())]
    Invalid {
        path: std::path::PathBuf,
        message: String,
    },
}

impl BuildConfig {
    /// Reads a TOML file of this form; absent keys keep their defaults.
    pub fn from_file(path: &Path) -> Result<BuildConfig, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let invalid = |message: String| ConfigError::Invalid {
            path: path.to_path_buf(),
            message,
        };
        let config: BuildConfig = toml::from_str(&text).map_err(|e| invalid(e.to_string()))?;
        config.validate().map_err(invalid)?;
        Ok(config)
    }

    /// Checks every value is in range.
    pub fn validate(&self) -> Result<(), String> {
        let positive = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(format!("{name} must be positive, not {v}"))
            }
        };
        if self.stride == 0 {
            return Err("stride must be at least 1".into());
        }
        if self.row_group_rows == 0 {
            return Err("row_group_rows must be at least 1".into());
        }
        positive("max_envelope_shift", self.max_envelope_shift)?;
        positive("shard_mb", self.shard_mb)?;
        if !(self.min_wrist_travel_m.is_finite() && self.min_wrist_travel_m >= 0.0) {
            return Err("min_wrist_travel_m must be 0 or more".into());
        }
        if !(0.0..=1.0).contains(&self.min_voiced_share) {
            return Err("min_voiced_share must be in [0, 1]".into());
        }
        if !self.voiced_threshold_dbfs.is_finite() {
            return Err("voiced_threshold_dbfs must be finite".into());
        }
        if !(1..=22).contains(&self.zstd_level) {
            return Err(format!("zstd_level must be 1-22, not {}", self.zstd_level));
        }
        Ok(())
    }

    /// sha256 of the config as `build.json` holds it (compact JSON): shards
    /// carry it in their metadata, the stats report quotes it.
    pub fn sha256(&self) -> String {
        use sha2::Digest;
        let json = serde_json::to_string(self).expect("a config serialises");
        crate::checksum::hex(&sha2::Sha256::digest(json.as_bytes()))
    }

    /// Windows per shard: the target size over one window's bytes.
    pub fn shard_rows(&self) -> usize {
        ((self.shard_mb * 1e6 / crate::shard::WINDOW_BYTES as f64) as usize).max(1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_config_is_the_default() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/build.toml");
        assert_eq!(
            BuildConfig::from_file(&path).unwrap(),
            BuildConfig::default()
        );
        assert_eq!(BuildConfig::default().shard_rows(), 2840);
    }

    #[test]
    fn bad_values_and_keys_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("b.toml");
        std::fs::write(&path, "stride = 0\n").unwrap();
        let err = BuildConfig::from_file(&path).unwrap_err().to_string();
        assert_eq!(
            err,
            format!("{}: stride must be at least 1", path.display())
        );
        std::fs::write(&path, "strides = 3\n").unwrap();
        let err = BuildConfig::from_file(&path).unwrap_err().to_string();
        assert!(err.contains("unknown field `strides`"), "{err}");
    }
}
