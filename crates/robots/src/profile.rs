//! Robot profiles (`robots/<name>.toml`): which links of a robot's URDF play
//! the shoulder, elbow, wrist and palm of each arm, the arm joints, the
//! velocity cap, the collision capsules, the base frame and the scale from
//! the 0.69 m canonical human arm, plus optional overrides of the
//! retargeting weights. A profile holds names and our own choices only;
//! every length is measured on the URDF when the profile is resolved.
//!
//! Two layers (STYLE rule 3): [`RawProfile`] is the file, checked by serde
//! with unknown keys refused; [`Profile`] is the same with the URDF loaded,
//! links and joints looked up, and the scale and workspace origin measured.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use serde::Deserialize;

use super::kinematics::{FrameId, Kinematics, KinematicsError};
use super::settings::Settings;
use gestadapt_dataset::skeleton::{Side, ARM_LENGTH_M};

/// The profiles shipped with the tool, by name.
pub const BUILT_IN: [(&str, &str); 4] = [
    ("demo", include_str!("../../../robots/demo.toml")),
    ("g1", include_str!("../../../robots/g1.toml")),
    ("gr3", include_str!("../../../robots/gr3.toml")),
    ("reachy2", include_str!("../../../robots/reachy2.toml")),
];

/// The demo robot's URDF (our own model), shipped in the binary.
pub const DEMO_URDF: &str = include_str!("../../../robots/demo/demo_humanoid.urdf");

/// Canonical spine3→neck length, metres: places the human torso origin
/// (spine3) below the shoulders.
pub const HUMAN_SPINE_M: f64 = 0.26;

/// Why a profile cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ProfileError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {source}")]
    Toml {
        path: PathBuf,
        source: Box<toml::de::Error>,
    },
    #[error("no robot profile `{name}` (built in: {known}); give a profile file instead")]
    Unknown { name: String, known: String },
    #[error("{path}: {message}")]
    Invalid { path: PathBuf, message: String },
    #[error(transparent)]
    Kinematics(#[from] KinematicsError),
}

/// A profile file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawProfile {
    pub name: String,
    pub description: String,
    /// Where the model is usually found (a hint for `--help` and errors).
    #[serde(default)]
    pub urdf_hint: Option<String>,
    /// The link whose frame is the robot frame of the retargeting (x
    /// forward, y left, z up): trajectories, wrist boxes and capsules are
    /// expressed in it.
    pub base: String,
    /// Speed cap of every arm joint for gestures, rad/s; a URDF limit below
    /// it wins.
    pub max_velocity_rad_s: f64,
    /// Robot arm length / 0.69 m; measured on the URDF when absent.
    #[serde(default)]
    pub scale: Option<f64>,
    /// The robot point that stands for the human spine3 (base frame,
    /// metres); by default the shoulder midpoint at the neutral pose,
    /// lowered by the scaled spine length.
    #[serde(default)]
    pub workspace_origin_m: Option<[f64; 3]>,
    pub left: RawArm,
    pub right: RawArm,
    /// Neutral pose (joint name → radians) for the posture term and the
    /// start; unlisted joints are 0 (clamped into their range).
    #[serde(default)]
    pub posture: BTreeMap<String, f64>,
    #[serde(default)]
    pub capsules: Vec<RawCapsule>,
    /// Capsule pairs kept apart (names from `capsules`).
    #[serde(default)]
    pub collisions: Vec<[String; 2]>,
    #[serde(default)]
    pub settings: Settings,
}

/// One arm of a profile file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawArm {
    /// Arm joints, shoulder to wrist.
    pub joints: Vec<String>,
    pub shoulder: String,
    pub elbow: String,
    /// The wrist centre: the point the wrist box holds.
    pub wrist: String,
    /// The link carrying the palm frame.
    pub palm: String,
    /// Axis of the palm link along the human palm's forward axis f (wrist
    /// towards the middle finger).
    pub palm_forward: [f64; 3],
    /// Axis of the palm link along the human palm normal n (out of the
    /// back of the hand).
    pub palm_normal: [f64; 3],
}

/// A capsule: the segment between two points fixed to links, and a radius.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawCapsule {
    pub name: String,
    pub a: RawPoint,
    pub b: RawPoint,
    pub radius_m: f64,
}

/// A point fixed to a link, given in that link's frame.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawPoint {
    pub link: String,
    #[serde(default)]
    pub offset_m: [f64; 3],
}

