//! Cost against trunk length: one RNEA and one step of the hierarchical law
//! (O(N) evaluation, and the shared-prefix one for comparison) on ANAT trunks
//! of k = 3, 5, 10, 20, 30 modules (`Model::anat_trunk`, k DOF).
use anat_core::control::{Controller, Evaluation, Hierarchical};
use anat_core::robots::{anat_trunk_gains, anat_trunk_rest};
use anat_core::{rnea, Data, Model};
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use std::time::Duration;

mod common;
use common::states;

fn trunk<const K: usize>(c: &mut Criterion) {
    let m = Model::<K>::anat_trunk().expect("k in range");
    let gains = anat_trunk_gains::<K>().expect("k in range");
    let rest = anat_trunk_rest::<K>().expect("k in range");
    let st = states::<K>(rest);
    let name = format!("trunk{K}");
    let mut i = 0;
    let mut g = c.benchmark_group("control");
    let mut h = Hierarchical::new(&m, gains);
    g.bench_function(format!("hierarchical/{name}"), |b| {
        b.iter(|| {
            let s = &st[i % st.len()];
            i += 1;
            black_box(h.update(&s[0], &s[1], &s[2], &s[3], &s[4]).ok())
        })
    });
    let mut h = Hierarchical::new(&m, gains).with_evaluation(Evaluation::SharedPrefix);
    g.bench_function(format!("hierarchical_shared_prefix/{name}"), |b| {
        b.iter(|| {
            let s = &st[i % st.len()];
            i += 1;
            black_box(h.update(&s[0], &s[1], &s[2], &s[3], &s[4]).ok())
        })
    });
    g.finish();
    let mut d = Data::new(&m);
    c.benchmark_group("rnea").bench_function(&name, |b| {
        b.iter(|| {
            let s = &st[i % st.len()];
            i += 1;
            black_box(rnea(&m, &mut d, &s[0], &s[1], &s[4])[0])
        })
    });
}

fn bench(c: &mut Criterion) {
    trunk::<3>(c);
    trunk::<5>(c);
    trunk::<10>(c);
    trunk::<20>(c);
    trunk::<30>(c);
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_millis(1500));
    targets = bench
}
criterion_main!(benches);
