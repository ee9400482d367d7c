//! Shared test helpers: fixture loading, seeded random models and states.
#![allow(dead_code)]

use anat_core::model::{name, BodySpec, JointLimits, TipSpec, BASE};
use anat_core::{Inertia, JointKind, Model, Se3, UrdfModel, UrdfOptions};
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use serde_json::Value;
use std::path::PathBuf;

/// Repository root.
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A Pinocchio reference fixture.
pub struct Fixture {
    pub json: Value,
    pub urdf: UrdfModel,
}

pub fn fixture(robot: &str) -> Fixture {
    let path = repo().join(format!("tests/data/reference/{robot}.json"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let json: Value = serde_json::from_str(&text).unwrap();
    let mut opts = UrdfOptions::default().with_tip(json["tip"].as_str().unwrap());
    for (k, v) in json["locked"].as_object().unwrap() {
        opts = opts.lock(k, v.as_f64().unwrap());
    }
    let g = vecf(&json["gravity"]);
    opts.gravity = [g[0], g[1], g[2]];
    let urdf = UrdfModel::from_file(repo().join(json["urdf"].as_str().unwrap()), &opts).unwrap();
    Fixture { json, urdf }
}

pub fn vecf(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

pub fn sv<const N: usize>(v: &Value) -> SVector<f64, N> {
    SVector::from_column_slice(&vecf(v))
}

pub fn mat<const R: usize, const C: usize>(v: &Value) -> SMatrix<f64, R, C> {
    let rows = v.as_array().unwrap();
    assert_eq!(rows.len(), R);
    SMatrix::from_fn(|r, c| rows[r][c].as_f64().unwrap())
}

/// Relative error `|a − b| / max(1, |b|)` (Frobenius).
pub fn rel_err<const R: usize, const C: usize>(
    a: &SMatrix<f64, R, C>,
    b: &SMatrix<f64, R, C>,
) -> f64 {
    (a - b).norm() / b.norm().max(1.0)
}

pub fn rng(seed: u64) -> SmallRng {
    SmallRng::seed_from_u64(seed)
}

pub fn randn<const N: usize>(r: &mut SmallRng) -> SVector<f64, N> {
    SVector::from_fn(|_, _| r.random_range(-1.0..1.0) + r.random_range(-1.0..1.0))
}

fn random_rotation(r: &mut SmallRng) -> Matrix3<f64> {
    Se3::from_xyz_rpy(
        [0.0; 3],
        [
            r.random_range(-3.0..3.0),
            r.random_range(-1.5..1.5),
            r.random_range(-3.0..3.0),
        ],
    )
    .rot
}

/// A random kinematic tree (or chain when `chain`) with mixed joint kinds,
/// including general axes, parents-first and depth-first.
pub fn random_model<const N: usize>(seed: u64, chain: bool) -> Model<N> {
    random_model_with(seed, chain, false)
}

/// [`random_model`], optionally with every inertia in principal axes (diagonal
/// in the body frame), which CRBA handles on its own path.
pub fn random_model_with<const N: usize>(seed: u64, chain: bool, principal: bool) -> Model<N> {
    let (bodies, tip) = random_bodies(N, seed, chain, principal);
    Model::from_bodies("random", &bodies, tip, [0.0, 0.0, -9.81]).unwrap()
}

/// The dynamically sized twin of [`random_model`]: the same bodies for the
/// same `(n, seed, chain)`.
#[allow(dead_code)]
pub fn random_dyn_model(n: usize, seed: u64, chain: bool) -> anat_core::DynModel {
    let (bodies, tip) = random_bodies(n, seed, chain, false);
    anat_core::DynModel::from_bodies("random", &bodies, tip, [0.0, 0.0, -9.81]).unwrap()
}

/// A vector of `n` random entries in (−2, 2), as [`randn`].
#[allow(dead_code)]
pub fn randn_dyn(r: &mut SmallRng, n: usize) -> nalgebra::DVector<f64> {
    nalgebra::DVector::from_fn(n, |_, _| {
        r.random_range(-1.0..1.0) + r.random_range(-1.0..1.0)
    })
}

/// Bodies and tip of [`random_model_with`] for `N` = `n`.
pub fn random_bodies(
    n: usize,
    seed: u64,
    chain: bool,
    principal: bool,
) -> (Vec<BodySpec>, TipSpec) {
    let mut r = rng(seed);
    // Random parent array, then relabel depth-first.
    let parents_raw: Vec<usize> = (0..n)
        .map(|i| {
            if i == 0 {
                BASE
            } else if chain {
                i - 1
            } else if r.random_bool(0.2) {
                BASE
            } else {
                r.random_range(0..i)
            }
        })
        .collect();
    let mut order = Vec::new();
    fn dfs(i: usize, p: &[usize], out: &mut Vec<usize>) {
        out.push(i);
        for j in 0..p.len() {
            if p[j] == i {
                dfs(j, p, out);
            }
        }
    }
    for i in 0..n {
        if parents_raw[i] == BASE {
            dfs(i, &parents_raw, &mut order);
        }
    }
    let mut new_index = vec![0; n];
    for (k, &i) in order.iter().enumerate() {
        new_index[i] = k;
    }
    let bodies: Vec<BodySpec> = order
        .iter()
        .map(|&i| {
            let kind = match r.random_range(0..6) {
                0 => JointKind::RevoluteX,
                1 => JointKind::RevoluteY,
                2 => JointKind::RevoluteZ,
                3 => JointKind::PrismaticZ,
                4 => JointKind::revolute(
                    Vector3::new(r.random_range(-1.0..1.0), r.random_range(-1.0..1.0), 0.5)
                        .normalize(),
                ),
                _ => JointKind::prismatic(
                    Vector3::new(0.3, r.random_range(-1.0..1.0), r.random_range(-1.0..1.0))
                        .normalize(),
                ),
            };
            let rot = random_rotation(&mut r);
            let d = Vector3::new(
                r.random_range(0.05..0.3),
                r.random_range(0.05..0.3),
                r.random_range(0.05..0.3),
            );
            let principal_moments = Vector3::new(d.y + d.z, d.x + d.z, d.x + d.y) * 0.1;
            let ic = if principal {
                Matrix3::from_diagonal(&principal_moments)
            } else {
                rot * Matrix3::from_diagonal(&principal_moments) * rot.transpose()
            };
            BodySpec {
                name: name(&format!("j{i}")),
                parent: if parents_raw[i] == BASE {
                    BASE
                } else {
                    new_index[parents_raw[i]]
                },
                joint: kind,
                placement: Se3::new(
                    random_rotation(&mut r),
                    Vector3::new(
                        r.random_range(-0.3..0.3),
                        r.random_range(-0.3..0.3),
                        r.random_range(-0.3..0.3),
                    ),
                ),
                inertia: Inertia::new(
                    r.random_range(0.5..3.0),
                    Vector3::new(
                        r.random_range(-0.2..0.2),
                        r.random_range(-0.2..0.2),
                        r.random_range(-0.2..0.2),
                    ),
                    ic,
                ),
                limits: JointLimits::default(),
                damping: 0.1,
                coulomb: 0.05,
            }
        })
        .collect();
    let tip = TipSpec {
        name: name("tip"),
        body: n - 1,
        placement: Se3::new(Matrix3::identity(), Vector3::new(0.1, 0.0, 0.05)),
    };
    (bodies, tip)
}
