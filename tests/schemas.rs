//! `schemas/` is an export of the code's tables; these tests keep them equal.
//! Run with `GESTADAPT_BLESS=1` to rewrite the files after a deliberate change.

use gestadapt::features::{dimension_names, FEATURE_DIM};
use gestadapt::motion_file::{arrow_schema, SCHEMA_VERSION};
use gestadapt::skeleton::{CANONICAL_LENGTH_M, JOINT_NAMES, PARENTS};
use serde_json::json;

use crate::common::root;

fn check(file: &str, expected: serde_json::Value) {
    let path = root().join("schemas").join(file);
    let text = serde_json::to_string_pretty(&expected).unwrap() + "\n";
    if std::env::var("GESTADAPT_BLESS").is_ok_and(|v| v == "1") {
        std::fs::write(&path, &text).unwrap();
    }
    let found = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        found == text,
        "{} is out of date; rerun with GESTADAPT_BLESS=1",
        path.display()
    );
}

#[test]
fn skeleton_schema_matches_the_code() {
    let joints: Vec<_> = (0..JOINT_NAMES.len())
        .map(|j| {
            json!({
                "index": j,
                "name": JOINT_NAMES[j],
                "parent": PARENTS[j].map(|p| JOINT_NAMES[p]),
                "canonical_length_m": PARENTS[j].map(|_| CANONICAL_LENGTH_M[j]),
            })
        })
        .collect();
    check(
        "skeleton.json",
        json!({
            "schema": "gestadapt.skeleton/1",
            "frame": "metres, +Y up, the subject faces +Z, the subject's left at +X, origin at spine3 of the same frame",
            "notes": "shoulder = gleno-humeral joint (BVH LeftArm, SMPL-X left_shoulder), not the clavicle; left/right are the subject's; canonical_length_m is the length of the bone from the parent (HA2G nominal lengths); the arm is 0.36 + 0.33 = 0.69 m",
            "joints": joints,
        }),
    );
}

#[test]
fn feature_schema_matches_the_code() {
    let names = dimension_names();
    assert_eq!(names.len(), FEATURE_DIM);
    check(
        "features.json",
        json!({
            "schema": "gestadapt.features/1",
            "dim": FEATURE_DIM,
            "fps": 15,
            "frame": "directions in the recording frame (canonical axes, subject facing +Z at the first frame); finger.* are in the palm frame R = [forward, normal, forward x normal]",
            "palm": "forward = unit(middle1 - wrist); normal = unit of the component orthogonal to forward of forward x (index1 - pinky1) on the right hand and forward x (pinky1 - index1) on the left, pointing out of the back of the hand",
            "decoding": "forward kinematics from spine3 at the origin with canonical_length_m of schemas/skeleton.json",
            "dimensions": names,
        }),
    );
}

#[test]
fn motion_file_schema_matches_the_writer() {
    let fields: Vec<_> = arrow_schema()
        .fields()
        .iter()
        .map(|f| json!({"name": f.name(), "type": f.data_type().to_string(), "nullable": f.is_nullable()}))
        .collect();
    check(
        "motion-file.json",
        json!({
            "schema": SCHEMA_VERSION,
            "format": "Parquet (zstd), one row per 15 Hz frame",
            "columns": fields,
            "column_meaning": {
                "frame": "frame index from 0",
                "features": "the 123-D representation of schemas/features.json",
                "wrists": "left xyz, right xyz in metres, canonical-length decoding, spine3 origin",
                "joints": "38 joints x xyz in metres (schemas/skeleton.json order), canonical-length decoding"
            },
            "metadata": {
                "gestadapt.schema": "this schema's version",
                "fps": "frame rate of the rows (15)",
                "corpus": "corpus spec name",
                "source_file": "file name of the source recording",
                "segment": "optional: number of this part of a recording split at missing frames (#segN)",
                "first_frame": "optional, with segment: 15 Hz index of the first row within the whole recording",
                "workspace": "optional: lx,ux,ly,uy,lz,uz, normalised by 0.69 m, torso-centred"
            }
        }),
    );
}
