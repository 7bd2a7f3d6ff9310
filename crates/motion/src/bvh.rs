//! BVH in and out: our own small parser and writer (README, "Dependencies", says why not `bvh_anim`).
//!
//! The reader rejects, with the file, the line and the problem: motion rows whose value count does not
//! match the hierarchy's channels, non-finite values, zero frames or no motion rows, unsupported
//! channel layouts, duplicate joint names, and sizes past [`Limits`]. It never panics and never
//! allocates more than the file's own size suggests.
//!
//! What Blender's importer, the client our output is checked against, reads, it reads too, and says
//! so in a [`BvhWarning`] (`read_noting`): a row count other than `Frames:` declares (every row is
//! read), and, where Blender gives up, a last row cut short (it is left out). Keywords are read in any case, and a file may
//! hold several hierarchies, each under its own ROOT, as Blender reads them.

use std::io::Read;
use std::path::Path;

use glam::{Quat, Vec3};

use crate::error::{BvhError, BvhErrorKind, BvhWarning, BvhWarningKind};
use crate::skeleton::{Channel, Joint, Motion, Skeleton, degrees_from_rotation, rotation_from_degrees};

/// Sizes past which a file is refused rather than read.
#[derive(Clone, Copy, Debug)]
pub struct Limits {
    pub max_bytes: u64,
    pub max_joints: usize,
    pub max_frames: usize,
}

impl Default for Limits {
    fn default() -> Self {
        // 1 GiB of text, 1024 joints, 24 hours at 60 fps.
        Limits { max_bytes: 1 << 30, max_joints: 1024, max_frames: 24 * 3600 * 60 }
    }
}

/// Reads a BVH file; what it accepted against the letter of the format is dropped ([`read_noting`]
/// keeps it).
pub fn read(path: &Path) -> Result<Motion, BvhError> {
    read_with(path, Limits::default())
}

pub fn read_with(path: &Path, limits: Limits) -> Result<Motion, BvhError> {
    read_noting(path, limits).map(|(motion, _)| motion)
}

/// Reads a BVH file, with what it accepted against the letter of the format, for the user to hear.
pub fn read_noting(path: &Path, limits: Limits) -> Result<(Motion, Vec<BvhWarning>), BvhError> {
    let fail = |kind| BvhError { path: path.to_path_buf(), line: None, kind };
    let file = std::fs::File::open(path).map_err(|e| fail(e.into()))?;
    let size = file.metadata().map_err(|e| fail(e.into()))?.len();
    if size > limits.max_bytes {
        return Err(fail(BvhErrorKind::TooLarge {
            what: "the file size in bytes",
            value: size,
            limit: limits.max_bytes,
        }));
    }
    let mut bytes = Vec::with_capacity(size as usize);
    file.take(limits.max_bytes + 1).read_to_end(&mut bytes).map_err(|e| fail(e.into()))?;
    parse_noting(&String::from_utf8_lossy(&bytes), path, limits)
}

/// Parses BVH text; `path` only names the source in errors.
pub fn parse(text: &str, path: &Path) -> Result<Motion, BvhError> {
    parse_with(text, path, Limits::default())
}

pub fn parse_with(text: &str, path: &Path, limits: Limits) -> Result<Motion, BvhError> {
    parse_noting(text, path, limits).map(|(motion, _)| motion)
}

