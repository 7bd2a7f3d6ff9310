//! The BVH reader: a hierarchy of joints with their offsets and channels, then one motion row a
//! frame, every token checked as it is read.

use std::path::Path;

use glam::{Quat, Vec3};

use super::Limits;
use crate::error::{BvhError, BvhErrorKind, BvhWarning, BvhWarningKind};
use crate::skeleton::{Channel, Joint, Motion, Skeleton, rotation_from_degrees};

/// `text` parsed, with its warnings.
pub(super) fn parse(text: &str, path: &Path, limits: Limits) -> Result<(Motion, Vec<BvhWarning>), BvhError> {
    // Windows tools may start the file with a UTF-8 byte order mark.
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut parser =
        Parser { path, limits, lines: text.lines().enumerate(), line: 0, pending: Vec::new(), warnings: Vec::new() };
    let motion = parser.parse()?;
    Ok((motion, parser.warnings))
}

struct Parser<'a, I> {
    path: &'a Path,
    limits: Limits,
    lines: I,
    /// 1-based number of the line the last token came from.
    line: usize,
    /// Tokens left on the current line, reversed.
    pending: Vec<&'a str>,
    warnings: Vec<BvhWarning>,
}

impl<'a, I: Iterator<Item = (usize, &'a str)>> Parser<'a, I> {
    fn error(&self, kind: BvhErrorKind) -> BvhError {
        BvhError { path: self.path.to_path_buf(), line: Some(self.line), kind }
    }

    fn next_token(&mut self, section: &'static str) -> Result<&'a str, BvhError> {
        loop {
            if let Some(token) = self.pending.pop() {
                return Ok(token);
            }
            let Some((index, line)) = self.lines.next() else {
                return Err(self.error(BvhErrorKind::UnexpectedEnd { section }));
            };
            self.line = index + 1;
            self.pending = line.split_ascii_whitespace().rev().collect();
        }
    }

    fn expect(&mut self, keyword: &'static str, section: &'static str) -> Result<(), BvhError> {
        let token = self.next_token(section)?;
        if token.eq_ignore_ascii_case(keyword) {
            Ok(())
        } else {
            Err(self.error(BvhErrorKind::Syntax { expected: keyword, found: shorten(token) }))
        }
    }

    fn number<T: std::str::FromStr + Into<f64> + Copy>(&self, token: &str) -> Result<T, BvhError> {
        let value: T = token.parse().map_err(|_| self.error(BvhErrorKind::NotANumber { token: shorten(token) }))?;
        if value.into().is_finite() {
            Ok(value)
        } else {
            Err(self.error(BvhErrorKind::NotFinite { token: shorten(token) }))
        }
    }

    fn vector(&mut self) -> Result<Vec3, BvhError> {
        let mut v = [0.0f32; 3];
        for x in &mut v {
            let token = self.next_token("OFFSET")?;
            *x = self.number(token)?;
        }
        Ok(Vec3::from(v))
    }

    /// Three more numbers on an OFFSET's line are a rest rotation, as NVIDIA's SOMA exports write
    /// (`OFFSET x y z rx ry rz`, with six channels on every joint and the rest pose as a frame).
    /// Like Blender's importer, which reads an OFFSET's first three values, this skips them: the
    /// rotation channels hold each joint's whole local rotation.
    fn skip_rest_rotation(&mut self) -> Result<(), BvhError> {
        if self.pending.len() == 3 && self.pending.iter().all(|t| t.parse::<f32>().is_ok()) {
            let extra: Vec<&str> = self.pending.drain(..).collect();
            for token in extra {
                self.number::<f32>(token)?;
            }
        }
        Ok(())
    }

    fn warn(&mut self, kind: BvhWarningKind) {
        self.warnings.push(BvhWarning { path: self.path.to_path_buf(), line: self.line, kind });
    }

    fn parse(&mut self) -> Result<Motion, BvhError> {
        self.expect("HIERARCHY", "header")?;
        self.expect("ROOT", "header")?;
        // One hierarchy after another, as Blender reads them: a prop, or a second character, beside
        // the first. The joint map takes the character's joints; the others ride along.
        let mut joints = Vec::new();
        loop {
            self.hierarchy(&mut joints)?;
            let token = self.next_token("MOTION section")?;
            if token.eq_ignore_ascii_case("MOTION") {
                break;
            }
            if !token.eq_ignore_ascii_case("ROOT") {
                return Err(self.error(BvhErrorKind::Syntax { expected: "MOTION or ROOT", found: shorten(token) }));
            }
        }
        let skeleton = Skeleton { joints };
        let frames = self.frame_count()?;
        let frame_time = self.frame_time()?;
        let values = self.rows(frames, skeleton.channel_count())?;
        Ok(build_motion(skeleton, frame_time, &values))
    }

    /// Everything from a root's name to its closing brace, appended to `joints`.
    fn hierarchy(&mut self, joints: &mut Vec<Joint>) -> Result<(), BvhError> {
        // The open joints, innermost last; `None` marks an End Site block.
        let mut open: Vec<Option<usize>> = Vec::new();
        let mut next = Some((self.joint_name()?, None));
        while let Some((name, parent)) = next {
            self.open_joint(joints, name, parent)?;
            open.push(Some(joints.len() - 1));
            next = self.joint_items(joints, &mut open)?.map(|child| (child, open.last().copied().flatten()));
        }
        Ok(())
    }

    /// A new joint `name` under `parent` appended to `joints`, through its opening brace.
    fn open_joint(&mut self, joints: &mut Vec<Joint>, name: String, parent: Option<usize>) -> Result<(), BvhError> {
        if joints.iter().any(|j| j.name == name) {
            return Err(self.error(BvhErrorKind::DuplicateJoint(name)));
        }
        if joints.len() >= self.limits.max_joints {
            return Err(self.error(BvhErrorKind::TooLarge {
                what: "the joint count",
                value: joints.len() as u64 + 1,
                limit: self.limits.max_joints as u64,
            }));
        }
        joints.push(Joint { name, parent, offset: Vec3::ZERO, channels: Vec::new(), end_site: None });
        self.expect("{", "hierarchy")
    }

    /// The items of the innermost `open` joint or End Site and the braces that close them, until a
    /// nested JOINT starts (its name is returned) or the hierarchy closes (`None`).
    fn joint_items(&mut self, joints: &mut [Joint], open: &mut Vec<Option<usize>>) -> Result<Option<String>, BvhError> {
        loop {
            let token = self.next_token("hierarchy")?;
            let current = open.last().copied().flatten();
            match token.to_ascii_uppercase().as_str() {
                "OFFSET" => {
                    let offset = self.vector()?;
                    self.skip_rest_rotation()?;
                    match current {
                        Some(j) => joints[j].offset = offset,
                        // An End Site's offset belongs to the joint it ends.
                        None => {
                            if let Some(j) = open.iter().rev().find_map(|o| *o) {
                                joints[j].end_site = Some(offset);
                            }
                        }
                    }
                }
                "CHANNELS" => {
                    let Some(j) = current else {
                        return Err(self.error(BvhErrorKind::Syntax { expected: "OFFSET or }", found: token.into() }));
                    };
                    joints[j].channels = self.channels(&joints[j].name)?;
                }
                "JOINT" if current.is_some() => return Ok(Some(self.joint_name()?)),
                "END" if current.is_some() => {
                    self.expect("Site", "hierarchy")?;
                    self.expect("{", "hierarchy")?;
                    open.push(None);
                }
                "}" => {
                    open.pop();
                    if open.is_empty() {
                        return Ok(None);
                    }
                }
                "ROOT" => {
                    let name = self.joint_name()?;
                    return Err(self.error(BvhErrorKind::NestedRoot(name)));
                }
                _ => {
                    // As written, not upper-cased.
                    return Err(self.error(BvhErrorKind::Syntax {
                        expected: "OFFSET, CHANNELS, JOINT, End Site or }",
                        found: shorten(token),
                    }));
                }
            }
        }
    }

    /// A joint's name: the rest of its line up to a `{`, single-spaced, so that 3ds Max Biped's
    /// `Bip01 L Thigh` is one name.
    fn joint_name(&mut self) -> Result<String, BvhError> {
        let mut name = self.next_token("hierarchy")?.to_string();
        while let Some(&word) = self.pending.last() {
            if word == "{" {
                break;
            }
            name.push(' ');
            name.push_str(word);
            self.pending.pop();
        }
        Ok(name)
    }

    fn channels(&mut self, joint: &str) -> Result<Vec<Channel>, BvhError> {
        let token = self.next_token("CHANNELS")?;
        let count: usize = token.parse().map_err(|_| self.error(BvhErrorKind::NotANumber { token: shorten(token) }))?;
        if count > 6 {
            return Err(self.error(BvhErrorKind::ChannelOrder {
                joint: joint.into(),
                channels: count.to_string(),
                reason: "a joint has at most 6 channels",
            }));
        }
        let mut channels = Vec::with_capacity(count);
        let mut names = Vec::with_capacity(count);
        for _ in 0..count {
            let token = self.next_token("CHANNELS")?;
            names.push(token);
            let channel = Channel::from_bvh_name(token).ok_or_else(|| {
                self.error(BvhErrorKind::Syntax { expected: "a channel name such as Xrotation", found: shorten(token) })
            })?;
            channels.push(channel);
        }
        let reject =
            |reason| self.error(BvhErrorKind::ChannelOrder { joint: joint.into(), channels: names.join(" "), reason });
        let mut seen = [false; 6];
        for c in &channels {
            let slot = &mut seen[*c as usize];
            if *slot {
                return Err(reject("a channel appears twice"));
            }
            *slot = true;
        }
        let positions = channels.iter().filter(|c| !c.is_rotation()).count();
        let rotations = channels.len() - positions;
        if positions != 0 && positions != 3 {
            return Err(reject("position channels must be all three of X, Y and Z, or none"));
        }
        if rotations != 0 && rotations != 3 {
            return Err(reject("rotation channels must be all three of X, Y and Z, or none"));
        }
        Ok(channels)
    }

    fn frame_count(&mut self) -> Result<usize, BvhError> {
        let token = self.next_token("MOTION section")?;
        let value = match strip_keyword(token, "Frames:") {
            Some("") => self.next_token("MOTION section")?,
            Some(rest) => rest,
            None if token.eq_ignore_ascii_case("Frames") => {
                self.expect(":", "MOTION section")?;
                self.next_token("MOTION section")?
            }
            None => return Err(self.error(BvhErrorKind::Syntax { expected: "Frames:", found: shorten(token) })),
        };
        let frames: u64 = value.parse().map_err(|_| self.error(BvhErrorKind::NotANumber { token: shorten(value) }))?;
        if frames == 0 {
            return Err(self.error(BvhErrorKind::ZeroFrames));
        }
        if frames > self.limits.max_frames as u64 {
            return Err(self.error(BvhErrorKind::TooLarge {
                what: "the frame count",
                value: frames,
                limit: self.limits.max_frames as u64,
            }));
        }
        Ok(frames as usize)
    }

    fn frame_time(&mut self) -> Result<f64, BvhError> {
        self.expect("Frame", "MOTION section")?;
        let token = self.next_token("MOTION section")?;
        let value = match strip_keyword(token, "Time:") {
            Some("") => self.next_token("MOTION section")?,
            Some(rest) => rest,
            None => return Err(self.error(BvhErrorKind::Syntax { expected: "Time:", found: shorten(token) })),
        };
        let seconds: f64 = self.number(value)?;
        if !(seconds > 0.0 && seconds <= 10.0) {
            return Err(self.error(BvhErrorKind::FrameTime(seconds)));
        }
        Ok(seconds)
    }

    /// The motion rows: one line per frame, each with exactly `channels` numbers. A row wrapped over
    /// several lines, each short and together exact, is one row, and warned of. As many rows are
    /// read as the file holds, whatever `frames` says, and a last row cut short is left out; both
    /// are warned of. A short line that the next does not complete (together they are too many)
    /// is an error at the short line.
    fn rows(&mut self, frames: usize, channels: usize) -> Result<Vec<f32>, BvhError> {
        if !self.pending.is_empty() {
            let found = shorten(self.pending[self.pending.len() - 1]);
            return Err(self.error(BvhErrorKind::Syntax { expected: "the end of the Frame Time line", found }));
        }
        let mut values = Vec::new();
        let mut rows = 0usize;
        // The row being read when it is not yet whole: the line it began on and its values so far.
        let mut partial: Option<(usize, usize)> = None;
        // The rows that took more than one line, and the line the first of them began on.
        let mut wrapped: Option<(usize, usize)> = None;
        while let Some((index, line)) = self.lines.next() {
            let count = line.split_ascii_whitespace().count();
            if count == 0 {
                continue;
            }
            self.line = index + 1;
            let (began, had) = partial.unwrap_or((self.line, 0));
            if had + count > channels {
                // Too many for one row: this line alone, or a short line before it that it does not
                // complete.
                let found = if had > 0 { had } else { count };
                self.line = began;
                return Err(self.error(BvhErrorKind::RowLength { found, expected: channels }));
            }
            for token in line.split_ascii_whitespace() {
                values.push(self.number(token)?);
            }
            if had + count < channels {
                partial = Some((began, had + count));
                continue;
            }
            if had > 0 {
                let (first, n) = wrapped.unwrap_or((began, 0));
                wrapped = Some((first, n + 1));
            }
            partial = None;
            rows += 1;
            if rows > self.limits.max_frames {
                return Err(self.error(BvhErrorKind::TooLarge {
                    what: "the motion row count",
                    value: rows as u64,
                    limit: self.limits.max_frames as u64,
                }));
            }
        }
        if let Some((first, rows)) = wrapped {
            self.line = first;
            self.warn(BvhWarningKind::WrappedRows { rows });
        }
        if let Some((at, found)) = partial {
            values.truncate(values.len() - found);
            self.line = at;
            self.warn(BvhWarningKind::CutRow { found, expected: channels });
        }
        if rows == 0 {
            return Err(self.error(BvhErrorKind::NoRows { expected: frames }));
        }
        if rows != frames {
            self.warn(BvhWarningKind::RowCount { declared: frames, found: rows });
        }
        Ok(values)
    }
}

