//! Building a [`Model`] (or, for any DOF, a [`crate::DynModel`]) from URDF
//! (feature `std`).
//!
//! Fixed joints and locked joints are folded: the child link's inertia is merged
//! into the body that carries it, and its child joints are re-anchored. Meshes
//! and `package://` paths are never read; `<visual>`, `<collision>` and
//! `<material>` elements are cut from the text before parsing, so geometry can
//! never refuse a model.
//!
//! What loads with a caveat is reported as a [`LoadWarning`]
//! ([`UrdfModel::warnings`]): mimic joints loaded as independent joints
//! ([`MimicMode`]) and inconsistent link inertias ([`InertiaPolicy`]).

use crate::dof::{Dof, DofAlloc};
pub use crate::inertia_policy::{InertiaPolicy, InertiaViolation};
use crate::joint::JointKind;
pub use crate::mimic::{Coupled, Coupling, MimicLink, MimicMode};
use crate::model::{
    self, BodySpec, Frame, JointLimits, Model, ModelOf, TipSpec, BASE, DEFAULT_GRAVITY,
};
use crate::spatial::{Inertia, Se3};
use crate::urdf_experiment::UrdfExperiment;
use nalgebra::{Matrix3, Vector3};
use std::collections::HashMap;
use std::format;
use std::string::{String, ToString};
use std::vec::Vec;

/// A URDF problem. Every variant names the file and the element.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum UrdfError {
    /// The file could not be read.
    #[error("{file}: cannot read: {message}")]
    Io {
        /// File.
        file: String,
        /// OS error.
        message: String,
    },
    /// The XML is malformed or does not follow the URDF schema.
    #[error("{file}: malformed URDF: {message}")]
    Parse {
        /// File.
        file: String,
        /// Parser message.
        message: String,
    },
    /// An attribute has an invalid value.
    #[error("{file}: {element}: `{attribute}` = {value}: {reason}")]
    InvalidValue {
        /// File.
        file: String,
        /// E.g. `link 'l1' <inertial>`.
        element: String,
        /// E.g. `mass value`.
        attribute: &'static str,
        /// The value found.
        value: String,
        /// What is wrong.
        reason: &'static str,
    },
    /// Floating, planar or spherical joints.
    #[error("{file}: joint '{joint}' has unsupported type `{kind}` (supported: revolute, continuous, prismatic, fixed)")]
    UnsupportedJoint {
        /// File.
        file: String,
        /// Joint.
        joint: String,
        /// Its type.
        kind: String,
    },
    /// A joint names a link that does not exist.
    #[error("{file}: joint '{joint}' names {role} link '{link}', which does not exist")]
    MissingLink {
        /// File.
        file: String,
        /// Joint.
        joint: String,
        /// "parent" or "child".
        role: &'static str,
        /// The missing link.
        link: String,
    },
    /// Two links or two joints share a name.
    #[error("{file}: duplicate {element} name '{name}'")]
    Duplicate {
        /// File.
        file: String,
        /// "link" or "joint".
        element: &'static str,
        /// The name.
        name: String,
    },
    /// A link is the child of two joints.
    #[error("{file}: link '{link}' is the child of two joints ('{first}' and '{second}')")]
    TwoParents {
        /// File.
        file: String,
        /// Link.
        link: String,
        /// First joint.
        first: String,
        /// Second joint.
        second: String,
    },
    /// The joints form a cycle.
    #[error("{file}: the kinematic graph has a cycle through link '{link}'")]
    Cycle {
        /// File.
        file: String,
        /// A link on the cycle.
        link: String,
    },
    /// More than one root link, or none.
    #[error("{file}: expected exactly one root link, found {count}: [{roots}]")]
    Roots {
        /// File.
        file: String,
        /// Number found.
        count: usize,
        /// Their names, comma separated.
        roots: String,
    },
    /// A frame was asked for by a link name the file does not have.
    #[error("{file}: no link named '{link}' (links: [{known}])")]
    UnknownLink {
        /// File.
        file: String,
        /// Requested name.
        link: String,
        /// The file's links, comma separated.
        known: String,
    },
    /// The requested tip link does not exist.
    #[error("{file}: tip link '{tip}' does not exist")]
    UnknownTip {
        /// File.
        file: String,
        /// Requested name.
        tip: String,
    },
    /// A locked joint does not exist or cannot be locked.
    #[error("{file}: cannot lock joint '{joint}': {reason} (movable joints: [{known}])")]
    BadLock {
        /// File.
        file: String,
        /// Joint.
        joint: String,
        /// Why.
        reason: &'static str,
        /// Movable joints, comma separated.
        known: String,
    },
    /// An option names a joint that is not an active joint of the model.
    #[error(
        "{file}: {option} names joint '{joint}', which is not an active joint (active: [{known}])"
    )]
    UnknownJoint {
        /// File.
        file: String,
        /// Which option.
        option: &'static str,
        /// The name given.
        joint: String,
        /// Movable joints, comma separated.
        known: String,
    },
    /// A `<mimic>` element that cannot be honoured.
    #[error("{file}: joint '{joint}' mimics '{mimicked}': {reason}")]
    Mimic {
        /// File.
        file: String,
        /// Mimic joint.
        joint: String,
        /// Joint it follows.
        mimicked: String,
        /// Why.
        reason: &'static str,
    },
    /// More active joints than the caller supports.
    #[error("{file}: {dof} active joints; supported: {}", dof_range(*max))]
    Dof {
        /// File.
        file: String,
        /// Active joints found.
        dof: usize,
        /// Maximum supported (`usize::MAX`: no limit).
        max: usize,
    },
}

/// An option value that names no choice (`mimic = "lenient"`).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{option} = `{value}`: expected one of {known}")]
pub struct OptionValueError {
    /// The option.
    pub option: &'static str,
    /// The value given.
    pub value: String,
    /// The accepted values, comma separated.
    pub known: &'static str,
}

