//! The real-time algorithms allocate nothing once their `Data` exists.
//!
//! A counting global allocator wraps `System`; it counts only on the thread that
//! enabled it (thread-local flag), so tests running in parallel on other threads
//! do not disturb the count. Every case is called once to warm up, then measured
//! over several states.
//!
//! Adding a case is one line in [`cases`]:
//! `("name", |c| { black_box(f(&c.m, &mut c.d, &c.q, &c.v)); }),` where `c` is a
//! [`Ctx`]: model `m`, warm data `d`, the current state `q, v, a, w, tau`, a mass
//! factor. A case that needs more state (a controller, an IK solver, a simulator)
//! adds a field to `Ctx`, built in [`Ctx::new`], outside the measured region.
mod common;
use anat_core::kinematics::jacobian_from_poses;
use anat_core::solve::MassFactor;
use anat_core::{
    aba, coriolis_matrix, crba, forward_kinematics, gravity_torque, jacobian, jdot_qdot,
    modified_rnea, position_jacobian, rnea, tip_pose, tip_position, Data, Model,
};
use common::*;
use nalgebra::SVector;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::hint::black_box;

struct Counting;

thread_local! {
    static ENABLED: Cell<bool> = const { Cell::new(false) };
    static COUNT: Cell<usize> = const { Cell::new(0) };
}

fn note() {
    // `try_with`: the allocator may run while thread-locals are torn down.
    let _ = ENABLED.try_with(|e| {
        if e.get() {
            let _ = COUNT.try_with(|c| c.set(c.get() + 1));
        }
    });
}

// SAFETY: every call is forwarded unchanged to `System`.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        note();
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// Number of allocator calls (alloc, realloc, dealloc) made by `f` on this thread.
fn allocations(f: impl FnOnce()) -> usize {
    COUNT.with(|c| c.set(0));
    ENABLED.with(|e| e.set(true));
    f();
    ENABLED.with(|e| e.set(false));
    COUNT.with(|c| c.get())
}

/// States a case is measured on.
const STATES: usize = 4;

/// Everything a case may use; built (and allocated) before measuring.
struct Ctx<const N: usize> {
    m: Model<N>,
    /// Warm scratch data.
    d: Data<N>,
    /// The current state (set from `states` before each call).
    q: SVector<f64, N>,
    v: SVector<f64, N>,
    a: SVector<f64, N>,
    w: SVector<f64, N>,
    tau: SVector<f64, N>,
    /// `[q, v, a, w, tau]` of each state.
    states: [[SVector<f64, N>; 5]; STATES],
    /// Factor of the mass matrix.
    factor: MassFactor<N>,
}

impl<const N: usize> Ctx<N> {
    fn new(m: Model<N>, seed: u64) -> Self {
        let mut r = rng(seed);
        let states = std::array::from_fn(|_| std::array::from_fn(|_| randn(&mut r)));
        let mut d = Data::new(&m);
        let factor = MassFactor::new(crba(&m, &mut d, &SVector::zeros())).unwrap();
        let mut c = Self {
            m,
            d,
            q: SVector::zeros(),
            v: SVector::zeros(),
            a: SVector::zeros(),
            w: SVector::zeros(),
            tau: SVector::zeros(),
            states,
            factor,
        };
        c.set_state(0);
        c
    }
    fn set_state(&mut self, k: usize) {
        [self.q, self.v, self.a, self.w, self.tau] = self.states[k];
    }
}

