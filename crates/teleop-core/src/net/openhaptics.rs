//! The `openhaptics` backend: joint 1 of a 3D Systems Touch / Phantom through OpenHaptics'
//! HD C API, loaded at run time, with the controller stepped inside HD's own servo loop.
//!
//! The library (`libHD.so`, or any file with its symbols) is opened with `dlopen` and its
//! functions looked up with `dlsym`, as pyOpenHaptics does through ctypes: nothing of
//! OpenHaptics is needed to build the crate, and a machine without it only fails when the
//! backend is asked for ([`HdApi::load`]). A run ([`run_side_hd`]):
//! 1. `hdInitDevice(HD_DEFAULT_DEVICE)` and `hdEnable(HD_FORCE_OUTPUT)`; a failure
//!    (`hdGetError`) is an [`Error::Config`] for `"device"` naming the HD error;
//! 2. `hdScheduleAsynchronous` of a servo callback at the highest priority, then
//!    `hdStartScheduler`: HD's scheduler thread calls it once a servo tick (1 kHz); each
//!    call is one [`Node::tick`]: `hdBeginFrame`, `hdGetDoublev(HD_CURRENT_JOINT_ANGLES)`
//!    (joint 1, the base, is the first of three), the link, the controller,
//!    `hdSetDoublev(HD_CURRENT_JOINT_TORQUE)` (mN·m, the first of three; the others 0),
//!    `hdEndFrame`. No Python and no GIL: the callback is Rust to the end;
//! 3. an error from `hdGetError` inside the loop stops the side: the motor gets no torque
//!    from then on, the node ramps down as for a stop request and the log's fault is an
//!    [`Error::Safety`] with [`Safety::Device`] (its code, e.g. `HD_COMM_ERROR`);
//! 4. when the run and its ramp are done (or on a stop request) the callback returns
//!    `HD_CALLBACK_DONE`; then `hdStopScheduler` and `hdDisableDevice`: the device is
//!    released, whatever happened.
//!
//! The constants are those of OpenHaptics' public header `HD/hdDefines.h` (3.x), as
//! pyOpenHaptics' `hd_define.py` transcribes them (`HD_CURRENT_JOINT_ANGLES = 0x2100`,
//! `HD_CURRENT_JOINT_TORQUE = 0x2703`, `HD_FORCE_OUTPUT = 0x4000`, `HD_INVALID_HANDLE =
//! 0xFFFFFFFF`, the error codes `0x100`–`0x600`); `HDErrorInfo` is `{HDerror errorCode;
//! int internalErrorCode; HHD hHD;}` and `HDSchedulerHandle` an `unsigned long`, as in
//! `HD/hdDefines.h` and `HD/hdScheduler.h`.
//!
//! The scheduler's own clock sets the tick: the scenario's `dt` must be 1 ms (HD's
//! default servo rate), and a node's `start_at` is not used (the first servo tick is tick
//! 0). The encoder's zero and sign are the device's own (calibrate it with Touch Setup
//! first): the controllers take joint 1's angle as it comes.

use core::ffi::{c_char, c_int, c_uint, c_ulong, c_ushort, c_void};
use std::ffi::CString;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use super::backend::Backend;
use super::node::{loop_settings, Node, NodeLog, NodeSettings, NodeSide};
use super::rt::{monotonic_ns, Flow, LoopStats};
use super::wire::Wire;
use super::Key;
use crate::control::any::Limited;
use crate::control::link::Controller;
use crate::error::Safety;
use crate::sim::system::SystemSettings;
use crate::{Error, Result};