/// Something the loader accepted but the user should know. Every variant names
/// the file and the element.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum LoadWarning {
    /// A mimic joint loaded as an independent joint ([`MimicMode::Independent`]).
    MimicIndependent {
        /// File.
        file: String,
        /// The mimic joint.
        joint: String,
        /// The joint it mimics.
        mimicked: String,
        /// `multiplier` (1 when absent).
        multiplier: f64,
        /// `offset` \[rad or m\] (0 when absent).
        offset: f64,
    },
    /// An inconsistent link inertia loaded as written ([`InertiaPolicy::Warn`]).
    InertiaKept {
        /// File.
        file: String,
        /// Link.
        link: String,
        /// The violated inequality and by how much.
        violation: InertiaViolation,
    },
    /// An inconsistent link inertia replaced by the nearest consistent one
    /// ([`InertiaPolicy::Balance`]).
    InertiaBalanced {
        /// File.
        file: String,
        /// Link.
        link: String,
        /// The violated inequality and by how much.
        violation: InertiaViolation,
        /// Principal moments before, ascending \[kg·m²\].
        before: [f64; 3],
        /// The same moments after \[kg·m²\].
        after: [f64; 3],
        /// Frobenius norm of the change of the inertia tensor \[kg·m²\].
        change: f64,
    },
}

impl core::fmt::Display for LoadWarning {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::MimicIndependent { file, joint, mimicked, multiplier, offset } => write!(
                f,
                "{file}: joint '{joint}' mimics '{mimicked}' (multiplier {multiplier}, offset {offset}): loaded as an independent joint, as Pinocchio does (mimic = \"coupled\" couples it; or lock it)"
            ),
            Self::InertiaKept { file, link, violation } => write!(
                f,
                "{file}: link '{link}' <inertial>: {violation}; loaded as written (inertia = \"strict\" refuses it, \"balance\" repairs it)"
            ),
            Self::InertiaBalanced { file, link, violation, before, after, change } => write!(
                f,
                "{file}: link '{link}' <inertial>: {violation}; balanced: principal moments [{:.3e}, {:.3e}, {:.3e}] -> [{:.3e}, {:.3e}, {:.3e}] kg·m², change {change:.3e} kg·m² (Frobenius norm)",
                before[0], before[1], before[2], after[0], after[1], after[2]
            ),
        }
    }
}

/// Options for loading a URDF.
#[derive(Clone, Debug, PartialEq)]
pub struct UrdfOptions {
    /// Tip link (default: the single leaf link).
    pub tip: Option<String>,
    /// Joints folded into fixed transforms at the given position \[rad or m\].
    pub lock: Vec<(String, f64)>,
    /// Gravity in the base frame \[m/s²\].
    pub gravity: [f64; 3],
    /// Reflected rotor inertia per joint name \[kg·m² or kg\] (URDF has no field for it).
    pub armature: Vec<(String, f64)>,
    /// How `<mimic>` joints load (default: independent, as Pinocchio).
    pub mimic: MimicMode,
    /// What an inconsistent link inertia does (default: load it and warn).
    pub inertia: InertiaPolicy,
}

impl Default for UrdfOptions {
    fn default() -> Self {
        Self {
            tip: None,
            lock: Vec::new(),
            gravity: DEFAULT_GRAVITY,
            armature: Vec::new(),
            mimic: MimicMode::default(),
            inertia: InertiaPolicy::default(),
        }
    }
}

impl UrdfOptions {
    /// Options with a tip link.
    pub fn with_tip(mut self, tip: &str) -> Self {
        self.tip = Some(tip.into());
        self
    }
    /// Options with the armature of one joint.
    pub fn armature(mut self, joint: &str, value: f64) -> Self {
        self.armature.push((joint.into(), value));
        self
    }
    /// Options with one more locked joint.
    pub fn lock(mut self, joint: &str, position: f64) -> Self {
        self.lock.push((joint.into(), position));
        self
    }
    /// Options with this mimic mode.
    pub fn mimic(mut self, mode: MimicMode) -> Self {
        self.mimic = mode;
        self
    }
    /// Options with this inertia policy.
    pub fn inertia(mut self, policy: InertiaPolicy) -> Self {
        self.inertia = policy;
        self
    }
}

/// A parsed and validated URDF whose DOF is known only at run time; turn it into
/// a [`Model`] with [`UrdfModel::build`] (or dispatch with [`crate::with_dof!`]).
#[derive(Clone, Debug)]
pub struct UrdfModel {
    /// Source label (file path or `<string>`).
    pub file: String,
    /// Robot name.
    pub name: String,
    /// Bodies in depth-first order.
    pub bodies: Vec<BodySpec>,
    /// The tip: the chosen link, else the single leaf; `None` for a tree with
    /// several leaves and no tip chosen (the frame kinematics still work).
    pub tip: Option<TipSpec>,
    /// Gravity.
    pub gravity: [f64; 3],
    /// Every link: (name, carrying body or [`BASE`], pose in that body).
    pub links: Vec<(String, usize, Se3)>,
    /// Armature per body.
    pub armature: Vec<f64>,
    /// What loaded with a caveat, in file order.
    pub warnings: Vec<LoadWarning>,
    /// The mimic coupling ([`MimicMode::Coupled`] and at least one free mimic joint).
    pub coupling: Option<Coupling>,
    /// The experiment it carries: its `<anat:experiment>`, with every lock
    /// the loader applied ([`crate::urdf_experiment`]).
    pub experiment: UrdfExperiment,
}

