//! From URDF text to a validated serial chain.

use std::collections::{HashMap, HashSet, VecDeque};

use nalgebra::{DMatrix, DVector, Dyn, Matrix4, OMatrix, OVector, Vector3, U6};
use urdf_rs::JointType;
use windup_core::{ForwardMap, Plant};

use crate::error::UrdfError;
use crate::kin::{self, Frame, Motion, Segment};
use crate::{MAX_ABS, MAX_DEPTH, MIN_AXIS_NORM};

/// What a movable joint of the chain is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum JointKind {
    /// Rotates about its axis within [lower, upper] (radians).
    Revolute,
    /// Rotates about its axis without position limits (lower = −∞, upper = +∞, radians).
    Continuous,
    /// Slides along its axis within [lower, upper] (metres).
    Prismatic,
}

/// One movable joint of a chain, in chain order (base to tip), with its limits from the file.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainJoint {
    /// The joint's `name` attribute.
    pub name: String,
    /// Revolute, continuous or prismatic.
    pub kind: JointKind,
    /// The unit axis in the joint frame (the file's `<axis xyz>`, normalised).
    pub axis: Vector3<f64>,
    /// Lower position limit: radians (revolute) or metres (prismatic); −∞ for continuous joints
    /// and for limits a URDF 1.2 file omits.
    pub lower: f64,
    /// Upper position limit, same units; +∞ where there is none.
    pub upper: f64,
    /// Velocity limit, radians or metres per second (> 0; +∞ where a URDF 1.2 file omits it).
    pub max_rate: f64,
}

/// How to read what a file leaves open.
#[derive(Debug, Clone, Default, PartialEq)]
#[non_exhaustive]
pub struct ChainOptions {
    /// The velocity limit (rad/s or m/s) of a joint whose `<limit>` has no `velocity`
    /// attribute. `None` (the default) refuses such a joint with
    /// [`UrdfError::MissingVelocityLimit`]; `Some(f64::INFINITY)` leaves it unlimited.
    pub default_velocity: Option<f64>,
    /// Whether an explicit `velocity="0"` (a joint that could never move; some exporters write
    /// it for "unknown") also takes [`ChainOptions::default_velocity`]. By default it is refused
    /// with [`UrdfError::ZeroVelocityLimit`], so that a file's 0 is never replaced unasked.
    pub replace_zero_velocity: bool,
}

impl ChainOptions {
    /// Use `v` (rad/s or m/s, > 0, may be +∞) where the file gives no velocity limit.
    pub fn with_default_velocity(mut self, v: f64) -> Self {
        self.default_velocity = Some(v);
        self
    }

    /// Let an explicit `velocity="0"` take the default velocity too.
    pub fn with_replace_zero_velocity(mut self, replace: bool) -> Self {
        self.replace_zero_velocity = replace;
        self
    }
}

/// The joints whose `<limit>` says `velocity="0"` (or another spelling of zero) outright:
/// `urdf-rs` reads an absent attribute as 0 too, and only the text tells them apart. A file
/// the reader cannot scan yields none (`urdf-rs` then reports what is malformed).
fn joints_with_zero_velocity(xml: &str) -> HashSet<String> {
    use quick_xml::events::Event;
    let mut reader = quick_xml::Reader::from_str(xml);
    let mut zero = HashSet::new();
    let mut joint: Option<String> = None;
    let attribute = |e: &quick_xml::events::BytesStart<'_>, key: &str| {
        e.try_get_attribute(key)
            .ok()
            .flatten()
            .and_then(|a| a.unescape_value().ok().map(|v| v.trim().to_string()))
    };
    loop {
        match reader.read_event() {
            Ok(Event::Start(e)) if e.name().as_ref() == b"joint" => joint = attribute(&e, "name"),
            Ok(Event::End(e)) if e.name().as_ref() == b"joint" => joint = None,
            Ok(Event::Start(e) | Event::Empty(e)) if e.name().as_ref() == b"limit" => {
                let v = attribute(&e, "velocity").and_then(|v| v.parse::<f64>().ok());
                if let (Some(name), true) = (&joint, v == Some(0.0)) {
                    zero.insert(name.clone());
                }
            }
            Ok(Event::Eof) | Err(_) => return zero,
            _ => {}
        }
    }
}

