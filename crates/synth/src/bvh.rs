//! BVH writers for the synthetic BEAT, Trinity and ZEGGS takes.
//!
//! Each corpus gets its real joint names, hierarchy, End Sites and channel
//! order; the OFFSETS are
//! invented here (a plausible adult in cm, T-pose, facing +Z, +Y up) and
//! copy nothing from any real file. An anatomical [`Pose`] becomes one
//! rotation matrix per joint in its parent's frame, written as Euler angles
//! in the corpus's channel order.
//!
//! Known simplification: native ZEGGS files have a non-T zero pose (arms
//! along ±Y); these synthetic ones use a T-pose zero pose like the others.

use std::fmt::Write as _;
use std::path::Path;

use nalgebra::{Rotation3, Vector3};

use crate::error::SynthError;
use crate::gesture::{Pose, Side};
use gestadapt_formats::bvh::euler_deg;

/// Which native layout a skeleton follows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BvhCorpus {
    /// 75 joints, metacarpals, `Xrotation Yrotation Zrotation`, 120 fps.
    Beat,
    /// 57 joints incl. `pCube4`, `Zrotation Xrotation Yrotation`, 60 fps.
    Trinity,
    /// 75 joints incl. zero-offset `*End` helpers, `Zrotation Yrotation Xrotation`, 60 fps.
    Zeggs,
}

impl BvhCorpus {
    /// The rotation channel order, outermost first (axes 0 = X, 1 = Y, 2 = Z).
    fn order(self) -> [usize; 3] {
        match self {
            BvhCorpus::Beat => [0, 1, 2],
            BvhCorpus::Trinity => [2, 0, 1],
            BvhCorpus::Zeggs => [2, 1, 0],
        }
    }

    /// Native frame rate in frames per second.
    pub fn fps(self) -> f64 {
        match self {
            BvhCorpus::Beat => 120.0,
            BvhCorpus::Trinity | BvhCorpus::Zeggs => 60.0,
        }
    }

    /// How the corpus spells the End Site keyword: real Trinity and GENEA
    /// 2020 files write `End site` (issue 17: their first one stops a
    /// case-sensitive reader at line 34, where this header has it too); the
    /// BEAT and ZEGGS samples write `End Site`.
    pub fn end_site(self) -> &'static str {
        match self {
            BvhCorpus::Trinity => "End site",
            BvhCorpus::Beat | BvhCorpus::Zeggs => "End Site",
        }
    }

    /// The root joint's OFFSET in cm (Trinity's is absolute and non-zero).
    fn root_offset(self) -> [f64; 3] {
        match self {
            BvhCorpus::Beat => [0.0, 0.0, 0.0],
            BvhCorpus::Trinity => [-11.5, 93.0, -78.0],
            BvhCorpus::Zeggs => [3.0, 94.0, 1.5],
        }
    }
}

/// What drives a joint's rotation.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Role {
    Root,
    /// One of the four spine joints: a quarter of lean and twist.
    Spine,
    Neck,
    Head,
    Shoulder(Side),
    Elbow(Side),
    Wrist(Side),
    /// Phalanges 1–3.
    Finger(Side),
    Thumb(Side),
    /// Never rotates (clavicles, metacarpals, tips, helpers, legs, props).
    Still,
}

#[derive(Clone, Debug)]
struct Joint {
    name: String,
    parent: Option<usize>,
    /// OFFSET from the parent, cm.
    offset: [f64; 3],
    role: Role,
}

/// A skeleton in depth-first (file) order.
#[derive(Clone, Debug)]
pub struct Skeleton {
    corpus: BvhCorpus,
    joints: Vec<Joint>,
}

fn side_sign(side: Side) -> f64 {
    match side {
        Side::Left => 1.0,
        Side::Right => -1.0,
    }
}

fn side_name(side: Side) -> &'static str {
    match side {
        Side::Left => "Left",
        Side::Right => "Right",
    }
}

/// Finger geometry (cm, right-handed sign applied later): from the wrist to
/// knuckle 1, and the lengths of phalanges 1→2, 2→3, 3→tip.
const FINGERS: [(&str, [f64; 3], [f64; 3]); 5] = [
    ("Thumb", [3.0, -1.5, 3.4], [3.4, 3.0, 2.4]),
    ("Index", [9.4, 0.0, 2.6], [4.2, 2.5, 2.0]),
    ("Middle", [9.8, 0.0, 0.6], [4.6, 2.9, 2.1]),
    ("Ring", [9.2, 0.0, -1.3], [4.2, 2.7, 2.0]),
    ("Pinky", [8.3, 0.0, -3.0], [3.3, 2.0, 1.8]),
];