/// `token` after `keyword`, which it starts with in any case.
fn strip_keyword<'t>(token: &'t str, keyword: &str) -> Option<&'t str> {
    let head = token.get(..keyword.len())?;
    head.eq_ignore_ascii_case(keyword).then(|| &token[keyword.len()..])
}

fn shorten(token: &str) -> String {
    match token.char_indices().nth(40) {
        Some((cut, _)) => format!("{}…", &token[..cut]),
        None => token.to_string(),
    }
}

fn build_motion(skeleton: Skeleton, frame_time: f64, values: &[f32]) -> Motion {
    let per_frame = skeleton.channel_count();
    let frames = values.len().checked_div(per_frame).unwrap_or(1);
    let mut motion = Motion::rest(skeleton, frames, frame_time);
    let joints = motion.skeleton.len();
    for f in 0..frames {
        let mut row = values[f * per_frame..(f + 1) * per_frame].iter().copied();
        for (j, joint) in motion.skeleton.joints.iter().enumerate() {
            let mut translation = joint.offset;
            let mut rotation = Vec::with_capacity(3);
            for (&channel, value) in joint.channels.iter().zip(row.by_ref()) {
                match channel {
                    Channel::PositionX => translation.x = value,
                    Channel::PositionY => translation.y = value,
                    Channel::PositionZ => translation.z = value,
                    rot => rotation.push((rot, value)),
                }
            }
            motion.translations[f * joints + j] = translation;
            motion.rotations[f * joints + j] =
                if rotation.is_empty() { Quat::IDENTITY } else { rotation_from_degrees(rotation.into_iter()) };
        }
    }
    motion
}