/// The HD constants used here, from OpenHaptics' `HD/hdDefines.h` (see the module
/// documentation).
pub mod hd {
    /// `HD_SUCCESS`: no error.
    pub const SUCCESS: u32 = 0x000;
    /// `HD_INVALID_ENUM`.
    pub const INVALID_ENUM: u32 = 0x0100;
    /// `HD_INVALID_VALUE`.
    pub const INVALID_VALUE: u32 = 0x0101;
    /// `HD_INVALID_OPERATION`.
    pub const INVALID_OPERATION: u32 = 0x0103;
    /// `HD_BAD_HANDLE`.
    pub const BAD_HANDLE: u32 = 0x0104;
    /// `HD_WARM_MOTORS`: the motors are too hot.
    pub const WARM_MOTORS: u32 = 0x0200;
    /// `HD_EXCEEDED_MAX_FORCE`.
    pub const EXCEEDED_MAX_FORCE: u32 = 0x0201;
    /// `HD_EXCEEDED_MAX_FORCE_IMPULSE`.
    pub const EXCEEDED_MAX_FORCE_IMPULSE: u32 = 0x0202;
    /// `HD_EXCEEDED_MAX_VELOCITY`.
    pub const EXCEEDED_MAX_VELOCITY: u32 = 0x0203;
    /// `HD_FORCE_ERROR`.
    pub const FORCE_ERROR: u32 = 0x0204;
    /// `HD_DEVICE_FAULT`.
    pub const DEVICE_FAULT: u32 = 0x0300;
    /// `HD_DEVICE_ALREADY_INITIATED`.
    pub const DEVICE_ALREADY_INITIATED: u32 = 0x0301;
    /// `HD_COMM_ERROR`: the device stopped answering.
    pub const COMM_ERROR: u32 = 0x0302;
    /// `HD_COMM_CONFIG_ERROR`.
    pub const COMM_CONFIG_ERROR: u32 = 0x0303;
    /// `HD_TIMER_ERROR`.
    pub const TIMER_ERROR: u32 = 0x0304;
    /// `HD_ILLEGAL_BEGIN`.
    pub const ILLEGAL_BEGIN: u32 = 0x0400;
    /// `HD_ILLEGAL_END`.
    pub const ILLEGAL_END: u32 = 0x0401;
    /// `HD_FRAME_ERROR`.
    pub const FRAME_ERROR: u32 = 0x0402;
    /// `HD_INVALID_PRIORITY`.
    pub const INVALID_PRIORITY: u32 = 0x0500;
    /// `HD_SCHEDULER_FULL`.
    pub const SCHEDULER_FULL: u32 = 0x0501;
    /// `HD_INVALID_LICENSE`.
    pub const INVALID_LICENSE: u32 = 0x0600;
    /// `HD_CURRENT_JOINT_ANGLES`: three base joint angles, rad (`hdGetDoublev`).
    pub const CURRENT_JOINT_ANGLES: u32 = 0x2100;
    /// `HD_CURRENT_JOINT_TORQUE`: three base joint torques, mN·m (`hdSetDoublev`).
    pub const CURRENT_JOINT_TORQUE: u32 = 0x2703;
    /// `HD_FORCE_OUTPUT`: the capability that lets forces reach the motors (`hdEnable`).
    pub const FORCE_OUTPUT: u32 = 0x4000;
    /// `HD_INVALID_HANDLE`: what `hdInitDevice` returns when it fails.
    pub const INVALID_HANDLE: u32 = 0xFFFF_FFFF;
    /// `HD_CALLBACK_DONE`: the callback is not called again.
    pub const CALLBACK_DONE: u32 = 0;
    /// `HD_CALLBACK_CONTINUE`: the callback is called again at the next servo tick.
    pub const CALLBACK_CONTINUE: u32 = 1;
    /// `HD_MAX_SCHEDULER_PRIORITY`: `(1 << 16) − 1`.
    pub const MAX_SCHEDULER_PRIORITY: u16 = u16::MAX;
}