/// A point fixed to a kept frame.
#[derive(Debug, Clone, Copy)]
pub struct Point {
    pub frame: FrameId,
    pub offset_m: Vector3<f64>,
}

/// A resolved capsule.
#[derive(Debug, Clone)]
pub struct Capsule {
    pub name: String,
    pub a: Point,
    pub b: Point,
    pub radius_m: f64,
}

/// A resolved arm: frames of its links and its palm axes (unit, orthogonal).
#[derive(Debug, Clone)]
pub struct Arm {
    pub shoulder: FrameId,
    pub elbow: FrameId,
    pub wrist: FrameId,
    pub palm: FrameId,
    pub palm_forward: Vector3<f64>,
    pub palm_normal: Vector3<f64>,
    /// Indices of this arm's joints in the configuration vector.
    pub joints: Vec<usize>,
    /// Shoulder→elbow and elbow→wrist at the neutral pose, metres.
    pub upper_m: f64,
    pub fore_m: f64,
}

/// A profile resolved against a URDF.
#[derive(Debug, Clone)]
pub struct Profile {
    pub name: String,
    pub urdf: PathBuf,
    pub kinematics: Kinematics,
    /// Left, then right.
    pub arms: [Arm; 2],
    /// Per variable: the speed limit used, rad/s (or m/s).
    pub velocity: Vec<f64>,
    /// Per variable: the neutral pose.
    pub neutral: Vec<f64>,
    pub scale: f64,
    pub workspace_origin_m: Vector3<f64>,
    pub capsules: Vec<Capsule>,
    /// Index pairs into `capsules`.
    pub collisions: Vec<(usize, usize)>,
    pub settings: Settings,
}

impl Profile {
    /// The built-in demo robot, resolved against its built-in URDF.
    pub fn demo() -> Profile {
        let (raw, path) = RawProfile::find("demo").expect("the demo profile is built in");
        raw.resolve(
            &path,
            Path::new("robots/demo/demo_humanoid.urdf"),
            Some(DEMO_URDF),
        )
        .expect("the demo profile resolves against its URDF")
    }
}

impl RawProfile {
    /// A built-in profile by name, or a profile file when `name` ends in
    /// `.toml`.
    pub fn find(name: &str) -> Result<(RawProfile, PathBuf), ProfileError> {
        if name.ends_with(".toml") {
            let path = PathBuf::from(name);
            let text = std::fs::read_to_string(&path).map_err(|source| ProfileError::Io {
                path: path.clone(),
                source,
            })?;
            return Ok((Self::parse(&text, &path)?, path));
        }
        let Some((_, text)) = BUILT_IN.iter().find(|(known, _)| *known == name) else {
            return Err(ProfileError::Unknown {
                name: name.to_string(),
                known: BUILT_IN.map(|(n, _)| n).join(", "),
            });
        };
        let path = PathBuf::from(format!("robots/{name}.toml"));
        Ok((Self::parse(text, &path)?, path))
    }

