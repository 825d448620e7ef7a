//! Why a URDF file or a chain in it was refused.

use thiserror::Error;

/// A URDF input refused, naming the element at fault (a joint, a link, an attribute).
///
/// Every path from text to a chain returns this instead of panicking.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum UrdfError {
    /// The file could not be read.
    #[error("cannot read {path}: {message}")]
    Io {
        /// The path given.
        path: String,
        /// The operating system's message.
        message: String,
    },
    /// Not well-formed XML, or XML that is not a URDF `<robot>` (as `urdf-rs` reports it).
    #[error("malformed URDF: {message}")]
    Malformed {
        /// The parser's message.
        message: String,
    },
    /// Elements nested deeper than [`crate::MAX_DEPTH`]: refused before parsing, because the
    /// parser recurses once per level and a deep enough file would overflow the stack.
    #[error("elements nested {depth} deep (at most {max} accepted)")]
    TooDeep {
        /// The depth found.
        depth: usize,
        /// The largest depth accepted.
        max: usize,
    },
    /// The parser panicked on this input (caught; reported instead of unwinding into the caller).
    #[error("the URDF parser failed on this input: {message}")]
    ParserPanicked {
        /// The panic's message, if it had one.
        message: String,
    },
    /// Two `<link>` elements share a name.
    #[error("link `{link}` is defined twice")]
    DuplicateLink {
        /// The name.
        link: String,
    },
    /// Two `<joint>` elements share a name.
    #[error("joint `{joint}` is defined twice")]
    DuplicateJoint {
        /// The name.
        joint: String,
    },
    /// The base or tip link asked for is not in the file.
    #[error("the {role} link `{link}` is not in the file; its links: {}", links.join(", "))]
    MissingLink {
        /// `"base"` or `"tip"`.
        role: &'static str,
        /// The name asked for.
        link: String,
        /// The file's links, in its order.
        links: Vec<String>,
    },
    /// A joint's `<parent>` or `<child>` names a link that is not in the file.
    #[error("joint `{joint}`: its {role} link `{link}` is not in the file")]
    UnknownLink {
        /// The joint.
        joint: String,
        /// `"parent"` or `"child"`.
        role: &'static str,
        /// The link it names.
        link: String,
    },
    /// A link is the child of two joints: a closed chain, which URDF (a tree) cannot describe.
    #[error("link `{link}` is the child of two joints, `{first}` and `{second}` (closed chain)")]
    ClosedChain {
        /// The link.
        link: String,
        /// The first joint naming it as child.
        first: String,
        /// The second.
        second: String,
    },
    /// Following parent joints up from a link comes back to it.
    #[error("the joints above link `{link}` form a cycle")]
    Cycle {
        /// A link on the cycle.
        link: String,
    },
    /// The tip link is not a descendant of the base link (it is the base, above it, or on
    /// another branch).
    #[error("tip link `{tip}` is not below base link `{base}`")]
    TipNotBelowBase {
        /// The base asked for.
        base: String,
        /// The tip asked for.
        tip: String,
    },
    /// A joint on the chain has a `<mimic>` element: its variable would not be free.
    #[error("joint `{joint}` on the chain mimics joint `{mimics}` (mimic joints are not supported)")]
    MimicJoint {
        /// The joint.
        joint: String,
        /// The joint it copies.
        mimics: String,
    },
    /// A joint on the chain is planar, floating or spherical (more than one variable).
    #[error("joint `{joint}` on the chain is {kind} (only revolute, continuous, prismatic and fixed are supported)")]
    UnsupportedJoint {
        /// The joint.
        joint: String,
        /// Its type.
        kind: &'static str,
    },
    /// A number the chain uses is NaN or infinite where a finite value is needed.
    #[error("{element}: {attribute} = {value} is not finite")]
    NonFinite {
        /// The element (e.g. ``joint `j2` ``).
        element: String,
        /// The attribute (e.g. `origin xyz`).
        attribute: &'static str,
        /// The value.
        value: f64,
    },
    /// A number the chain uses is larger in magnitude than [`crate::MAX_ABS`].
    #[error("{element}: {attribute} = {value} is larger in magnitude than {bound}")]
    OutOfRange {
        /// The element.
        element: String,
        /// The attribute.
        attribute: &'static str,
        /// The value.
        value: f64,
        /// The bound ([`crate::MAX_ABS`]).
        bound: f64,
    },
    /// A joint's `<axis xyz>` has (almost) zero length (below [`crate::MIN_AXIS_NORM`]).
    #[error("joint `{joint}`: axis has length {norm} (a zero axis has no direction)")]
    ZeroAxis {
        /// The joint.
        joint: String,
        /// The axis length.
        norm: f64,
    },
    /// A revolute or prismatic joint whose position limits are unusable: lower > upper, or the
    /// `<limit>` element missing (read by `urdf-rs` as lower = upper = velocity = 0).
    #[error("joint `{joint}`: {reason}")]
    InvalidLimit {
        /// The joint.
        joint: String,
        /// What is wrong.
        reason: String,
    },
    /// A joint's `<limit>` has no velocity and no default was given
    /// ([`crate::ChainOptions::default_velocity`]).
    #[error(
        "joint `{joint}` has no velocity limit in the file; give a default velocity (rad/s or m/s) for such joints"
    )]
    MissingVelocityLimit {
        /// The joint.
        joint: String,
    },
    /// A joint's `<limit>` says `velocity="0"`: the joint could never move. Some exporters
    /// write 0 for "unknown"; [`crate::ChainOptions::replace_zero_velocity`] with a default
    /// velocity reads it so.
    #[error("joint `{joint}` has velocity=\"0\" in the file, so it could never move; fix the file, make the joint fixed, or give a default velocity (rad/s or m/s) and ask for it to replace zeros")]
    ZeroVelocityLimit {
        /// The joint.
        joint: String,
    },
    /// The default velocity limit given for joints without one is not > 0 (it may be +∞).
    #[error("default velocity {value} must be > 0 (rad/s or m/s; inf leaves such joints unlimited)")]
    InvalidDefaultVelocity {
        /// The value given.
        value: f64,
    },
    /// Base to tip holds no revolute, continuous or prismatic joint.
    #[error("no movable joint between `{base}` and `{tip}`")]
    NoJoints {
        /// The base.
        base: String,
        /// The tip.
        tip: String,
    },
    /// A fixed-size arm was asked for with a joint count the chain does not have.
    #[error("the chain has {found} movable joints, the arm type {expected}")]
    JointCount {
        /// The arm type's N.
        expected: usize,
        /// The chain's count.
        found: usize,
    },
    /// Joint variables of the wrong length were given to a run-time-sized chain.
    #[error("q has {found} entries, the chain {expected} movable joints")]
    WrongLength {
        /// The chain's joint count.
        expected: usize,
        /// The length given.
        found: usize,
    },
    /// The tool offset is not a finite rigid transform.
    #[error("tool offset: {reason}")]
    InvalidTool {
        /// What is wrong.
        reason: String,
    },
}
