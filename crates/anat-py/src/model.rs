//! `anat.Model`: a rigid-body model whose DOF is known only at run time,
//! dispatched onto the core's const-generic `Model<N>` (1 to 12 joints: every
//! method) or its dynamically sized `DynModel` (more joints: the dynamics and
//! kinematics; controllers, simulation and identification refuse it).

use crate::convert::{array1, array2, check_finite, core_err, floats_n, urdf_err, vector};
use anat_core::derivatives::{aba_derivatives, rnea_derivatives, DerivativesData, Friction};
use anat_core::{robots, Data, DynData, DynModel, Model, UrdfModel, UrdfOptions};
use numpy::{PyArray1, PyArray2};
use pyo3::exceptions::{
    PyFileNotFoundError, PyIsADirectoryError, PyOSError, PyPermissionError, PyTypeError,
    PyValueError,
};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;
use std::sync::Arc;

/// A model and its scratch buffers, for one compile-time DOF.
pub struct Slot<const N: usize> {
    pub model: Model<N>,
    pub data: Data<N>,
    /// The URDF it came from (its links resolve frame names), if any.
    pub urdf: Option<Arc<UrdfModel>>,
}

impl<const N: usize> Slot<N> {
    pub fn new(model: Model<N>) -> Box<Self> {
        let data = Data::new(&model);
        Box::new(Self {
            model,
            data,
            urdf: None,
        })
    }
    /// A finite joint vector of this model's size.
    pub fn vector(
        &self,
        obj: &Bound<'_, PyAny>,
        what: &str,
    ) -> PyResult<nalgebra::SVector<f64, N>> {
        vector::<N>(obj, what)
    }
}

impl<const N: usize> Clone for Slot<N> {
    /// The same model with fresh scratch buffers.
    fn clone(&self) -> Self {
        Self {
            model: self.model.clone(),
            data: Data::new(&self.model),
            urdf: self.urdf.clone(),
        }
    }
}

/// A model past [`anat_core::MAX_DOF`] joints and its scratch buffers, sized
/// at load.
pub struct DynSlot {
    pub model: DynModel,
    pub data: DynData,
    /// The URDF it came from (its links resolve frame names), if any.
    pub urdf: Option<Arc<UrdfModel>>,
}

impl DynSlot {
    pub fn new(model: DynModel) -> Box<Self> {
        let data = DynData::new(&model);
        Box::new(Self {
            model,
            data,
            urdf: None,
        })
    }
    /// A finite joint vector of this model's size.
    pub fn vector(&self, obj: &Bound<'_, PyAny>, what: &str) -> PyResult<nalgebra::DVector<f64>> {
        let v = floats_n(obj, what, self.model.dof())?;
        Ok(nalgebra::DVector::from_column_slice(&v))
    }
}

impl Clone for DynSlot {
    /// The same model with fresh scratch buffers.
    fn clone(&self) -> Self {
        Self {
            model: self.model.clone(),
            data: DynData::new(&self.model),
            urdf: self.urdf.clone(),
        }
    }
}

/// What a const-only [`dispatch!`] returns for a dynamically sized model: an
/// error naming the DOF and the limit, in the caller's error type.
pub trait TooLarge {
    fn too_large(dof: usize) -> Self;
}

impl<T> TooLarge for PyResult<T> {
    fn too_large(dof: usize) -> Self {
        Err(PyValueError::new_err(format!(
            "the model has {dof} active joints: controllers, simulation, identification and derivatives support 1 to {} (the dynamics and kinematics methods of Model take any DOF)",
            anat_core::MAX_DOF
        )))
    }
}

impl<T> TooLarge for Result<T, anat_core::Error> {
    fn too_large(dof: usize) -> Self {
        Err(anat_core::Error::DofMismatch {
            expected: anat_core::MAX_DOF,
            got: dof,
        })
    }
}

impl<T> TooLarge for Option<T> {
    fn too_large(_dof: usize) -> Self {
        None
    }
}

