//! Calls one dynamics kernel a fixed number of times on the fixture states, for
//! instruction counts under valgrind (this VM has no hardware counters):
//!
//! ```text
//! cargo build --release -p anat-core --example count_calls
//! valgrind --tool=callgrind --callgrind-out-file=/dev/null \
//!     target/release/examples/count_calls crba panda 1000
//! ```
//!
//! Instructions per call = (Ir at `rounds` − Ir at 0 rounds) / (100 · rounds):
//! the difference removes loading. Kernels: `crba`, `coriolis`, `rnea`, `aba`,
//! and `hierarchical` (one step of the law with the paper's gains, on the states
//! of the `control/hierarchical/anat` bench: 100 of them, near the rest posture).

use anat_core::control::{Controller, Gains, Hierarchical};
use anat_core::experiment::anat_rest;
use anat_core::{aba, coriolis_matrix, crba, rnea, Data, Model, UrdfModel, UrdfOptions};
use nalgebra::SVector;
use serde_json::Value;
use std::hint::black_box;
use std::path::PathBuf;

struct State<const N: usize> {
    q: SVector<f64, N>,
    v: SVector<f64, N>,
    a: SVector<f64, N>,
    tau: SVector<f64, N>,
}

fn load<const N: usize>(robot: &str) -> (Model<N>, Vec<State<N>>) {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let path = root.join(format!("tests/data/reference/{robot}.json"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let json: Value = serde_json::from_str(&text).expect("fixture JSON");
    let mut opts = UrdfOptions::default().with_tip(json["tip"].as_str().expect("tip"));
    for (k, v) in json["locked"].as_object().expect("locked") {
        opts = opts.lock(k, v.as_f64().expect("lock value"));
    }
    let g = json["gravity"].as_array().expect("gravity");
    opts.gravity = [0, 1, 2].map(|i| g[i].as_f64().expect("gravity"));
    let urdf = root.join(json["urdf"].as_str().expect("urdf"));
    let model = UrdfModel::from_file(&urdf, &opts)
        .unwrap_or_else(|e| panic!("{robot}: {e}"))
        .build::<N>()
        .unwrap_or_else(|e| panic!("{robot}: {e}"));
    let vec = |v: &Value| {
        let a = v.as_array().expect("fixture vector");
        SVector::<f64, N>::from_fn(|i, _| a[i].as_f64().expect("fixture number"))
    };
    let states = json["samples"].as_array().expect("samples")[..100]
        .iter()
        .map(|s| State {
            q: vec(&s["q"]),
            v: vec(&s["v"]),
            a: vec(&s["a"]),
            tau: vec(&s["tau"]),
        })
        .collect();
    (model, states)
}

/// 100 states (q, v, q_d, v_d, a_d) near `rest` from the benches' stream
/// (benches/common: positions within ±0.1 of it, rates within ±0.5).
fn law_states<const N: usize>(rest: SVector<f64, N>) -> Vec<[SVector<f64, N>; 5]> {
    let mut s = 0x2545_F491_4F6C_DD1Du64;
    let mut u = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    (0..100)
        .map(|_| {
            let mut v = [SVector::zeros(); 5];
            for (k, x) in v.iter_mut().enumerate() {
                *x = SVector::from_fn(|_, _| u() * if k == 0 { 0.2 } else { 1.0 });
                if k == 0 || k == 2 {
                    *x += rest;
                }
            }
            v
        })
        .collect()
}

fn run_law(rounds: usize) {
    let m = Model::<5>::anat();
    let st = law_states(anat_rest());
    let mut h = Hierarchical::new(&m, Gains::paper());
    for _ in 0..rounds {
        for s in &st {
            // As the bench calls it: by value, through `Controller::update`.
            black_box(h.update(black_box(&s[0]), &s[1], &s[2], &s[3], &s[4]).ok());
        }
    }
}

fn run<const N: usize>(kernel: &str, robot: &str, rounds: usize) {
    if kernel == "hierarchical" {
        assert_eq!(robot, "anat", "the law runs on the ANAT only");
        return run_law(rounds);
    }
    let (m, st) = load::<N>(robot);
    let mut d = Data::new(&m);
    for _ in 0..rounds {
        for s in &st {
            match kernel {
                "crba" => {
                    black_box(crba(&m, &mut d, black_box(&s.q)));
                }
                "coriolis" => {
                    black_box(coriolis_matrix(&m, &mut d, black_box(&s.q), &s.v));
                }
                "rnea" => {
                    black_box(rnea(&m, &mut d, black_box(&s.q), &s.v, &s.a));
                }
                "aba" => {
                    black_box(aba(&m, &mut d, black_box(&s.q), &s.v, &s.tau));
                }
                _ => panic!("unknown kernel {kernel}"),
            }
        }
    }
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let usage = "usage: count_calls crba|coriolis|rnea|aba|hierarchical panda|ur5|anat ROUNDS";
    let (kernel, robot) = (a.get(1).expect(usage), a.get(2).expect(usage));
    let rounds: usize = a.get(3).expect(usage).parse().expect(usage);
    match robot.as_str() {
        "panda" => run::<7>(kernel, robot, rounds),
        "ur5" => run::<6>(kernel, robot, rounds),
        "anat" => run::<5>(kernel, robot, rounds),
        _ => panic!("{usage}"),
    }
}
