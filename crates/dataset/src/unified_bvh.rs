//! Writes motion of the unified 38-joint skeleton ([`crate::skeleton`]) as a
//! BVH file that any BVH reader opens and whose forward kinematics gives the
//! joint positions back.
//!
//! This module owns the BVH hierarchy of the unified skeleton, its rest pose
//! and the joint positions → channel values conversion.
//!
//! The hierarchy, in file order:
//!
//! - **Names.** Every unified joint keeps its unified name
//!   ([`bvh_joint_of`]). Twelve zero-length *link* joints ([`LINK_JOINTS`])
//!   are added where one unified joint has several children whose directions
//!   move independently, so that each child gets a rotation of its own:
//!   neck → `left_collar` → `left_shoulder` (and `right_collar`), and each
//!   wrist → `left_index0` → `left_index1` (`<side>_<finger>0` for the five
//!   fingers; the metacarpal's place in the hand).
//! - **Rest pose** ([`rest_pose`]): a T-pose facing +Z, +Y up, the subject's
//!   left at +X, every bone its canonical length. The spine points up (+Y),
//!   the shoulders and arms along ±X, the palms down. The finger bones of a
//!   finger all point along that finger's base direction (straight fingers),
//!   fanned in the horizontal plane on the left hand by +12° (index, toward
//!   +Z), 0° (middle), −12° (ring) and −24° (pinky) from +X; the thumb points
//!   along (1, −0.3, 1) normalised (forward and a little toward the palm).
//!   The right hand mirrors the left (x → −x).
//! - **Units.** OFFSETs and the root position are centimetres
//!   ([`CM_PER_M`]), as BVH viewers expect of human skeletons.
//! - **Root.** spine3 has the channels `Xposition Yposition Zposition
//!   Zrotation Xrotation Yrotation` and an OFFSET of 0; its position channels
//!   hold spine3's position, which is 0 in the unified frame
//!   ([`crate::features::decode`]'s output).
//! - **Rotations.** Every other joint has `Zrotation Xrotation Yrotation`
//!   (R = R_z · R_x · R_y, intrinsic, degrees; the convention of
//!   [`gestadapt_formats::bvh`]'s reader and of bvhio). Each finger tip (`*3`) ends in an
//!   End Site 1 cm along its rest direction.
//!
//! The rotation of each joint is expressed in its parent's accumulated
//! frame W_parent:
//!
//! - a joint with one child (or a link) turns the rest direction of the
//!   child's OFFSET onto the child's direction in the frame by the
//!   smallest angle (a swing, no twist);
//! - the neck, whose children are the two collars at its own position, takes
//!   the twist of the shoulder line about the spine: its frame has +Y along
//!   spine3→neck and +X along the right→left shoulder line made orthogonal
//!   to it, relative to that frame at rest;
//! - a wrist takes the palm frame ([`crate::features::palm_frame`],
//!   R = [f, n, f × n]) relative to the rest palm frame, so the BVH hand
//!   turns as the palm does; the finger links then aim the finger bases;
//! - a finger tip has no child to aim and stays unrotated.
//!
//! Bone directions come from the positions and bone lengths from
//! [`CANONICAL_LENGTH_M`], so forward kinematics gives the positions back for
//! frames whose bones have the canonical lengths (anything
//! [`crate::features::decode`] returns); other frames get their directions.
//! A bone of zero (or non-finite) length, or a degenerate shoulder line or
//! palm, keeps its parent's orientation (a degenerate palm aims the hand at
//! middle1 instead).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Rotation3, Unit, Vector3};

use crate::features::{palm_frame, Joints};
use crate::skeleton::{
    Side, CANONICAL_LENGTH_M, FINGER_MIDDLE, JOINT_COUNT, JOINT_NAMES, LEFT_ELBOW, LEFT_SHOULDER,
    LEFT_WRIST, NECK, PARENTS, RIGHT_ELBOW, RIGHT_SHOULDER, RIGHT_WRIST, SPINE3,
};
use gestadapt_formats::bvh::euler_deg;