/// The name of HD error `code` (`"HD_COMM_ERROR"`, ...; `"HD error"` for one not known).
pub fn error_name(code: u32) -> &'static str {
    match code {
        hd::SUCCESS => "HD_SUCCESS",
        hd::INVALID_ENUM => "HD_INVALID_ENUM",
        hd::INVALID_VALUE => "HD_INVALID_VALUE",
        hd::INVALID_OPERATION => "HD_INVALID_OPERATION",
        hd::BAD_HANDLE => "HD_BAD_HANDLE",
        hd::WARM_MOTORS => "HD_WARM_MOTORS",
        hd::EXCEEDED_MAX_FORCE => "HD_EXCEEDED_MAX_FORCE",
        hd::EXCEEDED_MAX_FORCE_IMPULSE => "HD_EXCEEDED_MAX_FORCE_IMPULSE",
        hd::EXCEEDED_MAX_VELOCITY => "HD_EXCEEDED_MAX_VELOCITY",
        hd::FORCE_ERROR => "HD_FORCE_ERROR",
        hd::DEVICE_FAULT => "HD_DEVICE_FAULT",
        hd::DEVICE_ALREADY_INITIATED => "HD_DEVICE_ALREADY_INITIATED",
        hd::COMM_ERROR => "HD_COMM_ERROR",
        hd::COMM_CONFIG_ERROR => "HD_COMM_CONFIG_ERROR",
        hd::TIMER_ERROR => "HD_TIMER_ERROR",
        hd::ILLEGAL_BEGIN => "HD_ILLEGAL_BEGIN",
        hd::ILLEGAL_END => "HD_ILLEGAL_END",
        hd::FRAME_ERROR => "HD_FRAME_ERROR",
        hd::INVALID_PRIORITY => "HD_INVALID_PRIORITY",
        hd::SCHEDULER_FULL => "HD_SCHEDULER_FULL",
        hd::INVALID_LICENSE => "HD_INVALID_LICENSE",
        _ => "HD error",
    }
}

/// `HDErrorInfo`: what `hdGetError` returns.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HdErrorInfo {
    /// `errorCode` (`HD_SUCCESS` when there is none).
    pub error_code: c_uint,
    /// `internalErrorCode`: the driver's own.
    pub internal_error_code: c_int,
    /// `hHD`: the device it concerns.
    pub hhd: c_uint,
}

/// An HD scheduler callback: `HDCallbackCode (*)(void *pUserData)`.
pub type HdCallback = unsafe extern "C" fn(*mut c_void) -> c_uint;

/// The default library name, found on the loader's path: `libHD.so`.
pub const DEFAULT_LIBRARY: &str = "libHD.so";

/// The functions of the HD API this backend calls, looked up in a library opened at run
/// time. Dropping it closes the library: only once the scheduler is stopped.
#[derive(Debug)]
pub struct HdApi {
    handle: *mut c_void,
    path: PathBuf,
    init_device: unsafe extern "C" fn(*const c_char) -> c_uint,
    disable_device: unsafe extern "C" fn(c_uint),
    enable: unsafe extern "C" fn(c_uint),
    begin_frame: unsafe extern "C" fn(c_uint),
    end_frame: unsafe extern "C" fn(c_uint),
    get_doublev: unsafe extern "C" fn(c_uint, *mut f64),
    set_doublev: unsafe extern "C" fn(c_uint, *const f64),
    get_error: unsafe extern "C" fn() -> HdErrorInfo,
    start_scheduler: unsafe extern "C" fn(),
    stop_scheduler: unsafe extern "C" fn(),
    schedule_asynchronous: unsafe extern "C" fn(HdCallback, *mut c_void, c_ushort) -> c_ulong,
    unschedule: unsafe extern "C" fn(c_ulong),
}

// SAFETY: the HD API is called from the thread that owns the run and from HD's scheduler
// thread, as OpenHaptics documents; the handle is only closed on drop.
unsafe impl Send for HdApi {}
// SAFETY: as above; the struct holds only function pointers and the library handle.
unsafe impl Sync for HdApi {}