macro_rules! any_model {
    ($($V:ident = $n:literal),* $(,)?) => {
        /// A model of any DOF: const-generic up to MAX_DOF, else dynamic.
        #[derive(Clone)]
        pub enum AnyModel { $($V(Box<Slot<$n>>),)* Dyn(Box<DynSlot>) }
        $(
            impl From<Box<Slot<$n>>> for AnyModel {
                fn from(s: Box<Slot<$n>>) -> Self { AnyModel::$V(s) }
            }
            impl From<Model<$n>> for AnyModel {
                fn from(m: Model<$n>) -> Self { AnyModel::$V(Slot::new(m)) }
            }
        )*
    };
}

any_model!(
    D1 = 1,
    D2 = 2,
    D3 = 3,
    D4 = 4,
    D5 = 5,
    D6 = 6,
    D7 = 7,
    D8 = 8,
    D9 = 9,
    D10 = 10,
    D11 = 11,
    D12 = 12
);

impl From<DynModel> for AnyModel {
    fn from(m: DynModel) -> Self {
        AnyModel::Dyn(DynSlot::new(m))
    }
}

/// Three (dof, dof) matrices: what the derivative functions return.
type Matrices3<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
);

/// `dispatch_all!(any, slot => body)`: run `body` with `slot` bound to the
/// `Box<Slot<N>>` or the `Box<DynSlot>` of the variant; `body` uses only
/// what both have (`s.model`, `s.data`, `s.vector(..)`, the generic core).
#[macro_export]
macro_rules! dispatch_all {
    ($any:expr, $s:ident => $body:expr) => {{
        use $crate::model::AnyModel as A;
        match $any {
            A::D1($s) => $body,
            A::D2($s) => $body,
            A::D3($s) => $body,
            A::D4($s) => $body,
            A::D5($s) => $body,
            A::D6($s) => $body,
            A::D7($s) => $body,
            A::D8($s) => $body,
            A::D9($s) => $body,
            A::D10($s) => $body,
            A::D11($s) => $body,
            A::D12($s) => $body,
            A::Dyn($s) => $body,
        }
    }};
}

/// Two numpy vectors (e.g. Kp and Kd).
type ArrayPair<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>);

/// `dispatch!(any, slot, N => body)`: run `body` with `slot` bound to the
/// `Box<Slot<N>>` of the variant and `N` a `const usize`. A dynamically sized
/// model returns [`TooLarge::too_large`] from the enclosing function.
#[macro_export]
macro_rules! dispatch {
    ($any:expr, $s:ident, $N:ident => $body:expr) => {{
        use $crate::model::AnyModel as A;
        match $any {
            A::Dyn($s) => {
                return $crate::model::TooLarge::too_large($s.model.dof());
            }
            A::D1($s) => {
                #[allow(dead_code)]
                const $N: usize = 1;
                $body
            }
            A::D2($s) => {
                #[allow(dead_code)]
                const $N: usize = 2;
                $body
            }
            A::D3($s) => {
                #[allow(dead_code)]
                const $N: usize = 3;
                $body
            }
            A::D4($s) => {
                #[allow(dead_code)]
                const $N: usize = 4;
                $body
            }
            A::D5($s) => {
                #[allow(dead_code)]
                const $N: usize = 5;
                $body
            }
            A::D6($s) => {
                #[allow(dead_code)]
                const $N: usize = 6;
                $body
            }
            A::D7($s) => {
                #[allow(dead_code)]
                const $N: usize = 7;
                $body
            }
            A::D8($s) => {
                #[allow(dead_code)]
                const $N: usize = 8;
                $body
            }
            A::D9($s) => {
                #[allow(dead_code)]
                const $N: usize = 9;
                $body
            }
            A::D10($s) => {
                #[allow(dead_code)]
                const $N: usize = 10;
                $body
            }
            A::D11($s) => {
                #[allow(dead_code)]
                const $N: usize = 11;
                $body
            }
            A::D12($s) => {
                #[allow(dead_code)]
                const $N: usize = 12;
                $body
            }
        }
    }};
}

