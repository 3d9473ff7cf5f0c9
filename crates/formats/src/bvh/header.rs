//! The BVH `HIERARCHY` and the `MOTION` preamble (`Frames:`, `Frame Time:`).

use std::collections::HashSet;
use std::fmt;

use super::number::parse_f64;
use super::ParseError;
use crate::limits::limits;

/// One BVH channel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Channel {
    Xposition,
    Yposition,
    Zposition,
    Xrotation,
    Yrotation,
    Zrotation,
}

impl Channel {
    fn parse(name: &str) -> Option<Channel> {
        // Exporters disagree on case (`Xrotation`, `XRotation`); the letters do not.
        Some(match name.to_ascii_lowercase().as_str() {
            "xposition" => Channel::Xposition,
            "yposition" => Channel::Yposition,
            "zposition" => Channel::Zposition,
            "xrotation" => Channel::Xrotation,
            "yrotation" => Channel::Yrotation,
            "zrotation" => Channel::Zrotation,
            _ => return None,
        })
    }

    /// The axis (0 = X, 1 = Y, 2 = Z) and whether it is a rotation.
    pub fn axis(self) -> (usize, bool) {
        match self {
            Channel::Xposition => (0, false),
            Channel::Yposition => (1, false),
            Channel::Zposition => (2, false),
            Channel::Xrotation => (0, true),
            Channel::Yrotation => (1, true),
            Channel::Zrotation => (2, true),
        }
    }
}

impl fmt::Display for Channel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Debug::fmt(self, f)
    }
}

/// A joint or End Site of the hierarchy.
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    /// The joint's name; End Sites are named `<parent>_EndSite`.
    pub name: String,
    /// Index of the parent in [`Header::joints`]; parents precede children.
    pub parent: Option<usize>,
    /// OFFSET from the parent, in the file's length unit.
    pub offset: [f64; 3],
    /// Channels in the order written, which is also the composition order of
    /// the rotation channels.
    pub channels: Vec<Channel>,
    /// Column of the joint's first channel in a data line.
    pub first_column: usize,
    pub is_end_site: bool,
}

impl Joint {
    /// The rotation axes in written order, e.g. `"ZYX"`; empty when none.
    pub fn rotation_order(&self) -> String {
        self.channels
            .iter()
            .filter(|c| c.axis().1)
            .map(|c| ["X", "Y", "Z"][c.axis().0])
            .collect()
    }
}

/// Everything before the first data line.
#[derive(Clone, Debug, PartialEq)]
pub struct Header {
    /// Joints and End Sites in file order.
    pub joints: Vec<Joint>,
    /// Values per data line.
    pub channel_count: usize,
    /// `Frames:` as written (it may disagree with the data lines).
    pub declared_frames: Option<f64>,
    /// `Frame Time:` in seconds as written: it may be zero, negative or
    /// absurd, which the reader of the rate checks against its limits.
    pub frame_time_s: Option<f64>,
    /// 1-based line number of the `MOTION` keyword.
    pub motion_line: u64,
}

impl Header {
    /// The frame rate the header declares, in frames per second, as written
    /// (infinite for a frame time of 0).
    pub fn declared_fps(&self) -> Option<f64> {
        self.frame_time_s.map(|t| 1.0 / t)
    }

    /// Index of a joint (not an End Site) by exact name.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints
            .iter()
            .position(|j| !j.is_end_site && j.name == name)
    }

    /// Name of the channel at a data-line column, e.g. `LeftArm.Zrotation`.
    pub fn column_name(&self, column: usize) -> String {
        self.joints
            .iter()
            .find(|j| (j.first_column..j.first_column + j.channels.len()).contains(&column))
            .map(|j| format!("{}.{}", j.name, j.channels[column - j.first_column]))
            .unwrap_or_else(|| format!("#{column}"))
    }
}

/// Deepest joint nesting accepted; real skeletons nest under 30.
const MAX_DEPTH: usize = 256;

/// A hierarchy keyword, matched without regard to case: real exporters write
/// `End Site` (Blender, BEAT, ZEGGS) and `End site` (Trinity, GENEA 2020),
/// and readers such as pymo compare only the first word of it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Keyword {
    Root,
    Joint,
    Offset,
    Channels,
    End,
    Motion,
    Open,
    Close,
}

