//! The `<anat:experiment>` extension element of a URDF (feature `std`): the
//! experiment a robot description carries — tip link, locked joints, rest
//! posture, gains — so that `anat --urdf FILE` with no other option runs it.
//!
//! ```xml
//! <robot name="anat" xmlns:anat="urn:anat:experiment">
//!   <anat:experiment tip="tool" rest="0 0.4 0.5 0.5 0.4">
//!     <anat:lock joint="joint6" position="0" lumped="true"/>
//!     <anat:gains kp="100 35 20 25 20" kd="100 1.85 2 4 4"/>
//!   </anat:experiment>
//!   ...
//! ```
//!
//! `rest`, `kp` and `kd` hold one number per active joint (after locking), in
//! model order, SI units. `<anat:lock>` locks a joint of this file as
//! [`UrdfOptions::lock`] does; with `lumped="true"` the joint is not in this
//! file — it was locked at `position` and folded into its links (the
//! identified URDF of `anat identify`) — and only a plant URDF of the whole
//! robot locks it. Options given by the caller win: the caller's tip, and a
//! caller's lock of the same joint. Other URDF readers ignore the element (an
//! element in another namespace); this one reads only elements of the
//! namespace [`NAMESPACE`].

use crate::control::Gains;
use crate::dof::{Dof, DofAlloc, VecD};
use crate::model::Model;
use crate::setup::{locked_list, Setup, SetupGains};
use crate::urdf::{UrdfError, UrdfOptions};
use nalgebra::DefaultAllocator;
use nalgebra::SVector;
use std::format;
use std::string::{String, ToString};
use std::vec::Vec;

/// The XML namespace of the extension (`xmlns:anat="urn:anat:experiment"`).
pub const NAMESPACE: &str = "urn:anat:experiment";

/// An `<anat:experiment>` element as read (DOF-free).
#[derive(Clone, Debug, PartialEq, Default)]
pub struct UrdfExperiment {
    /// `tip` attribute.
    pub tip: Option<String>,
    /// `<anat:lock>` of joints in this file: (joint, position).
    pub locks: Vec<(String, f64)>,
    /// `<anat:lock lumped="true">`: joints already folded into this file.
    pub lumped: Vec<(String, f64)>,
    /// `rest` attribute.
    pub rest: Option<Vec<f64>>,
    /// `<anat:gains kp kd>`.
    pub gains: Option<(Vec<f64>, Vec<f64>)>,
}

fn invalid(
    file: &str,
    element: &str,
    attribute: &'static str,
    value: &str,
    reason: &'static str,
) -> UrdfError {
    UrdfError::InvalidValue {
        file: file.into(),
        element: element.into(),
        attribute,
        value: format!("\"{value}\""),
        reason,
    }
}

fn numbers(
    file: &str,
    element: &str,
    attribute: &'static str,
    raw: &str,
) -> Result<Vec<f64>, UrdfError> {
    let v: Result<Vec<f64>, _> = raw.split_whitespace().map(str::parse::<f64>).collect();
    match v {
        Ok(v) if !v.is_empty() && v.iter().all(|x| x.is_finite()) => Ok(v),
        _ => Err(invalid(
            file,
            element,
            attribute,
            raw,
            "expected finite numbers separated by spaces",
        )),
    }
}

fn children(e: &xml::Element) -> impl Iterator<Item = &xml::Element> {
    e.children.iter().filter_map(|c| match c {
        xml::Xml::ElementNode(c) => Some(c),
        _ => None,
    })
}

