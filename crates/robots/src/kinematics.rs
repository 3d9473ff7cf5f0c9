//! Robot kinematics from a URDF: the links a retargeting profile names, the
//! joints between them and the profile's base link, forward kinematics of
//! those links and the Jacobians of points on them, all in the base link's
//! frame.
//!
//! Only the part of the tree between the base and the named links is kept.
//! Movable joints on those paths that are not variables stay at zero (a G1's
//! waist when the base is its torso is not on any path; a joint that is, and
//! that the profile does not list, is frozen). URDF conventions: a joint's
//! child frame is `parent · origin(xyz, rpy) · motion(q)`, rpy is fixed-axis
//! roll-pitch-yaw (R = Rz·Ry·Rx), the axis is in the joint frame.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Rotation3, Unit, Vector3};

use gestadapt_formats::limits::{limits, LimitError};

/// Why a URDF cannot serve a profile.
#[derive(Debug, thiserror::Error)]
pub enum KinematicsError {
    #[error("{path}: cannot read the URDF: {message}")]
    Read { path: PathBuf, message: String },
    #[error("{path}: no link `{link}` (the profile names it as {role})")]
    NoLink {
        path: PathBuf,
        link: String,
        role: String,
    },
    #[error("{path}: no joint `{joint}` (the profile lists it as a variable)")]
    NoJoint { path: PathBuf, joint: String },
    #[error("{path}: link `{link}` is not below the base link `{base}`")]
    NotBelowBase {
        path: PathBuf,
        link: String,
        base: String,
    },
    #[error("{path}: joint `{joint}` is not between the base `{base}` and any profile link")]
    VariableOffPath {
        path: PathBuf,
        joint: String,
        base: String,
    },
    #[error("{path}: joint `{joint}` is {kind}; only revolute, continuous, prismatic and fixed joints can be on an arm")]
    UnsupportedJoint {
        path: PathBuf,
        joint: String,
        kind: String,
    },
    #[error("{path}: joint `{joint}`: {message}")]
    BadJoint {
        path: PathBuf,
        joint: String,
        message: String,
    },
    #[error("{path}: link `{link}` is the child of two joints")]
    TwoParents { path: PathBuf, link: String },
    #[error("{path}: joint `{joint}` names {end} link `{link}`, which the URDF does not define")]
    UndefinedLink {
        path: PathBuf,
        joint: String,
        /// `parent` or `child`.
        end: &'static str,
        link: String,
    },
    #[error("{path}: joint `{joint}` closes a loop of joints ({cycle}) through link `{link}`; a URDF's joints must form a tree")]
    Loop {
        path: PathBuf,
        joint: String,
        /// The child link of `joint`, which is also its ancestor.
        link: String,
        /// The joints of the loop, from `joint` up, joined by ` → `.
        cycle: String,
    },
    #[error("{path}: joint `{joint}`: {field} {value} is not finite")]
    NonFinite {
        path: PathBuf,
        joint: String,
        /// The URDF attribute, e.g. `origin xyz` or `limit upper`.
        field: &'static str,
        value: String,
    },
    #[error("{path}: {source}")]
    TooLarge { path: PathBuf, source: LimitError },
    #[error("{path}: {count} variables; at most 64 are supported")]
    TooManyVariables { path: PathBuf, count: usize },
}

/// A rigid transform: `x ↦ rotation · x + translation`, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub rotation: Matrix3<f64>,
    pub translation: Vector3<f64>,
}

impl Pose {
    pub const IDENTITY: Pose = Pose {
        rotation: Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        translation: Vector3::new(0.0, 0.0, 0.0),
    };

    /// `self · other`.
    pub fn compose(&self, other: &Pose) -> Pose {
        Pose {
            rotation: self.rotation * other.rotation,
            translation: self.rotation * other.translation + self.translation,
        }
    }

    /// The image of a point given in this pose's local frame.
    pub fn apply(&self, point: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * point + self.translation
    }
}

/// A joint the retargeting moves.
#[derive(Debug, Clone, PartialEq)]
pub struct Variable {
    pub name: String,
    /// Range from the URDF (radians, or metres for a prismatic joint);
    /// ±∞ for a continuous joint.
    pub lower: f64,
    pub upper: f64,
    /// The URDF's velocity limit (rad/s or m/s), `None` where it gives none.
    pub velocity: Option<f64>,
    pub prismatic: bool,
}