/// Centimetres per metre: OFFSETs and positions are written in centimetres.
pub const CM_PER_M: f64 = 100.0;

/// The rotation channels of every joint, in composition order (0 = X,
/// 1 = Y, 2 = Z): `Zrotation Xrotation Yrotation`.
pub const ROTATION_ORDER: [usize; 3] = [2, 0, 1];

/// The zero-length joints added to the unified ones, in file order: per side
/// the collar (neck → shoulder) and one link per finger (wrist → finger1).
pub const LINK_JOINTS: [&str; 12] = [
    "left_collar",
    "left_index0",
    "left_middle0",
    "left_pinky0",
    "left_ring0",
    "left_thumb0",
    "right_collar",
    "right_index0",
    "right_middle0",
    "right_pinky0",
    "right_ring0",
    "right_thumb0",
];

/// Shoulder, elbow and wrist of each side.
const ARMS: [[usize; 3]; 2] = [
    [LEFT_SHOULDER, LEFT_ELBOW, LEFT_WRIST],
    [RIGHT_SHOULDER, RIGHT_ELBOW, RIGHT_WRIST],
];

/// Length of the End Site past each finger tip, in centimetres.
const END_SITE_CM: f64 = 1.0;

/// Decimals written for OFFSETs (cm), positions (cm) and angles (degrees):
/// rounding moves a joint by under 1e-8 m over the longest chain.
const DECIMALS: usize = 6;

/// A unified BVH file that cannot be written.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error("{}: no frames to write", path.display())]
    NoFrames { path: PathBuf },
    #[error("{}: frame rate {fps} fps is not a positive finite number", path.display())]
    FrameRate { path: PathBuf, fps: f64 },
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// The BVH joint name of a unified joint (its unified name), e.g.
/// `left_wrist`. Panics when `unified` is not below [`JOINT_COUNT`].
pub fn bvh_joint_of(unified: usize) -> &'static str {
    JOINT_NAMES[unified]
}

/// How a BVH joint's rotation follows the frame.
#[derive(Clone, Copy, Debug)]
enum Aim {
    /// Swing the rest direction of this unified joint's bone onto its
    /// direction in the frame.
    Child(usize),
    /// The shoulder line's twist about the spine (the neck).
    Girdle,
    /// The palm frame relative to the rest palm frame (a wrist).
    Palm(Side),
    /// Nothing to aim (a finger tip): no rotation.
    Tip,
}

/// One joint of the BVH hierarchy.
#[derive(Clone, Debug)]
struct Node {
    name: &'static str,
    /// Index of the parent node; parents precede children.
    parent: Option<usize>,
    /// OFFSET from the parent, in metres.
    offset_m: Vector3<f64>,
    aim: Aim,
    /// The End Site OFFSET, in metres, for finger tips.
    end_site_m: Option<Vector3<f64>>,
}

/// The rest direction of the bone ending at each unified joint (entry 0,
/// the root, unused), as the module doc gives them.
fn rest_directions() -> [Vector3<f64>; JOINT_COUNT] {
    let yawed = |deg: f64| {
        let (s, c) = deg.to_radians().sin_cos();
        Vector3::new(c, 0.0, s)
    };
    // Left hand, in the finger order of `FINGERS`.
    let fingers = [
        yawed(12.0),
        yawed(0.0),
        yawed(-24.0),
        yawed(-12.0),
        Vector3::new(1.0, -0.3, 1.0).normalize(),
    ];
    let mut directions = [Vector3::zeros(); JOINT_COUNT];
    directions[NECK] = Vector3::y();
    for side in Side::BOTH {
        let mirror = match side {
            Side::Left => Vector3::new(1.0, 1.0, 1.0),
            Side::Right => Vector3::new(-1.0, 1.0, 1.0),
        };
        for joint in ARMS[side as usize] {
            directions[joint] = mirror.component_mul(&Vector3::x());
        }
        for (finger, direction) in fingers.iter().enumerate() {
            for phalanx in 0..3 {
                directions[side.finger_joint(finger, phalanx)] = mirror.component_mul(direction);
            }
        }
    }
    directions
}