struct Builder {
    corpus: BvhCorpus,
    joints: Vec<Joint>,
}

impl Builder {
    fn add(&mut self, name: &str, parent: Option<usize>, offset: [f64; 3], role: Role) -> usize {
        self.joints.push(Joint {
            name: name.to_string(),
            parent,
            offset,
            role,
        });
        self.joints.len() - 1
    }

    /// A chain of phalanges from `parent`, `count` joints named `<prefix>1..`,
    /// the first at `first` from its parent (a thumb when `prefix` ends in
    /// `Thumb`).
    fn phalanges(
        &mut self,
        prefix: &str,
        parent: usize,
        first: [f64; 3],
        lengths: [f64; 3],
        count: usize,
        side: Side,
    ) {
        let thumb = prefix.ends_with("Thumb");
        let s = side_sign(side);
        let dir = if thumb {
            [0.75 * s, -0.15, 0.64]
        } else {
            [s, 0.0, 0.0]
        };
        let mut at = parent;
        for k in 1..=count {
            let offset = if k == 1 {
                first
            } else {
                dir.map(|d| d * lengths[k - 2])
            };
            let role = match (k, thumb) {
                (4, _) => Role::Still,
                (_, true) => Role::Thumb(side),
                (_, false) => Role::Finger(side),
            };
            at = self.add(&format!("{prefix}{k}"), Some(at), offset, role);
        }
    }

    fn arm(&mut self, spine3: usize, side: Side) {
        let s = side_sign(side);
        let n = side_name(side);
        let c = self.corpus;
        let clav = self.add(
            &format!("{n}Shoulder"),
            Some(spine3),
            [3.2 * s, 7.5, 2.2],
            Role::Still,
        );
        let arm = self.add(
            &format!("{n}Arm"),
            Some(clav),
            [13.5 * s, 0.0, 0.0],
            Role::Shoulder(side),
        );
        let fore = self.add(
            &format!("{n}ForeArm"),
            Some(arm),
            [28.5 * s, 0.0, 0.0],
            Role::Elbow(side),
        );
        let hand = self.add(
            &format!("{n}Hand"),
            Some(fore),
            [25.0 * s, 0.0, 0.0],
            Role::Wrist(side),
        );
        let mirror = |v: [f64; 3]| [v[0] * s, v[1], v[2]];
        let sub = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
        match c {
            BvhCorpus::Beat => {
                // Vicon: Middle from the hand; Ring, Pinky (under Ring), Index and
                // Thumb1 (under Index) hang off short metacarpal joints.
                let [thumb, index, middle, ring, pinky] = FINGERS;
                self.phalanges(
                    &format!("{n}HandMiddle"),
                    hand,
                    mirror(middle.1),
                    middle.2,
                    4,
                    side,
                );
                let ring_meta = [0.7, 0.0, -0.3];
                let ring_j = self.add(
                    &format!("{n}HandRing"),
                    Some(hand),
                    mirror(ring_meta),
                    Role::Still,
                );
                self.phalanges(
                    &format!("{n}HandRing"),
                    ring_j,
                    mirror(sub(ring.1, ring_meta)),
                    ring.2,
                    4,
                    side,
                );
                let pinky_meta = [0.4, 0.0, -0.6];
                let pinky_j = self.add(
                    &format!("{n}HandPinky"),
                    Some(ring_j),
                    mirror(pinky_meta),
                    Role::Still,
                );
                let pinky_rest = sub(sub(pinky.1, ring_meta), pinky_meta);
                self.phalanges(
                    &format!("{n}HandPinky"),
                    pinky_j,
                    mirror(pinky_rest),
                    pinky.2,
                    4,
                    side,
                );
                let index_meta = [0.8, 0.0, 0.5];
                let index_j = self.add(
                    &format!("{n}HandIndex"),
                    Some(hand),
                    mirror(index_meta),
                    Role::Still,
                );
                self.phalanges(
                    &format!("{n}HandIndex"),
                    index_j,
                    mirror(sub(index.1, index_meta)),
                    index.2,
                    4,
                    side,
                );
                self.phalanges(
                    &format!("{n}HandThumb"),
                    index_j,
                    mirror(sub(thumb.1, index_meta)),
                    thumb.2,
                    4,
                    side,
                );
            }
            BvhCorpus::Trinity | BvhCorpus::Zeggs => {
                let count = if c == BvhCorpus::Trinity { 3 } else { 4 };
                for (finger, first, lengths) in FINGERS {
                    self.phalanges(
                        &format!("{n}Hand{finger}"),
                        hand,
                        mirror(first),
                        lengths,
                        count,
                        side,
                    );
                }
                if c == BvhCorpus::Zeggs {
                    self.add(&format!("{n}ForeArmEnd"), Some(hand), [0.0; 3], Role::Still);
                    self.add(&format!("{n}ArmEnd"), Some(fore), [0.0; 3], Role::Still);
                }
            }
        }
    }