impl UrdfModel {
    /// Parse a URDF file.
    pub fn from_file(
        path: impl AsRef<std::path::Path>,
        opts: &UrdfOptions,
    ) -> Result<Self, UrdfError> {
        let path = path.as_ref();
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| UrdfError::Io {
            file: file.clone(),
            message: e.to_string(),
        })?;
        Self::from_str_labeled(&text, &file, opts)
    }

    /// Parse URDF text; `file` labels the errors.
    pub fn from_str_labeled(text: &str, file: &str, opts: &UrdfOptions) -> Result<Self, UrdfError> {
        Self::from_str_capped(text, file, opts, usize::MAX)
    }

    /// [`UrdfModel::from_str_labeled`] accepting up to `max_dof` active joints:
    /// the crate's own generated models are not bound by the dispatch limit.
    pub(crate) fn from_str_capped(
        text: &str,
        file: &str,
        opts: &UrdfOptions,
        max_dof: usize,
    ) -> Result<Self, UrdfError> {
        let robot = parse_robot(text, file)?;
        let drives = transmissions(text, file)?;
        // The file's <anat:experiment> gives defaults for the caller's options.
        let exp = UrdfExperiment::read(text, file)?.unwrap_or_default();
        let opts = &exp.options(opts, file)?;
        let mut m = Loader {
            file,
            opts,
            drives: &drives,
            max_dof,
        }
        .load(&robot)?;
        exp.check_dof(file, m.dof())?;
        m.experiment = exp.applied(opts);
        Ok(m)
    }

    /// Number of active joints.
    pub fn dof(&self) -> usize {
        self.bodies.len()
    }

    /// Active joint names in model order.
    pub fn joint_names(&self) -> Vec<String> {
        self.bodies
            .iter()
            .map(|b| b.name.as_str().to_string())
            .collect()
    }

    /// What loaded with a caveat (print them; the CLI and Python do).
    pub fn warnings(&self) -> &[LoadWarning] {
        &self.warnings
    }

    /// The mimic coupling, when loaded with [`MimicMode::Coupled`] and the file
    /// has a free mimic joint: [`UrdfModel::build`] gives every joint, and
    /// [`Coupled`] reduces it to the independent ones.
    pub fn coupling(&self) -> Option<&Coupling> {
        self.coupling.as_ref()
    }

    /// The coupled model ([`UrdfModel::coupling`]; without one, every joint is
    /// independent).
    pub fn build_coupled<const N: usize>(&self) -> crate::Result<Coupled<N>> {
        let c = match &self.coupling {
            Some(c) => c.clone(),
            None => Coupling::new(self.dof(), &[])?,
        };
        Coupled::new(self.build()?, c)
    }

    /// The model with its DOF fixed at compile time
    /// ([`crate::Error::DofMismatch`] unless the file has `N` active joints).
    pub fn build<const N: usize>(&self) -> crate::Result<Model<N>> {
        self.build_of()
    }

    /// The model sized at run time: any number of active joints.
    pub fn build_dyn(&self) -> crate::Result<crate::DynModel> {
        self.build_of()
    }

    /// The model for any joint-count type ([`UrdfModel::build`],
    /// [`UrdfModel::build_dyn`]).
    pub fn build_of<D: Dof>(&self) -> crate::Result<ModelOf<D>>
    where
        nalgebra::DefaultAllocator: DofAlloc<D>,
    {
        // Inertias the loader kept under the `warn` policy are not physical.
        let physical = !self
            .warnings
            .iter()
            .any(|w| matches!(w, LoadWarning::InertiaKept { .. }));
        let m = ModelOf::<D>::from_bodies_checked(
            &self.name,
            &self.bodies,
            self.tip.clone(),
            self.gravity,
            physical,
        )?
        .with_setup(self.experiment.setup::<D>(self.dof())?)?;
        if self.armature.iter().all(|a| *a == 0.0) {
            return Ok(m);
        }
        let armature = m.vector(&self.armature)?;
        m.with_armature(armature)
    }

    /// The frame of a link, by name: resolve once, then pass it to
    /// [`crate::kinematics::frame_pose`] / [`crate::kinematics::frame_jacobian`].
    /// [`UrdfError::UnknownLink`] names the link and the file.
    pub fn frame(&self, link: &str) -> Result<Frame, UrdfError> {
        match self.link_frame(link) {
            Some((body, placement)) => Ok(Frame {
                name: model::name(link),
                body,
                placement,
            }),
            None => Err(UrdfError::UnknownLink {
                file: self.file.clone(),
                link: link.into(),
                known: self
                    .links
                    .iter()
                    .map(|l| l.0.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
            }),
        }
    }

    /// Carrying body and pose in it of a link.
    pub fn link_frame(&self, link: &str) -> Option<(usize, Se3)> {
        self.links.iter().find(|l| l.0 == link).map(|l| (l.1, l.2))
    }
}

impl<const N: usize> Model<N> {
    /// Load from URDF text.
    pub fn from_urdf_str(text: &str, opts: &UrdfOptions) -> crate::Result<Self> {
        UrdfModel::from_str_labeled(text, "<string>", opts)?.build()
    }
    /// Load from a URDF file.
    pub fn from_urdf_file(
        path: impl AsRef<std::path::Path>,
        opts: &UrdfOptions,
    ) -> crate::Result<Self> {
        UrdfModel::from_file(path, opts)?.build()
    }
}

fn dof_range(max: usize) -> String {
    if max == usize::MAX {
        "any number".into()
    } else {
        format!("0 to {max}")
    }
}

fn parse_robot(text: &str, file: &str) -> Result<urdf_rs::Robot, UrdfError> {
    // urdf-rs is not hardened against every malformed input; never let it take
    // the process down.
    let res = std::panic::catch_unwind(|| {
        let stripped = strip_geometry(text);
        let text: &str = &stripped;
        check_numbers(text, file)?;
        urdf_rs::read_from_string(text).map_err(|e| {
            let mut message = e.to_string();
            if text.trim().is_empty() {
                message = "the file is empty".into();
            } else if message == "No elements found" {
                message = "no complete XML element: the file is truncated or has no <robot>".into();
            } else if message.contains("Unbound namespace prefix") {
                message.push_str(
                    " (declare each prefix on <robot>, e.g. xmlns:drake=\"http://drake.mit.edu\" for drake:rotor_inertia)",
                );
            }
            UrdfError::Parse {
                file: file.into(),
                message,
            }
        })
    });
    match res {
        Ok(r) => r,
        Err(_) => Err(UrdfError::Parse {
            file: file.into(),
            message: "the XML parser failed on this input".into(),
        }),
    }
}

