//! The one mapping from `teleop_core::Error` to Python exceptions, and the argument
//! readers that refuse bad input with an `InputError` (a call argument) or a
//! `ConfigError` (a setting) naming it.
//!
//! The exception classes are defined in Python (`teleop_asp/errors.py`), since
//! `ConfigError` subclasses both `TeleopError` and `ValueError`; they are imported on first
//! use and cached.
//!
//! A value of the wrong type is refused as one of the wrong value is, naming the argument
//! and saying what was expected: a number is an `int` or a `float`, a NumPy integer or
//! floating scalar, a 0-d array of one, or any other `numbers.Real` (an integer: any
//! `numbers.Integral`); never a `bool`, `None`, a `str`, a list or an array of shape
//! `(1,)`. An array is anything NumPy reads as an array of integers or floats; never of
//! bools, strings or objects.

use numpy::{
    AllowTypeChange, PyArrayDescrMethods, PyArrayLike1, PyArrayLikeDyn, PyUntypedArray,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyException, PyKeyboardInterrupt, PyOverflowError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyBool, PyBytes, PyDict, PyFloat, PyInt, PyString, PyType};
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
/// `SafetyError(msg, side=, reason=)`, `Interrupted` → `KeyboardInterrupt` (the binding
/// raises the signal handler's own exception where it has one, `interrupt.rs`).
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
        Error::Interrupted => PyKeyboardInterrupt::new_err(msg),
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
        Safety::Device { .. } => "device",
    })
}

/// `work()`, a panic in it caught and returned as an `Error::Numerical` saying so: the
/// last line of defence, not a way of reporting errors (the core returns those). A panic
/// would reach Python as a `PanicException`, a `BaseException` that `except Exception`
/// misses. Costs nothing unless it catches (the panic's message is still printed to
/// stderr by the panic hook).
pub fn caught<T>(work: impl FnOnce() -> teleop_core::Result<T>) -> teleop_core::Result<T> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(work)).unwrap_or_else(|panic| {
        let what = panic
            .downcast_ref::<&str>()
            .map(|s| (*s).to_string())
            .or_else(|| panic.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "no message".into());
        Err(Error::numerical(format!(
            "internal error, please report it: a panic in the core ({what})"
        )))
    })
}

/// The `InputError` for argument `field` given what was got instead of `expected`:
/// `"{expected}, got {got}"` (`got` as [`what`] says it, or `"shape (2, 3)"`).
fn expected_got<'a>(
    py: Python<'a>,
    field: &'a str,
    expected: String,
) -> impl Fn(String) -> PyErr + 'a {
    move |got| input_err(py, field, format!("{expected}, got {got}"))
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

// --- arrays -----------------------------------------------------------------------------

static ASARRAY: PyOnceLock<Py<PyAny>> = PyOnceLock::new();

/// `obj` as a float64 array (copied once unless it is one) if NumPy reads it as an array
/// of integers or floats (`numpy.asarray(obj)` has a dtype of kind `i`, `u` or `f`), else
/// `Ok(Err(what it is))`: `None`, a bool, a str, an array of bools, strings or objects, a
/// ragged sequence. Does not check the shape or finiteness.
pub fn numeric_array<'py>(
    obj: &Bound<'py, PyAny>,
) -> PyResult<Result<PyArrayLikeDyn<'py, f64, AllowTypeChange>, String>> {
    let py = obj.py();
    let text = obj.is_instance_of::<PyString>() || obj.is_instance_of::<PyBytes>();
    if obj.is_none() || obj.is_instance_of::<PyBool>() || text {
        return Ok(Err(what(obj)));
    }
    let arr = match obj.cast::<PyUntypedArray>() {
        Ok(a) => a.clone(),
        Err(_) => {
            let asarray = ASARRAY.get_or_try_init(py, || {
                Ok::<_, PyErr>(py.import("numpy")?.getattr("asarray")?.unbind())
            })?;
            match asarray.bind(py).call1((obj,)) {
                Ok(a) => a.cast_into::<PyUntypedArray>().map_err(PyErr::from)?,
                // A ragged sequence, say; KeyboardInterrupt and the like go through.
                Err(e) if e.is_instance_of::<PyException>(py) => {
                    return Ok(Err(format!(
                        "{} that NumPy cannot read as an array",
                        what(obj)
                    )))
                }
                Err(e) => return Err(e),
            }
        }
    };
    if !matches!(arr.dtype().kind(), b'i' | b'u' | b'f') {
        return Ok(Err(what(arr.as_any())));
    }
    Ok(arr
        .as_any()
        .extract::<PyArrayLikeDyn<'py, f64, AllowTypeChange>>()
        .map_err(|_| what(obj)))
}

