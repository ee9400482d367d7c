//! Batched evaluation, shared by every `Model` method and the controllers:
//! an argument is one state (1-D, `n` values) or a stack of states (2-D,
//! `K × n`, one per row). A 1-D argument is a batch of one (the result is
//! squeezed) or, beside stacked ones, the same vector for every row. The rows
//! are computed with the GIL released and, for large batches, split over
//! threads; each row is computed exactly as a single call would (same kernel,
//! same inputs), so the batch equals the loop of single calls bit for bit.
//!
//! Rows are counted from 0, as numpy indexes them (`` `q`[3, 1] `` is row 3,
//! joint 2); joints from 1, as everywhere in the project.

use numpy::ndarray::IxDyn;
use numpy::{
    PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArray, PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use std::ops::{Deref, DerefMut};
use std::sync::{Mutex, MutexGuard, OnceLock};

/// Fewest rows one thread is given: below about this many states the start-up
/// of a thread (tens of µs) costs more than the rows it would take over.
pub const MIN_ROWS_PER_THREAD: usize = 1024;

enum Store<'py> {
    /// A C-contiguous float64 array, read in place (held borrowed).
    View(PyReadonlyArrayDyn<'py, f64>),
    /// A copy (other dtype, strides, or a Python sequence).
    Owned(Vec<f64>),
}

/// One converted argument: `rows` states of `width` values, row-major.
pub struct Arg<'py> {
    name: &'static str,
    width: usize,
    /// `None`: a 1-D vector.
    rows: Option<usize>,
    store: Store<'py>,
}

impl Arg<'_> {
    fn slice(&self) -> &[f64] {
        match &self.store {
            // A C-contiguous array always has a slice; the copy is a fallback.
            Store::View(r) => r.as_slice().unwrap_or(&[]),
            Store::Owned(v) => v,
        }
    }
}

fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "?".into())
}

fn from_array<'py>(
    a: Bound<'py, PyArrayDyn<f64>>,
    name: &'static str,
    width: usize,
) -> PyResult<Arg<'py>> {
    let rows = match a.shape() {
        [len] => {
            if *len != width {
                return Err(PyValueError::new_err(format!(
                    "`{name}` has length {len}, expected {width}"
                )));
            }
            None
        }
        [k, len] => {
            if *len != width {
                return Err(PyValueError::new_err(format!(
                    "`{name}` has shape ({k}, {len}): each row must have {width} entries (one per joint)"
                )));
            }
            Some(*k)
        }
        shape => return Err(bad_ndim(name, shape, width)),
    };
    let r = a.try_readonly()?;
    let store = if r.as_slice().is_ok() {
        Store::View(r)
    } else {
        Store::Owned(r.as_array().iter().copied().collect())
    };
    Ok(Arg {
        name,
        width,
        rows,
        store,
    })
}

fn bad_ndim(name: &str, shape: &[usize], width: usize) -> PyErr {
    PyValueError::new_err(format!(
        "`{name}` must be 1-D ({width},) (one state) or 2-D (K, {width}) (one state per row), got an array of shape {shape:?}"
    ))
}

