//! Dynamics benchmarks: RNEA, CRBA, ABA, tip Jacobian, Coriolis matrix and the
//! derivatives of RNEA and ABA (no friction, no armature: Pinocchio's) of
//! anat-core on the Panda (fingers locked, tip `panda_hand_tcp`), the UR5 (tip
//! `tool0`) and the ANAT (joints 6, 7 locked, tip `tool`), cycling through the
//! first 100 states of the Pinocchio fixtures `tests/data/reference/<robot>.json`.
//!
//! Ids: `<algorithm>/<robot>` for anat-core and `dynibo_<algorithm>/<robot>` for
//! the Rust peer `dynibo` on the same URDFs (locked joints turned into fixed
//! joints, which is the same model since every fixture locks them at 0). dynibo
//! has no Coriolis matrix; its `C(q, v) v` is reported as
//! `dynibo_velocity_product/<robot>` (not comparable to `coriolis/<robot>`).
//!
//! `rnea/human`, `crba/human`, `aba/human`: the dynamically sized path
//! (`DynModel`) on the 36-DOF human of example-robot-data
//! (`tests/data/urdf/human.urdf`, a tree loaded without a tip), 100 seeded
//! random states (joint positions within the limits).
//!
//! `taskset -c 1 cargo bench --bench dynamics -- --noplot`; side by side with
//! C++ Pinocchio: `python3 benches/peers/compare.py`.

use anat_core::derivatives::{aba_derivatives, rnea_derivatives, DerivativesData, Friction};
use anat_core::{
    aba, coriolis_matrix, crba, jacobian, rnea, Data, DynData, Model, UrdfModel, UrdfOptions,
};
use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{DVector, SMatrix, SVector};
use serde_json::Value;
use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Fixture states cycled through.
const STATES: usize = 100;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

struct State<const N: usize> {
    q: SVector<f64, N>,
    v: SVector<f64, N>,
    a: SVector<f64, N>,
    tau: SVector<f64, N>,
}

struct Fixture<const N: usize> {
    model: Model<N>,
    states: Vec<State<N>>,
    /// URDF path, locked joints (name, value), tip link.
    urdf: PathBuf,
    locked: Vec<(String, f64)>,
    tip: String,
}

fn vector<const N: usize>(v: &Value) -> SVector<f64, N> {
    let a = v.as_array().expect("fixture vector");
    assert_eq!(a.len(), N, "fixture vector length");
    SVector::from_fn(|i, _| a[i].as_f64().expect("fixture number"))
}

fn load<const N: usize>(robot: &str) -> Fixture<N> {
    let path = root().join(format!("tests/data/reference/{robot}.json"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let json: Value = serde_json::from_str(&text).expect("fixture JSON");
    let tip = json["tip"].as_str().expect("tip").to_string();
    let locked: Vec<(String, f64)> = json["locked"]
        .as_object()
        .expect("locked")
        .iter()
        .map(|(k, v)| (k.clone(), v.as_f64().expect("lock value")))
        .collect();
    let mut opts = UrdfOptions::default().with_tip(&tip);
    for (k, v) in &locked {
        opts = opts.lock(k, *v);
    }
    let g = json["gravity"].as_array().expect("gravity");
    opts.gravity = [0, 1, 2].map(|i| g[i].as_f64().expect("gravity"));
    let urdf = root().join(json["urdf"].as_str().expect("urdf"));
    let model = UrdfModel::from_file(&urdf, &opts)
        .unwrap_or_else(|e| panic!("{robot}: {e}"))
        .build::<N>()
        .unwrap_or_else(|e| panic!("{robot}: {e}"));
    let states = json["samples"].as_array().expect("samples")[..STATES]
        .iter()
        .map(|s| State {
            q: vector(&s["q"]),
            v: vector(&s["v"]),
            a: vector(&s["a"]),
            tau: vector(&s["tau"]),
        })
        .collect();
    Fixture {
        model,
        states,
        urdf,
        locked,
        tip,
    }
}

/// Cycle through the states: `k` is the next index.
#[inline(always)]
fn next<'a, T>(states: &'a [T], k: &mut usize) -> &'a T {
    let s = &states[*k];
    *k += 1;
    if *k == states.len() {
        *k = 0;
    }
    s
}

