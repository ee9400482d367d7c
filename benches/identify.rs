//! Identification benchmarks: the regressor `Y(q, q̇, q̈)` of anat-core against
//! its RNEA on the same robot and states (ids `regressor/<robot>` and
//! `rnea/<robot>`), on the ANAT (joints 6, 7 locked) and the Panda (fingers
//! locked), cycling through the states of the Pinocchio fixtures
//! `tests/data/reference/regressor_<robot>.json`.
//!
//! `identify/anat_60s`: the whole identification (base parameters, processing,
//! WLS, physically consistent fit, fit report) of a 60 s log at 1 kHz: six
//! 10 s periods of an optimised excitation on a simulated ANAT whose bodies
//! are 20 % heavier than the model, realistic sensing.
//!
//! `taskset -c 1 cargo bench --bench identify -- --noplot`

use anat_core::{regressor, rnea, Data, Model, Regressor, UrdfModel, UrdfOptions};
use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::SVector;
use serde_json::Value;
use std::hint::black_box;
use std::path::PathBuf;
use std::time::Duration;

type State<const N: usize> = [SVector<f64, N>; 3];

fn load<const N: usize>(robot: &str) -> (Model<N>, Vec<State<N>>) {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let path = root.join(format!("tests/data/reference/regressor_{robot}.json"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let json: Value = serde_json::from_str(&text).expect("fixture JSON");
    let mut opts = UrdfOptions::default().with_tip(json["tip"].as_str().expect("tip"));
    for (k, v) in json["locked"].as_object().expect("locked") {
        opts = opts.lock(k, v.as_f64().expect("lock value"));
    }
    let g = json["gravity"].as_array().expect("gravity");
    opts.gravity = [0, 1, 2].map(|i| g[i].as_f64().expect("gravity"));
    let model = UrdfModel::from_file(root.join(json["urdf"].as_str().expect("urdf")), &opts)
        .map_err(anat_core::Error::from)
        .and_then(|u| u.build::<N>())
        .unwrap_or_else(|e| panic!("{robot}: {e}"));
    let vector = |v: &Value| -> SVector<f64, N> {
        let a = v.as_array().expect("vector");
        SVector::from_fn(|i, _| a[i].as_f64().expect("number"))
    };
    let states = json["samples"]
        .as_array()
        .expect("samples")
        .iter()
        .map(|s| [vector(&s["q"]), vector(&s["v"]), vector(&s["a"])])
        .collect();
    (model, states)
}

fn bench_robot<const N: usize>(c: &mut Criterion, robot: &str) {
    let (m, st) = load::<N>(robot);
    let mut d = Data::new(&m);
    let mut reg = Regressor::<N>::new();
    let mut k = 0;
    let mut next = || {
        let s = &st[k];
        k = (k + 1) % st.len();
        s
    };
    c.benchmark_group("regressor").bench_function(robot, |b| {
        b.iter(|| {
            let [q, v, a] = next();
            black_box(regressor(&m, &mut d, &mut reg, black_box(q), v, a, 1e-3));
        })
    });
    c.benchmark_group("rnea").bench_function(robot, |b| {
        b.iter(|| {
            let [q, v, a] = next();
            black_box(rnea(&m, &mut d, black_box(q), v, a));
        })
    });
}

fn bench_identify(c: &mut Criterion) {
    use anat_ident::*;
    let nominal = Model::<5>::anat();
    let plant = nominal
        .with_scaled_inertia(&SVector::repeat(0.2))
        .expect("plant");
    let base = BaseParams::find(&nominal, &BaseConfig::default()).expect("base");
    let xcfg = ExcitationConfig::new(5);
    let exc = optimise_excitation(&nominal, &base, &xcfg).expect("excitation");
    let log = log_excitation(
        &nominal,
        &plant,
        anat_core::SimConfig::realistic(),
        &exc.trajectory,
        6,
        30.0,
    )
    .expect("simulated log");
    assert_eq!(log.q.nrows(), 60_000);
    let mut cfg = IdentConfig::default();
    cfg.process.period = Some(xcfg.period);
    cfg.process.skip_periods = 1;
    cfg.process.cutoff_hz = 4.0;
    let mut g = c.benchmark_group("identify");
    g.sample_size(10);
    g.bench_function("anat_60s", |b| {
        b.iter(|| black_box(identify(&nominal, black_box(&log), &cfg).expect("identify")))
    });
    g.finish();
}

fn benches(c: &mut Criterion) {
    bench_robot::<5>(c, "anat");
    bench_robot::<7>(c, "panda");
    bench_identify(c);
}

criterion_group! {
    name = identify;
    config = Criterion::default()
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    targets = benches
}
criterion_main!(identify);