/// The rest pose the OFFSETs describe: every bone its canonical length along
/// its rest direction (module doc), spine3 at the origin, in metres. Every
/// rotation of this pose is 0.
pub fn rest_pose() -> Joints {
    let directions = rest_directions();
    let mut joints = [Vector3::zeros(); JOINT_COUNT];
    for j in 1..JOINT_COUNT {
        let parent = PARENTS[j].expect("every joint but spine3 has a parent");
        joints[j] = joints[parent] + directions[j] * CANONICAL_LENGTH_M[j];
    }
    joints
}

/// The hierarchy in file (depth-first) order.
fn hierarchy(rest: &[Vector3<f64>; JOINT_COUNT]) -> Vec<Node> {
    let mut nodes = Vec::with_capacity(JOINT_COUNT + LINK_JOINTS.len());
    let mut push = |name, parent, offset_m, aim, end_site_m| {
        nodes.push(Node {
            name,
            parent,
            offset_m,
            aim,
            end_site_m,
        });
        nodes.len() - 1
    };
    let bone = |j: usize| rest[j] * CANONICAL_LENGTH_M[j];
    let spine3 = push(
        JOINT_NAMES[SPINE3],
        None,
        Vector3::zeros(),
        Aim::Child(NECK),
        None,
    );
    let neck = push(
        JOINT_NAMES[NECK],
        Some(spine3),
        bone(NECK),
        Aim::Girdle,
        None,
    );
    for side in Side::BOTH {
        let links = &LINK_JOINTS[6 * side as usize..6 * side as usize + 6];
        let [shoulder, elbow, wrist] = ARMS[side as usize];
        let collar = push(
            links[0],
            Some(neck),
            Vector3::zeros(),
            Aim::Child(shoulder),
            None,
        );
        let at = push(
            JOINT_NAMES[shoulder],
            Some(collar),
            bone(shoulder),
            Aim::Child(elbow),
            None,
        );
        let at = push(
            JOINT_NAMES[elbow],
            Some(at),
            bone(elbow),
            Aim::Child(wrist),
            None,
        );
        let hand = push(
            JOINT_NAMES[wrist],
            Some(at),
            bone(wrist),
            Aim::Palm(side),
            None,
        );
        for (finger, &link) in links[1..].iter().enumerate() {
            let base = side.finger_joint(finger, 0);
            let mut at = push(link, Some(hand), Vector3::zeros(), Aim::Child(base), None);
            for j in base..base + 3 {
                let (aim, end_site_m) = if j < base + 2 {
                    (Aim::Child(j + 1), None)
                } else {
                    (Aim::Tip, Some(rest[j] * (END_SITE_CM / CM_PER_M)))
                };
                at = push(JOINT_NAMES[j], Some(at), bone(j), aim, end_site_m);
            }
        }
    }
    nodes
}

/// Unit direction of the bone ending at unified joint `child` in a frame,
/// or `None` when it has no length or is not finite.
fn direction(joints: &Joints, child: usize) -> Option<Vector3<f64>> {
    let parent = PARENTS[child].expect("directions are only taken for non-root joints");
    let v = joints[child] - joints[parent];
    let norm = v.norm();
    // Metres: a bone under a nanometre has no direction.
    (norm.is_finite() && norm > 1e-9).then(|| v / norm)
}