impl HdApi {
    /// Open the library at `path` (a bare name is searched on the loader's path, as
    /// [`DEFAULT_LIBRARY`]) and look up every function used. An [`Error::Config`] for
    /// `"hd_library"` if it cannot be opened or lacks one of them.
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        let text = path.display().to_string();
        let c = CString::new(path.as_os_str().as_encoded_bytes())
            .map_err(|_| Error::config("hd_library", &text, "holds a NUL byte"))?;
        // SAFETY: `c` is a NUL-terminated path; the flags are valid.
        let handle = unsafe { libc::dlopen(c.as_ptr(), libc::RTLD_NOW | libc::RTLD_LOCAL) };
        if handle.is_null() {
            return Err(Error::config("hd_library", &text, dl_error()));
        }
        let sym = |name: &str| -> Result<*mut c_void> {
            let n = CString::new(name).unwrap_or_default();
            // SAFETY: `handle` is a live library handle and `n` a NUL-terminated name.
            let p = unsafe { libc::dlsym(handle, n.as_ptr()) };
            if p.is_null() {
                Err(Error::config(
                    "hd_library",
                    &text,
                    format!("has no symbol {name}: not the OpenHaptics HD library"),
                ))
            } else {
                Ok(p)
            }
        };
        macro_rules! f {
            ($name:literal, $ty:ty) => {{
                let p = match sym($name) {
                    Ok(p) => p,
                    Err(e) => {
                        // SAFETY: the handle came from dlopen and nothing of it is kept.
                        unsafe { libc::dlclose(handle) };
                        return Err(e);
                    }
                };
                // SAFETY: the symbol is the HD function of that name, whose C signature
                // (HD/hd.h, HD/hdScheduler.h) the field's type transcribes.
                unsafe { core::mem::transmute::<*mut c_void, $ty>(p) }
            }};
        }
        Ok(Self {
            handle,
            path,
            init_device: f!(
                "hdInitDevice",
                unsafe extern "C" fn(*const c_char) -> c_uint
            ),
            disable_device: f!("hdDisableDevice", unsafe extern "C" fn(c_uint)),
            enable: f!("hdEnable", unsafe extern "C" fn(c_uint)),
            begin_frame: f!("hdBeginFrame", unsafe extern "C" fn(c_uint)),
            end_frame: f!("hdEndFrame", unsafe extern "C" fn(c_uint)),
            get_doublev: f!("hdGetDoublev", unsafe extern "C" fn(c_uint, *mut f64)),
            set_doublev: f!("hdSetDoublev", unsafe extern "C" fn(c_uint, *const f64)),
            get_error: f!("hdGetError", unsafe extern "C" fn() -> HdErrorInfo),
            start_scheduler: f!("hdStartScheduler", unsafe extern "C" fn()),
            stop_scheduler: f!("hdStopScheduler", unsafe extern "C" fn()),
            schedule_asynchronous: f!(
                "hdScheduleAsynchronous",
                unsafe extern "C" fn(HdCallback, *mut c_void, c_ushort) -> c_ulong
            ),
            unschedule: f!("hdUnschedule", unsafe extern "C" fn(c_ulong)),
        })
    }

    /// The library's path, as given.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The first error on HD's error stack, if any (the stack is then emptied).
    pub fn error(&self) -> Option<HdErrorInfo> {
        let mut first = None;
        // The stack is short; a driver that never empties it is not waited on.
        for _ in 0..16 {
            // SAFETY: hdGetError takes nothing and returns the struct by value.
            let e = unsafe { (self.get_error)() };
            if e.error_code == hd::SUCCESS {
                break;
            }
            first.get_or_insert(e);
        }
        first
    }
}

impl Drop for HdApi {
    fn drop(&mut self) {
        // SAFETY: the handle came from dlopen; no function of it runs any more (the
        // scheduler was stopped by the run that owned it).
        unsafe {
            libc::dlclose(self.handle);
        }
    }
}

fn dl_error() -> String {
    // SAFETY: dlerror returns NULL or a NUL-terminated string owned by the loader.
    let p = unsafe { libc::dlerror() };
    if p.is_null() {
        "cannot be opened".to_string()
    } else {
        // SAFETY: non-null, NUL-terminated, valid until the next dl call.
        unsafe { std::ffi::CStr::from_ptr(p) }
            .to_string_lossy()
            .into_owned()
    }
}