/// `text` without its `<visual>`, `<collision>` and `<material>` elements (each
/// replaced by its newlines, so positions keep their line). anat never reads
/// geometry or appearance, and urdf-rs refuses some that other parsers accept
/// (a `<mesh>` or `<texture>` without `filename`). Text this scanner cannot follow is returned whole, for the XML
/// parser to report.
fn strip_geometry(text: &str) -> std::borrow::Cow<'_, str> {
    const NAMES: [&str; 3] = ["visual", "collision", "material"];
    if !NAMES.iter().any(|n| text.contains(&format!("<{n}"))) {
        return text.into();
    }
    let mut out = String::with_capacity(text.len());
    let (mut i, mut copied) = (0, 0);
    while let Some(off) = text[i..].find('<') {
        i += off;
        let rest = &text[i..];
        if let Some(skip) = markup_len(rest) {
            i += skip;
            continue;
        }
        if let Some(name) = NAMES.iter().find(|n| opens(rest, n)) {
            let Some(end) = element_end(text, i, name) else {
                return text.into();
            };
            out.push_str(&text[copied..i]);
            out.extend(text[i..end].chars().filter(|&c| c == '\n'));
            copied = end;
            i = end;
            continue;
        }
        i += 1;
    }
    out.push_str(&text[copied..]);
    out.into()
}

/// Length of a comment, CDATA section or processing instruction at the start of
/// `s` (to its end, or all of `s` if unterminated).
fn markup_len(s: &str) -> Option<usize> {
    for (open, close) in [
        ("<!--", "-->"),
        ("<![CDATA[", "]]>"),
        ("<?", "?>"),
        ("<!", ">"),
    ] {
        if let Some(rest) = s.strip_prefix(open) {
            return Some(
                rest.find(close)
                    .map_or(s.len(), |e| open.len() + e + close.len()),
            );
        }
    }
    None
}

/// `s` starts with the start tag `<name` (then a space, `/` or `>`).
fn opens(s: &str, name: &str) -> bool {
    s.strip_prefix('<')
        .and_then(|r| r.strip_prefix(name))
        .and_then(|r| r.chars().next())
        .is_some_and(|c| c.is_whitespace() || c == '/' || c == '>')
}

/// `s` starts with the end tag `</name`.
fn closes(s: &str, name: &str) -> bool {
    s.strip_prefix("</")
        .and_then(|r| r.strip_prefix(name))
        .and_then(|r| r.chars().next())
        .is_some_and(|c| c.is_whitespace() || c == '>')
}

/// Index just past the `>` of the tag starting at `start` (quotes respected),
/// and whether it is self-closing.
fn tag_end(text: &str, start: usize) -> Option<(usize, bool)> {
    let mut quote = None;
    for (k, c) in text[start..].char_indices() {
        match (quote, c) {
            (Some(q), c) if c == q => quote = None,
            (Some(_), _) => {}
            (None, '"' | '\'') => quote = Some(c),
            (None, '>') => {
                let end = start + k + 1;
                return Some((end, text[..end - 1].ends_with('/')));
            }
            _ => {}
        }
    }
    None
}

/// Index just past the element `name` that starts at `start`.
fn element_end(text: &str, start: usize, name: &str) -> Option<usize> {
    let mut depth = 0usize;
    let mut i = start;
    while let Some(off) = text[i..].find('<') {
        i += off;
        let rest = &text[i..];
        if let Some(skip) = markup_len(rest) {
            i += skip;
            continue;
        }
        if opens(rest, name) {
            let (end, empty) = tag_end(text, i)?;
            if !empty {
                depth += 1;
            } else if depth == 0 {
                return Some(end);
            }
            i = end;
        } else if closes(rest, name) {
            let (end, _) = tag_end(text, i)?;
            depth = depth.checked_sub(1)?;
            if depth == 0 {
                return Some(end);
            }
            i = end;
        } else {
            i += 1;
        }
    }
    None
}

/// Numeric attributes the loader uses: (element, attribute, count, label).
const NUMERIC_ATTRS: &[(&str, &str, usize, &str)] = &[
    ("origin", "xyz", 3, "origin xyz"),
    ("origin", "rpy", 3, "origin rpy"),
    ("axis", "xyz", 3, "axis xyz"),
    ("mass", "value", 1, "mass value"),
    ("inertia", "ixx", 1, "inertia ixx"),
    ("inertia", "ixy", 1, "inertia ixy"),
    ("inertia", "ixz", 1, "inertia ixz"),
    ("inertia", "iyy", 1, "inertia iyy"),
    ("inertia", "iyz", 1, "inertia iyz"),
    ("inertia", "izz", 1, "inertia izz"),
    ("limit", "lower", 1, "limit lower"),
    ("limit", "upper", 1, "limit upper"),
    ("limit", "effort", 1, "limit effort"),
    ("limit", "velocity", 1, "limit velocity"),
    ("dynamics", "damping", 1, "dynamics damping"),
    ("dynamics", "friction", 1, "dynamics friction"),
];