    fn leg(&mut self, hips: usize, side: Side) {
        let s = side_sign(side);
        let n = side_name(side);
        let up = self.add(
            &format!("{n}UpLeg"),
            Some(hips),
            [9.0 * s, -3.0, 0.0],
            Role::Still,
        );
        let leg = self.add(&format!("{n}Leg"), Some(up), [0.0, -42.0, 0.0], Role::Still);
        let foot = self.add(
            &format!("{n}Foot"),
            Some(leg),
            [0.0, -42.5, -0.5],
            Role::Still,
        );
        match self.corpus {
            BvhCorpus::Beat => {
                let fore = self.add(
                    &format!("{n}ForeFoot"),
                    Some(foot),
                    [0.0, -5.5, 8.0],
                    Role::Still,
                );
                let toe = self.add(
                    &format!("{n}ToeBase"),
                    Some(fore),
                    [0.0, -2.0, 6.0],
                    Role::Still,
                );
                self.add(
                    &format!("{n}ToeBaseEnd"),
                    Some(toe),
                    [0.0, 0.0, 4.0],
                    Role::Still,
                );
            }
            BvhCorpus::Trinity => {
                let fore = self.add(
                    &format!("{n}ForeFoot"),
                    Some(foot),
                    [0.0, -5.5, 8.0],
                    Role::Still,
                );
                self.add(
                    &format!("{n}ToeBase"),
                    Some(fore),
                    [0.0, -2.0, 6.0],
                    Role::Still,
                );
            }
            BvhCorpus::Zeggs => {
                let toe = self.add(
                    &format!("{n}ToeBase"),
                    Some(foot),
                    [0.0, -7.5, 13.0],
                    Role::Still,
                );
                self.add(
                    &format!("{n}ToeBaseEnd"),
                    Some(toe),
                    [0.0, 0.0, 5.0],
                    Role::Still,
                );
                self.add(&format!("{n}LegEnd"), Some(foot), [0.0; 3], Role::Still);
                self.add(&format!("{n}UpLegEnd"), Some(leg), [0.0; 3], Role::Still);
            }
        }
    }
}

impl Skeleton {
    /// The corpus's native joint tree with invented offsets.
    pub fn new(corpus: BvhCorpus) -> Skeleton {
        let mut b = Builder {
            corpus,
            joints: Vec::new(),
        };
        let hips = b.add("Hips", None, corpus.root_offset(), Role::Root);
        let spine = b.add("Spine", Some(hips), [0.0, 8.5, -0.5], Role::Spine);
        let spine1 = b.add("Spine1", Some(spine), [0.0, 9.0, 0.0], Role::Spine);
        let spine2 = b.add("Spine2", Some(spine1), [0.0, 9.0, 0.5], Role::Spine);
        let spine3 = b.add("Spine3", Some(spine2), [0.0, 9.5, 0.5], Role::Spine);
        let neck = b.add("Neck", Some(spine3), [0.0, 12.0, 1.0], Role::Neck);
        let neck1 = b.add("Neck1", Some(neck), [0.0, 5.0, 0.5], Role::Still);
        let head = b.add("Head", Some(neck1), [0.0, 6.0, 1.0], Role::Head);
        if corpus != BvhCorpus::Trinity {
            b.add("HeadEnd", Some(head), [0.0, 12.0, 0.0], Role::Still);
        }
        b.arm(spine3, Side::Right);
        b.arm(spine3, Side::Left);
        if corpus == BvhCorpus::Trinity {
            b.add("pCube4", Some(spine3), [0.0, 4.0, 15.0], Role::Still);
        }
        b.leg(hips, Side::Right);
        b.leg(hips, Side::Left);
        Skeleton {
            corpus,
            joints: b.joints,
        }
    }

    pub fn joint_count(&self) -> usize {
        self.joints.len()
    }