/// A serial chain from a URDF file, between a base link and a tip link, of any length: forward
/// kinematics, the base-frame geometric Jacobian and the joint limits.
///
/// - **Joint variables**: radians (revolute, continuous), metres (prismatic), in chain order
///   (base to tip, fixed joints skipped).
/// - **Pose** ([`UrdfChain::forward_kinematics`]): the tool point's 4 × 4 homogeneous transform
///   in the base link's frame, translation in metres. The tool point is the tip link's frame,
///   times the tool offset if one was set ([`UrdfChain::with_tool`]).
/// - **Jacobian** ([`UrdfChain::jacobian`]): 6 × n, rows (v_x, v_y, v_z, ω_x, ω_y, ω_z): the
///   linear velocity of the tool point (m per joint unit) then the angular velocity (rad per
///   joint unit), **both in the base frame** (Pinocchio's `LOCAL_WORLD_ALIGNED`). Note that
///   `windup_arm::SerialArm` uses the gripper frame instead; each plant's
///   [`ForwardMap::output_error`] is in its own Jacobian's frame, so `J·du ≈ output_error`
///   holds for both.
///
/// This type is sized at run time (its [`Plant`] has `Dyn` actuators, and evaluating it on a
/// `DMatrix` allocates nothing but the caller's matrices); [`crate::UrdfArm`] is the fixed-size,
/// allocation-free form for a control loop.
#[derive(Debug, Clone, PartialEq)]
pub struct UrdfChain {
    pub(crate) segments: Vec<Segment>,
    /// Fixed transform from the last movable joint's frame to the tip link.
    pub(crate) end: Frame,
    /// The user's tool offset, in the tip link's frame.
    pub(crate) tool: Frame,
    /// end·tool, the transform the walk applies last.
    pub(crate) tail: Frame,
    pub(crate) joints: Vec<ChainJoint>,
    base: String,
    tip: String,
}

/// The deepest element nesting in `text`, counted the way an XML parser would (comments, CDATA,
/// processing instructions, declarations, closing and self-closing tags handled; quoted
/// attribute values may hold `>`). Stops counting at `limit + 1`.
fn nesting_depth(text: &str, limit: usize) -> usize {
    let b = text.as_bytes();
    let find = |from: usize, pat: &[u8]| -> usize {
        b.get(from..)
            .and_then(|rest| rest.windows(pat.len()).position(|w| w == pat))
            .map_or(b.len(), |k| from + k + pat.len())
    };
    let (mut i, mut depth, mut max) = (0, 0usize, 0usize);
    while i < b.len() {
        if b[i] != b'<' {
            i += 1;
            continue;
        }
        let rest = &b[i..];
        if rest.starts_with(b"<!--") {
            i = find(i + 4, b"-->");
        } else if rest.starts_with(b"<![CDATA[") {
            i = find(i + 9, b"]]>");
        } else if rest.starts_with(b"<?") {
            i = find(i + 2, b"?>");
        } else if rest.starts_with(b"<!") {
            i = find(i + 2, b">");
        } else if rest.starts_with(b"</") {
            depth = depth.saturating_sub(1);
            i = find(i + 2, b">");
        } else {
            // An opening tag: find its end outside quotes; `/>` closes it at once.
            let mut k = i + 1;
            let mut quote = None;
            while k < b.len() {
                match (quote, b[k]) {
                    (None, b'"' | b'\'') => quote = Some(b[k]),
                    (Some(qc), c) if c == qc => quote = None,
                    (None, b'>') => break,
                    _ => {}
                }
                k += 1;
            }
            let self_closing = k < b.len() && k > i + 1 && b[k - 1] == b'/';
            if !self_closing {
                depth += 1;
                max = max.max(depth);
                if max > limit {
                    return max;
                }
            }
            i = k + 1;
        }
    }
    max
}

/// The name of the first element (after the prolog, comments and declarations), if any.
fn root_name(text: &str) -> Option<&str> {
    let mut rest = text;
    loop {
        let start = rest.find('<')?;
        rest = &rest[start..];
        let skip_to = |pat: &str| rest.find(pat).map(|k| k + pat.len());
        let next = if rest.starts_with("<!--") {
            skip_to("-->")?
        } else if rest.starts_with("<?") {
            skip_to("?>")?
        } else if rest.starts_with("<!") {
            skip_to(">")?
        } else {
            let name = &rest[1..];
            let end = name
                .find(|c: char| c.is_whitespace() || c == '/' || c == '>')
                .unwrap_or(name.len());
            return Some(&name[..end]);
        };
        rest = &rest[next..];
    }
}