pub fn parse_noting(text: &str, path: &Path, limits: Limits) -> Result<(Motion, Vec<BvhWarning>), BvhError> {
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

/// BVH text for `motion`, every number at full f32 precision (Rust's shortest round-trip form). The
/// joints are written depth first, children in index order, whatever order the skeleton holds them
/// in, and each frame's values follow the hierarchy's order.
pub fn to_string(motion: &Motion) -> String {
    use std::fmt::Write;
    let order = depth_first(&motion.skeleton);
    let mut out = String::from("HIERARCHY\n");
    write_hierarchy(&mut out, &motion.skeleton, &order);
    let _ = writeln!(out, "MOTION\nFrames: {}\nFrame Time: {}", motion.frames(), motion.frame_time);
    let mut row = String::new();
    for f in 0..motion.frames() {
        row.clear();
        write_row(&mut row, motion, f, &order);
        out.push_str(row.trim_end());
        out.push('\n');
    }
    out
}

/// The joints of `skeleton` depth first from each root, children in index order.
fn depth_first(skeleton: &Skeleton) -> Vec<usize> {
    let mut order: Vec<usize> = Vec::with_capacity(skeleton.len());
    let mut stack: Vec<usize> = (0..skeleton.len()).rev().filter(|&j| skeleton.joints[j].parent.is_none()).collect();
    while let Some(j) = stack.pop() {
        order.push(j);
        let mut children: Vec<usize> = skeleton.children(j).collect();
        children.reverse();
        stack.extend(children);
    }
    order
}

/// How many parents joint `j` has above it.
fn depth(skeleton: &Skeleton, mut j: usize) -> usize {
    let mut d = 0;
    while let Some(p) = skeleton.joints[j].parent {
        d += 1;
        j = p;
    }
    d
}

/// The HIERARCHY section's joints in `order`, each closed when the next is not its child.
fn write_hierarchy(out: &mut String, skeleton: &Skeleton, order: &[usize]) {
    use std::fmt::Write;
    let mut open: Vec<usize> = Vec::new();
    for &j in order {
        let joint = &skeleton.joints[j];
        while let Some(&top) = open.last() {
            if Some(top) == joint.parent {
                break;
            }
            close_joint(out, skeleton, top, depth(skeleton, top));
            open.pop();
        }
        let indent = "\t".repeat(depth(skeleton, j));
        let keyword = if joint.parent.is_none() { "ROOT" } else { "JOINT" };
        let o = joint.offset;
        let _ = writeln!(out, "{indent}{keyword} {}\n{indent}{{\n{indent}\tOFFSET {} {} {}", joint.name, o.x, o.y, o.z);
        let names: Vec<_> = joint.channels.iter().map(|c| c.bvh_name()).collect();
        let _ = writeln!(out, "{indent}\tCHANNELS {} {}", names.len(), names.join(" "));
        open.push(j);
    }
    while let Some(top) = open.pop() {
        close_joint(out, skeleton, top, depth(skeleton, top));
    }
}

/// Frame `f`'s channel values, each followed by a space, the joints in `order`.
fn write_row(row: &mut String, motion: &Motion, f: usize, order: &[usize]) {
    use std::fmt::Write;
    let (t, r) = (motion.local_translations(f), motion.local_rotations(f));
    for &j in order {
        let joint = &motion.skeleton.joints[j];
        let rotation_order: Vec<Channel> = joint.rotation_order().collect();
        let angles = <[Channel; 3]>::try_from(rotation_order).map(|o| degrees_from_rotation(o, r[j])).ok();
        let mut next_angle = angles.into_iter().flatten();
        for channel in &joint.channels {
            let value = match channel {
                Channel::PositionX => t[j].x,
                Channel::PositionY => t[j].y,
                Channel::PositionZ => t[j].z,
                _ => next_angle.next().unwrap_or(0.0) as f32,
            };
            let _ = write!(row, "{value} ");
        }
    }
}

fn close_joint(out: &mut String, skeleton: &Skeleton, joint: usize, depth: usize) {
    use std::fmt::Write;
    let indent = "\t".repeat(depth);
    let has_children = skeleton.children(joint).next().is_some();
    if let Some(e) = skeleton.joints[joint].end_site.or((!has_children).then_some(Vec3::ZERO)) {
        let _ =
            writeln!(out, "{indent}\tEnd Site\n{indent}\t{{\n{indent}\t\tOFFSET {} {} {}\n{indent}\t}}", e.x, e.y, e.z);
    }
    let _ = writeln!(out, "{indent}}}");
}

/// Writes `motion` to `path` atomically (a temporary file beside it, then a rename).
pub fn write(motion: &Motion, path: &Path) -> std::io::Result<()> {
    crate::fsutil::write_atomic(path, to_string(motion).as_bytes())
}