    /// Channels per frame: 6 for the root, 3 for every other joint.
    pub fn channel_count(&self) -> usize {
        3 + 3 * self.joints.len()
    }

    fn children(&self, joint: usize) -> impl Iterator<Item = usize> + '_ {
        (0..self.joints.len()).filter(move |&j| self.joints[j].parent == Some(joint))
    }

    /// The HIERARCHY section, tab-indented, an End Site under every leaf
    /// (spelt as [`BvhCorpus::end_site`]).
    fn header(&self) -> String {
        let axis = ["X", "Y", "Z"];
        let rot: Vec<String> = self
            .corpus
            .order()
            .iter()
            .map(|&a| format!("{}rotation", axis[a]))
            .collect();
        let rot = rot.join(" ");
        let mut out = String::from("HIERARCHY\n");
        let mut visited = Vec::new();
        self.write_joint(0, 0, &rot, &mut out, &mut visited);
        debug_assert_eq!(
            visited,
            (0..self.joints.len()).collect::<Vec<_>>(),
            "joints are in depth-first order"
        );
        out
    }

    fn write_joint(
        &self,
        j: usize,
        depth: usize,
        rot: &str,
        out: &mut String,
        visited: &mut Vec<usize>,
    ) {
        visited.push(j);
        let pad = "\t".repeat(depth);
        let joint = &self.joints[j];
        let [x, y, z] = joint.offset;
        let kind = if depth == 0 { "ROOT" } else { "JOINT" };
        let _ = writeln!(out, "{pad}{kind} {}\n{pad}{{", joint.name);
        let _ = writeln!(out, "{pad}\tOFFSET {x:.6} {y:.6} {z:.6}");
        if depth == 0 {
            let _ = writeln!(out, "{pad}\tCHANNELS 6 Xposition Yposition Zposition {rot}");
        } else {
            let _ = writeln!(out, "{pad}\tCHANNELS 3 {rot}");
        }
        let mut leaf = true;
        for child in self.children(j) {
            leaf = false;
            self.write_joint(child, depth + 1, rot, out, visited);
        }
        if leaf {
            // Helper joints keep a zero End Site; others a short tip.
            let tip = if joint.offset == [0.0; 3] {
                [0.0; 3]
            } else {
                let n = (x * x + y * y + z * z).sqrt();
                [0.3 * x / n, 0.3 * y / n, 0.3 * z / n]
            };
            let _ = writeln!(
                out,
                "{pad}\t{}\n{pad}\t{{\n{pad}\t\tOFFSET {:.6} {:.6} {:.6}\n{pad}\t}}",
                self.corpus.end_site(),
                tip[0],
                tip[1],
                tip[2]
            );
        }
        let _ = writeln!(out, "{pad}}}");
    }

    /// One joint's local rotation for `pose`.
    fn rotation(role: Role, pose: &Pose) -> Rotation3<f64> {
        let rx = |deg: f64| Rotation3::from_axis_angle(&Vector3::x_axis(), deg.to_radians());
        let ry = |deg: f64| Rotation3::from_axis_angle(&Vector3::y_axis(), deg.to_radians());
        let rz = |deg: f64| Rotation3::from_axis_angle(&Vector3::z_axis(), deg.to_radians());
        match role {
            Role::Root | Role::Still => Rotation3::identity(),
            Role::Spine => ry(pose.torso_twist / 4.0) * rx(pose.torso_lean / 4.0),
            Role::Neck => rx(0.4 * pose.head_nod),
            Role::Head => rx(0.6 * pose.head_nod),
            Role::Shoulder(side) => {
                let arm = pose.arm(side);
                let s = side_sign(side);
                // Lower from the T-pose in the frontal plane, then swing forward.
                rx(-arm.shoulder_flexion) * rz(-s * (90.0 - arm.shoulder_abduction))
            }
            Role::Elbow(side) => ry(-side_sign(side) * pose.arm(side).elbow_flexion),
            Role::Wrist(side) => {
                let arm = pose.arm(side);
                let s = side_sign(side);
                rz(-s * arm.wrist_flexion) * ry(-s * arm.wrist_deviation)
            }
            Role::Finger(side) => rz(-side_sign(side) * pose.arm(side).finger_curl),
            Role::Thumb(side) => {
                let s = side_sign(side);
                let curl = pose.arm(side).finger_curl;
                rz(-s * 0.4 * curl) * ry(-s * 0.3 * curl)
            }
        }
    }

    /// One MOTION data line (no newline) for `pose`, root at `root_cm`.
    fn frame_line(&self, pose: &Pose, root_cm: [f64; 3], line: &mut String) {
        let order = self.corpus.order();
        let _ = write!(
            line,
            "{:.4} {:.4} {:.4}",
            root_cm[0], root_cm[1], root_cm[2]
        );
        for joint in &self.joints {
            let angles = euler_deg(Self::rotation(joint.role, pose).matrix(), order);
            for a in angles {
                // Avoid "-0.0000" so the text is stable.
                let a = if a.abs() < 5e-5 { 0.0 } else { a };
                let _ = write!(line, " {a:.4}");
            }
        }
    }

    /// The whole file: header, `Frames:` and `Frame Time:`, one line per pose.
    pub fn file_text(&self, poses: &[Pose]) -> String {
        let mut out = self.header();
        let fps = self.corpus.fps();
        let _ = write!(
            out,
            "MOTION\nFrames: {}\nFrame Time: {:.6}\n",
            poses.len(),
            1.0 / fps
        );
        let root = self.corpus.root_offset();
        // The hips stand at the root offset (BEAT's is 0: they stand at 94 cm).
        let root_cm = if root == [0.0; 3] {
            [0.0, 94.0, 0.0]
        } else {
            root
        };
        for pose in poses {
            self.frame_line(pose, root_cm, &mut out);
            out.push('\n');
        }
        out
    }
}