impl AnyModel {
    /// Build from a parsed URDF.
    pub fn from_urdf(urdf: &UrdfModel) -> PyResult<Self> {
        let n = urdf.dof();
        let built: Option<PyResult<AnyModel>> = anat_core::with_dof!(n, N => urdf
            .build::<N>()
            .map(|m| AnyModel::from(Slot::new(m)))
            .map_err(core_err));
        let built = built.unwrap_or_else(|| {
            // Past the compile-time list: sized at load.
            Ok(AnyModel::from(urdf.build_dyn().map_err(core_err)?))
        })?;
        Ok(built.with_urdf(Some(Arc::new(urdf.clone()))))
    }

    /// The URDF the model came from, if any.
    pub fn urdf(&self) -> Option<Arc<UrdfModel>> {
        dispatch_all!(self, s => s.urdf.clone())
    }

    /// The same model remembering the URDF it came from.
    pub fn with_urdf(mut self, urdf: Option<Arc<UrdfModel>>) -> Self {
        dispatch_all!(&mut self, s => s.urdf = urdf);
        self
    }

    /// "revolute" or "prismatic" per active joint.
    pub fn joint_types(&self) -> Vec<&'static str> {
        dispatch_all!(self, s => s.model.joints().iter()
            .map(|j| if j.is_revolute() { "revolute" } else { "prismatic" })
            .collect())
    }

    /// Number of active joints.
    pub fn dof(&self) -> usize {
        dispatch_all!(self, s => s.model.dof())
    }
}

fn io_err(path: &std::path::Path, e: std::io::Error) -> PyErr {
    let p = path.display().to_string();
    let errno = e.raw_os_error().unwrap_or(0);
    let msg = e.to_string();
    match e.kind() {
        std::io::ErrorKind::NotFound => PyFileNotFoundError::new_err((errno, msg, p)),
        std::io::ErrorKind::PermissionDenied => PyPermissionError::new_err((errno, msg, p)),
        std::io::ErrorKind::IsADirectory => PyIsADirectoryError::new_err((errno, msg, p)),
        _ => PyOSError::new_err((errno, msg, p)),
    }
}

/// `{name: value}` as `(name, value)` pairs in order, every value finite.
fn name_values(what: &str, d: Option<&Bound<'_, PyDict>>) -> PyResult<Vec<(String, f64)>> {
    let mut out = Vec::new();
    if let Some(d) = d {
        for (k, v) in d.iter() {
            let name: String = k.extract().map_err(|_| {
                PyTypeError::new_err(format!("`{what}` keys must be joint names (str)"))
            })?;
            let x: f64 = v
                .extract()
                .map_err(|_| PyTypeError::new_err(format!("`{what}`['{name}'] must be a float")))?;
            if !x.is_finite() {
                return Err(PyValueError::new_err(format!(
                    "`{what}`['{name}'] is not finite ({x})"
                )));
            }
            out.push((name, x));
        }
    }
    Ok(out)
}

fn options(
    tip: Option<String>,
    lock: Option<&Bound<'_, PyDict>>,
    gravity: Option<&Bound<'_, PyAny>>,
    armature: Option<&Bound<'_, PyDict>>,
    mimic: &str,
    inertia: &str,
) -> PyResult<UrdfOptions> {
    let mut o = UrdfOptions {
        tip,
        lock: name_values("lock", lock)?,
        armature: name_values("armature", armature)?,
        mimic: mimic
            .parse()
            .map_err(|e: anat_core::urdf::OptionValueError| PyValueError::new_err(e.to_string()))?,
        inertia: inertia
            .parse()
            .map_err(|e: anat_core::urdf::OptionValueError| PyValueError::new_err(e.to_string()))?,
        ..UrdfOptions::default()
    };
    if let Some(g) = gravity {
        let g = floats_n(g, "gravity", 3)?;
        o.gravity = [g[0], g[1], g[2]];
    }
    Ok(o)
}

