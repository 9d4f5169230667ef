//! The one mapping from `teleop_core::Error` to Python exceptions, and the argument
//! readers that refuse bad input with an `InputError` naming the argument.
//!
//! The exception classes are defined in Python (`teleop_asp/errors.py`), since
//! `ConfigError` subclasses both `TeleopError` and `ValueError`; they are imported on first
//! use and cached.

use numpy::{AllowTypeChange, PyArrayLike1, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyType};
use teleop_core::Error;

const ERRORS_MODULE: &str = "teleop_asp.errors";

static CONFIG_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static INPUT_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static NUMERICAL_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static SAFETY_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();

/// Nothing to add to the module: the classes live in `teleop_asp.errors`. Kept so that
/// every family registers the same way.
pub fn register(_m: &Bound<'_, PyModule>) -> PyResult<()> {
    Ok(())
}

fn build(
    py: Python<'_>,
    cell: &'static PyOnceLock<Py<PyType>>,
    name: &str,
    msg: String,
    kwargs: &[(&str, &str)],
) -> PyErr {
    let make = || -> PyResult<PyErr> {
        let cls = cell.import(py, ERRORS_MODULE, name)?;
        let kw = PyDict::new(py);
        for (k, v) in kwargs {
            kw.set_item(k, v)?;
        }
        let exc = cls.call((msg.as_str(),), Some(&kw))?;
        Ok(PyErr::from_value(exc))
    };
    // If the exception itself cannot be built, raise why (an ImportError, say).
    make().unwrap_or_else(|e| e)
}

/// The Python exception for a core error: `Config` → `ConfigError(msg, field=, value=)`,
/// `Input` → `InputError(msg, field=)`, `Numerical` → `NumericalError(msg)`, `Safety` →
/// `SafetyError(msg, side=, reason=)`.
pub fn core_err(py: Python<'_>, e: Error) -> PyErr {
    let msg = e.to_string();
    match &e {
        Error::Config { field, value, .. } => build(
            py,
            &CONFIG_ERROR,
            "ConfigError",
            msg,
            &[("field", field), ("value", value)],
        ),
        Error::Input { field, .. } => {
            build(py, &INPUT_ERROR, "InputError", msg, &[("field", field)])
        }
        Error::Numerical { .. } => build(py, &NUMERICAL_ERROR, "NumericalError", msg, &[]),
        Error::Safety { side, why } => build(
            py,
            &SAFETY_ERROR,
            "SafetyError",
            msg,
            &[
                ("side", side),
                ("reason", stop_reason(Some(*why)).unwrap_or("")),
            ],
        ),
    }
}

/// The name of a stop reason: `"soft_limit"`, `"out_of_range"`, `"controller"`; `None` for
/// a side that runs.
pub fn stop_reason(why: Option<teleop_core::error::Safety>) -> Option<&'static str> {
    use teleop_core::error::Safety;
    why.map(|w| match w {
        Safety::SoftLimit { .. } => "soft_limit",
        Safety::OutOfRange { .. } => "out_of_range",
        Safety::Controller => "controller",
    })
}

/// An `InputError` for argument `field`.
pub fn input_err(py: Python<'_>, field: &str, reason: impl Into<String>) -> PyErr {
    core_err(py, Error::input(field, reason))
}

/// A `ConfigError` for setting `field` holding `value`.
pub fn config_err(
    py: Python<'_>,
    field: &str,
    value: impl std::fmt::Display,
    reason: impl Into<String>,
) -> PyErr {
    core_err(py, Error::config(field, value, reason))
}