fn keyword(token: &str) -> Option<Keyword> {
    const WORDS: [(&str, Keyword); 8] = [
        ("ROOT", Keyword::Root),
        ("JOINT", Keyword::Joint),
        ("OFFSET", Keyword::Offset),
        ("CHANNELS", Keyword::Channels),
        ("End", Keyword::End),
        ("MOTION", Keyword::Motion),
        ("{", Keyword::Open),
        ("}", Keyword::Close),
    ];
    WORDS
        .iter()
        .find(|(word, _)| word.eq_ignore_ascii_case(token))
        .map(|(_, k)| *k)
}

/// Parses the header from `(line number, line)` pairs, stopping after the
/// `Frame Time:` line. `Err((line, error))` names the offending line.
///
/// Keywords match in any case; a joint's `{` may end its `ROOT`/`JOINT`
/// line; a file may hold several `ROOT` hierarchies (each joint's columns
/// follow file order, as the format defines).
pub(super) fn parse_header<'a, I: Iterator<Item = (u64, &'a str)>>(
    lines: &'a mut I,
) -> Result<Header, (u64, ParseError)> {
    let mut tokens = Tokens::new(lines);
    let (line, first) = tokens.next_or("hierarchy")?;
    if !first.eq_ignore_ascii_case("HIERARCHY") {
        return Err((line, unexpected("HIERARCHY", first)));
    }
    let mut joints: Vec<Joint> = Vec::new();
    // The joints' names, for the duplicate check in constant time per joint.
    let mut names: HashSet<String> = HashSet::new();
    let mut channel_count = 0;
    // Open blocks: the index of each joint whose `}` has not been read yet.
    let mut open: Vec<usize> = Vec::new();
    let motion_line = loop {
        let (line, token) = tokens.next_or("hierarchy")?;
        match keyword(token) {
            Some(kind @ (Keyword::Root | Keyword::Joint)) => {
                if (kind == Keyword::Root) != open.is_empty() {
                    let expected = if open.is_empty() { "ROOT" } else { "JOINT" };
                    return Err((line, unexpected(expected, token)));
                }
                let mut words = tokens.rest_of_line_tokens(line);
                // `ROOT Hips {`: the brace on the name's line.
                let brace_on_line = words.last() == Some(&"{");
                if brace_on_line {
                    words.pop();
                }
                if words.is_empty() {
                    return Err((
                        line,
                        ParseError::Truncated {
                            section: "hierarchy",
                        },
                    ));
                }
                let name = words.join(" ");
                if !names.insert(name.clone()) {
                    return Err((line, ParseError::DuplicateJoint(name)));
                }
                check_joint_count(line, joints.len() + 1)?;
                if !brace_on_line {
                    tokens.expect("{")?;
                }
                if open.len() >= MAX_DEPTH {
                    return Err((line, ParseError::TooDeep { max: MAX_DEPTH }));
                }
                joints.push(Joint {
                    name,
                    parent: open.last().copied(),
                    offset: [0.0; 3],
                    channels: Vec::new(),
                    first_column: channel_count,
                    is_end_site: false,
                });
                open.push(joints.len() - 1);
            }
            Some(Keyword::Offset) if !open.is_empty() => {
                let joint = *open.last().expect("checked non-empty");
                joints[joint].offset = tokens.vector3()?;
            }
            Some(Keyword::Channels) if !open.is_empty() => {
                let joint = *open.last().expect("checked non-empty");
                let (count_line, count) = tokens.next_or("hierarchy")?;
                let declared: usize = count.parse().map_err(|_| {
                    (
                        count_line,
                        ParseError::BadNumber {
                            token: count.into(),
                        },
                    )
                })?;
                let names = tokens.rest_of_line_tokens(count_line);
                if names.len() != declared {
                    let found = names.len();
                    return Err((
                        count_line,
                        ParseError::ChannelDeclaration { declared, found },
                    ));
                }
                let mut channels = Vec::with_capacity(declared);
                for name in names {
                    let channel = Channel::parse(name)
                        .ok_or_else(|| (count_line, ParseError::UnknownChannel(name.into())))?;
                    if channels.contains(&channel) {
                        let joint = joints[joint].name.clone();
                        return Err((count_line, ParseError::DuplicateChannel { joint, channel }));
                    }
                    channels.push(channel);
                }
                joints[joint].first_column = channel_count;
                channel_count += channels.len();
                joints[joint].channels = channels;
            }
            Some(Keyword::End) if !open.is_empty() => {
                tokens.expect("Site")?;
                tokens.expect("{")?;
                tokens.expect("OFFSET")?;
                let offset = tokens.vector3()?;
                tokens.expect("}")?;
                let parent = *open.last().expect("checked non-empty");
                check_joint_count(line, joints.len() + 1)?;
                joints.push(Joint {
                    name: format!("{}_EndSite", joints[parent].name),
                    parent: Some(parent),
                    offset,
                    channels: Vec::new(),
                    first_column: channel_count,
                    is_end_site: true,
                });
            }
            Some(Keyword::Close) if !open.is_empty() => {
                open.pop();
            }
            Some(Keyword::Motion) if open.is_empty() && !joints.is_empty() => break line,
            _ => {
                let expected = if open.is_empty() {
                    "ROOT or MOTION"
                } else {
                    "OFFSET, CHANNELS, JOINT, End Site or }"
                };
                return Err((line, unexpected(expected, token)));
            }
        }
    };
    let (declared_frames, frame_time) = tokens.motion_preamble()?;
    Ok(Header {
        joints,
        channel_count,
        declared_frames,
        frame_time_s: frame_time,
        motion_line,
    })
}