/// `urdf_rs::read_from_string`, with the nesting guarded, the root checked and any panic caught.
fn parse(text: &str) -> Result<urdf_rs::Robot, UrdfError> {
    let depth = nesting_depth(text, MAX_DEPTH);
    if depth > MAX_DEPTH {
        return Err(UrdfError::TooDeep { depth, max: MAX_DEPTH });
    }
    // urdf-rs reads any root element as a robot; a URDF's is <robot>.
    match root_name(text) {
        Some("robot") | None => {}
        Some(other) => {
            return Err(UrdfError::Malformed {
                message: format!("the root element is <{other}>, not <robot>"),
            })
        }
    }
    match std::panic::catch_unwind(|| urdf_rs::read_from_string(text)) {
        Ok(Ok(robot)) => Ok(robot),
        Ok(Err(e)) => Err(UrdfError::Malformed { message: e.to_string() }),
        Err(payload) => {
            let message = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_default();
            Err(UrdfError::ParserPanicked { message })
        }
    }
}

fn check_number(element: &str, attribute: &'static str, value: f64) -> Result<(), UrdfError> {
    if !value.is_finite() {
        return Err(UrdfError::NonFinite {
            element: element.to_string(),
            attribute,
            value,
        });
    }
    if value.abs() > MAX_ABS {
        return Err(UrdfError::OutOfRange {
            element: element.to_string(),
            attribute,
            value,
            bound: MAX_ABS,
        });
    }
    Ok(())
}

/// A limit that may be ±∞ (no limit) but not NaN nor finite beyond [`MAX_ABS`].
fn check_limit(element: &str, attribute: &'static str, value: f64) -> Result<(), UrdfError> {
    if value.is_infinite() {
        return Ok(());
    }
    check_number(element, attribute, value)
}

fn joint_origin(joint: &urdf_rs::Joint) -> Result<Frame, UrdfError> {
    let element = format!("joint `{}`", joint.name);
    for &v in joint.origin.xyz.iter() {
        check_number(&element, "origin xyz", v)?;
    }
    for &v in joint.origin.rpy.iter() {
        check_number(&element, "origin rpy", v)?;
    }
    Ok(Frame::from_xyz_rpy(joint.origin.xyz.0, joint.origin.rpy.0))
}

fn movable_joint(
    joint: &urdf_rs::Joint,
    kind: JointKind,
    options: &ChainOptions,
    zero_velocity: &HashSet<String>,
) -> Result<ChainJoint, UrdfError> {
    let element = format!("joint `{}`", joint.name);
    let name = joint.name.clone();
    for &v in joint.axis.xyz.iter() {
        check_number(&element, "axis xyz", v)?;
    }
    let raw = Vector3::from(joint.axis.xyz.0);
    let norm = raw.norm();
    if norm < MIN_AXIS_NORM {
        return Err(UrdfError::ZeroAxis { joint: name, norm });
    }
    let limit = &joint.limit;
    check_limit(&element, "limit lower", limit.lower)?;
    check_limit(&element, "limit upper", limit.upper)?;
    check_limit(&element, "limit velocity", limit.velocity)?;
    let (lower, upper) = match kind {
        JointKind::Continuous => (f64::NEG_INFINITY, f64::INFINITY),
        _ => {
            if limit.lower == 0.0 && limit.upper == 0.0 && limit.velocity == 0.0 {
                return Err(UrdfError::InvalidLimit {
                    joint: name,
                    reason: "no <limit> element (required on revolute and prismatic joints)".into(),
                });
            }
            if limit.lower > limit.upper {
                return Err(UrdfError::InvalidLimit {
                    joint: name,
                    reason: format!("lower {} > upper {}", limit.lower, limit.upper),
                });
            }
            (limit.lower, limit.upper)
        }
    };
    let max_rate = match limit.velocity {
        v if v < 0.0 => {
            return Err(UrdfError::InvalidLimit {
                joint: name,
                reason: format!("velocity {v} is negative"),
            })
        }
        0.0 if zero_velocity.contains(&joint.name) && !options.replace_zero_velocity => {
            return Err(UrdfError::ZeroVelocityLimit { joint: name })
        }
        // The default is checked before the file is read.
        0.0 => match options.default_velocity {
            Some(d) => d,
            None => return Err(UrdfError::MissingVelocityLimit { joint: name }),
        },
        v => v,
    };
    Ok(ChainJoint {
        name,
        kind,
        axis: raw / norm,
        lower,
        upper,
        max_rate,
    })
}