/// A loaded URDF as `Model`, or as `CoupledModel` with `mimic = "coupled"`;
/// its load warnings raised as `anat.UrdfWarning`.
fn loaded<'py>(
    py: Python<'py>,
    urdf: &UrdfModel,
    opts: &UrdfOptions,
) -> PyResult<Bound<'py, PyAny>> {
    crate::convert::warn_load(py, urdf.warnings())?;
    if opts.mimic == anat_core::MimicMode::Coupled {
        return Ok(Bound::new(py, crate::coupled::PyCoupledModel::from_urdf(urdf)?)?.into_any());
    }
    Ok(Bound::new(
        py,
        PyModel {
            inner: AnyModel::from_urdf(urdf)?,
        },
    )?
    .into_any())
}

/// A rigid-body tree with 1 to 12 one-DOF joints, loaded from URDF.
///
/// Joint angles are one number per joint; inputs accept any float sequence or
/// numpy array; outputs are new float64 arrays.
#[pyclass(module = "anat._anat", name = "Model")]
#[derive(Clone)]
pub struct PyModel {
    pub inner: AnyModel,
}

impl PyModel {
    /// The frame of the link `name`, resolved through the model's URDF.
    fn frame(&self, name: &str) -> PyResult<anat_core::Frame> {
        let Some(u) = self.inner.urdf() else {
            return Err(crate::convert::UrdfError::new_err(format!(
                "model `{}` was not loaded from a URDF: no link named '{name}' to resolve",
                self.name()
            )));
        };
        u.frame(name).map_err(urdf_err)
    }
}