/// `teleop_core::Result<T>` → `PyResult<T>`: `core_call().py_err(py)?`.
pub trait IntoPyResult<T> {
    /// Map the error with [`core_err`].
    fn py_err(self, py: Python<'_>) -> PyResult<T>;
}

impl<T> IntoPyResult<T> for teleop_core::Result<T> {
    fn py_err(self, py: Python<'_>) -> PyResult<T> {
        self.map_err(|e| core_err(py, e))
    }
}

/// Borrow `obj` as a 1-D float64 array of length `len` (any sequence convertible to
/// float64 is accepted and copied once). Refuses anything else with an `InputError`
/// naming `field` and the expected shape. Does not check finiteness.
pub fn read_array1<'py>(
    obj: &Bound<'py, PyAny>,
    field: &str,
    len: usize,
) -> PyResult<PyArrayLike1<'py, f64, AllowTypeChange>> {
    let py = obj.py();
    let arr = obj
        .extract::<PyArrayLike1<'py, f64, AllowTypeChange>>()
        .map_err(|_| {
            input_err(
                py,
                field,
                format!("expected a 1-D float64 array of shape ({len},)"),
            )
        })?;
    if arr.len() != len {
        return Err(input_err(
            py,
            field,
            format!(
                "expected a 1-D float64 array of shape ({len},), got shape {:?}",
                arr.shape()
            ),
        ));
    }
    Ok(arr)
}

/// As [`read_array1`], copied into a `Vec`.
pub fn read_vec(obj: &Bound<'_, PyAny>, field: &str, len: usize) -> PyResult<Vec<f64>> {
    Ok(read_array1(obj, field, len)?.as_array().to_vec())
}

/// As [`read_array1`] with the length fixed at compile time, copied into `[f64; N]`
/// without touching the heap when `obj` already is a float64 array.
pub fn read_fixed<const N: usize>(obj: &Bound<'_, PyAny>, field: &str) -> PyResult<[f64; N]> {
    let arr = read_array1(obj, field, N)?;
    let mut out = [0.0; N];
    for (o, v) in out.iter_mut().zip(arr.as_array().iter()) {
        *o = *v;
    }
    Ok(out)
}

/// As [`read_vec`], also refusing NaN and ±∞ (the error names the index, `"u[2]"`).
pub fn read_finite_vec(obj: &Bound<'_, PyAny>, field: &str, len: usize) -> PyResult<Vec<f64>> {
    let v = read_vec(obj, field, len)?;
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(input_err(
            obj.py(),
            &format!("{field}[{i}]"),
            format!("must be finite, got {}", v[i]),
        ));
    }
    Ok(v)
}

/// A covariance given as a length-`n` diagonal (1-D) or an `n × n` matrix (2-D), as a
/// `DMatrix`. A diagonal is checked here entry by entry (the error names `"q[3]"`): each
/// must be finite and `≥ 0`, or `> 0` when `definite`; a full matrix is returned as is for
/// the core's own symmetry and definiteness checks. Any other shape is an `InputError`
/// naming `field` and the accepted shapes.
pub fn read_covariance(
    obj: &Bound<'_, PyAny>,
    field: &str,
    n: usize,
    definite: bool,
) -> PyResult<nalgebra::DMatrix<f64>> {
    use numpy::{PyArrayLikeDyn, PyUntypedArrayMethods};
    let py = obj.py();
    let shape_err = |got: String| {
        input_err(
            py,
            field,
            format!("expected shape ({n},) or ({n}, {n}) of float64, got {got}"),
        )
    };
    let arr = obj
        .extract::<PyArrayLikeDyn<'_, f64, AllowTypeChange>>()
        .map_err(|_| shape_err("a value that is not a float array".into()))?;
    let view = arr.as_array();
    match *arr.shape() {
        [len] if len == n => {
            let d: Vec<f64> = view.iter().copied().collect();
            if definite {
                teleop_core::validate::diag_positive(field, &d).py_err(py)?;
            } else {
                teleop_core::validate::diag_nonneg(field, &d).py_err(py)?;
            }
            Ok(nalgebra::DMatrix::from_diagonal(
                &nalgebra::DVector::from_vec(d),
            ))
        }
        [r, c] if r == n && c == n => Ok(nalgebra::DMatrix::from_fn(n, n, |i, j| view[[i, j]])),
        ref s => Err(shape_err(format!("shape {s:?}"))),
    }
}

// --- numbers ----------------------------------------------------------------------------
//
// pyo3 converts a Python int that does not fit (an int beyond the doubles for `f64`, a
// negative or too large int for an unsigned type) with a bare `OverflowError`. The readers
// below convert exactly as pyo3 does, but refuse such a value with a `ConfigError` (a
// setting) or an `InputError` (a call argument) naming it. Any other conversion error (a
// `TypeError` for a value of the wrong Python type) is kept, as documented.