/// What `obj` is, for an error message: `"None"`, `"a bool"`, `"a list"`, `"an array of
/// shape (1,)"`, `"an array of dtype <U3"`.
pub fn what(obj: &Bound<'_, PyAny>) -> String {
    if obj.is_none() {
        return "None".into();
    }
    if let Ok(a) = obj.cast::<PyUntypedArray>() {
        let dtype = a.dtype();
        let name = dtype.str().map_or_else(|_| "?".into(), |s| s.to_string());
        return if matches!(dtype.kind(), b'i' | b'u' | b'f') {
            format!("an array of shape {}", shape_text(a.shape()))
        } else {
            format!("an array of dtype {name} (not a number)")
        };
    }
    let name = obj
        .get_type()
        .name()
        .map_or_else(|_| "?".to_string(), |n| n.to_string());
    let article = if name.starts_with(['a', 'e', 'i', 'o', 'u']) {
        "an"
    } else {
        "a"
    };
    format!("{article} {name}")
}

/// A shape as Python writes it: `()`, `(1,)`, `(2, 3)`.
fn shape_text(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        s => format!(
            "({})",
            s.iter()
                .map(usize::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// Borrow `obj` as a 1-D float64 array of length `len` (any sequence of numbers is
/// accepted and copied once, [`numeric_array`]). Refuses anything else with an
/// `InputError` naming `field` and the expected shape. Does not check finiteness.
pub fn read_array1<'py>(
    obj: &Bound<'py, PyAny>,
    field: &str,
    len: usize,
) -> PyResult<PyArrayLike1<'py, f64, AllowTypeChange>> {
    let py = obj.py();
    let expected = format!("expected a 1-D array of {len} numbers, shape ({len},)");
    let arr = numeric_array(obj)?
        .map_err(|got| input_err(py, field, format!("{expected}, got {got}")))?;
    if arr.ndim() != 1 {
        return Err(input_err(
            py,
            field,
            format!("{expected}, got shape {}", shape_text(arr.shape())),
        ));
    }
    let arr = arr
        .as_any()
        .extract::<PyArrayLike1<'py, f64, AllowTypeChange>>()
        .map_err(|_| input_err(py, field, expected.clone()))?;
    if arr.len() != len {
        return Err(input_err(
            py,
            field,
            format!("{expected}, got shape {}", shape_text(arr.shape())),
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
    let py = obj.py();
    let shape_err = expected_got(
        py,
        field,
        format!("expected numbers of shape ({n},) or ({n}, {n})"),
    );
    let arr = numeric_array(obj)?.map_err(&shape_err)?;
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
        ref s => Err(shape_err(format!("shape {}", shape_text(s)))),
    }
}

/// A series of `T` numbers for argument `field`: shape `(T,)`, or `(T, 1)` when
/// `column` (a column vector, as the IEAOB's `N`-vector measurements stack), as a `Vec`.
/// Anything else (a 2-D array, strings, bools) is an `InputError` naming `field`.
pub fn read_series(obj: &Bound<'_, PyAny>, field: &str, column: bool) -> PyResult<Vec<f64>> {
    let py = obj.py();
    let shapes = if column { "(T,) or (T, 1)" } else { "(T,)" };
    let err = expected_got(py, field, format!("expected numbers of shape {shapes}"));
    let arr = numeric_array(obj)?.map_err(&err)?;
    match *arr.shape() {
        [_] => Ok(arr.as_array().iter().copied().collect()),
        [_, 1] if column => Ok(arr.as_array().iter().copied().collect()),
        ref s => Err(err(format!("shape {}", shape_text(s)))),
    }
}

// --- numbers ----------------------------------------------------------------------------
//
// A number of the wrong type (`[0.1]`, `np.array([0.1])`, `None`, `True`, `"0.1"`) is refused
// like one out of range: with a `ConfigError` (a setting) or an `InputError` (a call
// argument) naming it and saying what was expected. An int that does not fit (beyond the
// doubles for `f64`, negative or too large for an unsigned type) is refused with `RANGE`.

/// A number a reader converts: its kind and, in words, what it must be.
pub trait Number: Sized {
    /// Why an out-of-range value is refused, e.g. `"must be an integer in 0..=4294967295"`.
    const RANGE: &'static str;
    /// What a value of the wrong type should have been, e.g. `"a real number"`.
    const EXPECTED: &'static str;
    /// Whether only integers are numbers of this kind.
    const INTEGER: bool;
    /// `obj`, already known to be a number of the right kind, as pyo3 converts it.
    fn convert(obj: &Bound<'_, PyAny>) -> PyResult<Self>;
}

const REAL: &str = "a real number (an int, a float or a NumPy number; not a bool)";
const INTEGER: &str = "an integer (an int or a NumPy integer; not a bool or a float)";

macro_rules! number {
    ($($ty:ty => $range:expr, $integer:expr;)*) => {
        $(impl Number for $ty {
            const RANGE: &'static str = $range;
            const EXPECTED: &'static str = if $integer { INTEGER } else { REAL };
            const INTEGER: bool = $integer;
            fn convert(obj: &Bound<'_, PyAny>) -> PyResult<Self> {
                obj.extract::<$ty>()
            }
        })*
    };
}

number! {
    f64 => "must be a float; an int beyond the range of the doubles (|x| > 1.8e308) is not", false;
    u64 => "must be an integer in 0..=18446744073709551615", true;
    u32 => "must be an integer in 0..=4294967295", true;
    usize => "must be a non-negative integer that fits in usize", true;
    i64 => "must be an integer in -9223372036854775808..=9223372036854775807", true;
}

static NUMBERS_REAL: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static NUMBERS_INTEGRAL: PyOnceLock<Py<PyType>> = PyOnceLock::new();

/// `None` if `obj` is a number of the kind `integer` asks for, else what it is.
fn not_a_number(obj: &Bound<'_, PyAny>, integer: bool) -> PyResult<Option<String>> {
    // The per-tick path first: a float or an int, one type check each.
    if obj.is_exact_instance_of::<PyFloat>() {
        return Ok(integer.then(|| what(obj)));
    }
    if obj.is_exact_instance_of::<PyInt>() {
        return Ok(None);
    }
    if obj.is_instance_of::<PyBool>() {
        return Ok(Some(what(obj)));
    }
    if let Ok(a) = obj.cast::<PyUntypedArray>() {
        let kind = a.dtype().kind();
        let ok = matches!(kind, b'i' | b'u') || (!integer && kind == b'f');
        return Ok((!(ok && a.ndim() == 0)).then(|| what(obj)));
    }
    // NumPy's integer and floating scalars are registered as numbers; numpy.bool_ is not.
    let py = obj.py();
    let abc = if integer {
        NUMBERS_INTEGRAL.import(py, "numbers", "Integral")?
    } else {
        NUMBERS_REAL.import(py, "numbers", "Real")?
    };
    Ok((!obj.is_instance(abc)?).then(|| what(obj)))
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

/// `obj` as a `T`, or the refusal `refuse(why)` builds: a value of the wrong type, or out
/// of `T`'s range (`range`).
fn convert_or<T: Number>(
    obj: &Bound<'_, PyAny>,
    range: &str,
    refuse: impl FnOnce(String) -> PyErr,
) -> PyResult<T> {
    if let Some(got) = not_a_number(obj, T::INTEGER)? {
        return Err(refuse(format!("expected {}, got {got}", T::EXPECTED)));
    }
    T::convert(obj).map_err(|e| {
        let py = obj.py();
        if e.is_instance_of::<PyOverflowError>(py) {
            refuse(range.to_string())
        } else if e.is_instance_of::<PyException>(py) {
            // A number whose __float__ or __index__ fails.
            refuse(format!("expected {}, got {} ({e})", T::EXPECTED, what(obj)))
        } else {
            e
        }
    })
}

/// Setting `field` as a `T`; of the wrong type or out of `T`'s range, a `ConfigError`
/// naming it (that says `reason` for the range).
pub fn read_setting_in<T: Number>(
    obj: &Bound<'_, PyAny>,
    field: &str,
    reason: &str,
) -> PyResult<T> {
    convert_or(obj, reason, |why| {
        config_err(obj.py(), field, shown(obj), why)
    })
}

/// Setting `field` as a `T`; of the wrong type or out of range, a `ConfigError` naming it.
pub fn read_setting<T: Number>(obj: &Bound<'_, PyAny>, field: &str) -> PyResult<T> {
    read_setting_in(obj, field, T::RANGE)
}

/// Call argument `field` as a `T`; of the wrong type or out of `T`'s range, an
/// `InputError` naming it (that says `reason` for the range).
pub fn read_arg_in<T: Number>(obj: &Bound<'_, PyAny>, field: &str, reason: &str) -> PyResult<T> {
    convert_or(obj, reason, |why| input_err(obj.py(), field, why))
}

/// Call argument `field` as a `T`; of the wrong type or out of range, an `InputError`
/// naming it.
pub fn read_arg<T: Number>(obj: &Bound<'_, PyAny>, field: &str) -> PyResult<T> {
    read_arg_in(obj, field, T::RANGE)
}

/// Call argument `field` as one number: a real number ([`read_arg`]'s), or an array of
/// one of the `shapes` (each a shape such as `[]`, `[1]` or `[1, 1]`), whose value it
/// is. Anything else is an `InputError` naming `field`; `shapes_text` says which shapes
/// are accepted.
pub fn read_scalar(
    obj: &Bound<'_, PyAny>,
    field: &str,
    shapes: &[&[usize]],
    shapes_text: &str,
) -> PyResult<f64> {
    let py = obj.py();
    if not_a_number(obj, false)?.is_none() {
        return read_arg(obj, field);
    }
    let err = expected_got(
        py,
        field,
        format!("expected {REAL} or an array of shape {shapes_text}"),
    );
    let arr = numeric_array(obj)?.map_err(&err)?;
    if !shapes.contains(&arr.shape()) {
        return Err(err(format!("shape {}", shape_text(arr.shape()))));
    }
    arr.as_array()
        .iter()
        .copied()
        .next()
        .ok_or_else(|| err("an empty array".into()))
}

/// `obj` as a bool (`True`, `False`, or a NumPy bool), or `refuse(why)`: an int is not a
/// bool here, as a bool is no number.
fn bool_or(obj: &Bound<'_, PyAny>, refuse: impl FnOnce(String) -> PyErr) -> PyResult<bool> {
    if let Ok(b) = obj.cast::<PyBool>() {
        return Ok(b.is_true());
    }
    let is_numpy_bool = obj.get_type().module().is_ok_and(|m| m == "numpy")
        && obj.get_type().name().is_ok_and(|n| n == "bool");
    if is_numpy_bool {
        return obj.is_truthy();
    }
    Err(refuse(format!(
        "expected a bool (True or False), got {}",
        what(obj)
    )))
}

/// Setting `field` as a bool; anything else is a `ConfigError` naming it.
pub fn read_setting_bool(obj: &Bound<'_, PyAny>, field: &str) -> PyResult<bool> {
    bool_or(obj, |why| config_err(obj.py(), field, shown(obj), why))
}

/// Call argument `field` as a bool; anything else is an `InputError` naming it.
pub fn read_arg_bool(obj: &Bound<'_, PyAny>, field: &str) -> PyResult<bool> {
    bool_or(obj, |why| input_err(obj.py(), field, why))
}

/// Setting `field` as a str; anything else is a `ConfigError` naming it.
pub fn read_setting_str(obj: &Bound<'_, PyAny>, field: &str) -> PyResult<String> {
    match obj.cast::<PyString>() {
        Ok(s) => Ok(s.to_string()),
        Err(_) => Err(config_err(
            obj.py(),
            field,
            shown(obj),
            format!("expected a str, got {}", what(obj)),
        )),
    }
}

/// Extractors for `#[pyo3(from_py_with = name)]`, one per argument (pyo3 hands an
/// extractor only the object): each line
/// `fn name(read_setting) -> f64 = "dt";` defines `fn name(obj) -> PyResult<f64>` reading
/// field `"dt"` with [`read_setting`] (or [`read_arg`], [`read_setting_bool`], ...: the
/// number's type is the return type); a trailing `, "must be ..."` passes a reason to the
/// `_in` variant. The signature's defaults stay as they are.
macro_rules! readers {
    ($(fn $name:ident($read:ident) -> $ty:ty = $field:literal $(, $reason:expr)?;)*) => {
        $(
            fn $name(obj: &pyo3::Bound<'_, pyo3::PyAny>) -> pyo3::PyResult<$ty> {
                $crate::errors::$read(obj, $field $(, $reason)?)
            }
        )*
    };
}
pub(crate) use readers;