/// Writes `text` to `path` through a temporary file beside it.
pub fn write_text_atomic(path: &Path, text: &[u8]) -> Result<(), SynthError> {
    gestadapt_formats::atomic::write(path, text).map_err(|source| SynthError::Io {
        path: path.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn axis_rot(axis: usize, deg: f64) -> Rotation3<f64> {
        let v = [Vector3::x_axis(), Vector3::y_axis(), Vector3::z_axis()][axis];
        Rotation3::from_axis_angle(&v, deg.to_radians())
    }

    #[test]
    fn euler_round_trips_in_all_three_orders() {
        for order in [[0, 1, 2], [2, 0, 1], [2, 1, 0]] {
            let angles = [23.0, -41.0, 67.0];
            let m = axis_rot(order[0], angles[0])
                * axis_rot(order[1], angles[1])
                * axis_rot(order[2], angles[2]);
            let got = euler_deg(m.matrix(), order);
            for (g, a) in got.iter().zip(angles) {
                assert!((g - a).abs() < 1e-9, "{order:?}: {got:?}");
            }
        }
    }

    #[test]
    fn skeletons_have_the_native_joint_and_channel_counts() {
        for (corpus, joints, channels) in [
            (BvhCorpus::Beat, 75, 228),
            (BvhCorpus::Trinity, 57, 174),
            (BvhCorpus::Zeggs, 75, 228),
        ] {
            let skeleton = Skeleton::new(corpus);
            assert_eq!(skeleton.joint_count(), joints, "{corpus:?}");
            assert_eq!(skeleton.channel_count(), channels, "{corpus:?}");
            let ends = skeleton.header().matches(corpus.end_site()).count();
            let expected_ends = match corpus {
                BvhCorpus::Beat => 13,
                BvhCorpus::Trinity => 14,
                BvhCorpus::Zeggs => 21,
            };
            assert_eq!(ends, expected_ends, "{corpus:?}");
        }
        let beat = Skeleton::new(BvhCorpus::Beat);
        let parent = |name: &str| {
            let j = beat.joints.iter().find(|j| j.name == name).unwrap();
            beat.joints[j.parent.unwrap()].name.clone()
        };
        assert_eq!(parent("RightHandPinky"), "RightHandRing");
        assert_eq!(parent("LeftHandThumb1"), "LeftHandIndex");
    }

    /// Trinity's first `End site` (under Head) is on line 34, as in the real
    /// files of issue 17; BEAT and ZEGGS spell it `End Site`.
    #[test]
    fn end_sites_are_spelt_as_each_corpus_spells_them() {
        let trinity = Skeleton::new(BvhCorpus::Trinity).header();
        let first = trinity
            .lines()
            .position(|l| l.trim() == "End site")
            .unwrap();
        assert_eq!(first + 1, 34);
        assert!(!trinity.contains("End Site"));
        for corpus in [BvhCorpus::Beat, BvhCorpus::Zeggs] {
            let header = Skeleton::new(corpus).header();
            assert!(header.contains("End Site") && !header.contains("End site"));
        }
    }
}