impl UrdfExperiment {
    /// The `<anat:experiment>` of URDF `text` (`file` labels errors), `None`
    /// if it has none. A second one, an unknown child or a bad value is an
    /// error naming the element.
    pub fn read(text: &str, file: &str) -> Result<Option<Self>, UrdfError> {
        // Malformed XML is reported by the URDF parser, which runs first.
        let Ok(robot) = text.parse::<xml::Element>() else {
            if text.contains(NAMESPACE) {
                return Err(UrdfError::Parse {
                    file: file.into(),
                    message: "cannot read the <anat:experiment> element: the XML is malformed"
                        .into(),
                });
            }
            return Ok(None);
        };
        let ours = |e: &xml::Element| e.ns.as_deref() == Some(NAMESPACE);
        let mut found = children(&robot).filter(|c| ours(c) && c.name == "experiment");
        let Some(e) = found.next() else {
            return Ok(None);
        };
        if found.next().is_some() {
            return Err(UrdfError::Duplicate {
                file: file.into(),
                element: "anat:experiment",
                name: "anat:experiment".into(),
            });
        }
        let el = "<anat:experiment>";
        let mut out = Self {
            tip: e.get_attribute("tip", None).map(ToString::to_string),
            rest: match e.get_attribute("rest", None) {
                Some(r) => Some(numbers(file, el, "rest", r)?),
                None => None,
            },
            ..Self::default()
        };
        for c in children(e) {
            if !ours(c) {
                continue;
            }
            match c.name.as_str() {
                "lock" => {
                    let el = "<anat:lock>";
                    let joint = c.get_attribute("joint", None).ok_or_else(|| {
                        invalid(file, el, "joint", "", "missing: the joint to lock")
                    })?;
                    let raw = c.get_attribute("position", None).unwrap_or("");
                    let p = numbers(
                        file,
                        &format!("<anat:lock joint=\"{joint}\">"),
                        "position",
                        raw,
                    )?;
                    if p.len() != 1 {
                        return Err(invalid(
                            file,
                            el,
                            "position",
                            raw,
                            "expected one number [rad or m]",
                        ));
                    }
                    let lumped = match c.get_attribute("lumped", None) {
                        None | Some("false") => false,
                        Some("true") => true,
                        Some(other) => {
                            return Err(invalid(
                                file,
                                el,
                                "lumped",
                                other,
                                "expected true or false",
                            ))
                        }
                    };
                    let list = if lumped {
                        &mut out.lumped
                    } else {
                        &mut out.locks
                    };
                    list.push((joint.to_string(), p[0]));
                }
                "gains" => {
                    let el = "<anat:gains>";
                    let kp = numbers(file, el, "kp", c.get_attribute("kp", None).unwrap_or(""))?;
                    let kd = numbers(file, el, "kd", c.get_attribute("kd", None).unwrap_or(""))?;
                    out.gains = Some((kp, kd));
                }
                _ => {
                    return Err(invalid(
                        file,
                        el,
                        "child",
                        &format!("<anat:{}>", c.name),
                        "unknown element (expected <anat:lock> or <anat:gains>)",
                    ))
                }
            }
        }
        Ok(Some(out))
    }

    /// The loader options: the caller's, with this element's tip and locks
    /// where the caller gave none. A caller's lock of a joint this file has
    /// folded in (`lumped`) is dropped if its position is the file's, and an
    /// error if not.
    pub fn options(&self, caller: &UrdfOptions, file: &str) -> Result<UrdfOptions, UrdfError> {
        let mut o = caller.clone();
        let mut kept = Vec::new();
        for (j, p) in &o.lock {
            match self.lumped.iter().find(|(l, _)| l == j) {
                None => kept.push((j.clone(), *p)),
                Some((_, q)) if (p - q).abs() <= 1e-12 * q.abs().max(1.0) => {}
                Some((_, q)) => {
                    return Err(UrdfError::InvalidValue {
                        file: file.into(),
                        element: format!("<anat:lock joint=\"{j}\" position=\"{q:?}\" lumped=\"true\">"),
                        attribute: "position",
                        value: format!("{p:?} (asked for)"),
                        reason: "the joint is folded into this file at another position; load the URDF of the whole robot to lock it elsewhere",
                    })
                }
            }
        }
        o.lock = kept;
        if o.tip.is_none() {
            o.tip.clone_from(&self.tip);
        }
        for (j, p) in &self.locks {
            if !o.lock.iter().any(|(c, _)| c == j) {
                o.lock.push((j.clone(), *p));
            }
        }
        Ok(o)
    }

