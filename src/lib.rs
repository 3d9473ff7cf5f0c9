//! gestadapt: rebuilds a workspace-conditioned co-speech gesture dataset from
//! six motion corpora.
//!
//! Data flows one way. A format reader ([`bvh`]) yields source frames;
//! [`load`] resamples them to 15 Hz ([`resample`]) and maps them onto the
//! unified skeleton ([`skeleton`], [`unify`]) as a corpus spec says
//! ([`spec`]); [`features`] encodes them into the 123-D representation, which
//! [`motion_file`] stores and [`check`] measures. [`scan`] and [`split`]
//! list and split the releases; [`build`] cuts windows into shards; the
//! consumers of the shards are [`stats`] (the report) and [`compare`] (two
//! builds side by side); [`retarget`] puts motion files on robots.

pub mod array;
pub mod atomic;
pub mod audio;
pub mod build;
pub mod bvh;
pub mod check;
pub mod compare;
pub mod eval;
pub mod features;
pub mod fgd;
pub mod inspect;
pub mod load;
pub mod metrics;
pub mod model;
pub mod motion_file;
pub mod npz;
pub mod parquet_file;
pub mod pickle;
pub mod plot;
pub mod render;
pub mod resample;
pub mod retarget;
pub mod rng;
pub mod sample;
pub mod scan;
pub mod skeleton;
pub mod smplx;
pub mod spec;
pub mod split;
pub mod stats;
pub mod synth;
pub mod table;
pub mod train;
pub mod unify;
pub mod workspace;
