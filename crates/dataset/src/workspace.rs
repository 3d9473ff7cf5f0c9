//! The workspace box as users give it: six bounds (lx, ux, ly, uy, lz, uz)
//! of a normalised, torso-centred box in units of the 0.69 m arm (canonical
//! axes: x left, y up, z forward, spine3 at the origin). This module parses
//! and checks boxes from the command line and from per-window box files
//! into [`NormalisedBox`], once; `retarget` registers them on a robot,
//! `sample` generates inside them.

use std::path::{Path, PathBuf};
use std::str::FromStr;

/// Why a box cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WorkspaceError {
    #[error("workspace `{text}`: {message}")]
    Parse { text: String, message: String },
    #[error("workspace bound {name} is {value} (not finite)")]
    NonFinite { name: &'static str, value: f64 },
    #[error("workspace is empty: {lower_name} {lower} > {upper_name} {upper}")]
    Empty {
        lower_name: &'static str,
        lower: f64,
        upper_name: &'static str,
        upper: f64,
    },
}

/// The six bounds' names, in their stored order (an envelope's too).
pub const BOUND_NAMES: [&str; 6] = ["lx", "ux", "ly", "uy", "lz", "uz"];

/// A checked normalised box: six finite bounds (lx, ux, ly, uy, lz, uz) in
/// arm lengths, each lower bound at most its upper bound (a flat box is a
/// plane the wrists keep to). Made by [`NormalisedBox::new`] or parsed from
/// `lx,ux,ly,uy,lz,uz`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NormalisedBox([f64; 6]);

impl NormalisedBox {
    /// Checks `bounds`: every one finite, each lower ≤ its upper.
    pub fn new(bounds: [f64; 6]) -> Result<NormalisedBox, WorkspaceError> {
        check(&bounds)?;
        Ok(NormalisedBox(bounds))
    }

    /// lx, ux, ly, uy, lz, uz in arm lengths.
    pub fn bounds(&self) -> [f64; 6] {
        self.0
    }

    /// The (lower, upper) corners in metres on the human skeleton (× the
    /// 0.69 m arm), canonical axes.
    pub fn corners_m(&self) -> ([f64; 3], [f64; 3]) {
        crate::metrics::box_corners_m(&self.0)
    }
}

impl FromStr for NormalisedBox {
    type Err = WorkspaceError;

    /// Parses and checks `lx,ux,ly,uy,lz,uz`.
    fn from_str(text: &str) -> Result<NormalisedBox, WorkspaceError> {
        NormalisedBox::new(parse(text)?)
    }
}

/// Parses `lx,ux,ly,uy,lz,uz`, unchecked.
fn parse(text: &str) -> Result<[f64; 6], WorkspaceError> {
    let parse_error = |message: String| WorkspaceError::Parse {
        text: text.to_string(),
        message,
    };
    let values: Vec<f64> = text
        .split(',')
        .map(|v| {
            v.trim()
                .parse::<f64>()
                .map_err(|_| parse_error(format!("`{}` is not a number", v.trim())))
        })
        .collect::<Result<_, _>>()?;
    values.try_into().map_err(|v: Vec<f64>| {
        parse_error(format!(
            "needs 6 values lx,ux,ly,uy,lz,uz, found {}",
            v.len()
        ))
    })
}

/// Checks that every bound is finite and each lower bound is at most its
/// upper bound.
fn check(normalised: &[f64; 6]) -> Result<(), WorkspaceError> {
    for (name, &value) in BOUND_NAMES.iter().zip(normalised) {
        if !value.is_finite() {
            return Err(WorkspaceError::NonFinite { name, value });
        }
    }
    for axis in 0..3 {
        let (lower, upper) = (normalised[2 * axis], normalised[2 * axis + 1]);
        if lower > upper {
            return Err(WorkspaceError::Empty {
                lower_name: BOUND_NAMES[2 * axis],
                lower,
                upper_name: BOUND_NAMES[2 * axis + 1],
                upper,
            });
        }
    }
    Ok(())
}

/// A box file that cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum BoxFileError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}:{line}: {source}", path.display())]
    Box {
        path: PathBuf,
        line: usize,
        source: WorkspaceError,
    },
    #[error("{}: no boxes (one `lx,ux,ly,uy,lz,uz` line per window)", path.display())]
    Empty { path: PathBuf },
}

/// Reads one checked box per line (`lx,ux,ly,uy,lz,uz`); blank lines and
/// lines starting with `#` are skipped.
pub fn read_boxes(path: &Path) -> Result<Vec<NormalisedBox>, BoxFileError> {
    let text = std::fs::read_to_string(path).map_err(|source| BoxFileError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut boxes = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let parsed = line.parse::<NormalisedBox>();
        boxes.push(parsed.map_err(|source| BoxFileError::Box {
            path: path.to_path_buf(),
            line: i + 1,
            source,
        })?);
    }
    if boxes.is_empty() {
        return Err(BoxFileError::Empty {
            path: path.to_path_buf(),
        });
    }
    Ok(boxes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_files_name_the_line_that_is_wrong() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("boxes.txt");
        std::fs::write(
            &path,
            "# per window\n-0.5,0.5,-1,0,0,1\n\n-0.4,0.4,-1,0,0.1,0.9\n",
        )
        .unwrap();
        let boxes: Vec<[f64; 6]> = read_boxes(&path)
            .unwrap()
            .iter()
            .map(|b| b.bounds())
            .collect();
        assert_eq!(
            boxes,
            vec![
                [-0.5, 0.5, -1.0, 0.0, 0.0, 1.0],
                [-0.4, 0.4, -1.0, 0.0, 0.1, 0.9]
            ]
        );
        std::fs::write(&path, "-0.5,0.5,-1,0,0,1\n0.5,-0.5,-1,0,0,1\n").unwrap();
        let message = read_boxes(&path).unwrap_err().to_string();
        assert!(
            message.contains("boxes.txt:2") && message.contains("lx 0.5 > ux -0.5"),
            "{message}"
        );
        std::fs::write(&path, "# nothing\n").unwrap();
        assert!(read_boxes(&path)
            .unwrap_err()
            .to_string()
            .contains("no boxes"));
    }
}