/// Strict check of the numeric attributes of every `<link>` and `<joint>` (and
/// of joint types, so an unknown one is reported with its joint's name).
/// urdf-rs silently drops tokens that are not numbers from vectors
/// (`xyz="0 0 0.3 m"` reads as `[0, 0, 0.3]`, `"0 abc 1"` is reported as "found
/// 2") and its number errors name no element; this names the element and value.
fn check_numbers(text: &str, file: &str) -> Result<(), UrdfError> {
    // Malformed XML is left to urdf-rs, which reports it.
    let Ok(robot) = text.parse::<xml::Element>() else {
        return Ok(());
    };
    fn walk(e: &xml::Element, label: &str, file: &str) -> Result<(), UrdfError> {
        for &(elem, attr, count, what) in NUMERIC_ATTRS {
            if e.name != elem {
                continue;
            }
            let Some(v) = e.get_attribute(attr, None) else {
                continue;
            };
            let tokens: Vec<&str> = v.split_whitespace().collect();
            if tokens.len() != count || tokens.iter().any(|t| t.parse::<f64>().is_err()) {
                return Err(UrdfError::InvalidValue {
                    file: file.into(),
                    element: label.into(),
                    attribute: what,
                    value: format!("\"{v}\""),
                    reason: if count == 3 {
                        "expected 3 numbers separated by spaces"
                    } else {
                        "expected a number"
                    },
                });
            }
        }
        for c in &e.children {
            if let xml::Xml::ElementNode(c) = c {
                let sub = match c.name.as_str() {
                    "inertial" => format!("{label} <{}>", c.name),
                    _ => label.into(),
                };
                walk(c, &sub, file)?;
            }
        }
        Ok(())
    }
    for c in &robot.children {
        if let xml::Xml::ElementNode(c) = c {
            if c.name == "link" || c.name == "joint" {
                let name = c.get_attribute("name", None).unwrap_or("?");
                if let Some(kind) = c.get_attribute("type", None).filter(|_| c.name == "joint") {
                    const KNOWN: [&str; 7] = [
                        "revolute",
                        "continuous",
                        "prismatic",
                        "fixed",
                        "floating",
                        "planar",
                        "spherical",
                    ];
                    if !KNOWN.contains(&kind) {
                        return Err(UrdfError::UnsupportedJoint {
                            file: file.into(),
                            joint: name.into(),
                            kind: kind.into(),
                        });
                    }
                }
                walk(c, &format!("{} '{name}'", c.name), file)?;
            }
        }
    }
    Ok(())
}

struct Loader<'a> {
    file: &'a str,
    opts: &'a UrdfOptions,
    /// Armature declared in the file's `<transmission>`s: (joint, N² J).
    drives: &'a [(String, f64)],
    max_dof: usize,
}

/// The drives' armature a URDF declares, as Drake writes it: a
/// `<transmission>` naming a `<joint>` whose `<actuator>` has
/// `<drake:rotor_inertia value="J"/>` \[kg·m²\] and optionally
/// `<drake:gear_ratio value="N"/>` (default 1): armature = N² J. Returns
/// (joint, armature) pairs in file order.
fn transmissions(text: &str, file: &str) -> Result<Vec<(String, f64)>, UrdfError> {
    let robot = match text.parse::<xml::Element>() {
        Ok(r) => r,
        // urdf-rs accepted the file; refuse rather than silently drop a
        // drive's inertia that this parser cannot see.
        Err(e) if text.contains("rotor_inertia") => {
            return Err(UrdfError::Parse {
                file: file.into(),
                message: format!(
                    "cannot read the <transmission> elements ({e}); is the `drake:` prefix declared (xmlns:drake=\"http://drake.mit.edu\")?"
                ),
            })
        }
        Err(_) => return Ok(Vec::new()),
    };
    let children = |e: &xml::Element| -> Vec<xml::Element> {
        e.children
            .iter()
            .filter_map(|c| match c {
                xml::Xml::ElementNode(c) => Some(c.clone()),
                _ => None,
            })
            .collect()
    };
    let mut out = Vec::new();
    for t in children(&robot).iter().filter(|c| c.name == "transmission") {
        let tname = t.get_attribute("name", None).unwrap_or("?").to_string();
        let element = format!("transmission '{tname}'");
        let kids = children(t);
        let Some(joint) = kids
            .iter()
            .find(|c| c.name == "joint")
            .and_then(|j| j.get_attribute("name", None))
        else {
            continue;
        };
        let mut rotor = None;
        let mut gear = 1.0;
        for a in kids.iter().filter(|c| c.name == "actuator") {
            for p in children(a) {
                let what: &'static str = match p.name.as_str() {
                    "rotor_inertia" => "rotor_inertia value",
                    "gear_ratio" => "gear_ratio value",
                    _ => continue,
                };
                let raw = p.get_attribute("value", None).unwrap_or("");
                let v: f64 = raw.trim().parse().map_err(|_| UrdfError::InvalidValue {
                    file: file.into(),
                    element: element.clone(),
                    attribute: what,
                    value: format!("\"{raw}\""),
                    reason: "expected a number",
                })?;
                let ok = v.is_finite()
                    && if p.name == "gear_ratio" {
                        v > 0.0
                    } else {
                        v >= 0.0
                    };
                if !ok {
                    return Err(UrdfError::InvalidValue {
                        file: file.into(),
                        element: element.clone(),
                        attribute: what,
                        value: v.to_string(),
                        reason: if p.name == "gear_ratio" {
                            "must be finite and > 0"
                        } else {
                            "must be finite and >= 0 [kg·m²]"
                        },
                    });
                }
                if p.name == "gear_ratio" {
                    gear = v;
                } else {
                    rotor = Some(v);
                }
            }
        }
        if let Some(j) = rotor {
            out.push((joint.to_string(), gear * gear * j));
        }
    }
    Ok(out)
}

enum Kind {
    Fixed,
    Active(JointKind),
}

