//! Invented BVH skeletons and motion for tests that must not depend on
//! licensed data: a small human with the BVH joint names the specs map, and
//! smooth seeded motion on every channel.

use std::fmt::Write;

/// One joint of an invented hierarchy.
pub struct Node {
    pub name: String,
    pub parent: Option<usize>,
    pub offset: [f64; 3],
    pub channels: Vec<String>,
    /// End Site offset, if the joint ends a chain.
    pub end_site: Option<[f64; 3]>,
}

/// A small human with BEAT/ZEGGS/Trinity joint names (the 38 mapped ones,
/// a clavicle and a root), T-pose, cm. `order` is the Euler order, e.g. "ZXY".
pub fn human(order: &str) -> Vec<Node> {
    let rot: Vec<String> = order.chars().map(|c| format!("{c}rotation")).collect();
    let mut nodes: Vec<Node> = Vec::new();
    let add = |name: &str, parent: Option<usize>, offset: [f64; 3], nodes: &mut Vec<Node>| {
        let mut channels = rot.clone();
        if parent.is_none() {
            channels = ["Xposition", "Yposition", "Zposition"]
                .iter()
                .map(|s| s.to_string())
                .chain(rot.clone())
                .collect();
        }
        nodes.push(Node {
            name: name.into(),
            parent,
            offset,
            channels,
            end_site: None,
        });
        nodes.len() - 1
    };
    let hips = add("Hips", None, [0.0, 95.0, 0.0], &mut nodes);
    let spine3 = add("Spine3", Some(hips), [0.0, 30.0, -1.0], &mut nodes);
    let neck = add("Neck", Some(spine3), [0.0, 22.0, 1.5], &mut nodes);
    nodes[neck].end_site = Some([0.0, 12.0, 0.0]);
    for (side, s) in [("Left", 1.0), ("Right", -1.0)] {
        let clavicle = add(
            &format!("{side}Shoulder"),
            Some(spine3),
            [s * 3.5, 19.0, 0.5],
            &mut nodes,
        );
        let arm = add(
            &format!("{side}Arm"),
            Some(clavicle),
            [s * 14.0, 0.0, 0.0],
            &mut nodes,
        );
        let fore = add(
            &format!("{side}ForeArm"),
            Some(arm),
            [s * 29.0, 0.0, 0.0],
            &mut nodes,
        );
        let hand = add(
            &format!("{side}Hand"),
            Some(fore),
            [s * 26.0, 0.0, 0.0],
            &mut nodes,
        );
        for (finger, z) in [
            ("Thumb", 3.0),
            ("Index", 2.2),
            ("Middle", 0.6),
            ("Ring", -0.9),
            ("Pinky", -2.3),
        ] {
            let mut parent = hand;
            let mut offset = [s * 9.5, -0.3, z];
            if finger == "Thumb" {
                offset = [s * 3.0, -1.0, z];
            }
            for k in 1..=3 {
                parent = add(
                    &format!("{side}Hand{finger}{k}"),
                    Some(parent),
                    offset,
                    &mut nodes,
                );
                offset = [s * (3.6 - 0.6 * k as f64), 0.0, 0.0];
            }
            nodes[parent].end_site = Some([s * 2.0, 0.0, 0.0]);
        }
    }
    nodes
}

/// Writes a BVH whose channel `c` at time `t` (seconds) is `value(t, c)`.
pub fn write_bvh_with(
    nodes: &[Node],
    frames: usize,
    fps: f64,
    line_end: &str,
    value: impl Fn(f64, usize) -> f64,
) -> String {
    fn emit(nodes: &[Node], i: usize, depth: usize, text: &mut String, nl: &str) {
        let pad = "\t".repeat(depth);
        let n = &nodes[i];
        let kind = if n.parent.is_none() { "ROOT" } else { "JOINT" };
        write!(text, "{pad}{kind} {}{nl}{pad}{{{nl}", n.name).unwrap();
        write!(
            text,
            "{pad}\tOFFSET {:.6} {:.6} {:.6}{nl}",
            n.offset[0], n.offset[1], n.offset[2]
        )
        .unwrap();
        write!(
            text,
            "{pad}\tCHANNELS {} {}{nl}",
            n.channels.len(),
            n.channels.join(" ")
        )
        .unwrap();
        for c in (0..nodes.len()).filter(|c| nodes[*c].parent == Some(i)) {
            emit(nodes, c, depth + 1, text, nl);
        }
        if let Some(e) = n.end_site {
            write!(text, "{pad}\tEnd Site{nl}{pad}\t{{{nl}{pad}\t\tOFFSET {:.6} {:.6} {:.6}{nl}{pad}\t}}{nl}", e[0], e[1], e[2]).unwrap();
        }
        write!(text, "{pad}}}{nl}").unwrap();
    }
    let mut text = format!("HIERARCHY{line_end}");
    emit(nodes, 0, 0, &mut text, line_end);
    write!(
        text,
        "MOTION{line_end}Frames: {frames}{line_end}Frame Time: {:.8}{line_end}",
        1.0 / fps
    )
    .unwrap();
    // Channels are numbered in data-line order, which is file order.
    let channels: usize = nodes.iter().map(|n| n.channels.len()).sum();
    for f in 0..frames {
        let t = f as f64 / fps;
        let row: Vec<String> = (0..channels)
            .map(|c| format!("{:.6}", value(t, c)))
            .collect();
        write!(text, "{}{line_end}", row.join(" ")).unwrap();
    }
    text
}

/// Smooth seeded motion: every channel a sinusoid of its own amplitude
/// (5-35 units), phase and rate (0.3-1.8 Hz); the root's positions move
/// about (0, 95, 0).
pub fn write_bvh(nodes: &[Node], frames: usize, fps: f64, seed: u64, line_end: &str) -> String {
    let channels: usize = nodes.iter().map(|n| n.channels.len()).sum();
    let mut rng = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let mut next = move || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        (rng >> 11) as f64 / (1u64 << 53) as f64
    };
    let params: Vec<(f64, f64, f64)> = (0..channels)
        .map(|_| {
            (
                next() * 30.0 + 5.0,
                next() * std::f64::consts::TAU,
                next() * 1.5 + 0.3,
            )
        })
        .collect();
    write_bvh_with(nodes, frames, fps, line_end, |t, c| {
        let (amp, phase, hz) = params[c];
        let base = if c < 3 { [0.0, 95.0, 0.0][c] } else { 0.0 };
        base + amp * (std::f64::consts::TAU * hz * t + phase).sin()
    })
}