/// Joint 1 of an HD device as a [`Backend`]: [`Backend::read`] opens the servo frame and
/// reads the joint angles, [`Backend::write`] sets the joint torques and closes it. Each
/// checks `hdGetError`; the first error is kept ([`HdJoint::error`]) and the motor gets
/// no torque from then on. Used from inside HD's servo callback only.
#[derive(Debug)]
pub struct HdJoint {
    api: std::sync::Arc<HdApi>,
    hhd: c_uint,
    in_frame: bool,
    released: bool,
    error: Option<HdErrorInfo>,
}

impl HdJoint {
    /// The first HD error seen, if any.
    pub fn error(&self) -> Option<HdErrorInfo> {
        self.error
    }

    fn check(&mut self) {
        if self.error.is_none() {
            self.error = self.api.error();
        }
    }
}

impl Backend for HdJoint {
    fn read(&mut self, _t: f64) -> f64 {
        let mut q = [f64::NAN; 3];
        // SAFETY: inside the servo callback, on the device initialised; `q` holds the
        // three doubles HD_CURRENT_JOINT_ANGLES writes.
        unsafe {
            (self.api.begin_frame)(self.hhd);
            (self.api.get_doublev)(hd::CURRENT_JOINT_ANGLES, q.as_mut_ptr());
        }
        self.in_frame = true;
        self.check();
        if self.error.is_some() {
            f64::NAN
        } else {
            q[0]
        }
    }

    fn write(&mut self, _t: f64, torque: f64) -> f64 {
        let u = if self.released || self.error.is_some() || !torque.is_finite() {
            0.0
        } else {
            torque
        };
        let t = [u * 1e3, 0.0, 0.0];
        // SAFETY: as in `read`; `t` holds the three doubles HD_CURRENT_JOINT_TORQUE takes
        // (mN·m).
        unsafe {
            if !self.in_frame {
                (self.api.begin_frame)(self.hhd);
            }
            (self.api.set_doublev)(hd::CURRENT_JOINT_TORQUE, t.as_ptr());
            (self.api.end_frame)(self.hhd);
        }
        self.in_frame = false;
        self.check();
        u
    }

    fn release(&mut self) {
        self.released = true;
    }

    fn name(&self) -> &'static str {
        "openhaptics"
    }
}

/// How the `openhaptics` backend is set up.
#[derive(Debug, Clone, PartialEq)]
pub struct HdSettings {
    /// The HD library to load ([`DEFAULT_LIBRARY`] by default).
    pub library: PathBuf,
    /// Longest wait, s, beyond the run's own length, for the scheduler to finish the
    /// servo loop before the run is abandoned (10 s by default).
    pub grace: f64,
}

impl Default for HdSettings {
    fn default() -> Self {
        Self {
            library: PathBuf::from(DEFAULT_LIBRARY),
            grace: 10.0,
        }
    }
}

/// What the servo callback owns while the scheduler runs.
struct Servo<'a, S: NodeSide>
where
    S::Tx: Wire,
    S::Rx: Wire,
{
    node: Node<S, HdJoint>,
    stats: LoopStats,
    k: u64,
    epoch: Option<u64>,
    last_wake: u64,
    dt_ns: u64,
    stop: &'a AtomicBool,
    done: &'a AtomicBool,
    /// The tick of the first device error.
    failed_at: Option<u64>,
}