/// The smallest rotation turning unit `from` onto unit `to`.
fn swing(from: &Vector3<f64>, to: &Vector3<f64>) -> Rotation3<f64> {
    let cross = from.cross(to);
    let sin = cross.norm();
    let cos = from.dot(to);
    if sin > 1e-15 {
        // atan2 keeps small and near-half-turn angles accurate, where acos
        // of the dot product would not.
        Rotation3::from_axis_angle(&Unit::new_unchecked(cross / sin), sin.atan2(cos))
    } else if cos > 0.0 {
        Rotation3::identity()
    } else {
        // Opposite: half a turn about any axis perpendicular to `from`.
        let helper = if from.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        Rotation3::from_axis_angle(
            &Unit::new_normalize(from.cross(&helper)),
            std::f64::consts::PI,
        )
    }
}

/// The neck's frame: +Y along spine3→neck, +X along right→left shoulder
/// made orthogonal to it; `None` when the two are (nearly) parallel.
fn girdle_frame(joints: &Joints) -> Option<Matrix3<f64>> {
    let up = direction(joints, NECK)?;
    let across = joints[LEFT_SHOULDER] - joints[RIGHT_SHOULDER];
    let across = across - up * up.dot(&across);
    let norm = across.norm();
    // Relative to the ~0.44 m shoulder width: below this the line has no
    // direction about the spine.
    (norm.is_finite() && norm > 1e-9).then(|| {
        let x = across / norm;
        Matrix3::from_columns(&[x, up, x.cross(&up)])
    })
}

/// Everything a frame's channel values are computed from, made once.
struct Skeleton {
    nodes: Vec<Node>,
    rest: [Vector3<f64>; JOINT_COUNT],
    rest_girdle: Matrix3<f64>,
    rest_palm: [Matrix3<f64>; 2],
}

impl Skeleton {
    fn new() -> Skeleton {
        let rest = rest_directions();
        let pose = rest_pose();
        let palm = |side| palm_frame(&pose, side).expect("the rest palms are not degenerate");
        Skeleton {
            nodes: hierarchy(&rest),
            rest,
            rest_girdle: girdle_frame(&pose).expect("the rest shoulder line is across the spine"),
            rest_palm: [palm(Side::Left), palm(Side::Right)],
        }
    }

    /// Each node's rotation in its parent's frame, for one frame.
    fn local_rotations(
        &self,
        joints: &Joints,
        world: &mut Vec<Rotation3<f64>>,
        local: &mut Vec<Rotation3<f64>>,
    ) {
        world.clear();
        local.clear();
        for node in &self.nodes {
            let parent = node.parent.map_or_else(Rotation3::identity, |p| world[p]);
            let aim = |child: usize| {
                direction(joints, child)
                    .map(|d| parent * swing(&self.rest[child], &(parent.inverse() * d)))
            };
            let rotation = match node.aim {
                Aim::Child(child) => aim(child),
                Aim::Girdle => girdle_frame(joints)
                    .map(|g| Rotation3::from_matrix_unchecked(g * self.rest_girdle.transpose())),
                Aim::Palm(side) => palm_frame(joints, side)
                    .ok()
                    .map(|p| {
                        Rotation3::from_matrix_unchecked(
                            p * self.rest_palm[side as usize].transpose(),
                        )
                    })
                    .or_else(|| aim(side.finger_joint(FINGER_MIDDLE, 0))),
                Aim::Tip => None,
            }
            .unwrap_or(parent);
            local.push(parent.inverse() * rotation);
            world.push(rotation);
        }
    }

    fn header(&self, out: &mut String) {
        out.push_str("HIERARCHY\n");
        self.node(0, 0, out);
    }

    fn node(&self, k: usize, depth: usize, out: &mut String) {
        let node = &self.nodes[k];
        let indent = "\t".repeat(depth);
        let keyword = if node.parent.is_none() {
            "ROOT"
        } else {
            "JOINT"
        };
        let _ = writeln!(out, "{indent}{keyword} {}\n{indent}{{", node.name);
        offset_line(out, depth + 1, &node.offset_m);
        let channels = if node.parent.is_none() {
            "6 Xposition Yposition Zposition"
        } else {
            "3"
        };
        let _ = write!(out, "{indent}\tCHANNELS {channels}");
        for axis in ROTATION_ORDER {
            let _ = write!(out, " {}rotation", ["X", "Y", "Z"][axis]);
        }
        out.push('\n');
        for child in (k + 1..self.nodes.len()).filter(|&c| self.nodes[c].parent == Some(k)) {
            self.node(child, depth + 1, out);
        }
        if let Some(end_site) = &node.end_site_m {
            let _ = writeln!(out, "{indent}\tEnd Site\n{indent}\t{{");
            offset_line(out, depth + 2, end_site);
            let _ = writeln!(out, "{indent}\t}}");
        }
        let _ = writeln!(out, "{indent}}}");
    }
}