#[derive(Debug, Clone, Copy)]
enum Motion {
    Fixed,
    Revolute { axis: Vector3<f64>, variable: usize },
    Prismatic { axis: Vector3<f64>, variable: usize },
}

/// One kept link: its parent among the kept frames (the base has none), the
/// fixed transform of the joint that leads to it, and that joint's motion.
#[derive(Debug, Clone)]
struct Frame {
    parent: Option<usize>,
    origin: Pose,
    motion: Motion,
    /// Bit j set: variable j moves this frame.
    depends: u64,
}

/// The kinematic tree between a base link and the links a profile names.
#[derive(Debug, Clone)]
pub struct Kinematics {
    frames: Vec<Frame>,
    names: HashMap<String, usize>,
    variables: Vec<Variable>,
    /// The frame each variable's joint moves (its child link).
    variable_frame: Vec<usize>,
}

/// Index of a kept link in [`Kinematics::forward`]'s output.
pub type FrameId = usize;

impl Kinematics {
    /// Reads `path` and keeps the tree from `base` to `links` (each with the
    /// role it plays, for error messages); `variables` are joint names in
    /// the order of the configuration vector.
    pub fn from_urdf(
        path: &Path,
        base: &str,
        links: &[(&str, String)],
        variables: &[&str],
    ) -> Result<Kinematics, KinematicsError> {
        let text = std::fs::read_to_string(path).map_err(|e| KinematicsError::Read {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        Self::from_urdf_str(&text, path, base, links, variables)
    }

    /// As [`Kinematics::from_urdf`], from URDF text; `path` names it in errors.
    pub fn from_urdf_str(
        text: &str,
        path: &Path,
        base: &str,
        links: &[(&str, String)],
        variables: &[&str],
    ) -> Result<Kinematics, KinematicsError> {
        let robot = urdf_rs::read_from_string(text).map_err(|e| KinematicsError::Read {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        Builder::new(&robot, path)?.build(base, links, variables)
    }

    /// The variables, in configuration order.
    pub fn variables(&self) -> &[Variable] {
        &self.variables
    }

    /// The kept frame of a link.
    pub fn frame(&self, link: &str) -> Option<FrameId> {
        self.names.get(link).copied()
    }

    /// Number of kept frames.
    pub fn frame_count(&self) -> usize {
        self.frames.len()
    }

    /// Poses of every kept frame in the base frame at configuration `q`
    /// (one value per variable), written into `poses`.
    pub fn forward(&self, q: &[f64], poses: &mut Vec<Pose>) {
        assert_eq!(q.len(), self.variables.len(), "one value per variable");
        poses.clear();
        for frame in &self.frames {
            let local = match frame.motion {
                Motion::Fixed => frame.origin,
                Motion::Revolute { axis, variable } => {
                    let turn = Rotation3::from_axis_angle(&Unit::new_unchecked(axis), q[variable]);
                    Pose {
                        rotation: frame.origin.rotation * turn.matrix(),
                        translation: frame.origin.translation,
                    }
                }
                Motion::Prismatic { axis, variable } => Pose {
                    rotation: frame.origin.rotation,
                    translation: frame.origin.translation
                        + frame.origin.rotation * axis * q[variable],
                },
            };
            let pose = match frame.parent {
                None => local,
                Some(parent) => poses[parent].compose(&local),
            };
            poses.push(pose);
        }
    }

    /// Jacobian of a point fixed to `frame` (given in the base frame, at the
    /// poses `forward` returned): column j = ∂point/∂q_j, in metres per unit
    /// of variable j. `out` gets one column per variable.
    pub fn point_jacobian(
        &self,
        poses: &[Pose],
        frame: FrameId,
        point: &Vector3<f64>,
        out: &mut [Vector3<f64>],
    ) {
        out.fill(Vector3::zeros());
        for j in self.moving(frame) {
            let (axis, origin, prismatic) = self.joint_axis(poses, j);
            out[j] = if prismatic {
                axis
            } else {
                axis.cross(&(point - origin))
            };
        }
    }

    /// Angular Jacobian of `frame`: column j = the frame's angular velocity
    /// per unit rate of variable j, in the base frame.
    pub fn angular_jacobian(&self, poses: &[Pose], frame: FrameId, out: &mut [Vector3<f64>]) {
        out.fill(Vector3::zeros());
        for j in self.moving(frame) {
            let (axis, _, prismatic) = self.joint_axis(poses, j);
            if !prismatic {
                out[j] = axis;
            }
        }
    }

    /// The variables that move `frame`.
    fn moving(&self, frame: FrameId) -> impl Iterator<Item = usize> {
        let depends = self.frames[frame].depends;
        (0..self.variables.len()).filter(move |&j| depends & (1 << j) != 0)
    }

    /// World axis, world anchor and kind of variable `j`'s joint. The axis
    /// is fixed in the child frame, so the child's rotation carries it.
    fn joint_axis(&self, poses: &[Pose], j: usize) -> (Vector3<f64>, Vector3<f64>, bool) {
        let child = self.variable_frame[j];
        let pose = &poses[child];
        match self.frames[child].motion {
            Motion::Revolute { axis, .. } => (pose.rotation * axis, pose.translation, false),
            Motion::Prismatic { axis, .. } => (pose.rotation * axis, pose.translation, true),
            Motion::Fixed => unreachable!("a variable's frame has a moving joint"),
        }
    }
}

/// The URDF's joints indexed by child link, for walking up from a link.
struct Builder<'a> {
    path: &'a Path,
    links: HashMap<&'a str, ()>,
    parent_joint: HashMap<&'a str, &'a urdf_rs::Joint>,
}

impl<'a> Builder<'a> {
    fn new(robot: &'a urdf_rs::Robot, path: &'a Path) -> Result<Builder<'a>, KinematicsError> {
        let too_large = |source| KinematicsError::TooLarge {
            path: path.to_path_buf(),
            source,
        };
        let caps = limits();
        caps.check_joints("the URDF's joint count", robot.joints.len())
            .map_err(too_large)?;
        caps.check_joints("the URDF's link count", robot.links.len())
            .map_err(too_large)?;
        for joint in &robot.joints {
            check_finite(joint, path)?;
        }
        let mut parent_joint = HashMap::new();
        for joint in &robot.joints {
            if parent_joint
                .insert(joint.child.link.as_str(), joint)
                .is_some()
            {
                return Err(KinematicsError::TwoParents {
                    path: path.to_path_buf(),
                    link: joint.child.link.clone(),
                });
            }
        }
        let links: HashMap<&str, ()> = robot.links.iter().map(|l| (l.name.as_str(), ())).collect();
        for joint in &robot.joints {
            for (end, link) in [("parent", &joint.parent.link), ("child", &joint.child.link)] {
                if !links.contains_key(link.as_str()) {
                    return Err(KinematicsError::UndefinedLink {
                        path: path.to_path_buf(),
                        joint: joint.name.clone(),
                        end,
                        link: link.clone(),
                    });
                }
            }
        }
        check_tree(&robot.joints, &parent_joint, path)?;
        Ok(Builder {
            path,
            links,
            parent_joint,
        })
    }

    /// Joints from `base` down to `link`, base side first.
    fn path_to(&self, base: &str, link: &str) -> Result<Vec<&'a urdf_rs::Joint>, KinematicsError> {
        let mut joints = Vec::new();
        let mut at = link;
        while at != base {
            match self.parent_joint.get(at) {
                Some(joint) => {
                    joints.push(*joint);
                    at = joint.parent.link.as_str();
                }
                None => {
                    return Err(KinematicsError::NotBelowBase {
                        path: self.path.to_path_buf(),
                        link: link.to_string(),
                        base: base.to_string(),
                    })
                }
            }
            if joints.len() > self.parent_joint.len() {
                // A cycle in the joint graph, which `check_tree` refuses
                // first; kept so that the walk always ends.
                return Err(KinematicsError::NotBelowBase {
                    path: self.path.to_path_buf(),
                    link: link.to_string(),
                    base: base.to_string(),
                });
            }
        }
        joints.reverse();
        Ok(joints)
    }

    fn build(
        &self,
        base: &str,
        links: &[(&str, String)],
        variables: &[&str],
    ) -> Result<Kinematics, KinematicsError> {
        let path = self.path.to_path_buf();
        if !self.links.contains_key(base) {
            return Err(KinematicsError::NoLink {
                path,
                link: base.to_string(),
                role: "the base".into(),
            });
        }
        if variables.len() > 64 {
            return Err(KinematicsError::TooManyVariables {
                path,
                count: variables.len(),
            });
        }
        let variable_index: HashMap<&str, usize> =
            variables.iter().enumerate().map(|(i, v)| (*v, i)).collect();
        let mut frames = vec![Frame {
            parent: None,
            origin: Pose::IDENTITY,
            motion: Motion::Fixed,
            depends: 0,
        }];
        let mut names = HashMap::from([(base.to_string(), 0)]);
        let mut slots: Vec<Option<(Variable, usize)>> = vec![None; variables.len()];
        for (link, role) in links {
            if !self.links.contains_key(link) {
                return Err(KinematicsError::NoLink {
                    path,
                    link: link.to_string(),
                    role: role.clone(),
                });
            }
            let mut parent = 0;
            for joint in self.path_to(base, link)? {
                let child = joint.child.link.as_str();
                if let Some(&known) = names.get(child) {
                    parent = known;
                    continue;
                }
                let (motion, variable) = self.motion(joint, &variable_index)?;
                let mut depends = frames[parent].depends;
                if let Some(j) = variable {
                    depends |= 1 << j;
                }
                frames.push(Frame {
                    parent: Some(parent),
                    origin: origin(joint),
                    motion,
                    depends,
                });
                parent = frames.len() - 1;
                names.insert(child.to_string(), parent);
                if let Some(j) = variable {
                    slots[j] = Some((self.variable(joint)?, parent));
                }
            }
        }
        let mut kept = Vec::with_capacity(variables.len());
        let mut variable_frame = Vec::with_capacity(variables.len());
        for (name, slot) in variables.iter().zip(slots) {
            match slot {
                Some((variable, frame)) => {
                    kept.push(variable);
                    variable_frame.push(frame);
                }
                None if self.parent_joint.values().any(|j| j.name == *name) => {
                    return Err(KinematicsError::VariableOffPath {
                        path,
                        joint: name.to_string(),
                        base: base.to_string(),
                    })
                }
                None => {
                    return Err(KinematicsError::NoJoint {
                        path,
                        joint: name.to_string(),
                    })
                }
            }
        }
        Ok(Kinematics {
            frames,
            names,
            variables: kept,
            variable_frame,
        })
    }

    /// The motion of a joint on a kept path: a variable's own, or fixed for
    /// a fixed joint and a movable one the profile does not list.
    fn motion(
        &self,
        joint: &urdf_rs::Joint,
        variables: &HashMap<&str, usize>,
    ) -> Result<(Motion, Option<usize>), KinematicsError> {
        use urdf_rs::JointType;
        let variable = variables.get(joint.name.as_str()).copied();
        let kind = match joint.joint_type {
            JointType::Fixed => return Ok((Motion::Fixed, None)),
            JointType::Revolute | JointType::Continuous => false,
            JointType::Prismatic => true,
            JointType::Floating | JointType::Planar | JointType::Spherical => {
                return Err(KinematicsError::UnsupportedJoint {
                    path: self.path.to_path_buf(),
                    joint: joint.name.clone(),
                    kind: format!("{:?}", joint.joint_type).to_lowercase(),
                })
            }
        };
        let Some(variable) = variable else {
            return Ok((Motion::Fixed, None));
        };
        let axis = Vector3::from(*joint.axis.xyz);
        let norm = axis.norm();
        if !(norm.is_finite() && norm > 1e-9) {
            return Err(KinematicsError::BadJoint {
                path: self.path.to_path_buf(),
                joint: joint.name.clone(),
                message: format!("axis {:?} has no direction", *joint.axis.xyz),
            });
        }
        let axis = axis / norm;
        let motion = if kind {
            Motion::Prismatic { axis, variable }
        } else {
            Motion::Revolute { axis, variable }
        };
        Ok((motion, Some(variable)))
    }
}

impl Builder<'_> {
    /// A variable's name, range and velocity limit; a range that is empty
    /// or not a number is an error.
    fn variable(&self, joint: &urdf_rs::Joint) -> Result<Variable, KinematicsError> {
        let limit = &joint.limit;
        let (lower, upper) = if joint.joint_type == urdf_rs::JointType::Continuous {
            (f64::NEG_INFINITY, f64::INFINITY)
        } else {
            (limit.lower, limit.upper)
        };
        if lower.is_nan() || upper.is_nan() || lower > upper {
            return Err(KinematicsError::BadJoint {
                path: self.path.to_path_buf(),
                joint: joint.name.clone(),
                message: format!("limits lower {lower} > upper {upper}"),
            });
        }
        Ok(Variable {
            name: joint.name.clone(),
            lower,
            upper,
            velocity: (limit.velocity.is_finite() && limit.velocity > 0.0)
                .then_some(limit.velocity),
            prismatic: joint.joint_type == urdf_rs::JointType::Prismatic,
        })
    }
}

