//! Corpus specs: the declarative `loaders/<corpus>.toml` files, parsed and
//! validated into one [`CorpusSpec`].
//!
//! Two layers (STYLE rule 3): [`RawSpec`] mirrors the TOML and rejects unknown
//! fields; [`CorpusSpec`] has units converted, axes turned into a matrix and
//! every unified joint mapped. A bad spec fails here, naming its file.
//! [`layout`] owns the release-tree sections (`[layout]`, `[official_split]`).

pub mod layout;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use nalgebra::Matrix3;
use serde::Deserialize;

use crate::skeleton::{JOINT_COUNT, JOINT_NAMES};
use crate::smplx::{SmplxError, SmplxModel};

/// The corpus specs shipped with the tool, by name: every
/// `loaders/<name>.toml`, sorted (written by `build.rs`).
const BUILTIN: &[(&str, &str)] = include!(concat!(env!("OUT_DIR"), "/builtin_specs.rs"));

/// Names of the built-in corpus specs.
pub fn builtin_names() -> impl Iterator<Item = &'static str> {
    BUILTIN.iter().map(|(name, _)| *name)
}

/// A spec that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum SpecError {
    #[error("unknown corpus `{name}` (built in: {known}; or give a path to a .toml spec)")]
    UnknownCorpus { name: String, known: String },
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{origin}: {message}")]
    Invalid { origin: String, message: String },
}

/// Native motion format of a corpus.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Format {
    /// BVH motion capture (BEAT, Trinity, ZEGGS).
    Bvh,
    /// A pickle of SMPL-X parameters (SHOW, Streamer).
    SmplxPickle,
    /// An `.npz` of SMPL-X parameters (BEAT2).
    SmplxNpz,
    /// A TED-Expressive clip as `scripts/export_ted_expressive.py` writes it.
    TedExport,
}

impl Format {
    /// The file extension of its recordings, without the dot.
    pub fn extension(self) -> &'static str {
        match self {
            Format::Bvh => "bvh",
            Format::SmplxPickle => "pkl",
            Format::SmplxNpz | Format::TedExport => "npz",
        }
    }
}

/// Where a file keeps its SMPL-X pose.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RawPoseLayout {
    /// SHOW's separate arrays: `global_orient`, `body_pose_axis`, `jaw_pose`,
    /// `leye_pose`, `reye_pose`, `left_hand_pose`, `right_hand_pose`.
    Separate,
    /// One (T, 165) array in SMPL-X joint order (`pose_key`).
    Smplx,
    /// One (T, 165) array in TalkSHOW/Streamer order: jaw, leye, reye,
    /// global, body 63, left hand 45, right hand 45 (`pose_key`).
    Talkshow,
}

/// `[smplx]` of an SMPL-X corpus spec.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSmplx {
    /// The SMPL-X model `.npz`; relative paths are taken from the working
    /// directory. `--smplx-model` overrides it.
    pub model: PathBuf,
    pub pose_layout: RawPoseLayout,
    /// The (T, 165) pose array, for the one-array layouts.
    pub pose_key: Option<String>,
    /// Root translation (T, 3); absent means none (torso-centred features
    /// do not need it).
    pub transl_key: Option<String>,
    /// Shape coefficients, (S,), (1, S) or (T, S) (the first row is used).
    pub betas_key: String,
    /// smplx's `flat_hand_mean`: true means a zero hand pose is a flat hand;
    /// false adds the model's `hands_mean` to every hand pose.
    pub flat_hand_mean: bool,
    /// Values per hand and frame the corpus ships (SHOW 12 PCA coefficients,
    /// Streamer 45 axis-angle values). A file that differs is read as it is,
    /// with a warning; `inspect` also tells the corpora apart by it.
    pub hand_values: Option<usize>,
}

/// How an SMPL-X corpus stores its pose.
#[derive(Clone, Debug, PartialEq)]
pub enum PoseSource {
    Separate,
    Vector {
        key: String,
        layout: crate::smplx::PoseLayout,
    },
}

