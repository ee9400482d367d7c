//! Controllers: `anat.Controller` and its subclasses, one per law of the core
//! (`anat_core::control`). Each holds the core controller for its model's DOF.

use crate::convert::{array1, core_err, floats_n};
use crate::model::{AnyModel, PyModel};
use anat_core::control::registry;
use anat_core::{Controller, Error, Gains, Law, LawParams, Model, Robust};
use nalgebra::SVector;
use numpy::PyArray1;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// The law by name, as every front end names it (the core's registry).
pub fn parse_law(name: &str) -> PyResult<Law> {
    Law::from_name(name).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// Everything needed to rebuild a controller for any model of the right DOF,
/// without the DOF in the type. `kp`, `kd` are the law's gains: for
/// computed torque its error-dynamics gains (1/s², 1/s).
#[derive(Clone, Debug)]
pub struct Spec {
    pub law: Law,
    pub kp: Vec<f64>,
    pub kd: Vec<f64>,
    /// Robust reaching term (k, φ) of hierarchical_robust (`None`: the defaults).
    pub robust: Option<(Vec<f64>, Vec<f64>)>,
}

impl Spec {
    /// Check lengths now, so that errors name the Python argument.
    pub fn check(&self, dof: usize) -> PyResult<()> {
        crate::convert::check_len("kp", &self.kp, dof)?;
        crate::convert::check_len("kd", &self.kd, dof)?;
        if let Some((k, phi)) = &self.robust {
            crate::convert::check_len("robust_k", k, dof)?;
            crate::convert::check_len("robust_phi", phi, dof)?;
        }
        Ok(())
    }

    /// The registry's parameters for this spec on `model`.
    pub fn params<const N: usize>(&self, model: &Model<N>) -> Result<LawParams<N>, Error> {
        let gains = Gains::<N>::from_slices(&self.kp, &self.kd)?;
        let mut p = LawParams::new(model, gains)?;
        if self.law == Law::ComputedTorque {
            p.computed_torque = gains;
        }
        if let Some((k, phi)) = &self.robust {
            anat_core::error::check_len("robust_k", k, N)?;
            anat_core::error::check_len("robust_phi", phi, N)?;
            p.robust = Robust {
                k: SVector::from_column_slice(k),
                phi: SVector::from_column_slice(phi),
            };
        }
        Ok(p)
    }

    /// The core controller on `model`, built by the registry.
    pub fn build<const N: usize>(
        &self,
        model: &Model<N>,
    ) -> Result<anat_core::AnyController<N>, Error> {
        registry::build(self.law, model, &self.params(model)?)
    }
}

/// A controller of run-time DOF: the core's `Controller<N>` behind slices.
pub trait DynController: Send + Sync {
    fn name(&self) -> &'static str;
    /// `(tau, equivalent, switching, sliding)`.
    fn update(&mut self, x: [&[f64]; 5]) -> Result<[Vec<f64>; 4], Error>;
}

struct Typed<const N: usize>(anat_core::AnyController<N>);

impl<const N: usize> DynController for Typed<N> {
    fn name(&self) -> &'static str {
        self.0.name()
    }
    fn update(&mut self, x: [&[f64]; 5]) -> Result<[Vec<f64>; 4], Error> {
        let v = |s: &[f64]| SVector::<f64, N>::from_column_slice(s);
        let o = self
            .0
            .update(&v(x[0]), &v(x[1]), &v(x[2]), &v(x[3]), &v(x[4]))?;
        Ok([o.tau, o.equivalent, o.switching, o.sliding].map(|s| s.as_slice().to_vec()))
    }
}

fn build_dyn(model: &AnyModel, spec: &Spec) -> PyResult<Box<dyn DynController>> {
    spec.check(model.dof())?;
    crate::dispatch!(model, s, N => {
        let c = spec.build::<N>(&s.model).map_err(core_err)?;
        Ok(Box::new(Typed::<N>(c)) as Box<dyn DynController>)
    })
}