impl UrdfChain {
    /// The chain from `base_link` down to `tip_link` in the URDF text `xml`, with the default
    /// [`ChainOptions`].
    pub fn from_urdf_str(xml: &str, base_link: &str, tip_link: &str) -> Result<Self, UrdfError> {
        Self::from_urdf_str_with(xml, base_link, tip_link, &ChainOptions::default())
    }

    /// The chain from the URDF file at `path` (read as UTF-8; `xacro` is not run).
    pub fn from_file(path: impl AsRef<std::path::Path>, base_link: &str, tip_link: &str) -> Result<Self, UrdfError> {
        Self::from_file_with(path, base_link, tip_link, &ChainOptions::default())
    }

    /// [`UrdfChain::from_file`] with options.
    pub fn from_file_with(
        path: impl AsRef<std::path::Path>,
        base_link: &str,
        tip_link: &str,
        options: &ChainOptions,
    ) -> Result<Self, UrdfError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| UrdfError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        Self::from_urdf_str_with(&text, base_link, tip_link, options)
    }

    /// The chain from `base_link` down to `tip_link` in `xml`.
    ///
    /// The whole file must be a tree: unique link and joint names, every joint's parent and
    /// child links defined, no link the child of two joints, no cycle. Only the joints on the
    /// chain are read further (their numbers checked, their types and mimic tags refused where
    /// unsupported); everything else — other branches, meshes, materials, `package://` URIs,
    /// `<transmission>` and `<gazebo>` — is ignored.
    pub fn from_urdf_str_with(
        xml: &str,
        base_link: &str,
        tip_link: &str,
        options: &ChainOptions,
    ) -> Result<Self, UrdfError> {
        if let Some(d) = options.default_velocity {
            if !(d > 0.0 && (d.is_infinite() || d <= MAX_ABS)) {
                return Err(UrdfError::InvalidDefaultVelocity { value: d });
            }
        }
        let robot = parse(xml)?;
        let zero_velocity = joints_with_zero_velocity(xml);
        let mut link_index: HashMap<&str, usize> = HashMap::with_capacity(robot.links.len());
        for (i, l) in robot.links.iter().enumerate() {
            if link_index.insert(l.name.as_str(), i).is_some() {
                return Err(UrdfError::DuplicateLink { link: l.name.clone() });
            }
        }
        let mut joint_names: HashMap<&str, ()> = HashMap::with_capacity(robot.joints.len());
        // parent_joint[link] = the joint whose child it is.
        let mut parent_joint: Vec<Option<usize>> = vec![None; robot.links.len()];
        let mut children: Vec<Vec<usize>> = vec![Vec::new(); robot.links.len()];
        for (ji, j) in robot.joints.iter().enumerate() {
            if joint_names.insert(j.name.as_str(), ()).is_some() {
                return Err(UrdfError::DuplicateJoint { joint: j.name.clone() });
            }
            let find = |role: &'static str, link: &str| {
                link_index.get(link).copied().ok_or_else(|| UrdfError::UnknownLink {
                    joint: j.name.clone(),
                    role,
                    link: link.to_string(),
                })
            };
            let parent = find("parent", &j.parent.link)?;
            let child = find("child", &j.child.link)?;
            if let Some(first) = parent_joint[child] {
                return Err(UrdfError::ClosedChain {
                    link: j.child.link.clone(),
                    first: robot.joints[first].name.clone(),
                    second: j.name.clone(),
                });
            }
            parent_joint[child] = Some(ji);
            children[parent].push(child);
        }
        // A tree: every link is reached from the links without a parent joint.
        let mut reached = vec![false; robot.links.len()];
        let mut queue: VecDeque<usize> = (0..robot.links.len()).filter(|&l| parent_joint[l].is_none()).collect();
        for &l in &queue {
            reached[l] = true;
        }
        while let Some(l) = queue.pop_front() {
            for &c in &children[l] {
                if !reached[c] {
                    reached[c] = true;
                    queue.push_back(c);
                }
            }
        }
        if let Some(l) = reached.iter().position(|r| !r) {
            return Err(UrdfError::Cycle {
                link: robot.links[l].name.clone(),
            });
        }
        let missing = |role, link: &str| UrdfError::MissingLink {
            role,
            link: link.to_string(),
            links: robot.links.iter().map(|l| l.name.clone()).collect(),
        };
        let base = *link_index.get(base_link).ok_or_else(|| missing("base", base_link))?;
        let tip = *link_index.get(tip_link).ok_or_else(|| missing("tip", tip_link))?;
        // Up from the tip to the base (the tree check bounds this walk).
        let mut path = Vec::new();
        let mut cur = tip;
        while cur != base {
            let Some(ji) = parent_joint[cur] else {
                return Err(UrdfError::TipNotBelowBase {
                    base: base_link.to_string(),
                    tip: tip_link.to_string(),
                });
            };
            path.push(ji);
            cur = link_index[robot.joints[ji].parent.link.as_str()];
        }
        if path.is_empty() {
            return Err(UrdfError::TipNotBelowBase {
                base: base_link.to_string(),
                tip: tip_link.to_string(),
            });
        }
        path.reverse();

        let mut segments = Vec::new();
        let mut joints = Vec::new();
        let mut pending = Frame::identity();
        for &ji in &path {
            let j = &robot.joints[ji];
            if let Some(m) = &j.mimic {
                return Err(UrdfError::MimicJoint {
                    joint: j.name.clone(),
                    mimics: m.joint.clone(),
                });
            }
            let (kind, motion) = match j.joint_type {
                JointType::Fixed => {
                    pending = pending.then(&joint_origin(j)?);
                    continue;
                }
                JointType::Revolute => (JointKind::Revolute, Motion::Rotate),
                JointType::Continuous => (JointKind::Continuous, Motion::Rotate),
                JointType::Prismatic => (JointKind::Prismatic, Motion::Slide),
                JointType::Floating | JointType::Planar | JointType::Spherical => {
                    return Err(UrdfError::UnsupportedJoint {
                        joint: j.name.clone(),
                        kind: match j.joint_type {
                            JointType::Floating => "floating",
                            JointType::Planar => "planar",
                            _ => "spherical",
                        },
                    })
                }
            };
            let origin = joint_origin(j)?;
            let info = movable_joint(j, kind, options, &zero_velocity)?;
            segments.push((pending.then(&origin), info.axis, motion));
            joints.push(info);
            pending = Frame::identity();
        }
        if segments.is_empty() {
            return Err(UrdfError::NoJoints {
                base: base_link.to_string(),
                tip: tip_link.to_string(),
            });
        }
        let (segments, end) = kin::canonical_chain(&segments, &pending);
        Ok(Self {
            segments,
            end,
            tool: Frame::identity(),
            tail: end,
            joints,
            base: base_link.to_string(),
            tip: tip_link.to_string(),
        })
    }

    /// The same chain with a tool offset: `tool` is the tool point's pose in the tip link's
    /// frame (4 × 4 rigid transform, translation in metres). Replaces any previous offset.
    /// Refused ([`UrdfError::InvalidTool`]) unless every entry is finite, the last row is
    /// (0, 0, 0, 1), the rotation block is orthonormal to 1e-9 with determinant +1, and the
    /// translation is at most [`MAX_ABS`] m.
    pub fn with_tool(mut self, tool: &Matrix4<f64>) -> Result<Self, UrdfError> {
        self.tool = Frame::from_matrix(tool).map_err(|reason| UrdfError::InvalidTool { reason })?;
        self.tail = self.end.then(&self.tool);
        Ok(self)
    }

    /// The tool offset (identity unless [`UrdfChain::with_tool`] set one).
    pub fn tool(&self) -> Matrix4<f64> {
        self.tool.to_matrix()
    }

    /// Number of movable joints n.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// The movable joints in chain order, with their limits.
    pub fn joints(&self) -> &[ChainJoint] {
        &self.joints
    }

    /// The base link's name.
    pub fn base_link(&self) -> &str {
        &self.base
    }

    /// The tip link's name.
    pub fn tip_link(&self) -> &str {
        &self.tip
    }

    /// Lower position limits (rad or m; −∞ where none).
    pub fn lower(&self) -> DVector<f64> {
        DVector::from_iterator(self.dof(), self.joints.iter().map(|j| j.lower))
    }

    /// Upper position limits (rad or m; +∞ where none).
    pub fn upper(&self) -> DVector<f64> {
        DVector::from_iterator(self.dof(), self.joints.iter().map(|j| j.upper))
    }

    /// Velocity limits (rad/s or m/s; +∞ where none).
    pub fn max_rate(&self) -> DVector<f64> {
        DVector::from_iterator(self.dof(), self.joints.iter().map(|j| j.max_rate))
    }

    fn check_len(&self, q: &[f64]) -> Result<(), UrdfError> {
        if q.len() != self.dof() {
            return Err(UrdfError::WrongLength {
                expected: self.dof(),
                found: q.len(),
            });
        }
        Ok(())
    }

    /// The tool point's pose in the base link's frame at joint variables `q` (rad or m, one per
    /// movable joint; [`UrdfError::JointCount`] otherwise). Translation in metres.
    pub fn forward_kinematics(&self, q: &[f64]) -> Result<Matrix4<f64>, UrdfError> {
        self.check_len(q)?;
        Ok(kin::walk::<Dyn, nalgebra::VecStorage<f64, U6, Dyn>>(&self.segments, &self.tail, q, None).to_matrix())
    }

    /// The base-frame geometric Jacobian at `q` (6 × n; see the type's docs for the rows).
    pub fn jacobian(&self, q: &[f64]) -> Result<DMatrix<f64>, UrdfError> {
        Ok(self.forward_and_jacobian(q)?.1)
    }

    /// Pose and Jacobian from one pass.
    pub fn forward_and_jacobian(&self, q: &[f64]) -> Result<(Matrix4<f64>, DMatrix<f64>), UrdfError> {
        self.check_len(q)?;
        let mut j = DMatrix::zeros(6, self.dof());
        let t = self.walk_dyn(q, &mut j);
        Ok((t, j))
    }

    fn walk_dyn(&self, q: &[f64], j: &mut DMatrix<f64>) -> Matrix4<f64> {
        let mut view = j.fixed_rows_mut::<6>(0);
        kin::walk(&self.segments, &self.tail, q, Some(&mut view)).to_matrix()
    }
}