type Case<const N: usize> = (&'static str, fn(&mut Ctx<N>));

/// The measured calls, one line each.
#[rustfmt::skip]
fn cases<const N: usize>() -> Vec<Case<N>> {
    vec![
        ("forward_kinematics", |c| forward_kinematics(&c.m, &mut c.d, &c.q)),
        ("tip_pose", |c| { black_box(tip_pose(&c.m, &mut c.d, &c.q)); }),
        ("tip_position", |c| { black_box(tip_position(&c.m, &mut c.d, &c.q)); }),
        ("jacobian", |c| { black_box(jacobian(&c.m, &mut c.d, &c.q)); }),
        ("jacobian_from_poses", |c| jacobian_from_poses(&c.m, &mut c.d)),
        ("position_jacobian", |c| { black_box(position_jacobian(&c.m, &mut c.d, &c.q)); }),
        ("jdot_qdot", |c| { black_box(jdot_qdot(&c.m, &mut c.d, &c.q, &c.v)); }),
        ("rnea", |c| { black_box(rnea(&c.m, &mut c.d, &c.q, &c.v, &c.a)); }),
        ("modified_rnea", |c| { black_box(modified_rnea(&c.m, &mut c.d, &c.q, &c.v, &c.w, &c.a)); }),
        ("gravity_torque", |c| { black_box(gravity_torque(&c.m, &mut c.d, &c.q)); }),
        ("coriolis_matrix", |c| { black_box(coriolis_matrix(&c.m, &mut c.d, &c.q, &c.v)); }),
        ("crba", |c| { black_box(crba(&c.m, &mut c.d, &c.q)); }),
        ("aba", |c| { black_box(aba(&c.m, &mut c.d, &c.q, &c.v, &c.tau)); }),
        ("MassFactor::new", |c| c.factor = MassFactor::new(crba(&c.m, &mut c.d, &c.q)).unwrap()),
        ("MassFactor::solve", |c| { black_box(c.factor.solve(&c.tau)); }),
    ]
}

/// Run every case on `ctx`; returns "name: count" for each case that allocated.
fn allocating_cases<const N: usize>(ctx: &mut Ctx<N>, cases: &[Case<N>]) -> Vec<String> {
    let mut bad = Vec::new();
    for (name, f) in cases {
        ctx.set_state(0);
        f(ctx); // warm-up
        let n = allocations(|| {
            for k in 0..STATES {
                ctx.set_state(k);
                f(black_box(&mut *ctx));
            }
        });
        if n != 0 {
            bad.push(format!("{name}: {n} allocator calls"));
        }
    }
    bad
}

fn check<const N: usize>(robot: &str, model: Model<N>) {
    let mut ctx = Ctx::new(model, 42);
    let cases = cases::<N>();
    let bad = allocating_cases(&mut ctx, &cases);
    assert!(
        bad.is_empty(),
        "{robot} (N = {N}) allocates:\n  {}",
        bad.join("\n  ")
    );
}

#[test]
fn anat_allocates_nothing() {
    check("anat", Model::<5>::anat());
}

#[test]
fn panda_allocates_nothing() {
    check::<7>("panda", fixture("panda").urdf.build().unwrap());
}

#[test]
fn ur5_allocates_nothing() {
    check::<6>("ur5", fixture("ur5").urdf.build().unwrap());
}

#[test]
fn random_12_dof_tree_allocates_nothing() {
    let model = random_model::<12>(2024, false);
    assert!(
        model
            .parents()
            .iter()
            .filter(|&&p| p == anat_core::BASE)
            .count()
            > 1
            || (1..12).any(|i| model.parents()[i] != i - 1),
        "the random model should be a tree, not a chain"
    );
    check("random tree", model);
}

/// The counter really sees allocations in the measured region, through the same
/// path the cases take.
#[test]
fn the_counter_sees_an_allocation() {
    assert_eq!(allocations(|| {}), 0);
    assert!(allocations(|| drop(black_box(Vec::<u8>::with_capacity(1)))) >= 1);
    let mut ctx = Ctx::new(Model::<5>::anat(), 1);
    let alloc: Vec<Case<5>> = vec![("vec", |c| {
        black_box(Vec::<f64>::with_capacity(1));
        black_box(&c.q);
    })];
    let bad = allocating_cases(&mut ctx, &alloc);
    assert_eq!(bad.len(), 1, "{bad:?}");
    assert!(bad[0].starts_with("vec: "), "{bad:?}");
    // A clean case is not flagged.
    let clean: Vec<Case<5>> = vec![("rnea", |c| {
        black_box(rnea(&c.m, &mut c.d, &c.q, &c.v, &c.a));
    })];
    assert!(allocating_cases(&mut ctx, &clean).is_empty());
}

/// Allocations on other threads are not counted (the tests run in parallel,
/// each measuring its own thread).
#[test]
fn other_threads_do_not_count() {
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    let busy = std::thread::spawn(move || {
        let mut n = 0u64;
        while !s.load(Ordering::Relaxed) {
            drop(black_box(vec![1u8; 64]));
            n += 1;
        }
        n
    });
    let here = allocations(|| {
        let t = std::time::Instant::now();
        while t.elapsed() < std::time::Duration::from_millis(20) {
            std::hint::spin_loop();
        }
    });
    stop.store(true, Ordering::Relaxed);
    let there = busy.join().unwrap();
    assert_eq!(here, 0);
    assert!(there > 0);
}