/// The servo callback: one [`Node::tick`] per call; `HD_CALLBACK_DONE` once the node is
/// done. A panic (none is expected) ends the loop instead of crossing into C.
unsafe extern "C" fn servo_callback<S: NodeSide>(data: *mut c_void) -> c_uint
where
    S::Tx: Wire,
    S::Rx: Wire,
    Limited<S::Ctl>: Controller<S>,
{
    // SAFETY: `data` is the `Servo` that `run_side_hd` scheduled, alive and touched by
    // no one else until the scheduler is stopped.
    let servo = unsafe { &mut *data.cast::<Servo<'_, S>>() };
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| servo.step()));
    match r {
        Ok(Flow::Continue) => hd::CALLBACK_CONTINUE,
        _ => {
            servo.done.store(true, Ordering::Release);
            hd::CALLBACK_DONE
        }
    }
}

impl<S: NodeSide> Servo<'_, S>
where
    S::Tx: Wire,
    S::Rx: Wire,
    Limited<S::Ctl>: Controller<S>,
{
    fn step(&mut self) -> Flow {
        let wake = monotonic_ns();
        let epoch = *self.epoch.get_or_insert(wake);
        if self.k > 0 {
            self.stats
                .period
                .record(wake.saturating_sub(self.last_wake));
        }
        self.last_wake = wake;
        // A device error stops the side from the tick after it was seen (on that tick the
        // reading was NaN and no torque was applied).
        let stop = self.stop.load(Ordering::Relaxed) || self.failed_at.is_some();
        let now = wake.saturating_sub(epoch) as f64 / 1e9;
        let flow = self.node.tick(self.k, now, stop);
        if self.failed_at.is_none() && self.node.backend().error().is_some() {
            self.failed_at = Some(self.k);
        }
        let end = monotonic_ns();
        let took = end.saturating_sub(wake);
        self.stats.step_max_us = self.stats.step_max_us.max(took as f64 / 1e3);
        if took > self.dt_ns {
            self.stats.deadline_misses += 1;
        }
        self.stats.ticks += 1;
        self.k += 1;
        flow
    }
}