    /// Check the per-joint vectors against the model's `dof` active joints.
    pub fn check_dof(&self, file: &str, dof: usize) -> Result<(), UrdfError> {
        let vectors = [
            ("rest", self.rest.as_ref()),
            ("kp", self.gains.as_ref().map(|g| &g.0)),
            ("kd", self.gains.as_ref().map(|g| &g.1)),
        ];
        for (what, v) in vectors {
            if let Some(v) = v {
                if v.len() != dof {
                    let element = if what == "rest" {
                        "<anat:experiment>"
                    } else {
                        "<anat:gains>"
                    };
                    return Err(UrdfError::InvalidValue {
                        file: file.into(),
                        element: element.into(),
                        attribute: what,
                        value: format!("{} values", v.len()),
                        reason: "expected one number per active joint (after locking)",
                    });
                }
            }
        }
        Ok(())
    }

    /// This element as loaded with `opts` (the merged [`Self::options`]):
    /// `locks` become every lock the loader applied.
    pub fn applied(mut self, opts: &UrdfOptions) -> Self {
        self.locks.clone_from(&opts.lock);
        self
    }

    /// The [`Setup`] of a model with `N` active joints: the locked joints
    /// (`locks`, then `lumped`), the rest posture and the gains (lengths
    /// checked by [`Self::check_dof`] first).
    pub fn setup<D: Dof>(&self, n: usize) -> crate::Result<Setup<D>>
    where
        DefaultAllocator: DofAlloc<D>,
    {
        let locked = locked_list(
            self.locks
                .iter()
                .chain(self.lumped.iter())
                .map(|(j, p)| (j.as_str(), *p)),
        )?;
        let vec = |v: &Vec<f64>| {
            VecD::<D>::from_iterator_generic(D::from_usize(n), nalgebra::U1, v.iter().copied())
        };
        let rest = self.rest.as_ref().filter(|r| r.len() == n).map(vec);
        let gains = match &self.gains {
            Some((kp, kd)) if kp.len() == n && kd.len() == n => Some(SetupGains {
                kp: vec(kp),
                kd: vec(kd),
            }),
            _ => None,
        };
        Ok(Setup {
            locked,
            rest,
            gains,
        })
    }
}

/// The `<anat:experiment>` element of `model` as XML lines (indented two
/// spaces), for a writer of URDF: tip, rest posture ([`crate::plan::default_rest`],
/// unless it lies outside the limits),
/// gains ([`Gains::default_for`], if any) and every locked joint as
/// `lumped="true"` — a writer that writes only the model's active joints has
/// folded them. Numbers in Rust's shortest round-trip form. The `<robot>`
/// element must declare `xmlns:anat="urn:anat:experiment"`.
pub fn element<const N: usize>(model: &Model<N>) -> String {
    let list = |v: &SVector<f64, N>| {
        v.iter()
            .map(|x| format!("{x:?}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    let rest = crate::plan::default_rest(model);
    // A default outside the limits (all zero on some arms) is not a rest
    // posture to carry; the reader of the file would refuse it.
    let rest = match model.check_position_limits(&rest) {
        Ok(()) => format!(" rest=\"{}\"", list(&rest)),
        Err(_) => String::new(),
    };
    let tip = model
        .tip()
        .map(|t| format!(" tip=\"{}\"", t.name))
        .unwrap_or_default();
    let mut s = format!("  <anat:experiment{tip}{rest}>\n");
    for (j, p) in &model.setup().locked {
        s.push_str(&format!(
            "    <anat:lock joint=\"{j}\" position=\"{p:?}\" lumped=\"true\"/>\n"
        ));
    }
    if let Some(g) = Gains::default_for(model) {
        s.push_str(&format!(
            "    <anat:gains kp=\"{}\" kd=\"{}\"/>\n",
            list(&g.kp),
            list(&g.kd)
        ));
    }
    s.push_str("  </anat:experiment>\n");
    s
}