/// Base class of the joint-space controllers. Use a subclass:
/// `HierarchicalController`, `PdGravityController`, `ComputedTorqueController`,
/// `SlotineLiController`.
#[pyclass(module = "anat._anat", name = "Controller", subclass)]
pub struct PyController {
    pub spec: Spec,
    pub model: AnyModel,
    inner: Box<dyn DynController>,
}

impl PyController {
    fn make(
        model: &PyModel,
        law: Law,
        kp: &Bound<'_, PyAny>,
        kd: &Bound<'_, PyAny>,
        robust: Option<(Vec<f64>, Vec<f64>)>,
    ) -> PyResult<Self> {
        let n = model.inner.dof();
        let spec = Spec {
            law,
            kp: floats_n(kp, "kp", n)?,
            kd: floats_n(kd, "kd", n)?,
            robust,
        };
        let inner = build_dyn(&model.inner, &spec)?;
        Ok(Self {
            spec,
            model: model.inner.clone(),
            inner,
        })
    }

    fn inputs(&self, args: [(&Bound<'_, PyAny>, &str); 5]) -> PyResult<[Vec<f64>; 5]> {
        let n = self.model.dof();
        let mut out: [Vec<f64>; 5] = Default::default();
        for (o, (a, what)) in out.iter_mut().zip(args) {
            *o = floats_n(a, what, n)?;
        }
        Ok(out)
    }
}

#[pymethods]
impl PyController {
    /// The law's name (`hierarchical`, `hierarchical_robust`, `pd_gravity`, …).
    #[getter]
    fn name(&self) -> &'static str {
        self.inner.name()
    }

    /// Number of joints.
    #[getter]
    fn dof(&self) -> usize {
        self.model.dof()
    }

    /// Proportional gains Kp.
    #[getter]
    fn kp<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        array1(py, &self.spec.kp)
    }

    /// Derivative gains Kd.
    #[getter]
    fn kd<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        array1(py, &self.spec.kd)
    }

    /// The torque command for measured `(q, v)` and desired `(q_d, v_d, a_d)`.
    fn torque<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        v: &Bound<'py, PyAny>,
        q_d: &Bound<'py, PyAny>,
        v_d: &Bound<'py, PyAny>,
        a_d: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let x = self.inputs([(q, "q"), (v, "v"), (q_d, "q_d"), (v_d, "v_d"), (a_d, "a_d")])?;
        let [tau, ..] = self
            .inner
            .update([&x[0], &x[1], &x[2], &x[3], &x[4]])
            .map_err(core_err)?;
        Ok(array1(py, &tau))
    }

    /// Like `torque`, with every term: a dict of arrays `tau`, `equivalent`
    /// (model-based part), `switching` (feedback part), `sliding` (S_i, eq. 12).
    fn update<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        v: &Bound<'py, PyAny>,
        q_d: &Bound<'py, PyAny>,
        v_d: &Bound<'py, PyAny>,
        a_d: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let x = self.inputs([(q, "q"), (v, "v"), (q_d, "q_d"), (v_d, "v_d"), (a_d, "a_d")])?;
        let out = self
            .inner
            .update([&x[0], &x[1], &x[2], &x[3], &x[4]])
            .map_err(core_err)?;
        let d = PyDict::new(py);
        for (k, v) in ["tau", "equivalent", "switching", "sliding"]
            .iter()
            .zip(out.iter())
        {
            d.set_item(*k, array1(py, v))?;
        }
        Ok(d)
    }

    fn __repr__(&self) -> String {
        format!(
            "anat.{}(dof={}, kp={:?}, kd={:?})",
            class_name(self.spec.law),
            self.model.dof(),
            self.spec.kp,
            self.spec.kd
        )
    }
}