    /// Parses profile text; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<RawProfile, ProfileError> {
        toml::from_str(text).map_err(|source| ProfileError::Toml {
            path: path.to_path_buf(),
            source: Box::new(source),
        })
    }

    /// Loads `urdf` (the text, when given, else the file) and resolves
    /// every name; `path` is the profile's, for errors.
    pub fn resolve(
        &self,
        path: &Path,
        urdf: &Path,
        urdf_text: Option<&str>,
    ) -> Result<Profile, ProfileError> {
        let invalid = |message: String| ProfileError::Invalid {
            path: path.to_path_buf(),
            message,
        };
        if !(self.max_velocity_rad_s.is_finite() && self.max_velocity_rad_s > 0.0) {
            return Err(invalid(format!(
                "max_velocity_rad_s = {} must be positive",
                self.max_velocity_rad_s
            )));
        }
        let mut links: Vec<(&str, String)> = Vec::new();
        for (side, arm) in [("left", &self.left), ("right", &self.right)] {
            for (role, link) in [
                ("shoulder", &arm.shoulder),
                ("elbow", &arm.elbow),
                ("wrist", &arm.wrist),
                ("palm", &arm.palm),
            ] {
                links.push((link, format!("the {side} {role}")));
            }
        }
        for capsule in &self.capsules {
            for point in [&capsule.a, &capsule.b] {
                links.push((&point.link, format!("an end of capsule `{}`", capsule.name)));
            }
        }
        let variables: Vec<&str> = self
            .left
            .joints
            .iter()
            .chain(&self.right.joints)
            .map(String::as_str)
            .collect();
        if let Some(twice) = variables
            .iter()
            .enumerate()
            .find(|(i, v)| variables[..*i].contains(v))
        {
            return Err(invalid(format!("joint `{}` is listed twice", twice.1)));
        }
        let kinematics = match urdf_text {
            Some(text) => Kinematics::from_urdf_str(text, urdf, &self.base, &links, &variables)?,
            None => Kinematics::from_urdf(urdf, &self.base, &links, &variables)?,
        };
        let velocity = kinematics
            .variables()
            .iter()
            .map(|v| {
                v.velocity
                    .map_or(self.max_velocity_rad_s, |u| u.min(self.max_velocity_rad_s))
            })
            .collect();
        let mut neutral: Vec<f64> = vec![0.0; variables.len()];
        for (joint, value) in &self.posture {
            let Some(i) = variables.iter().position(|v| v == joint) else {
                return Err(invalid(format!(
                    "posture names `{joint}`, which is not an arm joint"
                )));
            };
            neutral[i] = *value;
        }
        for (q, v) in neutral.iter_mut().zip(kinematics.variables()) {
            *q = q.clamp(v.lower, v.upper);
        }
        let frame = |link: &str| kinematics.frame(link).expect("resolved links are kept");
        let mut poses = Vec::new();
        kinematics.forward(&neutral, &mut poses);
        let position = |link: &str| poses[frame(link)].translation;
        let mut first = 0;
        let arms = [&self.left, &self.right].map(|arm| {
            let joints: Vec<usize> = (first..first + arm.joints.len()).collect();
            first += arm.joints.len();
            Arm {
                shoulder: frame(&arm.shoulder),
                elbow: frame(&arm.elbow),
                wrist: frame(&arm.wrist),
                palm: frame(&arm.palm),
                palm_forward: Vector3::from(arm.palm_forward),
                palm_normal: Vector3::from(arm.palm_normal),
                joints,
                upper_m: (position(&arm.elbow) - position(&arm.shoulder)).norm(),
                fore_m: (position(&arm.wrist) - position(&arm.elbow)).norm(),
            }
        });
        for (side, arm) in Side::BOTH.iter().zip(&arms) {
            check_palm_axes(arm, *side).map_err(invalid)?;
            if arm.upper_m < 1e-3 || arm.fore_m < 1e-3 {
                return Err(invalid(format!(
                    "the {} arm has a segment shorter than 1 mm (upper {:.4} m, forearm {:.4} m): \
                     shoulder, elbow and wrist must be distinct points",
                    side.name(),
                    arm.upper_m,
                    arm.fore_m
                )));
            }
        }
        let [left, right] = &arms;
        let measured =
            (left.upper_m + left.fore_m + right.upper_m + right.fore_m) / 2.0 / ARM_LENGTH_M;
        let scale = self.scale.unwrap_or(measured);
        if !(scale.is_finite() && scale > 0.0) {
            return Err(invalid(format!("scale {scale} must be positive")));
        }
        let workspace_origin_m = match self.workspace_origin_m {
            Some(origin) => Vector3::from(origin),
            None => {
                let mid =
                    (poses[left.shoulder].translation + poses[right.shoulder].translation) / 2.0;
                mid - Vector3::z() * (scale * HUMAN_SPINE_M)
            }
        };
        let mut capsules = Vec::new();
        for raw in &self.capsules {
            if !(raw.radius_m.is_finite() && raw.radius_m >= 0.0) {
                return Err(invalid(format!(
                    "capsule `{}`: radius_m {} must be ≥ 0",
                    raw.name, raw.radius_m
                )));
            }
            let point = |p: &RawPoint| Point {
                frame: frame(&p.link),
                offset_m: Vector3::from(p.offset_m),
            };
            capsules.push(Capsule {
                name: raw.name.clone(),
                a: point(&raw.a),
                b: point(&raw.b),
                radius_m: raw.radius_m,
            });
        }
        let capsule = |name: &str| {
            capsules
                .iter()
                .position(|c| c.name == name)
                .ok_or_else(|| invalid(format!("collision pair names no capsule `{name}`")))
        };
        let collisions = self
            .collisions
            .iter()
            .map(|[a, b]| Ok((capsule(a)?, capsule(b)?)))
            .collect::<Result<Vec<_>, ProfileError>>()?;
        self.settings.check().map_err(invalid)?;
        Ok(Profile {
            name: self.name.clone(),
            urdf: urdf.to_path_buf(),
            kinematics,
            arms,
            velocity,
            neutral,
            scale,
            workspace_origin_m,
            capsules,
            collisions,
            settings: self.settings.clone(),
        })
    }
}

