//! Control-loop timing: one control step of the hierarchical law and of computed
//! torque, one IK step, one simulation period (10 RK4 substeps), for the ANAT.
use anat_core::control::{ComputedTorque, Controller, Gains, Hierarchical, SlotineLi};
use anat_core::experiment::{anat_rectangle, anat_rest};
use anat_core::{Ik, IkConfig, Model, SimConfig, Simulator, Trajectory};
use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::SVector;
use std::hint::black_box;
use std::time::Duration;

mod common;
use common::states;

fn bench(c: &mut Criterion) {
    let m = Model::<5>::anat();
    let st = states(anat_rest());
    let mut g = c.benchmark_group("control");
    g.warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_millis(1500));
    let mut h = Hierarchical::new(&m, Gains::paper());
    let mut i = 0;
    g.bench_function("hierarchical/anat", |b| {
        b.iter(|| {
            let s = &st[i % st.len()];
            i += 1;
            black_box(h.update(&s[0], &s[1], &s[2], &s[3], &s[4]).ok())
        })
    });
    let mut ct = ComputedTorque::critically_damped(&m, 20.0).unwrap();
    g.bench_function("computed_torque/anat", |b| {
        b.iter(|| {
            let s = &st[i % st.len()];
            i += 1;
            black_box(ct.update(&s[0], &s[1], &s[2], &s[3], &s[4]).ok())
        })
    });
    let mut sl = SlotineLi::new(&m, Gains::paper());
    g.bench_function("slotine_li/anat", |b| {
        b.iter(|| {
            let s = &st[i % st.len()];
            i += 1;
            black_box(sl.update(&s[0], &s[1], &s[2], &s[3], &s[4]).ok())
        })
    });
    g.finish();

    let traj = anat_rectangle(&m, 1000).unwrap();
    let mut ik = Ik::new(&m, anat_rest(), IkConfig::new(anat_rest())).unwrap();
    let mut k = 0usize;
    let mut g = c.benchmark_group("ik");
    g.warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_millis(1500));
    g.bench_function("step/anat", |b| {
        b.iter(|| {
            k += 1;
            black_box(ik.step(&m, &traj.sample(k as f64 * 1e-3), 1e-3).ok())
        })
    });
    g.finish();

    let mut sim = Simulator::new(&m, SimConfig::realistic(), anat_rest()).unwrap();
    let tau = black_box(SVector::<f64, 5>::from([50.3, 0.01, 0.0, -0.01, 0.005]));
    let mut g = c.benchmark_group("sim");
    g.warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_millis(1500));
    g.bench_function("step/anat", |b| {
        b.iter(|| {
            let meas = sim.measure();
            if sim.step(&tau).is_err() || meas.q[0].abs() > 0.1 {
                sim.set_state(anat_rest(), SVector::zeros());
            }
            black_box(meas)
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