/// Run side `S` of `s` on joint 1 of the HD device, its controller stepped in HD's servo
/// callback (see the module documentation), over the link of `node` under `key`, until
/// the run and its ramp are done or `stop` is set. Errors: the library's
/// ([`HdApi::load`], `"hd_library"`); `"dt"` unless it is 1 ms; the device's
/// (`hdInitDevice`, `hdEnable`, `hdScheduleAsynchronous`, `hdStartScheduler` failing, or
/// the scheduler not finishing the loop: an [`Error::Config`] for `"device"` naming the HD
/// error); the node's ([`Node::new`]). An HD error during the run is the log's fault
/// ([`Safety::Device`]). The device is disabled on every path after it was initialised.
pub fn run_side_hd<S: NodeSide>(
    s: &SystemSettings,
    node: &NodeSettings,
    key: Option<Key>,
    hd_settings: &HdSettings,
    stop: &AtomicBool,
) -> Result<NodeLog>
where
    S::Tx: Wire,
    S::Rx: Wire,
    Limited<S::Ctl>: Controller<S>,
{
    if (s.dt - 1e-3).abs() > 1e-12 {
        return Err(Error::config(
            "dt",
            s.dt,
            "the openhaptics backend runs at HD's servo rate: dt must be 0.001 s",
        ));
    }
    crate::validate::positive("grace", hd_settings.grace)?;
    if !S::sensor(s).is_empty() {
        // Injected faults are the simulated joint's: refused, not silently dropped.
        return Err(Error::config(
            format!("{}_device.fault", S::NAME),
            "set",
            "a sensor fault is injected only into the simulated device (device = sim); \
             the openhaptics backend reads the real encoder",
        ));
    }
    loop_settings(s, node).validate()?;
    let api = std::sync::Arc::new(HdApi::load(&hd_settings.library)?);
    let device_error = |what: &str, e: Option<HdErrorInfo>| {
        let why = e.map_or_else(
            || format!("{what} failed"),
            |e| {
                format!(
                    "{what} failed: {} (0x{:03x}, internal code {})",
                    error_name(e.error_code),
                    e.error_code,
                    e.internal_error_code
                )
            },
        );
        Error::config("device", "openhaptics", why)
    };
    // HD_DEFAULT_DEVICE is a null name.
    // SAFETY: a null name asks for the default device.
    let hhd = unsafe { (api.init_device)(core::ptr::null()) };
    let e = api.error();
    if hhd == hd::INVALID_HANDLE || e.is_some() {
        if hhd != hd::INVALID_HANDLE {
            // SAFETY: the handle hdInitDevice returned.
            unsafe { (api.disable_device)(hhd) };
        }
        return Err(device_error("hdInitDevice", e));
    }
    let disable = |api: &HdApi| {
        // SAFETY: the handle hdInitDevice returned; the scheduler is not running.
        unsafe { (api.disable_device)(hhd) };
    };
    // SAFETY: a valid capability of the current device.
    unsafe { (api.enable)(hd::FORCE_OUTPUT) };
    if let Some(e) = api.error() {
        disable(&api);
        return Err(device_error("hdEnable(HD_FORCE_OUTPUT)", Some(e)));
    }
    let joint = HdJoint {
        api: api.clone(),
        hhd,
        in_frame: false,
        released: false,
        error: None,
    };
    let built = Node::<S, HdJoint>::new(s, node, key, joint);
    let n = match built {
        Ok(n) => n,
        Err(e) => {
            disable(&api);
            return Err(e);
        }
    };
    let max_ticks = n.max_ticks();
    let done = AtomicBool::new(false);
    let mut servo = Box::new(Servo::<S> {
        node: n,
        stats: LoopStats::new(),
        k: 0,
        epoch: None,
        last_wake: 0,
        dt_ns: (s.dt * 1e9).round() as u64,
        stop,
        done: &done,
        failed_at: None,
    });
    let data: *mut Servo<'_, S> = &mut *servo;
    // SAFETY: `servo_callback::<S>` takes the `Servo<S>` that `data` points to, which outlives the
    // scheduler (stopped below before `servo` is touched again or dropped).
    let handle = unsafe {
        (api.schedule_asynchronous)(servo_callback::<S>, data.cast(), hd::MAX_SCHEDULER_PRIORITY)
    };
    let scheduled = api.error();
    if scheduled.is_none() {
        // SAFETY: starts HD's scheduler thread, which calls the callback.
        unsafe { (api.start_scheduler)() };
    }
    let started = if scheduled.is_some() {
        Err(device_error("hdScheduleAsynchronous", scheduled))
    } else {
        api.error()
            .map_or(Ok(()), |e| Err(device_error("hdStartScheduler", Some(e))))
    };
    let mut finished = false;
    if started.is_ok() {
        let limit = Duration::from_secs_f64(max_ticks as f64 * s.dt + hd_settings.grace);
        let t0 = Instant::now();
        while t0.elapsed() < limit {
            if done.load(Ordering::Acquire) {
                finished = true;
                break;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }
    if !finished {
        // SAFETY: the handle hdScheduleAsynchronous returned; removing a callback that is
        // no longer scheduled is harmless.
        unsafe { (api.unschedule)(handle) };
    }
    // SAFETY: stops the scheduler thread: no callback runs after it returns.
    unsafe { (api.stop_scheduler)() };
    disable(&api);
    started?;
    let servo = *servo;
    let failed_at = servo.failed_at;
    let device = servo.node.backend().error();
    let timing = servo.stats;
    let mut log = servo.node.finish(timing);
    if let Some(e) = device {
        if log.fault.is_none() {
            log.fault = Some((
                failed_at.unwrap_or(0),
                Error::Safety {
                    side: S::NAME,
                    why: Safety::Device {
                        code: e.error_code,
                        internal: e.internal_error_code,
                    },
                },
            ));
        }
        return Ok(log);
    }
    if !finished {
        return Err(Error::config(
            "device",
            "openhaptics",
            format!(
                "the HD scheduler did not finish the servo loop ({} of {max_ticks} ticks run)",
                log.stats.timing.ticks
            ),
        ));
    }
    Ok(log)
}