/// Palm axes must be unit (within 1e-6, so a typo is caught) and orthogonal.
fn check_palm_axes(arm: &Arm, side: Side) -> Result<(), String> {
    let (f, n) = (arm.palm_forward, arm.palm_normal);
    for (name, axis) in [("palm_forward", f), ("palm_normal", n)] {
        if (axis.norm() - 1.0).abs() > 1e-6 {
            return Err(format!(
                "{} {name} {:?} is not a unit vector",
                side.name(),
                axis.as_slice()
            ));
        }
    }
    if f.dot(&n).abs() > 1e-6 {
        return Err(format!(
            "{} palm_forward and palm_normal are not orthogonal",
            side.name()
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn demo_text() -> &'static str {
        BUILT_IN[0].1
    }

    fn resolve(text: &str) -> Result<Profile, ProfileError> {
        let path = Path::new("test.toml");
        RawProfile::parse(text, path)?.resolve(path, Path::new("demo.urdf"), Some(DEMO_URDF))
    }

    #[test]
    fn every_built_in_profile_parses() {
        for (name, text) in BUILT_IN {
            let raw = RawProfile::parse(text, Path::new(name)).unwrap();
            assert_eq!(raw.name, name);
            assert_eq!(raw.left.joints.len(), 7);
            assert_eq!(raw.right.joints.len(), 7);
            assert_eq!(raw.collisions.len(), 8);
        }
    }

    #[test]
    fn the_demo_robot_measures_its_own_arm() {
        let profile = resolve(demo_text()).unwrap();
        // Shoulder→elbow 0.30 m and elbow→wrist 0.27 m in the URDF, whatever
        // the neutral pose.
        for arm in &profile.arms {
            assert!((arm.upper_m - 0.30).abs() < 1e-12 && (arm.fore_m - 0.27).abs() < 1e-12);
        }
        assert!((profile.scale - 0.57 / 0.69).abs() < 1e-12);
        assert_eq!(profile.velocity, vec![6.0; 14]);
        let elbow = profile
            .kinematics
            .variables()
            .iter()
            .position(|v| v.name == "left_elbow_joint");
        assert_eq!(profile.neutral[elbow.unwrap()], -0.4);
    }

    #[test]
    fn profile_mistakes_are_errors_naming_the_file() {
        let message = |text: String| resolve(&text).unwrap_err().to_string();
        let typo = message(demo_text().replace("max_velocity_rad_s", "max_velocity"));
        assert!(
            typo.starts_with("test.toml: ") && typo.contains("unknown field `max_velocity`"),
            "{typo}"
        );
        assert_eq!(
            message(demo_text().replace(
                "palm_forward = [0.0, 0.0, -1.0]",
                "palm_forward = [0.0, 0.0, -2.0]"
            )),
            "test.toml: left palm_forward [0.0, 0.0, -2.0] is not a unit vector"
        );
        assert_eq!(
            message(demo_text().replace(
                "palm_normal = [0.0, 1.0, 0.0]",
                "palm_normal = [0.0, 0.0, 1.0]"
            )),
            "test.toml: left palm_forward and palm_normal are not orthogonal"
        );
        assert_eq!(
            message(demo_text().replace("\"right_elbow_joint\",", "\"left_elbow_joint\",")),
            "test.toml: joint `left_elbow_joint` is listed twice"
        );
        assert_eq!(
            message(
                demo_text().replace("[\"left_hand\", \"torso\"]", "[\"left_foot\", \"torso\"]")
            ),
            "test.toml: collision pair names no capsule `left_foot`"
        );
        assert_eq!(
            message(demo_text().replace("left_elbow_joint = -0.4", "left_knee = -0.4")),
            "test.toml: posture names `left_knee`, which is not an arm joint"
        );
        assert_eq!(
            message(demo_text().replace("max_velocity_rad_s = 6.0", "max_velocity_rad_s = 0.0")),
            "test.toml: max_velocity_rad_s = 0 must be positive"
        );
        assert_eq!(
            message(format!("{}\n[settings]\ndamping = -1.0\n", demo_text())),
            "test.toml: settings.damping = -1 must be finite and ≥ 0"
        );
    }
}
