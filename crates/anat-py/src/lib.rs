//! Python bindings of `anat-core` (PyO3 + rust-numpy): the compiled part of the
//! `anat` package, imported as `anat._anat`. Every function is a thin wrapper
//! over the core: convert and check the arguments, call, copy the result into a
//! new numpy array. Long calls release the GIL.

mod batch;
mod control;
mod convert;
mod coupled;
#[macro_use]
mod model;
mod ident;
mod linearize;
mod pickle;
mod sim;

use pyo3::prelude::*;

/// The compiled core of the `anat` package.
#[pymodule]
fn _anat(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("UrdfError", m.py().get_type::<convert::UrdfError>())?;
    m.add("UrdfWarning", m.py().get_type::<convert::UrdfWarning>())?;
    m.add("MAX_DOF", anat_core::MAX_DOF)?;
    m.add_class::<model::PyModel>()?;
    m.add_class::<coupled::PyCoupledModel>()?;
    m.add_class::<control::PyController>()?;
    m.add_class::<control::PyHierarchical>()?;
    m.add_class::<control::PyPdGravity>()?;
    m.add_class::<control::PyComputedTorque>()?;
    m.add_class::<control::PySlotineLi>()?;
    m.add_function(wrap_pyfunction!(model::anat_urdf, m)?)?;
    m.add_function(wrap_pyfunction!(sim::simulate_raw, m)?)?;
    m.add_function(wrap_pyfunction!(sim::law_gains, m)?)?;
    let laws: Vec<&str> = anat_core::Law::ALL.iter().map(|l| l.name()).collect();
    m.add("LAWS", laws)?;
    m.add_function(wrap_pyfunction!(linearize::linearize_raw, m)?)?;
    m.add_function(wrap_pyfunction!(ident::excitation_raw, m)?)?;
    m.add_function(wrap_pyfunction!(ident::identify_raw, m)?)?;
    m.add_function(wrap_pyfunction!(ident::base_parameters, m)?)?;
    Ok(())
}