/// A number pyo3 converts, and what its range is in words (for the error).
pub trait Number: Sized {
    /// Why an out-of-range value is refused, e.g. `"must be an integer in 0..=4294967295"`.
    const RANGE: &'static str;
    /// `obj` as pyo3 converts it.
    fn convert(obj: &Bound<'_, PyAny>) -> PyResult<Self>;
}

macro_rules! number {
    ($($ty:ty => $range:expr;)*) => {
        $(impl Number for $ty {
            const RANGE: &'static str = $range;
            fn convert(obj: &Bound<'_, PyAny>) -> PyResult<Self> {
                obj.extract::<$ty>()
            }
        })*
    };
}

number! {
    f64 => "must be a float; an int beyond the range of the doubles (|x| > 1.8e308) is not";
    u64 => "must be an integer in 0..=18446744073709551615";
    u32 => "must be an integer in 0..=4294967295";
    usize => "must be a non-negative integer that fits in usize";
    i64 => "must be an integer in -9223372036854775808..=9223372036854775807";
    Vec<f64> => "must be a sequence of floats; an int beyond the range of the doubles is not";
}

/// `obj` as text for a `ConfigError`'s value: its `repr()`, cut short past 40 characters
/// (`10**400` is `"1000000000000000000000...(401 characters)"`), or `"?"` (an int of more
/// than 4300 digits has none).
fn shown(obj: &Bound<'_, PyAny>) -> String {
    const LONG: usize = 40;
    let Ok(r) = obj.repr() else {
        return "?".to_string();
    };
    let r = r.to_string();
    let n = r.chars().count();
    if n <= LONG {
        r
    } else {
        let head: String = r.chars().take(LONG / 2).collect();
        format!("{head}...({n} characters)")
    }
}

fn convert_or<T: Number>(obj: &Bound<'_, PyAny>, refuse: impl FnOnce() -> PyErr) -> PyResult<T> {
    T::convert(obj).map_err(|e| {
        if e.is_instance_of::<pyo3::exceptions::PyOverflowError>(obj.py()) {
            refuse()
        } else {
            e
        }
    })
}

/// Setting `field` as a `T`; out of `T`'s range, a `ConfigError` naming it that says
/// `reason`.
pub fn read_setting_in<T: Number>(
    obj: &Bound<'_, PyAny>,
    field: &str,
    reason: &str,
) -> PyResult<T> {
    convert_or(obj, || config_err(obj.py(), field, shown(obj), reason))
}

/// Setting `field` as a `T`; out of `T`'s range, a `ConfigError` naming it.
pub fn read_setting<T: Number>(obj: &Bound<'_, PyAny>, field: &str) -> PyResult<T> {
    read_setting_in(obj, field, T::RANGE)
}

/// Call argument `field` as a `T`; out of `T`'s range, an `InputError` naming it that
/// says `reason`.
pub fn read_arg_in<T: Number>(obj: &Bound<'_, PyAny>, field: &str, reason: &str) -> PyResult<T> {
    convert_or(obj, || input_err(obj.py(), field, reason))
}

/// Call argument `field` as a `T`; out of `T`'s range, an `InputError` naming it.
pub fn read_arg<T: Number>(obj: &Bound<'_, PyAny>, field: &str) -> PyResult<T> {
    read_arg_in(obj, field, T::RANGE)
}

/// Extractors for `#[pyo3(from_py_with = name)]`, one per argument (pyo3 hands an
/// extractor only the object): each line
/// `fn name(read_setting) -> f64 = "dt";` defines `fn name(obj) -> PyResult<f64>` reading
/// field `"dt"` with [`read_setting`] (or [`read_arg`], ...); a trailing
/// `, "must be ..."` passes a reason to the `_in` variant. The signature's defaults stay
/// as they are.
macro_rules! readers {
    ($(fn $name:ident($read:ident) -> $ty:ty = $field:literal $(, $reason:expr)?;)*) => {
        $(
            fn $name(obj: &pyo3::Bound<'_, pyo3::PyAny>) -> pyo3::PyResult<$ty> {
                $crate::errors::$read::<$ty>(obj, $field $(, $reason)?)
            }
        )*
    };
}
pub(crate) use readers;