fn class_name(law: Law) -> &'static str {
    match law {
        Law::Hierarchical | Law::HierarchicalRobust => "HierarchicalController",
        Law::PdGravity => "PdGravityController",
        Law::ComputedTorque => "ComputedTorqueController",
        Law::SlotineLi => "SlotineLiController",
        _ => "Controller",
    }
}

/// The paper's hierarchical sliding-mode law, eq. (24): per joint i, the model
/// evaluated with every other joint at its desired value, plus `Kd_i S_i`
/// (γ = Kp/Kd). Optional robust term `robust_k_i sat(S_i / robust_phi_i)`.
#[pyclass(module = "anat._anat", name = "HierarchicalController", extends = PyController)]
pub struct PyHierarchical;

#[pymethods]
impl PyHierarchical {
    #[new]
    #[pyo3(signature = (model, kp, kd, robust_k=None, robust_phi=None))]
    fn new(
        model: PyRef<'_, PyModel>,
        kp: &Bound<'_, PyAny>,
        kd: &Bound<'_, PyAny>,
        robust_k: Option<&Bound<'_, PyAny>>,
        robust_phi: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PyClassInitializer<Self>> {
        let n = model.inner.dof();
        let robust = match (robust_k, robust_phi) {
            (None, None) => None,
            (Some(k), Some(p)) => {
                Some((floats_n(k, "robust_k", n)?, floats_n(p, "robust_phi", n)?))
            }
            _ => {
                return Err(PyValueError::new_err(
                    "`robust_k` and `robust_phi` go together: give both or neither",
                ))
            }
        };
        let law = if robust.is_some() {
            Law::HierarchicalRobust
        } else {
            Law::Hierarchical
        };
        Ok(
            PyClassInitializer::from(PyController::make(&model, law, kp, kd, robust)?)
                .add_subclass(Self),
        )
    }
}

/// PD with gravity compensation: `τ = G(q) + Kp q̃ + Kd q̃̇`.
#[pyclass(module = "anat._anat", name = "PdGravityController", extends = PyController)]
pub struct PyPdGravity;

#[pymethods]
impl PyPdGravity {
    #[new]
    fn new(
        model: PyRef<'_, PyModel>,
        kp: &Bound<'_, PyAny>,
        kd: &Bound<'_, PyAny>,
    ) -> PyResult<PyClassInitializer<Self>> {
        Ok(
            PyClassInitializer::from(PyController::make(&model, Law::PdGravity, kp, kd, None)?)
                .add_subclass(Self),
        )
    }
}

/// Computed torque: `τ = B(q)(q̈_d + Kd q̃̇ + Kp q̃) + C(q, q̇)q̇ + G(q) + F q̇`
/// (gains in 1/s², 1/s).
#[pyclass(module = "anat._anat", name = "ComputedTorqueController", extends = PyController)]
pub struct PyComputedTorque;

#[pymethods]
impl PyComputedTorque {
    #[new]
    fn new(
        model: PyRef<'_, PyModel>,
        kp: &Bound<'_, PyAny>,
        kd: &Bound<'_, PyAny>,
    ) -> PyResult<PyClassInitializer<Self>> {
        Ok(PyClassInitializer::from(PyController::make(
            &model,
            Law::ComputedTorque,
            kp,
            kd,
            None,
        )?)
        .add_subclass(Self))
    }
}

/// Slotine-Li: `τ = B(q) q̈_r + C(q, q̇) q̇_r + G(q) + F q̇ + Kd s`, Λ = Kp/Kd.
#[pyclass(module = "anat._anat", name = "SlotineLiController", extends = PyController)]
pub struct PySlotineLi;

#[pymethods]
impl PySlotineLi {
    #[new]
    fn new(
        model: PyRef<'_, PyModel>,
        kp: &Bound<'_, PyAny>,
        kd: &Bound<'_, PyAny>,
    ) -> PyResult<PyClassInitializer<Self>> {
        Ok(
            PyClassInitializer::from(PyController::make(&model, Law::SlotineLi, kp, kd, None)?)
                .add_subclass(Self),
        )
    }
}