/// The [`Plant`] of a run-time-sized chain: J is the base-frame Jacobian (6 × n). A command of
/// the wrong length (a caller's bug: the allocators size it from [`Plant::dims`]) gives a J of
/// NaN, which the allocators refuse, rather than a panic.
impl Plant for UrdfChain {
    type Outputs = U6;
    type Actuators = Dyn;

    fn dims(&self) -> (U6, Dyn) {
        (U6, Dyn(self.dof()))
    }

    fn effectiveness(&self, command: &DVector<f64>, j: &mut OMatrix<f64, U6, Dyn>) {
        if command.len() != self.dof() || j.ncols() != self.dof() {
            j.fill(f64::NAN);
            return;
        }
        kin::walk(&self.segments, &self.tail, command.as_slice(), Some(j));
    }
}

/// Output: the tool pose (4 × 4, base frame, metres); error in the base frame like the rows of
/// J (see [`UrdfChain`]).
impl ForwardMap for UrdfChain {
    type Output = Matrix4<f64>;

    fn forward(&self, command: &DVector<f64>) -> Matrix4<f64> {
        self.forward_kinematics(command.as_slice())
            .unwrap_or_else(|_| Matrix4::from_element(f64::NAN))
    }

    fn forward_and_effectiveness(&self, command: &DVector<f64>, j: &mut OMatrix<f64, U6, Dyn>) -> Matrix4<f64> {
        if command.len() != self.dof() || j.ncols() != self.dof() {
            j.fill(f64::NAN);
            return Matrix4::from_element(f64::NAN);
        }
        kin::walk(&self.segments, &self.tail, command.as_slice(), Some(j)).to_matrix()
    }

    /// (p_d − p_a, δ) in the base frame, with R_d ≈ (I + \[δ\]×)·R_a (metres, radians).
    fn output_error(&self, desired: &Matrix4<f64>, actual: &Matrix4<f64>, out: &mut OVector<f64, U6>) {
        let mut e = [0.0; 6];
        kin::base_frame_error(desired, actual, &mut e);
        out.copy_from_slice(&e);
    }
}