fn offset_line(out: &mut String, depth: usize, offset_m: &Vector3<f64>) {
    out.push_str(&"\t".repeat(depth));
    out.push_str("OFFSET");
    for v in offset_m.iter() {
        out.push(' ');
        push_number(out, v * CM_PER_M);
    }
    out.push('\n');
}

/// Appends `v` with [`DECIMALS`] decimals, trailing zeros dropped, and never
/// as "-0".
fn push_number(out: &mut String, v: f64) {
    let start = out.len();
    let _ = write!(out, "{v:.DECIMALS$}");
    if out[start..].contains('.') {
        let trimmed = out[start..]
            .trim_end_matches('0')
            .trim_end_matches('.')
            .len();
        out.truncate(start + trimmed);
    }
    if &out[start..] == "-0" {
        out.truncate(start);
        out.push('0');
    }
}

/// The whole BVH file for `frames` (unified joint positions in metres, as
/// [`crate::features::decode`] gives them) played at `fps` frames per
/// second (positive and finite; [`write`] checks): the hierarchy of the
/// module doc, then one data line per frame. Positions are reproduced by
/// the file's forward kinematics (in centimetres) for frames with canonical
/// bone lengths.
pub fn bvh_text(frames: &[Joints], fps: f64) -> String {
    let skeleton = Skeleton::new();
    let mut out = String::new();
    skeleton.header(&mut out);
    // Shortest round-trip float, so 1 / Frame Time gives `fps` back.
    let _ = write!(
        out,
        "MOTION\nFrames: {}\nFrame Time: {}\n",
        frames.len(),
        1.0 / fps
    );
    let (mut world, mut local) = (Vec::new(), Vec::new());
    for joints in frames {
        for (axis, v) in joints[SPINE3].iter().enumerate() {
            if axis > 0 {
                out.push(' ');
            }
            push_number(&mut out, v * CM_PER_M);
        }
        skeleton.local_rotations(joints, &mut world, &mut local);
        for rotation in &local {
            for angle in euler_deg(rotation.matrix(), ROTATION_ORDER) {
                out.push(' ');
                push_number(&mut out, angle);
            }
        }
        out.push('\n');
    }
    out
}