/// Every number of a joint's origin, axis and limit is finite: a NaN would
/// otherwise surface far from its cause (as a NaN scale or trajectory).
fn check_finite(joint: &urdf_rs::Joint, path: &Path) -> Result<(), KinematicsError> {
    let limit = &joint.limit;
    let vectors: [(&'static str, [f64; 3]); 3] = [
        ("origin xyz", *joint.origin.xyz),
        ("origin rpy", *joint.origin.rpy),
        ("axis xyz", *joint.axis.xyz),
    ];
    let scalars: [(&'static str, f64); 4] = [
        ("limit lower", limit.lower),
        ("limit upper", limit.upper),
        ("limit velocity", limit.velocity),
        ("limit effort", limit.effort),
    ];
    let bad = |field, value| KinematicsError::NonFinite {
        path: path.to_path_buf(),
        joint: joint.name.clone(),
        field,
        value,
    };
    for (field, v) in vectors {
        if !v.iter().all(|x| x.is_finite()) {
            return Err(bad(field, format!("{v:?}")));
        }
    }
    for (field, v) in scalars {
        if !v.is_finite() {
            return Err(bad(field, v.to_string()));
        }
    }
    Ok(())
}

/// No joint closes a loop. Each link has at most one parent joint
/// (`parent_joint`, by child link), so a loop is a walk up from some link
/// that comes back to a link it passed; each link is walked over once.
fn check_tree(
    joints: &[urdf_rs::Joint],
    parent_joint: &HashMap<&str, &urdf_rs::Joint>,
    path: &Path,
) -> Result<(), KinematicsError> {
    // 1: on the walk now under way; 2: known to reach a root.
    let mut state: HashMap<&str, u8> = HashMap::with_capacity(joints.len() * 2);
    for joint in joints {
        let mut walk = Vec::new();
        let mut at = joint.child.link.as_str();
        loop {
            match state.get(at) {
                Some(2) => break,
                Some(_) => {
                    let from = walk.iter().position(|l| *l == at).unwrap_or(0);
                    let cycle: Vec<&str> = walk[from..]
                        .iter()
                        .map(|l| parent_joint[l].name.as_str())
                        .collect();
                    return Err(KinematicsError::Loop {
                        path: path.to_path_buf(),
                        joint: cycle[0].to_string(),
                        link: at.to_string(),
                        cycle: cycle.join(" → "),
                    });
                }
                None => {}
            }
            state.insert(at, 1);
            walk.push(at);
            match parent_joint.get(at) {
                Some(up) => at = up.parent.link.as_str(),
                None => break,
            }
        }
        for link in walk {
            state.insert(link, 2);
        }
    }
    Ok(())
}

/// The transform of a joint's `<origin>`.
fn origin(joint: &urdf_rs::Joint) -> Pose {
    let [roll, pitch, yaw] = *joint.origin.rpy;
    Pose {
        rotation: *Rotation3::from_euler_angles(roll, pitch, yaw).matrix(),
        translation: Vector3::from(*joint.origin.xyz),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A planar two-link arm on a base, a prismatic slider, and a fixed tip.
    const ARM: &str = r#"<robot name="arm">
      <link name="base"/><link name="upper"/><link name="fore"/><link name="tip"/>
      <link name="slider"/><link name="floater"/><link name="elsewhere"/>
      <joint name="shoulder" type="revolute">
        <origin xyz="0 0 0.1"/><parent link="base"/><child link="upper"/>
        <axis xyz="0 0 2"/><limit lower="-2" upper="2" velocity="3"/>
      </joint>
      <joint name="elbow" type="continuous">
        <origin xyz="0.3 0 0"/><parent link="upper"/><child link="fore"/>
        <axis xyz="0 0 1"/>
      </joint>
      <joint name="hand" type="fixed">
        <origin xyz="0.2 0 0" rpy="0 0 1.5707963267948966"/><parent link="fore"/><child link="tip"/>
      </joint>
      <joint name="slide" type="prismatic">
        <origin xyz="0 0 0" rpy="0.3 -0.2 0.5"/><parent link="tip"/><child link="slider"/>
        <axis xyz="1 0 0"/><limit lower="0" upper="0.1" velocity="1"/>
      </joint>
      <joint name="free" type="floating">
        <parent link="slider"/><child link="floater"/>
      </joint>
      <joint name="other" type="revolute">
        <parent link="base"/><child link="elsewhere"/><axis xyz="1 0 0"/>
        <limit lower="-1" upper="1" velocity="1"/>
      </joint>
    </robot>"#;

    fn arm(links: &[&str], variables: &[&str]) -> Result<Kinematics, KinematicsError> {
        let links: Vec<(&str, String)> = links.iter().map(|l| (*l, format!("`{l}`"))).collect();
        Kinematics::from_urdf_str(ARM, Path::new("arm.urdf"), "base", &links, variables)
    }

    #[test]
    fn planar_arm_forward_kinematics_is_the_textbook_one() {
        let kin = arm(&["tip", "slider"], &["shoulder", "elbow", "slide"]).unwrap();
        let (a, b, d) = (0.4, -1.1, 0.05);
        let mut poses = Vec::new();
        kin.forward(&[a, b, d], &mut poses);
        let tip = poses[kin.frame("tip").unwrap()];
        // x = 0.3 cos a + 0.2 cos(a + b), y likewise with sin, z = 0.1.
        let expected = Vector3::new(
            0.3 * a.cos() + 0.2 * (a + b).cos(),
            0.3 * a.sin() + 0.2 * (a + b).sin(),
            0.1,
        );
        assert!((tip.translation - expected).norm() < 1e-12);
        let turn =
            Rotation3::from_axis_angle(&Vector3::z_axis(), a + b + std::f64::consts::FRAC_PI_2);
        assert!((tip.rotation - turn.matrix()).norm() < 1e-12);
        // The slider moves d along its own x, whose frame is rpy (0.3,
        // -0.2, 0.5) = Rz(0.5)·Ry(-0.2)·Rx(0.3) off the tip's.
        let slider = poses[kin.frame("slider").unwrap()];
        let rpy = Rotation3::from_axis_angle(&Vector3::z_axis(), 0.5)
            * Rotation3::from_axis_angle(&Vector3::y_axis(), -0.2)
            * Rotation3::from_axis_angle(&Vector3::x_axis(), 0.3);
        assert!((slider.rotation - tip.rotation * rpy.matrix()).norm() < 1e-12);
        let moved = tip.translation + slider.rotation * Vector3::x() * d;
        assert!((slider.translation - moved).norm() < 1e-12);
        // Limits: the axis (0 0 2) is normalised; continuous is unbounded.
        let v = kin.variables();
        assert_eq!(
            (v[0].lower, v[0].upper, v[0].velocity),
            (-2.0, 2.0, Some(3.0))
        );
        assert_eq!((v[1].lower, v[1].upper), (f64::NEG_INFINITY, f64::INFINITY));
        assert!(v[2].prismatic && !v[0].prismatic);
    }

    #[test]
    fn jacobian_columns_are_axis_cross_lever_and_axis() {
        let kin = arm(&["tip", "slider"], &["shoulder", "elbow", "slide"]).unwrap();
        let mut poses = Vec::new();
        kin.forward(&[0.4, -1.1, 0.05], &mut poses);
        let tip = kin.frame("tip").unwrap();
        let point = poses[tip].translation;
        let mut linear = vec![Vector3::zeros(); 3];
        kin.point_jacobian(&poses, tip, &point, &mut linear);
        // Shoulder: z × (p − (0, 0, 0.1)); the tip does not move with the slider.
        let lever = point - Vector3::new(0.0, 0.0, 0.1);
        assert!((linear[0] - Vector3::z().cross(&lever)).norm() < 1e-12);
        assert_eq!(linear[2], Vector3::zeros());
        let slider = kin.frame("slider").unwrap();
        kin.point_jacobian(&poses, slider, &poses[slider].translation, &mut linear);
        assert!((linear[2] - poses[slider].rotation * Vector3::x()).norm() < 1e-12);
        let mut angular = vec![Vector3::zeros(); 3];
        kin.angular_jacobian(&poses, slider, &mut angular);
        assert_eq!(angular, vec![Vector3::z(), Vector3::z(), Vector3::zeros()]);
    }

    #[test]
    fn a_joint_left_out_of_the_variables_is_frozen_at_zero() {
        let kin = arm(&["tip"], &["shoulder"]).unwrap();
        let mut poses = Vec::new();
        kin.forward(&[0.0], &mut poses);
        let tip = poses[kin.frame("tip").unwrap()];
        assert!((tip.translation - Vector3::new(0.5, 0.0, 0.1)).norm() < 1e-12);
    }

    #[test]
    fn errors_name_the_file_the_link_and_the_joint() {
        let message = |r: Result<Kinematics, KinematicsError>| r.unwrap_err().to_string();
        assert_eq!(
            message(arm(&["hand"], &[])),
            "arm.urdf: no link `hand` (the profile names it as `hand`)"
        );
        assert_eq!(
            message(arm(&["tip"], &["wrist"])),
            "arm.urdf: no joint `wrist` (the profile lists it as a variable)"
        );
        assert_eq!(
            message(arm(&["tip"], &["other"])),
            "arm.urdf: joint `other` is not between the base `base` and any profile link"
        );
        assert_eq!(
            message(arm(&["floater"], &[])),
            "arm.urdf: joint `free` is floating; only revolute, continuous, prismatic and fixed joints can be on an arm"
        );
        let links = [("base", "the base".to_string())];
        let upside_down = Kinematics::from_urdf_str(ARM, Path::new("arm.urdf"), "tip", &links, &[]);
        assert_eq!(
            message(upside_down),
            "arm.urdf: link `base` is not below the base link `tip`"
        );
        let bad_axis = ARM.replace(r#"<axis xyz="0 0 1"/>"#, r#"<axis xyz="0 0 0"/>"#);
        let links = [("fore", "x".to_string())];
        let zero =
            Kinematics::from_urdf_str(&bad_axis, Path::new("arm.urdf"), "base", &links, &["elbow"]);
        assert_eq!(
            message(zero),
            "arm.urdf: joint `elbow`: axis [0.0, 0.0, 0.0] has no direction"
        );
        let reversed = ARM.replace(r#"lower="-2" upper="2""#, r#"lower="2" upper="-2""#);
        let empty = Kinematics::from_urdf_str(
            &reversed,
            Path::new("arm.urdf"),
            "base",
            &links,
            &["shoulder"],
        );
        assert_eq!(
            message(empty),
            "arm.urdf: joint `shoulder`: limits lower 2 > upper -2"
        );
        let broken =
            Kinematics::from_urdf_str("<robot>", Path::new("arm.urdf"), "base", &links, &[]);
        assert!(message(broken).starts_with("arm.urdf: cannot read the URDF: "));
    }

    /// `ARM` with `extra` added before its closing tag, resolved for the tip.
    fn arm_with(extra: &str) -> Result<Kinematics, KinematicsError> {
        let text = ARM.replace("</robot>", &format!("{extra}</robot>"));
        let links = [("tip", "the tip".to_string())];
        Kinematics::from_urdf_str(&text, Path::new("arm.urdf"), "base", &links, &["shoulder"])
    }

    #[test]
    fn a_loop_of_joints_is_refused_naming_the_file_the_joints_and_the_link() {
        // tip → base closes base → upper → fore → tip; the tip's own path
        // from the base is still there, so only a whole-tree check sees it.
        let looped =
            r#"<joint name="back" type="fixed"><parent link="tip"/><child link="base"/></joint>"#;
        assert_eq!(
            arm_with(looped).unwrap_err().to_string(),
            "arm.urdf: joint `shoulder` closes a loop of joints (shoulder → back → hand → elbow) \
             through link `upper`; a URDF's joints must form a tree"
        );
        // A joint that is its own parent, off every path the profile uses.
        let own = r#"<link name="x"/><joint name="self" type="fixed"><parent link="x"/><child link="x"/></joint>"#;
        assert_eq!(
            arm_with(own).unwrap_err().to_string(),
            "arm.urdf: joint `self` closes a loop of joints (self) through link `x`; \
             a URDF's joints must form a tree"
        );
    }

    #[test]
    fn a_joint_naming_an_undefined_link_is_refused() {
        let ghost =
            r#"<joint name="extra" type="fixed"><parent link="tip"/><child link="ghost"/></joint>"#;
        assert_eq!(
            arm_with(ghost).unwrap_err().to_string(),
            "arm.urdf: joint `extra` names child link `ghost`, which the URDF does not define"
        );
        let orphan = r#"<joint name="up" type="fixed"><parent link="sky"/><child link="elsewhere"/></joint>"#;
        // `elsewhere` already has a parent; a fresh child shows the parent end.
        let orphan = orphan.replace("elsewhere", "fresh");
        let text = format!(r#"<link name="fresh"/>{orphan}"#);
        assert_eq!(
            arm_with(&text).unwrap_err().to_string(),
            "arm.urdf: joint `up` names parent link `sky`, which the URDF does not define"
        );
    }

    #[test]
    fn a_non_finite_number_in_any_joint_is_refused_naming_the_joint_and_the_field() {
        let cases = [
            (
                r#"<origin xyz="0.3 0 0"/>"#,
                r#"<origin xyz="0.3 nan 0"/>"#,
                "joint `elbow`: origin xyz [0.3, NaN, 0.0] is not finite",
            ),
            (
                r#"rpy="0.3 -0.2 0.5""#,
                r#"rpy="0.3 inf 0.5""#,
                "joint `slide`: origin rpy [0.3, inf, 0.5] is not finite",
            ),
            (
                r#"<axis xyz="0 0 2"/>"#,
                r#"<axis xyz="0 NaN 2"/>"#,
                "joint `shoulder`: axis xyz [0.0, NaN, 2.0] is not finite",
            ),
            (
                r#"lower="-1" upper="1" velocity="1"/>
      </joint>
    </robot>"#,
                r#"lower="-1" upper="NaN" velocity="1"/>
      </joint>
    </robot>"#,
                "joint `other`: limit upper NaN is not finite",
            ),
            (
                r#"velocity="3""#,
                r#"velocity="-inf""#,
                "joint `shoulder`: limit velocity -inf is not finite",
            ),
        ];
        let links = [("tip", "the tip".to_string())];
        for (from, to, message) in cases {
            assert!(ARM.contains(from), "{from}");
            let text = ARM.replace(from, to);
            let e = Kinematics::from_urdf_str(&text, Path::new("arm.urdf"), "base", &links, &[])
                .unwrap_err();
            assert_eq!(e.to_string(), format!("arm.urdf: {message}"));
        }
    }

    #[test]
    fn a_urdf_with_more_joints_than_the_limit_is_refused() {
        let cap = limits().max_joints;
        let mut extra = String::new();
        for i in 0..cap {
            let parent = if i == 0 {
                "tip".to_string()
            } else {
                format!("l{}", i - 1)
            };
            extra.push_str(&format!(
                r#"<link name="l{i}"/><joint name="j{i}" type="fixed"><parent link="{parent}"/><child link="l{i}"/></joint>"#
            ));
        }
        assert_eq!(
            arm_with(&extra).unwrap_err().to_string(),
            format!(
                "arm.urdf: the URDF's joint count is {} joints, above the limit max_joints = \
                 {cap} (raise it with --limit max_joints=VALUE)",
                cap + 6
            )
        );
    }
}