/// A validated `[smplx]` section.
#[derive(Clone, Debug, PartialEq)]
pub struct SmplxSpec {
    pub model: PathBuf,
    pub pose: PoseSource,
    pub transl_key: Option<String>,
    pub betas_key: String,
    pub hand_mean: crate::smplx::HandMean,
    pub hand_values: Option<usize>,
    /// The model at `model` once [`SmplxSpec::body_model`] loaded it.
    loaded: LoadedModel,
}

impl SmplxSpec {
    /// The body model at `model`, loaded on first use and then shared by
    /// this spec and its clones, so a build loads each corpus's model once,
    /// not once per recording (inflating the model was 4 % of a build).
    /// After `model` is changed, the next call loads the new file.
    pub fn body_model(&self) -> Result<Arc<SmplxModel>, SmplxError> {
        let mut slot = self.loaded.0.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((path, model)) = slot.as_ref() {
            if *path == self.model {
                return Ok(model.clone());
            }
        }
        let model = Arc::new(SmplxModel::load(&self.model)?);
        *slot = Some((self.model.clone(), model.clone()));
        Ok(model)
    }
}

/// A loaded SMPL-X model and the path it came from. It is a cache, not part
/// of what a spec says: any two compare equal.
#[derive(Clone, Default)]
struct LoadedModel(Arc<Mutex<Option<PathAndModel>>>);

/// A model and the file it was loaded from.
type PathAndModel = (PathBuf, Arc<SmplxModel>);

impl PartialEq for LoadedModel {
    fn eq(&self, _: &LoadedModel) -> bool {
        true
    }
}

impl std::fmt::Debug for LoadedModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("LoadedModel")
    }
}

/// Length unit of a corpus's positions and offsets.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LengthUnit {
    M,
    Cm,
    Mm,
}

impl LengthUnit {
    pub fn metres(self) -> f64 {
        match self {
            LengthUnit::M => 1.0,
            LengthUnit::Cm => 0.01,
            LengthUnit::Mm => 0.001,
        }
    }
}

/// A signed source axis, written `+x`, `-y`, ….
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
pub enum Axis {
    #[serde(rename = "+x")]
    PosX,
    #[serde(rename = "-x")]
    NegX,
    #[serde(rename = "+y")]
    PosY,
    #[serde(rename = "-y")]
    NegY,
    #[serde(rename = "+z")]
    PosZ,
    #[serde(rename = "-z")]
    NegZ,
}

impl Axis {
    fn index_and_sign(self) -> (usize, f64) {
        match self {
            Axis::PosX => (0, 1.0),
            Axis::NegX => (0, -1.0),
            Axis::PosY => (1, 1.0),
            Axis::NegY => (1, -1.0),
            Axis::PosZ => (2, 1.0),
            Axis::NegZ => (2, -1.0),
        }
    }
}

/// The source axes that point to the subject's left, up and forward: these
/// become canonical +X, +Y and +Z.
#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawAxes {
    pub left: Axis,
    pub up: Axis,
    pub forward: Axis,
}

/// `loaders/<corpus>.toml` as written.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSpec {
    pub name: String,
    /// How tables and figures name the corpus, e.g. "BEAT"; the name when absent.
    pub title: Option<String>,
    pub format: Format,
    /// Native frame rate, used when neither `--fps` nor the file says.
    pub fps: f64,
    pub length_unit: LengthUnit,
    /// The Euler order the corpus writes on every non-root joint, e.g. "ZXY";
    /// a file that differs is read as written, with a warning.
    pub rotation_order: Option<String>,
    pub axes: RawAxes,
    /// For the SMPL-X formats: the body model and the parameter layout.
    pub smplx: Option<RawSmplx>,
    /// Unified joint name → the source's joint name.
    pub joints: BTreeMap<String, String>,
    /// The release tree, for `scan`.
    pub layout: Option<layout::RawLayout>,
    pub official_split: Option<layout::RawOfficialSplit>,
}

/// A validated corpus spec.
#[derive(Clone, Debug, PartialEq)]
pub struct CorpusSpec {
    pub name: String,
    /// How tables and figures name the corpus.
    pub title: String,
    pub format: Format,
    pub default_fps: f64,
    /// Multiply a source length by this to get metres.
    pub metres_per_unit: f64,
    pub rotation_order: Option<String>,
    /// Canonical = `to_canonical` · source (a signed permutation).
    pub to_canonical: Matrix3<f64>,
    /// Source joint name of each unified joint, in unified order.
    pub joints: Vec<String>,
    /// Present exactly for the SMPL-X formats.
    pub smplx: Option<SmplxSpec>,
    /// The release tree; a spec without one can convert but not scan.
    pub layout: Option<layout::Layout>,
}