#[pymethods]
impl PyModel {
    /// Load a URDF file. `tip`: link name (default: the single leaf);
    /// `lock`: {joint_name: position} [rad or m] (the CLI's `--lock`);
    /// `gravity`: 3 floats [m/s²];
    /// `armature`: {joint_name: reflected rotor inertia} (URDF has no field for it);
    /// `mimic`: "independent" (default, as Pinocchio; a warning names each) or
    /// "coupled" (returns a `CoupledModel` in the independent coordinates);
    /// `inertia`: "warn" (default: load an inconsistent link inertia as written,
    /// with a warning), "strict" (refuse it) or "balance" (repair it to the
    /// nearest consistent one, with a warning saying by how much).
    /// Warnings are `anat.UrdfWarning` (`warnings.warn`).
    #[staticmethod]
    #[pyo3(signature = (path, tip=None, lock=None, gravity=None, armature=None, mimic="independent", inertia="warn"))]
    #[allow(clippy::too_many_arguments)]
    fn from_urdf<'py>(
        py: Python<'py>,
        path: PathBuf,
        tip: Option<String>,
        lock: Option<&Bound<'_, PyDict>>,
        gravity: Option<&Bound<'_, PyAny>>,
        armature: Option<&Bound<'_, PyDict>>,
        mimic: &str,
        inertia: &str,
    ) -> PyResult<Bound<'py, PyAny>> {
        let opts = options(tip, lock, gravity, armature, mimic, inertia)?;
        let text = std::fs::read_to_string(&path).map_err(|e| io_err(&path, e))?;
        let urdf = UrdfModel::from_str_labeled(&text, &path.display().to_string(), &opts)
            .map_err(urdf_err)?;
        loaded(py, &urdf, &opts)
    }

    /// Parse URDF text (same options as `from_urdf`).
    #[staticmethod]
    #[pyo3(signature = (text, tip=None, lock=None, gravity=None, armature=None, mimic="independent", inertia="warn"))]
    #[allow(clippy::too_many_arguments)]
    fn from_urdf_string<'py>(
        py: Python<'py>,
        text: &str,
        tip: Option<String>,
        lock: Option<&Bound<'_, PyDict>>,
        gravity: Option<&Bound<'_, PyAny>>,
        armature: Option<&Bound<'_, PyDict>>,
        mimic: &str,
        inertia: &str,
    ) -> PyResult<Bound<'py, PyAny>> {
        let opts = options(tip, lock, gravity, armature, mimic, inertia)?;
        let urdf = UrdfModel::from_str_labeled(text, "<string>", &opts).map_err(urdf_err)?;
        loaded(py, &urdf, &opts)
    }

    /// The embedded 5-DOF experiment model: the ANAT with joints 6 and 7
    /// locked at `q6`, `q7` [rad], and the drives' armature.
    #[staticmethod]
    #[pyo3(signature = (q6=0.0, q7=0.0))]
    fn anat(q6: f64, q7: f64) -> PyResult<Self> {
        check_finite("q6", &[q6])?;
        check_finite("q7", &[q7])?;
        // `Model::anat_locked`'s path, keeping the link table for the frames.
        let u = UrdfModel::from_str_labeled(
            robots::ANAT_URDF,
            "anat.urdf (embedded)",
            &robots::anat_options(q6, q7),
        )
        .map_err(urdf_err)?;
        Ok(Self {
            inner: AnyModel::from_urdf(&u)?,
        })
    }

    /// Number of active joints.
    #[getter]
    fn dof(&self) -> usize {
        self.inner.dof()
    }

    /// Active joint names, in model order.
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        dispatch_all!(&self.inner, s => s.model.joint_names().iter().map(|n| n.to_string()).collect())
    }

    /// Kind of each active joint: "revolute" (continuous too) or "prismatic".
    #[getter]
    fn joint_types(&self) -> Vec<&'static str> {
        self.inner.joint_types()
    }

    /// Robot name from the URDF.
    #[getter]
    fn name(&self) -> String {
        dispatch_all!(&self.inner, s => s.model.robot_name().to_string())
    }

    /// Tip link name (None for a model loaded without a tip).
    #[getter]
    fn tip(&self) -> Option<String> {
        dispatch_all!(&self.inner, s => s.model.tip().map(|t| t.name.to_string()))
    }

    /// Gravity in the base frame [m/s²].
    #[getter]
    fn gravity<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        dispatch_all!(&self.inner, s => array1(py, s.model.gravity().as_slice()))
    }

    /// Viscous friction coefficients F (URDF `<dynamics damping>`).
    #[getter]
    fn damping<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        dispatch_all!(&self.inner, s => array1(py, s.model.damping().as_slice()))
    }

    /// Reflected rotor inertia per joint (added to the mass matrix diagonal).
    #[getter]
    fn armature<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        dispatch_all!(&self.inner, s => array1(py, s.model.armature().as_slice()))
    }

    /// Coulomb friction levels (URDF `<dynamics friction>`).
    #[getter]
    fn coulomb<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        dispatch_all!(&self.inner, s => array1(py, s.model.coulomb().as_slice()))
    }

    /// The experiment's rest posture [m, rad]: the model's own (a URDF's
    /// `<anat:experiment rest>`), else the paper's for the ANAT, else zeros.
    #[getter]
    fn q_rest<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        dispatch!(&self.inner, s, N => Ok(array1(py, anat_core::plan::default_rest(&s.model).as_slice())))
    }

    /// The experiment's gains `(kp, kd)`: the model's own (a URDF's
    /// `<anat:gains>`), else the paper's for the ANAT, else None.
    #[getter]
    fn gains<'py>(&self, py: Python<'py>) -> Option<ArrayPair<'py>> {
        dispatch!(&self.inner, s, N => anat_core::Gains::default_for(&s.model)
            .map(|g| (array1(py, g.kp.as_slice()), array1(py, g.kd.as_slice()))))
    }

    /// Joints of the description folded into this model, `{name: position}`
    /// [rad or m]: locked when loading, or recorded as lumped by the file.
    #[getter]
    fn locked<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        dispatch!(&self.inner, s, N => {
            for (j, p) in &s.model.setup().locked {
                d.set_item(j.as_str(), *p)?;
            }
        });
        Ok(d)
    }

    /// Position limits, shape (2, dof): lower row, upper row (±inf when unbounded).
    #[getter]
    fn position_limits<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        dispatch_all!(&self.inner, s => {
            let l = s.model.limits();
            let mut flat: Vec<f64> = l.iter().map(|x| x.lower).collect();
            flat.extend(l.iter().map(|x| x.upper));
            crate::convert::array2_rows(py, 2, s.model.dof(), flat)
        })
    }

    /// Velocity limits (inf when unknown).
    #[getter]
    fn velocity_limits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        dispatch_all!(&self.inner, s => {
            let v: Vec<f64> = s.model.limits().iter().map(|x| x.velocity).collect();
            array1(py, &v)
        })
    }

    /// Effort limits (inf when unknown).
    #[getter]
    fn effort_limits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        dispatch_all!(&self.inner, s => {
            let v: Vec<f64> = s.model.limits().iter().map(|x| x.effort).collect();
            array1(py, &v)
        })
    }

    /// Total mass of the moving bodies [kg].
    #[getter]
    fn total_mass(&self) -> f64 {
        dispatch_all!(&self.inner, s => s.model.total_mass())
    }

    /// A copy with another gravity vector.
    fn with_gravity(&self, gravity: &Bound<'_, PyAny>) -> PyResult<Self> {
        let g = floats_n(gravity, "gravity", 3)?;
        let inner = dispatch_all!(&self.inner, s => AnyModel::from(
            s.model.with_gravity([g[0], g[1], g[2]]).map_err(core_err)?));
        Ok(Self {
            inner: inner.with_urdf(self.inner.urdf()),
        })
    }

    /// Inverse dynamics `B(q) a + C(q, v) v + G(q)` (no friction).
    fn rnea<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        v: &Bound<'py, PyAny>,
        a: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        dispatch_all!(&mut self.inner, s => {
            let (q, v, a) = (s.vector(q, "q")?, s.vector(v, "v")?, s.vector(a, "a")?);
            Ok(array1(py, anat_core::rnea(&s.model, &mut s.data, &q, &v, &a).as_slice()))
        })
    }

    /// The identification regressor `Y(q, v, a)`, shape (n, 10·n + 3·n):
    /// `Y @ parameters() = rnea + damping·v + coulomb·tanh(v / v_eps) +
    /// armature·a`. Columns: per body the ten inertial parameters in
    /// Pinocchio's order (m, m·c, I about the body origin: xx, xy, yy, xz,
    /// yz, zz), then per joint viscous, Coulomb, armature.
    #[pyo3(signature = (q, v, a, v_eps=1e-3))]
    fn regressor<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        v: &Bound<'py, PyAny>,
        a: &Bound<'py, PyAny>,
        v_eps: f64,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        if !(v_eps.is_finite() && v_eps > 0.0) {
            return Err(PyValueError::new_err(format!(
                "`v_eps` must be finite and > 0 [rad/s or m/s], got {v_eps}"
            )));
        }
        dispatch!(&mut self.inner, s, N => {
            let (q, v, a) = (vector::<N>(q, "q")?, vector::<N>(v, "v")?, vector::<N>(a, "a")?);
            let mut reg = Box::new(anat_core::Regressor::<N>::new());
            anat_core::regressor(&s.model, &mut s.data, &mut reg, &q, &v, &a, v_eps);
            let cols = anat_core::regressor::param_count(N);
            let flat: Vec<f64> = (0..N)
                .flat_map(|j| (0..cols).map(move |c| (j, c)))
                .map(|(j, c)| reg.get(j, c))
                .collect();
            crate::convert::array2_rows(py, N, cols, flat)
        })
    }

    /// The model's parameters π in the regressor's column order (10 per body,
    /// then viscous, Coulomb, armature per joint).
    fn parameters<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        dispatch!(&self.inner, s, N => {
            let mut pi = vec![0.0; anat_core::regressor::param_count(N)];
            anat_core::Params::from_model(&s.model).write_to(&mut pi).map_err(core_err)?;
            Ok(array1(py, &pi))
        })
    }

    /// The modified recursion `B(q) a + C(q, v) w + G(q)` (Christoffel-consistent C).
    fn modified_rnea<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        v: &Bound<'py, PyAny>,
        w: &Bound<'py, PyAny>,
        a: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        dispatch_all!(&mut self.inner, s => {
            let (q, v) = (s.vector(q, "q")?, s.vector(v, "v")?);
            let (w, a) = (s.vector(w, "w")?, s.vector(a, "a")?);
            Ok(array1(py, anat_core::modified_rnea(&s.model, &mut s.data, &q, &v, &w, &a).as_slice()))
        })
    }

    /// Joint-space mass matrix `B(q)`, shape (dof, dof).
    fn mass_matrix<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        dispatch_all!(&mut self.inner, s => {
            let q = s.vector(q, "q")?;
            Ok(array2(py, anat_core::crba(&s.model, &mut s.data, &q)))
        })
    }

    /// Pinocchio's name for `mass_matrix`: the composite-rigid-body algorithm.
    fn crba<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        self.mass_matrix(py, q)
    }

    /// Christoffel-consistent Coriolis matrix `C(q, v)`, shape (dof, dof).
    fn coriolis_matrix<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        v: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        dispatch_all!(&mut self.inner, s => {
            let (q, v) = (s.vector(q, "q")?, s.vector(v, "v")?);
            Ok(array2(py, anat_core::coriolis_matrix(&s.model, &mut s.data, &q, &v)))
        })
    }

    /// Generalized gravity `G(q)`.
    fn gravity_torque<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        dispatch_all!(&mut self.inner, s => {
            let q = s.vector(q, "q")?;
            Ok(array1(py, anat_core::gravity_torque(&s.model, &mut s.data, &q).as_slice()))
        })
    }

    /// Forward dynamics of the rigid body (no friction): `q̈` with `rnea(q, v, q̈) = tau`.
    fn forward_dynamics<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        v: &Bound<'py, PyAny>,
        tau: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        dispatch_all!(&mut self.inner, s => {
            let (q, v, tau) = (s.vector(q, "q")?, s.vector(v, "v")?, s.vector(tau, "tau")?);
            let ddq = anat_core::aba(&s.model, &mut s.data, &q, &v, &tau);
            if ddq.iter().any(|x| !x.is_finite()) {
                return Err(PyValueError::new_err(
                    "forward dynamics: the mass matrix is singular at this configuration (a joint carries no inertia)",
                ));
            }
            Ok(array1(py, ddq.as_slice()))
        })
    }

    /// Derivatives of inverse dynamics (rigid body and armature, no friction:
    /// Pinocchio's `computeRNEADerivatives`): `(dtau_dq, dtau_dv, dtau_da)`,
    /// each (dof, dof), `dtau_da = M(q)`.
    fn rnea_derivatives<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        v: &Bound<'py, PyAny>,
        a: &Bound<'py, PyAny>,
    ) -> PyResult<Matrices3<'py>> {
        dispatch!(&mut self.inner, s, N => {
            let (q, v, a) = (vector::<N>(q, "q")?, vector::<N>(v, "v")?, vector::<N>(a, "a")?);
            let mut dd = Box::new(DerivativesData::new(&s.model));
            rnea_derivatives(&s.model, &mut s.data, &mut dd, &q, &v, &a, Friction::None);
            Ok((array2(py, &dd.dtau_dq), array2(py, &dd.dtau_dv), array2(py, &dd.mass_matrix)))
        })
    }

    /// Derivatives of forward dynamics (rigid body and armature, no friction:
    /// Pinocchio's `computeABADerivatives`): `(ddq_dq, ddq_dv, ddq_dtau)`,
    /// each (dof, dof), `ddq_dtau = M(q)⁻¹`.
    fn forward_dynamics_derivatives<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        v: &Bound<'py, PyAny>,
        tau: &Bound<'py, PyAny>,
    ) -> PyResult<Matrices3<'py>> {
        dispatch!(&mut self.inner, s, N => {
            let (q, v, tau) = (vector::<N>(q, "q")?, vector::<N>(v, "v")?, vector::<N>(tau, "tau")?);
            let mut dd = Box::new(DerivativesData::new(&s.model));
            aba_derivatives(&s.model, &mut s.data, &mut dd, &q, &v, &tau, Friction::None)
                .map_err(core_err)?;
            Ok((array2(py, &dd.ddq_dq), array2(py, &dd.ddq_dv), array2(py, &dd.minv)))
        })
    }

    /// Pinocchio's name for `forward_dynamics`: the articulated-body algorithm.
    fn aba<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        v: &Bound<'py, PyAny>,
        tau: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        self.forward_dynamics(py, q, v, tau)
    }

    /// Pose of the tip in the base frame, 4×4 homogeneous matrix.
    fn tip_pose<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        dispatch_all!(&mut self.inner, s => {
            let q = s.vector(q, "q")?;
            Ok(array2(py, &anat_core::tip_pose(&s.model, &mut s.data, &q).map_err(core_err)?))
        })
    }

    /// Tip position in the base frame [m].
    fn tip_position<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        dispatch_all!(&mut self.inner, s => {
            let q = s.vector(q, "q")?;
            Ok(array1(py, anat_core::tip_position(&s.model, &mut s.data, &q).map_err(core_err)?.as_slice()))
        })
    }

    /// Tip Jacobian, shape (6, dof): `[linear; angular]` rows, base axes, at the
    /// tip origin (Pinocchio's LOCAL_WORLD_ALIGNED).
    fn jacobian<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        dispatch_all!(&mut self.inner, s => {
            let q = s.vector(q, "q")?;
            Ok(array2(py, anat_core::jacobian(&s.model, &mut s.data, &q).map_err(core_err)?))
        })
    }

    /// Pose of the link `frame` in the base frame, 4×4 homogeneous matrix
    /// (`tip_pose` for any link).
    fn frame_pose<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        frame: &str,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let f = self.frame(frame)?;
        dispatch_all!(&mut self.inner, s => {
            let q = s.vector(q, "q")?;
            Ok(array2(py, &anat_core::kinematics::frame_pose(&s.model, &mut s.data, &q, &f).map_err(core_err)?))
        })
    }

    /// Jacobian of the link `frame`, shape (6, dof), as `jacobian` for the tip
    /// (zero columns for the joints that do not move it).
    fn frame_jacobian<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        frame: &str,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let f = self.frame(frame)?;
        dispatch_all!(&mut self.inner, s => {
            let q = s.vector(q, "q")?;
            Ok(array2(py, anat_core::kinematics::frame_jacobian(&s.model, &mut s.data, &q, &f).map_err(core_err)?))
        })
    }

    fn __repr__(&self) -> String {
        format!(
            "anat.Model(name={:?}, dof={}, tip={}, joints={:?})",
            self.name(),
            self.dof(),
            self.tip().map_or("None".into(), |t| format!("{t:?}")),
            self.joint_names()
        )
    }

    fn __copy__(&self) -> Self {
        self.clone()
    }

    fn __deepcopy__(&self, _memo: &Bound<'_, PyAny>) -> Self {
        self.clone()
    }
}

/// The embedded ANAT URDF text (all 7 joints).
#[pyfunction]
pub fn anat_urdf() -> &'static str {
    robots::ANAT_URDF
}