/// Convert `obj` (numpy array of any real dtype and strides, a sequence of
/// floats, or a sequence of such rows) into an argument of `width` values
/// per state. Shapes and types are checked here, finiteness by [`run`].
pub fn arg<'py>(obj: &Bound<'py, PyAny>, name: &'static str, width: usize) -> PyResult<Arg<'py>> {
    if let Ok(a) = obj.cast::<PyArrayDyn<f64>>() {
        return from_array(a.clone(), name, width);
    }
    if let Ok(a) = obj.cast::<PyUntypedArray>() {
        if !(1..=2).contains(&a.ndim()) {
            return Err(bad_ndim(name, a.shape(), width));
        }
        let f = a.call_method1("astype", ("float64",)).map_err(|e| {
            PyTypeError::new_err(format!("`{name}`: cannot convert to float64: {e}"))
        })?;
        return from_array(f.cast_into::<PyArrayDyn<f64>>()?, name, width);
    }
    if obj.is_instance_of::<pyo3::types::PyString>() || obj.is_instance_of::<pyo3::types::PyBytes>()
    {
        return Err(PyTypeError::new_err(format!(
            "`{name}` must be a sequence of floats, got a string"
        )));
    }
    let not_floats = || {
        PyTypeError::new_err(format!(
            "`{name}` must be a sequence of floats or of rows of floats, got {}",
            type_name(obj)
        ))
    };
    if let Ok(v) = obj.extract::<Vec<f64>>() {
        if v.len() != width {
            return Err(PyValueError::new_err(format!(
                "`{name}` has length {}, expected {width}",
                v.len()
            )));
        }
        return Ok(Arg {
            name,
            width,
            rows: None,
            store: Store::Owned(v),
        });
    }
    // Not a flat sequence of floats: a sequence of rows, unless its first
    // entry is a number (then it was meant flat and holds a non-number).
    let first = obj.get_item(0).map_err(|_| not_floats())?;
    if first.extract::<f64>().is_ok() {
        return Err(not_floats());
    }
    let mut flat = Vec::new();
    let mut k = 0;
    for (i, row) in obj.try_iter().map_err(|_| not_floats())?.enumerate() {
        let row = row?;
        let what = format!("{name}[{i}]");
        let v = crate::convert::floats(&row, &what)?;
        if v.len() != width {
            return Err(PyValueError::new_err(format!(
                "`{name}`[{i}] (row {i}) has length {}, expected {width}",
                v.len()
            )));
        }
        flat.extend_from_slice(&v);
        k += 1;
    }
    Ok(Arg {
        name,
        width,
        rows: Some(k),
        store: Store::Owned(flat),
    })
}

/// Why one row failed.
pub enum Fault {
    /// The core refused the row.
    Core(anat_core::Error),
    /// A condition of the method (e.g. a singular mass matrix).
    Msg(&'static str),
}

impl From<anat_core::Error> for Fault {
    fn from(e: anat_core::Error) -> Self {
        Fault::Core(e)
    }
}

enum RowFault {
    NonFinite {
        row: usize,
        arg: &'static str,
        col: usize,
        value: f64,
    },
    Kernel {
        row: usize,
        fault: Fault,
    },
}

impl RowFault {
    fn into_err(self, single: bool) -> PyErr {
        match self {
            RowFault::NonFinite {
                row,
                arg,
                col,
                value,
            } => PyValueError::new_err(format!(
                "`{arg}`[{row}, {col}] is not finite ({value}): row {row}, joint {}",
                col + 1
            )),
            RowFault::Kernel { row, fault } => match (fault, single) {
                (Fault::Core(e), true) => crate::convert::core_err(e),
                (Fault::Msg(m), true) => PyValueError::new_err(m),
                (Fault::Core(e), false) => PyValueError::new_err(format!("row {row}: {e}")),
                (Fault::Msg(m), false) => PyValueError::new_err(format!("row {row}: {m}")),
            },
        }
    }
}

/// The thread count: `threads` if given (≥ 1), else the machine's cores
/// (asked once: on Linux the answer reads cgroup files, tens of µs).
pub fn thread_count(threads: Option<usize>) -> PyResult<usize> {
    static CORES: OnceLock<usize> = OnceLock::new();
    match threads {
        Some(0) => Err(PyValueError::new_err("`threads` must be >= 1")),
        Some(t) => Ok(t),
        None => {
            Ok(*CORES.get_or_init(|| std::thread::available_parallelism().map_or(1, |n| n.get())))
        }
    }
}

/// Per-thread scratch space: the object's own (when free) or a fresh one.
pub enum Scratch<'a, T> {
    /// The owner's buffers, locked for this call.
    Shared(MutexGuard<'a, T>),
    /// A fresh copy, for a second thread or a concurrent call.
    Own(T),
}

impl<T> Deref for Scratch<'_, T> {
    type Target = T;
    fn deref(&self) -> &T {
        match self {
            Scratch::Shared(g) => g,
            Scratch::Own(t) => t,
        }
    }
}

impl<T> DerefMut for Scratch<'_, T> {
    fn deref_mut(&mut self) -> &mut T {
        match self {
            Scratch::Shared(g) => &mut *g,
            Scratch::Own(t) => t,
        }
    }
}