fn bench_anat<const N: usize>(c: &mut Criterion, robot: &str, fx: &Fixture<N>) {
    let m = &fx.model;
    let st = &fx.states;
    let mut d = Data::new(m);
    let mut k = 0;
    c.benchmark_group("rnea").bench_function(robot, |b| {
        b.iter(|| {
            let s = next(st, &mut k);
            black_box(rnea(m, &mut d, black_box(&s.q), &s.v, &s.a));
        })
    });
    c.benchmark_group("crba").bench_function(robot, |b| {
        b.iter(|| {
            let s = next(st, &mut k);
            black_box(crba(m, &mut d, black_box(&s.q)));
        })
    });
    c.benchmark_group("aba").bench_function(robot, |b| {
        b.iter(|| {
            let s = next(st, &mut k);
            black_box(aba(m, &mut d, black_box(&s.q), &s.v, &s.tau));
        })
    });
    c.benchmark_group("jacobian").bench_function(robot, |b| {
        b.iter(|| {
            let s = next(st, &mut k);
            black_box(jacobian(m, &mut d, black_box(&s.q)).expect("tip"));
        })
    });
    c.benchmark_group("coriolis").bench_function(robot, |b| {
        b.iter(|| {
            let s = next(st, &mut k);
            black_box(coriolis_matrix(m, &mut d, black_box(&s.q), &s.v));
        })
    });
    let mut dd = DerivativesData::new(m);
    c.benchmark_group("rnea_derivatives")
        .bench_function(robot, |b| {
            b.iter(|| {
                let s = next(st, &mut k);
                rnea_derivatives(
                    m,
                    &mut d,
                    &mut dd,
                    black_box(&s.q),
                    &s.v,
                    &s.a,
                    Friction::None,
                );
                black_box(&dd.dtau_dq);
            })
        });
    c.benchmark_group("aba_derivatives")
        .bench_function(robot, |b| {
            b.iter(|| {
                let s = next(st, &mut k);
                let r = aba_derivatives(
                    m,
                    &mut d,
                    &mut dd,
                    black_box(&s.q),
                    &s.v,
                    &s.tau,
                    Friction::None,
                );
                black_box(r).expect("mass matrix positive definite");
                black_box(&dd.ddq_dq);
            })
        });
}

/// The URDF text with the given joints made fixed (their `<mimic>` removed): the
/// same model as locking them at 0, in a form dynibo (which has no locking and
/// refuses mimic joints) loads.
fn fix_joints(text: &str, joints: &[(String, f64)]) -> String {
    let mut out = text.to_string();
    for (name, value) in joints {
        assert!(
            *value == 0.0,
            "joint {name}: only locks at 0 map to a fixed joint"
        );
        let open = format!("<joint name=\"{name}\"");
        let start = out
            .find(&open)
            .unwrap_or_else(|| panic!("joint {name} not found"));
        let len = out[start..].find("</joint>").expect("</joint>") + "</joint>".len();
        let mut el = out[start..start + len].to_string();
        for kind in ["revolute", "continuous", "prismatic"] {
            el = el.replace(&format!("type=\"{kind}\""), "type=\"fixed\"");
        }
        if let Some(m) = el.find("<mimic") {
            let e = el[m..].find("/>").expect("<mimic .../>") + 2;
            el.replace_range(m..m + e, "");
        }
        out.replace_range(start..start + len, &el);
    }
    out
}

struct Peer {
    robot: dynibo::Robot,
    tip: dynibo::LinkId,
    n: usize,
}

