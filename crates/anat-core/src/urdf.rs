//! Building a [`Model`] from URDF (feature `std`).
//!
//! Fixed joints and locked joints are folded: the child link's inertia is merged
//! into the body that carries it, and its child joints are re-anchored. Meshes
//! and `package://` paths are never read.

use crate::joint::JointKind;
use crate::model::{self, BodySpec, JointLimits, Model, TipSpec, BASE, DEFAULT_GRAVITY, MAX_DOF};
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
    /// Several leaves and no tip chosen.
    #[error("{file}: several leaf links [{leaves}]: choose the tip link explicitly")]
    AmbiguousTip {
        /// File.
        file: String,
        /// Leaf names, comma separated.
        leaves: String,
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
    /// A `<mimic>` joint that is not locked.
    #[error("{file}: joint '{joint}' mimics '{mimicked}': mimic joints are not supported as free joints; lock it (locked = {{\"{joint}\": <position>}})")]
    Mimic {
        /// File.
        file: String,
        /// Mimic joint.
        joint: String,
        /// Joint it follows.
        mimicked: String,
    },
    /// Too many or no active joints.
    #[error("{file}: {dof} active joints; supported: 1 to {max}")]
    Dof {
        /// File.
        file: String,
        /// Active joints found.
        dof: usize,
        /// Maximum supported.
        max: usize,
    },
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
}

impl Default for UrdfOptions {
    fn default() -> Self {
        Self {
            tip: None,
            lock: Vec::new(),
            gravity: DEFAULT_GRAVITY,
            armature: Vec::new(),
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
    /// The tip.
    pub tip: TipSpec,
    /// Gravity.
    pub gravity: [f64; 3],
    /// Every link: (name, carrying body or [`BASE`], pose in that body).
    pub links: Vec<(String, usize, Se3)>,
    /// Armature per body.
    pub armature: Vec<f64>,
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
        Self::from_str_capped(text, file, opts, MAX_DOF)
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

    /// The model with its DOF fixed at compile time.
    pub fn build<const N: usize>(&self) -> crate::Result<Model<N>> {
        let m = Model::from_bodies(&self.name, &self.bodies, self.tip.clone(), self.gravity)?
            .with_setup(self.experiment.setup::<N>()?)?;
        if self.armature.iter().all(|a| *a == 0.0) {
            return Ok(m);
        }
        m.with_armature(nalgebra::SVector::from_fn(|i, _| self.armature[i]))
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

fn parse_robot(text: &str, file: &str) -> Result<urdf_rs::Robot, UrdfError> {
    // urdf-rs is not hardened against every malformed input; never let it take
    // the process down.
    let res = std::panic::catch_unwind(|| {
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
                    "inertial" | "visual" | "collision" => format!("{label} <{}>", c.name),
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
                        if let Some(m) = &j.mimic {
                            return Err(UrdfError::Mimic {
                                file: file.into(),
                                joint: j.name.clone(),
                                mimicked: m.joint.clone(),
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
        if bodies.is_empty() || bodies.len() > self.max_dof {
            return Err(UrdfError::Dof {
                file: file.into(),
                dof: bodies.len(),
                max: self.max_dof,
            });
        }
        // Inertias, merged into the carrying body.
        for (l, link) in robot.links.iter().enumerate() {
            let (body, pose) = final_frame[l];
            let y = self.link_inertia(link)?;
            if body != BASE {
                let yb = pose.act_inertia(&y);
                bodies[body].inertia = bodies[body].inertia.add(&yb);
            }
        }
        // Tip.
        let tip_link = match &self.opts.tip {
            Some(t) => *link_idx
                .get(t.as_str())
                .ok_or_else(|| UrdfError::UnknownTip {
                    file: file.into(),
                    tip: t.clone(),
                })?,
            None => {
                let leaves: Vec<usize> = (0..robot.links.len())
                    .filter(|&l| children[l].is_empty())
                    .collect();
                if leaves.len() != 1 {
                    let names: Vec<&str> = leaves
                        .iter()
                        .map(|&l| robot.links[l].name.as_str())
                        .collect();
                    return Err(UrdfError::AmbiguousTip {
                        file: file.into(),
                        leaves: names.join(", "),
                    });
                }
                leaves[0]
            }
        };
        let (tb, tp) = final_frame[tip_link];
        let tip = TipSpec {
            name: model::name(&robot.links[tip_link].name),
            body: tb,
            placement: tp,
        };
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

    fn link_inertia(&self, link: &urdf_rs::Link) -> Result<Inertia, UrdfError> {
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
        let ic = Matrix3::new(
            t.ixx, t.ixy, t.ixz, t.ixy, t.iyy, t.iyz, t.ixz, t.iyz, t.izz,
        );
        let eig = ic.symmetric_eigenvalues();
        let min = eig.iter().cloned().fold(f64::INFINITY, f64::min);
        let scale = 1e-12 * (1.0 + ic.norm());
        if min < -scale {
            return Err(self.invalid(
                el,
                "inertia",
                format!("eigenvalue {min:e}"),
                "inertia tensor is not positive semi-definite",
            ));
        }
        let sum: f64 = eig.iter().sum();
        if let Some(e) = eig.iter().find(|&&e| e > sum - e + 1e-9 * (1.0 + sum)) {
            return Err(self.invalid(
                el,
                "inertia",
                format!("principal moment {e:e}"),
                "principal moments violate the triangle inequality",
            ));
        }
        let origin = self.pose(&el, &i.origin)?;
        Ok(Inertia::new(
            m,
            origin.trans,
            origin.rot * ic * origin.rot.transpose(),
        ))
    }
}