/// Lock `m` if nobody holds it, else make a fresh one with `fresh`.
pub fn scratch<'a, T>(m: &'a Mutex<T>, fresh: impl FnOnce() -> T) -> Scratch<'a, T> {
    match m.try_lock() {
        Ok(g) => Scratch::Shared(g),
        Err(_) => Scratch::Own(fresh()),
    }
}

struct Input<'a> {
    name: &'static str,
    data: &'a [f64],
    width: usize,
    batched: bool,
}

/// Compute rows `r0..r0 + count` into `outs` (one slice per output, whole
/// rows of `sizes[o]`); stops at the first failing row.
fn rows<St, Mk, F>(
    inputs: &[Input<'_>],
    r0: usize,
    count: usize,
    mut outs: Vec<&mut [f64]>,
    sizes: &[usize],
    make: &Mk,
    kernel: &F,
) -> Result<(), RowFault>
where
    Mk: Fn() -> St,
    F: Fn(&mut St, &[&[f64]], &mut [f64]) -> Result<(), Fault>,
{
    let mut st = make();
    let mut xs: Vec<&[f64]> = Vec::with_capacity(inputs.len());
    // Several outputs: the kernel writes one row of each, concatenated, here.
    let mut row_buf = vec![
        0.0;
        if sizes.len() > 1 {
            sizes.iter().sum()
        } else {
            0
        }
    ];
    for i in 0..count {
        let r = r0 + i;
        xs.clear();
        for inp in inputs {
            let x = if inp.batched {
                &inp.data[r * inp.width..(r + 1) * inp.width]
            } else {
                inp.data
            };
            if inp.batched {
                if let Some(col) = x.iter().position(|v| !v.is_finite()) {
                    return Err(RowFault::NonFinite {
                        row: r,
                        arg: inp.name,
                        col,
                        value: x[col],
                    });
                }
            }
            xs.push(x);
        }
        let fault = |fault| RowFault::Kernel { row: r, fault };
        if let ([out], [sz]) = (outs.as_mut_slice(), sizes) {
            kernel(&mut st, &xs, &mut out[i * sz..(i + 1) * sz]).map_err(fault)?;
        } else {
            kernel(&mut st, &xs, &mut row_buf).map_err(fault)?;
            let mut off = 0;
            for (out, &sz) in outs.iter_mut().zip(sizes) {
                out[i * sz..(i + 1) * sz].copy_from_slice(&row_buf[off..off + sz]);
                off += sz;
            }
        }
    }
    Ok(())
}

/// Evaluate `kernel` on every row of `args` and return one numpy array per
/// entry of `outs` (each the shape of one row's result, row-major), stacked
/// along a first axis of length K unless every argument is 1-D. `make`
/// builds one thread's scratch state; the kernel writes one row's outputs,
/// concatenated, into its slice. The GIL is released for batches (more than
/// one row); batches of `2 × MIN_ROWS_PER_THREAD` rows or more are split over
/// `threads` threads (default: all cores).
pub fn run<'py, St, Mk, F>(
    py: Python<'py>,
    args: &[Arg<'py>],
    outs: &[&[usize]],
    threads: Option<usize>,
    make: Mk,
    kernel: F,
) -> PyResult<Vec<Bound<'py, PyAny>>>
where
    Mk: Fn() -> St + Sync,
    F: Fn(&mut St, &[&[f64]], &mut [f64]) -> Result<(), Fault> + Sync,
{
    let threads = thread_count(threads)?;
    let mut k: Option<(usize, &str)> = None;
    for a in args {
        if let Some(r) = a.rows {
            match k {
                None => k = Some((r, a.name)),
                Some((k0, n0)) if k0 != r => {
                    return Err(PyValueError::new_err(format!(
                        "`{n0}` has {k0} rows, `{}` has {r}: give the same number of rows (or a 1-D vector, used for every row)",
                        a.name
                    )))
                }
                Some(_) => {}
            }
        }
    }
    let single = k.is_none();
    let k = k.map_or(1, |x| x.0);
    let inputs: Vec<Input<'_>> = args
        .iter()
        .map(|a| Input {
            name: a.name,
            data: a.slice(),
            width: a.width,
            batched: a.rows.is_some(),
        })
        .collect();
    // A 1-D argument is checked once, and named without a row.
    for inp in inputs.iter().filter(|i| !i.batched) {
        crate::convert::check_finite(inp.name, inp.data).map_err(|e| {
            let col = inp.data.iter().position(|v| !v.is_finite()).unwrap_or(0);
            PyValueError::new_err(format!("{}: joint {}", e.value(py), col + 1))
        })?;
    }
    let sizes: Vec<usize> = outs.iter().map(|s| s.iter().product()).collect();
    // The results are written in place into new numpy arrays.
    let arrays: Vec<Bound<'py, PyArrayDyn<f64>>> = outs
        .iter()
        .map(|s| {
            let shape: Vec<usize> = if single {
                s.to_vec()
            } else {
                std::iter::once(k).chain(s.iter().copied()).collect()
            };
            PyArrayDyn::<f64>::zeros(py, IxDyn(&shape), false)
        })
        .collect();
    let mut slices: Vec<&mut [f64]> = Vec::with_capacity(arrays.len());
    for a in &arrays {
        // SAFETY: the array was created above and is not yet visible to
        // Python or anyone else; this is the only reference to its data
        // until it is returned (after `work` has finished with the slice).
        let s = unsafe { a.as_slice_mut() }
            .map_err(|e| PyValueError::new_err(format!("internal error: {e}")))?;
        slices.push(s);
    }
    let chunks = threads.min(k / MIN_ROWS_PER_THREAD).max(1);
    let (make, kernel) = (&make, &kernel);
    let work = move || {
        if chunks == 1 {
            return rows(&inputs, 0, k, slices, &sizes, make, kernel);
        }
        let per = k.div_ceil(chunks);
        // parts[c][o]: chunk c of output o.
        let mut parts: Vec<Vec<&mut [f64]>> = (0..chunks).map(|_| Vec::new()).collect();
        for (s, &sz) in slices.into_iter().zip(&sizes) {
            for (c, part) in s.chunks_mut((per * sz).max(1)).enumerate() {
                if let Some(p) = parts.get_mut(c) {
                    p.push(part);
                }
            }
        }
        std::thread::scope(|sc| {
            let mut it = parts.into_iter().enumerate();
            let first = it.next();
            let handles: Vec<_> = it
                .map(|(c, part)| {
                    let (inputs, sizes) = (&inputs, &sizes);
                    let (r0, n) = (c * per, per.min(k.saturating_sub(c * per)));
                    (
                        r0,
                        sc.spawn(move || rows(inputs, r0, n, part, sizes, make, kernel)),
                    )
                })
                .collect();
            let mut res = match first {
                Some((_, part)) => rows(&inputs, 0, per.min(k), part, &sizes, make, kernel),
                None => Ok(()),
            };
            // The lowest failing row wins: chunks are in row order.
            for (r0, h) in handles {
                let r = h.join().unwrap_or(Err(RowFault::Kernel {
                    row: r0,
                    fault: Fault::Msg("internal error: a worker thread panicked"),
                }));
                if res.is_ok() {
                    res = r;
                }
            }
            res
        })
    };
    // A single state takes about a µs: releasing the GIL would cost a tenth of it.
    let result = if single { work() } else { py.detach(work) };
    result.map_err(|f| f.into_err(single))?;
    Ok(arrays.into_iter().map(|a| a.into_any()).collect())
}

/// [`run`] for a method with one result.
pub fn run1<'py, St, Mk, F>(
    py: Python<'py>,
    args: &[Arg<'py>],
    out: &[usize],
    threads: Option<usize>,
    make: Mk,
    kernel: F,
) -> PyResult<Bound<'py, PyAny>>
where
    Mk: Fn() -> St + Sync,
    F: Fn(&mut St, &[&[f64]], &mut [f64]) -> Result<(), Fault> + Sync,
{
    let mut v = run(py, args, &[out], threads, make, kernel)?;
    v.pop()
        .ok_or_else(|| PyValueError::new_err("internal error: no result"))
}

/// Write a column-major nalgebra matrix row-major (numpy's order).
pub fn put_matrix<R: nalgebra::Dim, C: nalgebra::Dim, S: nalgebra::RawStorage<f64, R, C>>(
    out: &mut [f64],
    m: &nalgebra::Matrix<f64, R, C, S>,
) {
    let (rows, cols) = m.shape();
    for i in 0..rows {
        for j in 0..cols {
            out[i * cols + j] = m[(i, j)];
        }
    }
}