fn dynibo_robot<const N: usize>(robot: &str, fx: &Fixture<N>) -> Result<Peer, String> {
    let text = std::fs::read_to_string(&fx.urdf).map_err(|e| e.to_string())?;
    let path = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("dynibo_{robot}.urdf"));
    std::fs::write(&path, fix_joints(&text, &fx.locked)).map_err(|e| e.to_string())?;
    let r = dynibo::Robot::from_urdf(&path).map_err(|e| format!("{e}"))?;
    let tip = r.link_id(&fx.tip).map_err(|e| format!("{e}"))?;
    let n = r.joint_count();
    if n != N {
        return Err(format!("dynibo sees {n} joints, anat-core {N}"));
    }
    Ok(Peer { robot: r, tip, n })
}

/// One-off agreement check of dynibo with anat-core (dynibo's gravity is fixed at
/// 9.80665 m/s², so the RNEA comparison uses that gravity).
fn cross_check<const N: usize>(robot: &str, fx: &Fixture<N>, p: &mut Peer) {
    let names: Vec<String> = (0..p.n)
        .map(|i| p.robot.joint_name(i).unwrap_or("?").to_string())
        .collect();
    let ours: Vec<&str> = fx.model.joint_names().iter().map(|n| n.as_str()).collect();
    if names != ours {
        eprintln!("dynibo/{robot}: joint order differs: {names:?} vs {ours:?}");
        return;
    }
    let model = fx
        .model
        .with_gravity([0.0, 0.0, -9.80665])
        .expect("gravity");
    let mut d = Data::new(&model);
    let (mut e_m, mut e_tau, mut e_ddq) = (0.0f64, 0.0f64, 0.0f64);
    let mut out = vec![0.0; N * N];
    let mut tau = vec![0.0; N];
    for s in &fx.states {
        p.robot
            .mass_matrix(s.q.as_slice(), &mut out)
            .expect("dynibo mass_matrix");
        let mm = SMatrix::<f64, N, N>::from_column_slice(&out);
        e_m = e_m.max((mm - crba(&model, &mut d, &s.q)).amax());
        p.robot
            .inverse_dynamics(
                s.q.as_slice(),
                s.v.as_slice(),
                s.a.as_slice(),
                &[],
                &mut tau,
            )
            .expect("dynibo inverse_dynamics");
        e_tau = e_tau.max(
            (SVector::<f64, N>::from_column_slice(&tau) - rnea(&model, &mut d, &s.q, &s.v, &s.a))
                .amax(),
        );
        p.robot
            .forward_dynamics(
                s.q.as_slice(),
                s.v.as_slice(),
                s.tau.as_slice(),
                &[],
                &mut tau,
            )
            .expect("dynibo forward_dynamics");
        e_ddq = e_ddq.max(
            (SVector::<f64, N>::from_column_slice(&tau) - aba(&model, &mut d, &s.q, &s.v, &s.tau))
                .amax(),
        );
    }
    eprintln!(
        "dynibo/{robot}: max |Δ| vs anat-core over {} states: M {e_m:.1e}, rnea {e_tau:.1e}, aba {e_ddq:.1e}",
        fx.states.len()
    );
}