impl CorpusSpec {
    /// A built-in spec by name, or a spec file when `name_or_path` ends in `.toml`.
    pub fn find(name_or_path: &str) -> Result<CorpusSpec, SpecError> {
        if name_or_path.ends_with(".toml") {
            return CorpusSpec::from_file(Path::new(name_or_path));
        }
        let (_, text) = BUILTIN
            .iter()
            .find(|(name, _)| *name == name_or_path)
            .ok_or_else(|| SpecError::UnknownCorpus {
                name: name_or_path.into(),
                known: builtin_names().collect::<Vec<_>>().join(", "),
            })?;
        CorpusSpec::from_toml(text, &format!("loaders/{name_or_path}.toml"))
    }

    pub fn from_file(path: &Path) -> Result<CorpusSpec, SpecError> {
        let text = std::fs::read_to_string(path).map_err(|source| SpecError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        CorpusSpec::from_toml(&text, &path.display().to_string())
    }

    /// Parses and validates spec text; `origin` names it in errors.
    pub fn from_toml(text: &str, origin: &str) -> Result<CorpusSpec, SpecError> {
        let invalid = |message: String| SpecError::Invalid {
            origin: origin.to_string(),
            message,
        };
        let raw: RawSpec = toml::from_str(text).map_err(|e| invalid(e.to_string()))?;
        if !(raw.fps.is_finite() && raw.fps > 0.0) {
            return Err(invalid(format!("fps must be positive, found {}", raw.fps)));
        }
        if let Some(order) = &raw.rotation_order {
            let mut letters: Vec<char> = order.chars().collect();
            letters.sort_unstable();
            if letters != ['X', 'Y', 'Z'] {
                return Err(invalid(format!(
                    "rotation_order must be a permutation of XYZ, found `{order}`"
                )));
            }
        }
        let to_canonical = axes_matrix(&raw.axes).map_err(invalid)?;
        if let Some(unknown) = raw
            .joints
            .keys()
            .find(|k| !JOINT_NAMES.contains(&k.as_str()))
        {
            return Err(invalid(format!(
                "[joints] names `{unknown}`, not a unified joint"
            )));
        }
        let missing: Vec<&str> = JOINT_NAMES
            .iter()
            .copied()
            .filter(|j| !raw.joints.contains_key(*j))
            .collect();
        if !missing.is_empty() {
            return Err(invalid(format!("[joints] lacks {}", missing.join(", "))));
        }
        let joints: Vec<String> = JOINT_NAMES.iter().map(|j| raw.joints[*j].clone()).collect();
        let wants_smplx = matches!(raw.format, Format::SmplxPickle | Format::SmplxNpz);
        let smplx = match (raw.smplx, wants_smplx) {
            (Some(raw_smplx), true) => Some(smplx_spec(raw_smplx).map_err(invalid)?),
            (None, true) => {
                return Err(invalid("an SMPL-X format needs an [smplx] section".into()))
            }
            (Some(_), false) => {
                return Err(invalid("[smplx] is only for the SMPL-X formats".into()))
            }
            (None, false) => None,
        };
        let layout = match (raw.layout, raw.official_split) {
            (Some(l), official) => Some(layout::Layout::new(l, official).map_err(invalid)?),
            (None, None) => None,
            (None, Some(_)) => return Err(invalid("[official_split] needs a [layout]".into())),
        };
        debug_assert_eq!(joints.len(), JOINT_COUNT);
        Ok(CorpusSpec {
            title: raw.title.unwrap_or_else(|| raw.name.clone()),
            name: raw.name,
            format: raw.format,
            default_fps: raw.fps,
            metres_per_unit: raw.length_unit.metres(),
            rotation_order: raw.rotation_order,
            to_canonical,
            joints,
            smplx,
            layout,
        })
    }
}

fn smplx_spec(raw: RawSmplx) -> Result<SmplxSpec, String> {
    use crate::smplx::{HandMean, PoseLayout};
    let vector = |layout| match &raw.pose_key {
        Some(key) => Ok(PoseSource::Vector {
            key: key.clone(),
            layout,
        }),
        None => Err("[smplx] pose_layout of one array needs pose_key".to_string()),
    };
    let pose = match raw.pose_layout {
        RawPoseLayout::Separate if raw.pose_key.is_some() => {
            return Err("[smplx] pose_key is only for the one-array layouts".into())
        }
        RawPoseLayout::Separate => PoseSource::Separate,
        RawPoseLayout::Smplx => vector(PoseLayout::SmplX)?,
        RawPoseLayout::Talkshow => vector(PoseLayout::TalkShow)?,
    };
    Ok(SmplxSpec {
        model: raw.model,
        pose,
        transl_key: raw.transl_key,
        betas_key: raw.betas_key,
        hand_values: raw.hand_values,
        hand_mean: if raw.flat_hand_mean {
            HandMean::Flat
        } else {
            HandMean::Model
        },
        loaded: LoadedModel::default(),
    })
}

fn axes_matrix(axes: &RawAxes) -> Result<Matrix3<f64>, String> {
    let mut m = Matrix3::zeros();
    let mut used = [false; 3];
    for (row, axis) in [axes.left, axes.up, axes.forward].into_iter().enumerate() {
        let (column, sign) = axis.index_and_sign();
        if used[column] {
            return Err("[axes] left, up and forward must be three different axes".into());
        }
        used[column] = true;
        m[(row, column)] = sign;
    }
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_loaders_file_is_a_builtin_corpus_with_its_title() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../loaders");
        let mut files: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "toml"))
            .map(|p| p.file_stem().unwrap().to_string_lossy().into_owned())
            .collect();
        files.sort();
        assert_eq!(builtin_names().collect::<Vec<_>>(), files);
        let titles: Vec<String> = builtin_names()
            .map(|n| CorpusSpec::find(n).unwrap().title)
            .collect();
        assert_eq!(
            titles,
            ["BEAT", "BEAT2", "SHOW", "Streamer", "TED", "Trinity", "ZEGGS"]
        );
        // A spec without a title is named by its name.
        let text = include_str!("../../../../loaders/zeggs.toml").replace("title = \"ZEGGS\"", "");
        assert_eq!(
            CorpusSpec::from_toml(&text, "untitled").unwrap().title,
            "zeggs"
        );
    }

    #[test]
    fn builtin_specs_are_valid() {
        for name in builtin_names() {
            let spec = CorpusSpec::find(name).unwrap();
            assert_eq!(spec.name, name);
            assert_eq!(spec.joints.len(), JOINT_COUNT);
            assert!(
                (spec.to_canonical.determinant() - 1.0).abs() < 1e-12,
                "{name}: a rotation"
            );
            assert_eq!(
                spec.smplx.is_some(),
                matches!(spec.format, Format::SmplxPickle | Format::SmplxNpz)
            );
            assert!(spec.layout.is_some(), "{name}: a [layout] for scan");
        }
    }

    #[test]
    fn missing_joint_is_named() {
        let text = include_str!("../../../../loaders/beat.toml").replace("left_thumb3 = ", "# ");
        let err = CorpusSpec::from_toml(&text, "beat.toml").unwrap_err();
        assert_eq!(err.to_string(), "beat.toml: [joints] lacks left_thumb3");
    }

    #[test]
    fn unknown_field_is_rejected() {
        let text = format!(
            "framerate = 3\n{}",
            include_str!("../../../../loaders/zeggs.toml")
        );
        let err = CorpusSpec::from_toml(&text, "zeggs.toml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("unknown field `framerate`"), "{err}");
    }

    #[test]
    fn axes_become_a_signed_permutation() {
        let axes = RawAxes {
            left: Axis::NegX,
            up: Axis::NegY,
            forward: Axis::NegZ,
        };
        assert_eq!(axes_matrix(&axes).unwrap(), -Matrix3::identity());
        let clash = RawAxes {
            left: Axis::PosX,
            up: Axis::NegX,
            forward: Axis::PosZ,
        };
        assert!(axes_matrix(&clash).is_err());
    }
}