/// Writes [`bvh_text`] of `frames` to `path` atomically (a temporary file
/// beside it, then a rename).
///
/// Errors: no frames, a frame rate that is not positive and finite, or the
/// file system's error, each naming `path`.
pub fn write(path: &Path, frames: &[Joints], fps: f64) -> Result<(), ExportError> {
    if frames.is_empty() {
        return Err(ExportError::NoFrames {
            path: path.to_path_buf(),
        });
    }
    if !(fps.is_finite() && fps > 0.0) {
        return Err(ExportError::FrameRate {
            path: path.to_path_buf(),
            fps,
        });
    }
    gestadapt_formats::atomic::write(path, bvh_text(frames, fps).as_bytes()).map_err(|source| {
        ExportError::Io {
            path: path.to_path_buf(),
            source,
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::{decode, encode};
    use crate::rng::Rng;
    use gestadapt_formats::bvh::{BvhReader, Header, LocalPose, PoseScratch};

    fn random_unit(rng: &mut Rng) -> Vector3<f64> {
        loop {
            let v = Vector3::new(rng.uniform(), rng.uniform(), rng.uniform()) * 2.0
                - Vector3::repeat(1.0);
            let n = v.norm();
            if n > 1e-3 && n <= 1.0 {
                return v / n;
            }
        }
    }

    /// Frames through the 123-D round trip (canonical lengths): poses whose
    /// bones point anywhere, and poses near the rest pose with every bone
    /// turned by up to about 35°.
    fn frames(seed: u64, count: usize) -> Vec<Joints> {
        let mut rng = Rng::new(seed);
        let rest = rest_directions();
        let mut out = Vec::new();
        while out.len() < count {
            let wild = out.len() % 2 == 0;
            let mut joints = [Vector3::zeros(); JOINT_COUNT];
            for j in 1..JOINT_COUNT {
                let d = if wild {
                    random_unit(&mut rng)
                } else {
                    (rest[j] + random_unit(&mut rng) * 0.6 * rng.uniform()).normalize()
                };
                joints[j] = joints[PARENTS[j].unwrap()] + d * CANONICAL_LENGTH_M[j];
            }
            if let Ok(features) = encode(&joints) {
                out.push(decode(&features));
            }
        }
        out
    }

    /// Header and each frame's world positions (cm), through our reader.
    fn read_back(text: &str) -> (Header, Vec<Vec<Vector3<f64>>>) {
        let mut reader = BvhReader::new(text.as_bytes(), Path::new("unified.bvh")).unwrap();
        let header = reader.header().clone();
        let mut values = vec![0.0; header.channel_count];
        let mut pose = LocalPose::rest(&header);
        let mut scratch = PoseScratch::default();
        let mut out = Vec::new();
        while reader.read_frame(&mut values).unwrap() {
            pose.set_from_channels(&header, &values);
            let mut world = Vec::new();
            pose.world_positions(&header, &mut scratch, &mut world);
            out.push(world);
        }
        (header, out)
    }

    #[test]
    fn forward_kinematics_reproduces_the_joints() {
        let mut input = frames(0x5eed_b1a5, 400);
        input.push(rest_pose());
        // Away from the origin, spine3's position goes into the root channels.
        input.push(input[1].map(|p| p + Vector3::new(0.3, 1.2, -0.7)));
        let (header, output) = read_back(&bvh_text(&input, 15.0));
        assert_eq!(output.len(), input.len());
        assert_eq!(header.declared_fps(), Some(15.0));
        let mut worst = 0.0f64;
        for (f, (joints, world)) in input.iter().zip(&output).enumerate() {
            for (j, joint) in joints.iter().enumerate() {
                let k = header.joint_index(bvh_joint_of(j)).unwrap();
                let error_m = (world[k] / CM_PER_M - joint).norm();
                worst = worst.max(error_m);
                assert!(error_m < 1e-5, "frame {f} {}: {error_m} m", JOINT_NAMES[j]);
            }
        }
        eprintln!("max FK error through our reader: {worst:.3e} m");
    }

    #[test]
    fn the_rest_pose_has_no_rotation() {
        let text = bvh_text(&[rest_pose()], 30.0);
        let data = text.lines().last().unwrap();
        let values: Vec<f64> = data.split(' ').map(|v| v.parse().unwrap()).collect();
        assert_eq!(values.len(), 3 + 3 * (JOINT_COUNT + LINK_JOINTS.len()));
        assert!(values.iter().all(|&v| v == 0.0), "{data}");
        // Zeros are written as "0", never "-0" nor with padding decimals.
        assert!(data.split(' ').all(|v| v == "0"), "{data}");
        assert!(!text.contains("-0 ") && !text.contains("-0\n"));
    }

    #[test]
    fn the_header_lists_every_unified_joint_once() {
        let (header, _) = read_back(&bvh_text(&[rest_pose()], 15.0));
        let joints: Vec<&str> = header
            .joints
            .iter()
            .filter(|j| !j.is_end_site)
            .map(|j| j.name.as_str())
            .collect();
        for name in JOINT_NAMES.iter().chain(&LINK_JOINTS) {
            assert_eq!(joints.iter().filter(|n| *n == name).count(), 1, "{name}");
        }
        assert_eq!(joints.len(), JOINT_COUNT + LINK_JOINTS.len());
        // One End Site per finger tip, 1 cm past it.
        let tips: Vec<_> = header.joints.iter().filter(|j| j.is_end_site).collect();
        assert_eq!(tips.len(), 10);
        for tip in tips {
            let parent = &header.joints[tip.parent.unwrap()];
            assert!(parent.name.ends_with('3'), "{}", parent.name);
            assert!((Vector3::from(tip.offset).norm() - END_SITE_CM).abs() < 1e-6);
        }
        // Links sit at their parent; unified joints at their canonical length.
        for joint in header.joints.iter().filter(|j| !j.is_end_site) {
            let length_cm = Vector3::from(joint.offset).norm();
            let expected_cm = match crate::skeleton::joint_index(&joint.name) {
                Some(j) => CANONICAL_LENGTH_M[j] * CM_PER_M,
                None => 0.0,
            };
            assert!((length_cm - expected_cm).abs() < 1e-5, "{}", joint.name);
            assert_eq!(joint.rotation_order(), "ZXY", "{}", joint.name);
        }
        // Per side the collar, then one link per finger in the unified order.
        let expected: Vec<String> = Side::BOTH
            .iter()
            .flat_map(|side| {
                let fingers = crate::skeleton::FINGERS.map(|f| format!("{}_{f}0", side.name()));
                std::iter::once(format!("{}_collar", side.name())).chain(fingers)
            })
            .collect();
        assert_eq!(LINK_JOINTS.to_vec(), expected);
        let parent_of = |name: &str| {
            let joint = &header.joints[header.joint_index(name).unwrap()];
            header.joints[joint.parent.unwrap()].name.as_str()
        };
        assert_eq!(parent_of("left_collar"), "neck");
        assert_eq!(parent_of("right_shoulder"), "right_collar");
        assert_eq!(parent_of("left_thumb0"), "left_wrist");
        assert_eq!(parent_of("right_pinky1"), "right_pinky0");
    }

    #[test]
    fn the_rest_palms_follow_the_palm_convention() {
        // n points out of the back of each hand: up, for palms-down T-pose.
        let pose = rest_pose();
        for side in Side::BOTH {
            let palm = palm_frame(&pose, side).unwrap();
            assert!((palm.column(1) - Vector3::y()).norm() < 1e-12, "{side:?}");
        }
    }

    #[test]
    fn numbers_are_short_and_never_negative_zero() {
        let text = |v: f64| {
            let mut s = String::new();
            push_number(&mut s, v);
            s
        };
        assert_eq!(text(26.0), "26");
        assert_eq!(text(-0.0), "0");
        assert_eq!(text(-1e-9), "0");
        assert_eq!(text(-12.5), "-12.5");
        assert_eq!(text(0.1234564), "0.123456");
        assert_eq!(text(-179.9999996), "-180");
    }

    #[test]
    fn bad_writes_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("take.bvh");
        let error = write(&path, &[], 15.0).unwrap_err();
        assert_eq!(
            error.to_string(),
            format!("{}: no frames to write", path.display())
        );
        let error = write(&path, &[rest_pose()], 0.0).unwrap_err();
        assert_eq!(
            error.to_string(),
            format!(
                "{}: frame rate 0 fps is not a positive finite number",
                path.display()
            )
        );
        let missing = dir.path().join("no/such/dir/take.bvh");
        let error = write(&missing, &[rest_pose()], 15.0).unwrap_err();
        assert!(
            error
                .to_string()
                .starts_with(&format!("{}: ", missing.display())),
            "{error}"
        );
        assert!(!path.exists());
        write(&path, &[rest_pose()], 15.0).unwrap();
        assert_eq!(
            std::fs::read_to_string(&path).unwrap(),
            bvh_text(&[rest_pose()], 15.0)
        );
    }
}