fn bench_dynibo<const N: usize>(c: &mut Criterion, robot: &str, fx: &Fixture<N>) {
    let mut p = match dynibo_robot(robot, fx) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("dynibo cannot load {robot}: {e}; skipping its benchmarks");
            return;
        }
    };
    cross_check(robot, fx, &mut p);
    let st = &fx.states;
    let tip = p.tip;
    let r = &mut p.robot;
    let mut out = vec![0.0; 6 * N.max(N * N)];
    let mut k = 0;
    c.benchmark_group("dynibo_rnea").bench_function(robot, |b| {
        b.iter(|| {
            let s = next(st, &mut k);
            r.inverse_dynamics(
                black_box(s.q.as_slice()),
                s.v.as_slice(),
                s.a.as_slice(),
                &[],
                &mut out[..N],
            )
            .expect("dynibo");
            black_box(&out);
        })
    });
    c.benchmark_group("dynibo_crba").bench_function(robot, |b| {
        b.iter(|| {
            let s = next(st, &mut k);
            r.mass_matrix(black_box(s.q.as_slice()), &mut out[..N * N])
                .expect("dynibo");
            black_box(&out);
        })
    });
    c.benchmark_group("dynibo_aba").bench_function(robot, |b| {
        b.iter(|| {
            let s = next(st, &mut k);
            r.forward_dynamics(
                black_box(s.q.as_slice()),
                s.v.as_slice(),
                s.tau.as_slice(),
                &[],
                &mut out[..N],
            )
            .expect("dynibo");
            black_box(&out);
        })
    });
    c.benchmark_group("dynibo_jacobian")
        .bench_function(robot, |b| {
            b.iter(|| {
                let s = next(st, &mut k);
                r.jacobian(black_box(s.q.as_slice()), tip, &mut out[..6 * N])
                    .expect("dynibo");
                black_box(&out);
            })
        });
    c.benchmark_group("dynibo_velocity_product")
        .bench_function(robot, |b| {
            b.iter(|| {
                let s = next(st, &mut k);
                r.velocity_product_forces(black_box(s.q.as_slice()), s.v.as_slice(), &mut out[..N])
                    .expect("dynibo");
                black_box(&out);
            })
        });
}

fn robot<const N: usize>(c: &mut Criterion, name: &str) {
    let fx = load::<N>(name);
    bench_anat(c, name, &fx);
    bench_dynibo(c, name, &fx);
}

/// The dynamically sized path on a robot past `MAX_DOF`.
fn dyn_robot(c: &mut Criterion, name: &str) {
    let path = root().join(format!("tests/data/urdf/{name}.urdf"));
    let model = UrdfModel::from_file(&path, &UrdfOptions::default())
        .unwrap_or_else(|e| panic!("{name}: {e}"))
        .build_dyn()
        .unwrap_or_else(|e| panic!("{name}: {e}"));
    let n = model.dof();
    // xorshift64*: a fixed, dependency-free stream in [0, 1).
    let mut x = 0x9E37_79B9_7F4A_7C15u64;
    let mut unit = move || {
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        (x.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    };
    let states: Vec<[DVector<f64>; 3]> = (0..STATES)
        .map(|_| {
            let q = DVector::from_fn(n, |i, _| {
                let l = &model.limits()[i];
                let (lo, hi) = if l.lower.is_finite() && l.upper.is_finite() {
                    (l.lower, l.upper)
                } else {
                    (-std::f64::consts::PI, std::f64::consts::PI)
                };
                lo + (hi - lo) * unit()
            });
            let v = DVector::from_fn(n, |_, _| 2.0 * unit() - 1.0);
            let a = DVector::from_fn(n, |_, _| 2.0 * unit() - 1.0);
            [q, v, a]
        })
        .collect();
    let mut d = DynData::new(&model);
    let mut k = 0;
    c.benchmark_group("rnea").bench_function(name, |b| {
        b.iter(|| {
            let [q, v, a] = next(&states, &mut k);
            black_box(rnea(&model, &mut d, black_box(q), v, a));
        })
    });
    c.benchmark_group("crba").bench_function(name, |b| {
        b.iter(|| {
            let [q, _, _] = next(&states, &mut k);
            black_box(crba(&model, &mut d, black_box(q)));
        })
    });
    c.benchmark_group("aba").bench_function(name, |b| {
        b.iter(|| {
            let [q, v, a] = next(&states, &mut k);
            black_box(aba(&model, &mut d, black_box(q), v, a));
        })
    });
}

fn dynamics(c: &mut Criterion) {
    robot::<7>(c, "panda");
    robot::<6>(c, "ur5");
    robot::<5>(c, "anat");
    dyn_robot(c, "human");
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_millis(1500));
    targets = dynamics
}
criterion_main!(benches);