/// Refuses a hierarchy of more than the `max_joints` limit (End Sites count).
fn check_joint_count(line: u64, joints: usize) -> Result<(), (u64, ParseError)> {
    limits()
        .check_joints("the hierarchy's joint count", joints)
        .map_err(|e| (line, ParseError::Limit(e)))
}

fn unexpected(expected: &str, found: &str) -> ParseError {
    let mut found: String = found.chars().take(40).collect();
    if found.is_empty() {
        found = "end of line".into();
    }
    ParseError::Unexpected {
        expected: expected.into(),
        found,
    }
}

/// Whitespace tokens with their line numbers, able to take the rest of a line.
struct Tokens<'a, I> {
    lines: &'a mut I,
    line: u64,
    pending: std::str::SplitAsciiWhitespace<'a>,
}

impl<'a, I: Iterator<Item = (u64, &'a str)>> Tokens<'a, I> {
    fn new(lines: &'a mut I) -> Self {
        Tokens {
            lines,
            line: 0,
            pending: "".split_ascii_whitespace(),
        }
    }

    fn next(&mut self) -> Option<(u64, &'a str)> {
        loop {
            if let Some(token) = self.pending.next() {
                return Some((self.line, token));
            }
            let (line, text) = self.lines.next()?;
            self.line = line;
            self.pending = text.split_ascii_whitespace();
        }
    }

    fn next_or(&mut self, section: &'static str) -> Result<(u64, &'a str), (u64, ParseError)> {
        self.next()
            .ok_or((self.line, ParseError::Truncated { section }))
    }

    fn expect(&mut self, expected: &str) -> Result<(), (u64, ParseError)> {
        let (line, token) = self.next_or("hierarchy")?;
        if token.eq_ignore_ascii_case(expected) {
            Ok(())
        } else {
            Err((line, unexpected(expected, token)))
        }
    }

    /// The remaining tokens of the current line (empty when it is used up).
    fn rest_of_line_tokens(&mut self, line: u64) -> Vec<&'a str> {
        if self.line != line {
            return Vec::new();
        }
        self.pending.by_ref().collect()
    }

    fn number(&mut self) -> Result<f64, (u64, ParseError)> {
        let (line, token) = self.next_or("hierarchy")?;
        match parse_f64(token.as_bytes()) {
            Some(v) if v.is_finite() => Ok(v),
            _ => Err((
                line,
                ParseError::BadNumber {
                    token: token.into(),
                },
            )),
        }
    }

    fn vector3(&mut self) -> Result<[f64; 3], (u64, ParseError)> {
        Ok([self.number()?, self.number()?, self.number()?])
    }

    /// `Frames: N` then `Frame Time: T`. The labels match in any case
    /// (`Frame time:` occurs), with the colon glued to the label or the
    /// number, on its own, or left out (pymo drops colons altogether), and
    /// any blanks between; the count may be written `N.0`.
    fn motion_preamble(&mut self) -> Result<(Option<f64>, Option<f64>), (u64, ParseError)> {
        let frames = self.labelled_number(&["Frames"])?;
        let frame_time = self.labelled_number(&["Frame", "Time"])?;
        Ok((Some(frames), Some(frame_time)))
    }

    fn labelled_number(&mut self, label: &[&str]) -> Result<f64, (u64, ParseError)> {
        let joined = format!("{}:", label.join(" "));
        let (line, first) = self.next().ok_or((
            self.line,
            ParseError::Truncated {
                section: "MOTION preamble",
            },
        ))?;
        let mut words = vec![first];
        words.extend(self.rest_of_line_tokens(line));
        // Split `Frames:7669` and `Frames :` alike into words and colons.
        let mut parts: Vec<&str> = Vec::new();
        for word in words {
            let mut rest = word;
            while let Some(at) = rest.find(':') {
                if at > 0 {
                    parts.push(&rest[..at]);
                }
                parts.push(":");
                rest = &rest[at + 1..];
            }
            if !rest.is_empty() {
                parts.push(rest);
            }
        }
        let mut parts = parts.into_iter().peekable();
        for part in label {
            match parts.next() {
                Some(word) if word.eq_ignore_ascii_case(part) => {}
                found => return Err((line, unexpected(&joined, found.unwrap_or(first)))),
            }
        }
        if parts.peek() == Some(&":") {
            parts.next();
        }
        let Some(number) = parts.next() else {
            return Err((line, unexpected(&format!("a number after {joined}"), "")));
        };
        if let Some(extra) = parts.next() {
            return Err((line, unexpected("the end of the line", extra)));
        }
        parse_f64(number.as_bytes()).ok_or((
            line,
            ParseError::BadNumber {
                token: number.into(),
            },
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Header, (u64, ParseError)> {
        let mut lines = text.lines().enumerate().map(|(i, l)| (i as u64 + 1, l));
        parse_header(&mut lines)
    }

    const SMALL: &str = "HIERARCHY\nROOT Hips\n{\n OFFSET 1 2 3\n CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n JOINT Spine\n {\n  OFFSET 0 10 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n  End Site\n  {\n   OFFSET 0 5 0\n  }\n }\n}\nMOTION\nFrames: 2.0\nFrame Time: 0.0166667\n";

    #[test]
    fn reads_joints_channels_and_end_sites() {
        let header = parse(SMALL).unwrap();
        assert_eq!(header.joints.len(), 3);
        assert_eq!(header.channel_count, 9);
        assert_eq!(header.joints[1].first_column, 6);
        assert_eq!(header.joints[1].rotation_order(), "ZXY");
        assert_eq!(header.joints[2].name, "Spine_EndSite");
        assert_eq!(header.joints[2].parent, Some(1));
        assert_eq!(header.declared_frames, Some(2.0));
        assert!((header.declared_fps().unwrap() - 60.0).abs() < 1e-3);
        assert_eq!(header.motion_line, 16);
        assert_eq!(header.column_name(7), "Spine.Xrotation");
    }

    #[test]
    fn unknown_channel_names_its_line() {
        let text = SMALL.replace(
            "Zrotation Xrotation Yrotation\n  End",
            "Zrotation Xrotation Wrotation\n  End",
        );
        assert_eq!(
            parse(&text).unwrap_err(),
            (9, ParseError::UnknownChannel("Wrotation".into()))
        );
    }

    #[test]
    fn truncated_hierarchy_is_reported() {
        // The cut leaves line 10 holding only its indentation: the end of the file.
        let text = &SMALL[..SMALL.find("End Site").unwrap()];
        assert_eq!(
            parse(text).unwrap_err(),
            (
                10,
                ParseError::Truncated {
                    section: "hierarchy"
                }
            )
        );
    }
}
