//! Running an excitation on the simulated plant, logging what a real rig would
//! log: measured (quantised) positions and commanded torques.

use crate::error::Result;
use crate::excitation::Fourier;
use crate::process::Log;
use anat_core::{ComputedTorque, Controller, Model, SimConfig, Simulator};
use nalgebra::DMatrix;

/// Track `periods` periods of `traj` on a simulated `plant` with computed
/// torque on `model` (critically damped, natural frequency `wn` \[rad/s\]),
/// starting at rest at the trajectory's start; one log row per control period
/// of `sim` (`tau[k]` is held over `[t_k, t_k+1)`).
pub fn log_excitation<const N: usize>(
    model: &Model<N>,
    plant: &Model<N>,
    sim: SimConfig,
    traj: &Fourier,
    periods: usize,
    wn: f64,
) -> Result<Log> {
    let [q0, _, _] = traj.sample::<N>(0.0);
    let mut s = Simulator::with_plant(plant.clone(), sim, q0)?;
    let mut ctl = ComputedTorque::critically_damped(model, wn)?;
    let dt = sim.control_dt;
    let steps = (periods as f64 * traj.period / dt).round() as usize;
    let mut q = DMatrix::zeros(steps, N);
    let mut tau = DMatrix::zeros(steps, N);
    for k in 0..steps {
        let [qd, vd, ad] = traj.sample::<N>(k as f64 * dt);
        let m = s.measure();
        let out = ctl.update(&m.q, &m.v, &qd, &vd, &ad)?;
        q.set_row(k, &m.q.transpose());
        tau.set_row(k, &out.tau.transpose());
        s.step(&out.tau)?;
    }
    Ok(Log { dt, q, tau })
}