impl Loader<'_> {
    fn invalid(
        &self,
        element: String,
        attribute: &'static str,
        value: impl ToString,
        reason: &'static str,
    ) -> UrdfError {
        UrdfError::InvalidValue {
            file: self.file.into(),
            element,
            attribute,
            value: value.to_string(),
            reason,
        }
    }

    fn finite3(
        &self,
        element: &str,
        attribute: &'static str,
        v: &[f64; 3],
    ) -> Result<(), UrdfError> {
        if v.iter().all(|x| x.is_finite()) {
            Ok(())
        } else {
            Err(self.invalid(
                element.into(),
                attribute,
                format!("{:?}", v),
                "must be finite",
            ))
        }
    }

    fn pose(&self, element: &str, p: &urdf_rs::Pose) -> Result<Se3, UrdfError> {
        self.finite3(element, "origin xyz", &p.xyz.0)?;
        self.finite3(element, "origin rpy", &p.rpy.0)?;
        Ok(Se3::from_xyz_rpy(p.xyz.0, p.rpy.0))
    }

    fn load(&self, robot: &urdf_rs::Robot) -> Result<UrdfModel, UrdfError> {
        let file = self.file;
        let mut link_idx: HashMap<&str, usize> = HashMap::new();
        for (i, l) in robot.links.iter().enumerate() {
            if link_idx.insert(l.name.as_str(), i).is_some() {
                return Err(UrdfError::Duplicate {
                    file: file.into(),
                    element: "link",
                    name: l.name.clone(),
                });
            }
        }
        if robot.links.is_empty() {
            return Err(UrdfError::Roots {
                file: file.into(),
                count: 0,
                roots: String::new(),
            });
        }
        let mut joint_names: HashMap<&str, ()> = HashMap::new();
        let mut parent_joint: Vec<Option<usize>> = vec![None; robot.links.len()];
        let mut children: Vec<Vec<usize>> = vec![Vec::new(); robot.links.len()];
        for (ji, j) in robot.joints.iter().enumerate() {
            if joint_names.insert(j.name.as_str(), ()).is_some() {
                return Err(UrdfError::Duplicate {
                    file: file.into(),
                    element: "joint",
                    name: j.name.clone(),
                });
            }
            let p =
                *link_idx
                    .get(j.parent.link.as_str())
                    .ok_or_else(|| UrdfError::MissingLink {
                        file: file.into(),
                        joint: j.name.clone(),
                        role: "parent",
                        link: j.parent.link.clone(),
                    })?;
            let c = *link_idx
                .get(j.child.link.as_str())
                .ok_or_else(|| UrdfError::MissingLink {
                    file: file.into(),
                    joint: j.name.clone(),
                    role: "child",
                    link: j.child.link.clone(),
                })?;
            if let Some(first) = parent_joint[c] {
                return Err(UrdfError::TwoParents {
                    file: file.into(),
                    link: j.child.link.clone(),
                    first: robot.joints[first].name.clone(),
                    second: j.name.clone(),
                });
            }
            if p == c {
                return Err(UrdfError::Cycle {
                    file: file.into(),
                    link: j.child.link.clone(),
                });
            }
            parent_joint[c] = Some(ji);
            children[p].push(ji);
        }
        let roots: Vec<usize> = (0..robot.links.len())
            .filter(|&l| parent_joint[l].is_none())
            .collect();
        if roots.len() != 1 {
            if roots.is_empty() {
                return Err(UrdfError::Cycle {
                    file: file.into(),
                    link: robot.links[0].name.clone(),
                });
            }
            let names: Vec<&str> = roots
                .iter()
                .map(|&r| robot.links[r].name.as_str())
                .collect();
            return Err(UrdfError::Roots {
                file: file.into(),
                count: roots.len(),
                roots: names.join(", "),
            });
        }
        // Locked joints.
        let movable: Vec<&str> = robot
            .joints
            .iter()
            .filter(|j| {
                matches!(
                    j.joint_type,
                    urdf_rs::JointType::Revolute
                        | urdf_rs::JointType::Continuous
                        | urdf_rs::JointType::Prismatic
                )
            })
            .map(|j| j.name.as_str())
            .collect();
        let mut locked: HashMap<&str, f64> = HashMap::new();
        for (name, pos) in &self.opts.lock {
            let Some(j) = robot.joints.iter().find(|j| &j.name == name) else {
                return Err(UrdfError::BadLock {
                    file: file.into(),
                    joint: name.clone(),
                    reason: "no such joint",
                    known: movable.join(", "),
                });
            };
            if !movable.contains(&j.name.as_str()) {
                return Err(UrdfError::BadLock {
                    file: file.into(),
                    joint: name.clone(),
                    reason: "it is not a revolute, continuous or prismatic joint",
                    known: movable.join(", "),
                });
            }
            if !pos.is_finite() {
                return Err(UrdfError::BadLock {
                    file: file.into(),
                    joint: name.clone(),
                    reason: "the lock position is not finite",
                    known: movable.join(", "),
                });
            }
            locked.insert(j.name.as_str(), *pos);
        }
        if let Some(g) = self.opts.gravity.iter().find(|x| !x.is_finite()) {
            return Err(self.invalid("options".into(), "gravity", g, "must be finite"));
        }
        let coupled = self.opts.mimic == MimicMode::Coupled;
        let mut warnings: Vec<LoadWarning> = Vec::new();
        // Every <mimic>: (follower, master, multiplier, offset), checked.
        let mut mimics: Vec<(&str, &str, f64, f64)> = Vec::new();
        for j in &robot.joints {
            let Some(m) = &j.mimic else { continue };
            if !movable.contains(&j.name.as_str()) {
                continue;
            }
            let err = |reason| UrdfError::Mimic {
                file: file.into(),
                joint: j.name.clone(),
                mimicked: m.joint.clone(),
                reason,
            };
            let (k, c) = (m.multiplier.unwrap_or(1.0), m.offset.unwrap_or(0.0));
            // An independent joint's <mimic> is not used (Pinocchio's default
            // ignores it too, even naming a joint that does not exist).
            if !coupled {
                continue;
            }
            if !(k.is_finite() && c.is_finite()) {
                return Err(err("multiplier and offset must be finite"));
            }
            if !robot.joints.iter().any(|x| x.name == m.joint) {
                return Err(err("the mimicked joint does not exist"));
            }
            if !movable.contains(&m.joint.as_str()) {
                return Err(err(
                    "the mimicked joint is not a revolute, continuous or prismatic joint",
                ));
            }
            if m.joint == j.name {
                return Err(err("a joint cannot mimic itself"));
            }
            mimics.push((j.name.as_str(), m.joint.as_str(), k, c));
        }
        if coupled {
            // A follower of a locked joint is locked where it follows it to
            // (chains resolved by repetition; a cycle never gets a position).
            for _ in 0..mimics.len() {
                for &(f, m, k, c) in &mimics {
                    if !locked.contains_key(f) {
                        if let Some(&p) = locked.get(m) {
                            locked.insert(f, k * p + c);
                        }
                    }
                }
            }
        }

        // Depth-first pre-order walk: a body is created when its link is popped,
        // so bodies come parents-first and every subtree is contiguous.
        let root = roots[0];
        let mut final_frame: Vec<(usize, Se3)> = vec![(BASE, Se3::IDENTITY); robot.links.len()];
        let mut bodies: Vec<BodySpec> = Vec::new();
        let mut stack: Vec<usize> = vec![root];
        let mut visited = vec![false; robot.links.len()];
        while let Some(l) = stack.pop() {
            if visited[l] {
                return Err(UrdfError::Cycle {
                    file: file.into(),
                    link: robot.links[l].name.clone(),
                });
            }
            visited[l] = true;
            if let Some(ji) = parent_joint[l] {
                let j = &robot.joints[ji];
                let (parent_body, parent_pose) = final_frame[link_idx[j.parent.link.as_str()]];
                let el = format!("joint '{}'", j.name);
                let origin = parent_pose.compose(&self.pose(&el, &j.origin)?);
                final_frame[l] = match (self.joint_kind(j, &el)?, locked.get(j.name.as_str())) {
                    (Kind::Fixed, _) => (parent_body, origin),
                    (Kind::Active(k), Some(&pos)) => (parent_body, k.placement_at(&origin, pos)),
                    (Kind::Active(kind), None) => {
                        if let (Some(m), false) = (&j.mimic, coupled) {
                            warnings.push(LoadWarning::MimicIndependent {
                                file: file.into(),
                                joint: j.name.clone(),
                                mimicked: m.joint.clone(),
                                multiplier: m.multiplier.unwrap_or(1.0),
                                offset: m.offset.unwrap_or(0.0),
                            });
                        }
                        let limits = self.limits(j, &el)?;
                        let (damping, friction) = match &j.dynamics {
                            Some(d) => (d.damping, d.friction),
                            None => (0.0, 0.0),
                        };
                        if !damping.is_finite() || damping < 0.0 {
                            return Err(self.invalid(
                                el,
                                "dynamics damping",
                                damping,
                                "must be finite and >= 0",
                            ));
                        }
                        if !friction.is_finite() || friction < 0.0 {
                            return Err(self.invalid(
                                el,
                                "dynamics friction",
                                friction,
                                "must be finite and >= 0",
                            ));
                        }
                        bodies.push(BodySpec {
                            name: model::name(&j.name),
                            parent: parent_body,
                            joint: kind,
                            placement: origin,
                            inertia: Inertia::ZERO,
                            limits,
                            damping,
                            coulomb: friction,
                        });
                        (bodies.len() - 1, Se3::IDENTITY)
                    }
                };
            }
            for &ji in children[l].iter().rev() {
                stack.push(link_idx[robot.joints[ji].child.link.as_str()]);
            }
        }
        if let Some(l) = (0..robot.links.len()).find(|&l| !visited[l]) {
            return Err(UrdfError::Cycle {
                file: file.into(),
                link: robot.links[l].name.clone(),
            });
        }
        // No moving joint is a model too (nq = 0, as Pinocchio): a fixed tree.
        if bodies.len() > self.max_dof {
            return Err(UrdfError::Dof {
                file: file.into(),
                dof: bodies.len(),
                max: self.max_dof,
            });
        }
        // The coupling of the free mimic joints.
        let coupling = if coupled {
            let index = |n: &str| bodies.iter().position(|b| b.name.as_str() == n);
            let links: Vec<MimicLink> = mimics
                .iter()
                .filter_map(|&(f, m, k, c)| {
                    Some(MimicLink {
                        follower: index(f)?,
                        master: index(m)?,
                        multiplier: k,
                        offset: c,
                    })
                })
                .collect();
            if links.is_empty() {
                None
            } else {
                // Indices are valid and factors finite (checked above): the
                // only failure left is a cycle, reported at the joint it names.
                Some(Coupling::new(bodies.len(), &links).map_err(|e| {
                    let on_cycle = match e {
                        crate::Error::InvalidBody { body, .. } => body,
                        _ => links[0].follower,
                    };
                    let f = bodies.get(on_cycle).map_or("?", |b| b.name.as_str());
                    let m = mimics.iter().find(|x| x.0 == f).map_or("?", |x| x.1);
                    UrdfError::Mimic {
                        file: file.into(),
                        joint: f.into(),
                        mimicked: m.into(),
                        reason: "the mimic joints form a cycle",
                    }
                })?)
            }
        } else {
            None
        };
        // Inertias, merged into the carrying body.
        for (l, link) in robot.links.iter().enumerate() {
            let (body, pose) = final_frame[l];
            let y = self.link_inertia(link, &mut warnings)?;
            if body != BASE {
                let yb = pose.act_inertia(&y);
                bodies[body].inertia = bodies[body].inertia.add(&yb);
            }
        }
        // Tip.
        // Tip: the chosen link, else the single leaf, else none.
        let tip_link = match &self.opts.tip {
            Some(t) => Some(
                *link_idx
                    .get(t.as_str())
                    .ok_or_else(|| UrdfError::UnknownTip {
                        file: file.into(),
                        tip: t.clone(),
                    })?,
            ),
            None => {
                let mut leaves = (0..robot.links.len()).filter(|&l| children[l].is_empty());
                match (leaves.next(), leaves.next()) {
                    (Some(l), None) => Some(l),
                    _ => None,
                }
            }
        };
        let tip = tip_link.map(|l| TipSpec {
            name: model::name(&robot.links[l].name),
            body: final_frame[l].0,
            placement: final_frame[l].1,
        });
        let mut armature = vec![0.0; bodies.len()];
        // The file's drives first; a locked joint's drive does not move.
        for (name, a) in self.drives {
            if let Some(b) = bodies.iter().position(|b| b.name.as_str() == name) {
                armature[b] = *a;
            } else if !locked.contains_key(name.as_str()) {
                let known: Vec<&str> = bodies.iter().map(|b| b.name.as_str()).collect();
                return Err(UrdfError::UnknownJoint {
                    file: file.into(),
                    option: "transmission",
                    joint: name.clone(),
                    known: known.join(", "),
                });
            }
        }
        // Options override the file.
        for (name, a) in &self.opts.armature {
            let Some(b) = bodies.iter().position(|b| b.name.as_str() == name) else {
                let known: Vec<&str> = bodies.iter().map(|b| b.name.as_str()).collect();
                return Err(UrdfError::UnknownJoint {
                    file: file.into(),
                    option: "armature",
                    joint: name.clone(),
                    known: known.join(", "),
                });
            };
            if !(a.is_finite() && *a >= 0.0) {
                return Err(self.invalid(
                    format!("joint '{name}'"),
                    "armature",
                    a,
                    "must be finite and >= 0",
                ));
            }
            armature[b] = *a;
        }
        let links = robot
            .links
            .iter()
            .enumerate()
            .map(|(l, link)| (link.name.clone(), final_frame[l].0, final_frame[l].1))
            .collect();
        Ok(UrdfModel {
            file: file.into(),
            name: robot.name.clone(),
            bodies,
            tip,
            gravity: self.opts.gravity,
            links,
            armature,
            warnings,
            coupling,
            experiment: UrdfExperiment::default(),
        })
    }

    fn joint_kind(&self, j: &urdf_rs::Joint, el: &str) -> Result<Kind, UrdfError> {
        use urdf_rs::JointType as T;
        let axis = || -> Result<Vector3<f64>, UrdfError> {
            let a = j.axis.xyz.0;
            self.finite3(el, "axis xyz", &a)?;
            let v = Vector3::from(a);
            let n = v.norm();
            if n < 1e-9 {
                return Err(self.invalid(
                    el.into(),
                    "axis xyz",
                    format!("{:?}", a),
                    "the axis must be non-zero",
                ));
            }
            Ok(v / n)
        };
        Ok(match j.joint_type {
            T::Fixed => Kind::Fixed,
            T::Revolute | T::Continuous => Kind::Active(JointKind::revolute(axis()?)),
            T::Prismatic => Kind::Active(JointKind::prismatic(axis()?)),
            ref other => {
                return Err(UrdfError::UnsupportedJoint {
                    file: self.file.into(),
                    joint: j.name.clone(),
                    kind: format!("{:?}", other).to_lowercase(),
                })
            }
        })
    }

    fn limits(&self, j: &urdf_rs::Joint, el: &str) -> Result<JointLimits, UrdfError> {
        let l = &j.limit;
        let mut out = JointLimits::default();
        for (v, attr) in [
            (l.lower, "limit lower"),
            (l.upper, "limit upper"),
            (l.effort, "limit effort"),
            (l.velocity, "limit velocity"),
        ] {
            if v.is_nan() {
                return Err(self.invalid(el.into(), attr, v, "must be a number"));
            }
        }
        if j.joint_type != urdf_rs::JointType::Continuous {
            let unset = l.lower == 0.0 && l.upper == 0.0;
            if !unset {
                if l.lower > l.upper {
                    return Err(self.invalid(
                        el.into(),
                        "limit lower",
                        l.lower,
                        "lower limit is above the upper limit",
                    ));
                }
                out.lower = l.lower;
                out.upper = l.upper;
            }
        }
        // Zero or absent effort/velocity means "not specified": no saturation.
        if l.effort < 0.0 {
            return Err(self.invalid(el.into(), "limit effort", l.effort, "must be >= 0"));
        }
        if l.velocity < 0.0 {
            return Err(self.invalid(el.into(), "limit velocity", l.velocity, "must be >= 0"));
        }
        if l.effort > 0.0 {
            out.effort = l.effort;
        }
        if l.velocity > 0.0 {
            out.velocity = l.velocity;
        }
        Ok(out)
    }

    fn link_inertia(
        &self,
        link: &urdf_rs::Link,
        warnings: &mut Vec<LoadWarning>,
    ) -> Result<Inertia, UrdfError> {
        let el = format!("link '{}' <inertial>", link.name);
        let i = &link.inertial;
        let m = i.mass.value;
        if !m.is_finite() || m < 0.0 {
            return Err(self.invalid(el, "mass value", m, "mass must be finite and >= 0"));
        }
        let t = &i.inertia;
        let vals = [t.ixx, t.ixy, t.ixz, t.iyy, t.iyz, t.izz];
        if let Some(v) = vals.iter().find(|v| !v.is_finite()) {
            return Err(self.invalid(el, "inertia", v, "must be finite"));
        }
        let mut ic = Matrix3::new(
            t.ixx, t.ixy, t.ixz, t.ixy, t.iyy, t.iyz, t.ixz, t.iyz, t.izz,
        );
        if let Some(violation) = crate::inertia_policy::check(&ic) {
            let link = link.name.clone();
            let file = self.file.to_string();
            match self.opts.inertia {
                InertiaPolicy::Strict => {
                    return Err(match violation {
                        InertiaViolation::Negative { moment } => self.invalid(
                            el,
                            "inertia",
                            format!("eigenvalue {moment:e}"),
                            "inertia tensor is not positive semi-definite",
                        ),
                        InertiaViolation::Triangle { moment, .. } => self.invalid(
                            el,
                            "inertia",
                            format!("principal moment {moment:e}"),
                            "principal moments violate the triangle inequality",
                        ),
                    })
                }
                InertiaPolicy::Warn => warnings.push(LoadWarning::InertiaKept {
                    file,
                    link,
                    violation,
                }),
                InertiaPolicy::Balance => {
                    let b = crate::inertia_policy::balance(&ic);
                    ic = b.inertia;
                    warnings.push(LoadWarning::InertiaBalanced {
                        file,
                        link,
                        violation,
                        before: b.before,
                        after: b.after,
                        change: b.change,
                    });
                }
            }
        }
        let origin = self.pose(&el, &i.origin)?;
        Ok(Inertia::new(
            m,
            origin.trans,
            origin.rot * ic * origin.rot.transpose(),
        ))
    }
}
