//! Shared helpers: a perturbed ANAT plant and simulated excitation runs.
#![allow(dead_code)]

use anat_core::model::{BodySpec, TipSpec};
use anat_core::rng::SplitMix64;
use anat_core::{Inertia, Model, Se3, SimConfig};
use anat_ident::{Fourier, Log};
use nalgebra::{Matrix3, SVector, Vector3};

fn uniform(r: &mut SplitMix64, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * r.uniform()
}

/// The nominal ANAT with every body changed: mass ×(1 ± 30 %), centre of mass
/// moved by up to 30 % of its distance (plus up to 1 cm), the principal second
/// moments of the mass distribution ×(1 ± 30 %) and the inertial frame rotated
/// by up to 0.3 rad about each axis (physical by construction); viscous and
/// Coulomb friction ×2 or ×0.5 per joint, armature ×(1 ± 30 %).
pub fn perturbed_anat(seed: u64) -> Model<5> {
    let nom = Model::<5>::anat();
    let mut r = SplitMix64::new(seed);
    let bodies: Vec<BodySpec> = (0..5)
        .map(|i| {
            let y = &nom.inertias()[i];
            let mass = y.mass * uniform(&mut r, 0.7, 1.3);
            let dc = Vector3::from_fn(|_, _| uniform(&mut r, -1.0, 1.0));
            let com = y.com + dc * (0.3 * y.com.norm() + 0.01) / 3f64.sqrt();
            // Second moments Σ = ½ tr(I) 𝟙 − I per unit mass: PSD iff physical.
            let sigma =
                (Matrix3::identity() * (0.5 * y.rot_inertia.trace()) - y.rot_inertia) / y.mass;
            let eig = sigma.symmetric_eigen();
            let scaled = Matrix3::from_diagonal(
                &eig.eigenvalues
                    .map(|l| l.max(0.0) * uniform(&mut r, 0.7, 1.3)),
            );
            let rot = Se3::from_xyz_rpy(
                [0.0; 3],
                [
                    uniform(&mut r, -0.3, 0.3),
                    uniform(&mut r, -0.3, 0.3),
                    uniform(&mut r, -0.3, 0.3),
                ],
            )
            .rot * eig.eigenvectors;
            let s2 = rot * scaled * rot.transpose() * mass;
            let ic = Matrix3::identity() * s2.trace() - s2;
            let ic = (ic + ic.transpose()) * 0.5;
            let f = |r: &mut SplitMix64| if r.uniform() < 0.5 { 2.0 } else { 0.5 };
            BodySpec {
                name: nom.joint_names()[i].clone(),
                parent: nom.parents()[i],
                joint: nom.joints()[i],
                placement: nom.placements()[i],
                inertia: Inertia::new(mass, com, ic),
                limits: nom.limits()[i],
                damping: nom.damping()[i] * f(&mut r),
                coulomb: nom.coulomb()[i] * f(&mut r),
            }
        })
        .collect();
    let tip = TipSpec {
        ..nom.tip().cloned().unwrap()
    };
    let plant = Model::from_bodies("anat-perturbed", &bodies, tip, [0.0, 0.0, -9.81]).unwrap();
    let arm = SVector::<f64, 5>::from_fn(|j, _| nom.armature()[j] * uniform(&mut r, 0.7, 1.3));
    plant.with_armature(arm).unwrap()
}

/// Run `periods` periods of `traj` on `plant` (computed torque on `model`,
/// natural frequency 30 rad/s) from rest at its start.
pub fn run_excitation(
    model: &Model<5>,
    plant: &Model<5>,
    cfg: SimConfig,
    traj: &Fourier,
    periods: usize,
) -> Log {
    anat_ident::log_excitation(model, plant, cfg, traj, periods, 30.0).unwrap()
}
