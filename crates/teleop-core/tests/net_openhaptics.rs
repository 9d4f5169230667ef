//! The `openhaptics` backend against a fake HD library (`tests/fake_hd.c`, compiled here
//! with the C compiler into a temporary directory): the controller, stepped in the fake
//! scheduler's servo callback, reads the simulated joint and writes its torques; an HD
//! error becomes a typed device fault; a device that cannot be opened, a typed
//! configuration error; the device is released on every path. Skipped (passing) when no
//! C compiler is found. The link is to 127.0.0.1 only, to a port nobody answers on.

use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};

use teleop_core::control::link::{MasterSide, SlaveSide};
use teleop_core::error::Safety;
use teleop_core::net::node::{NodeLog, NodeSettings};
use teleop_core::net::openhaptics::{run_side_hd, HdSettings};
use teleop_core::sim::scenarios::paper_tuned;
use teleop_core::sim::system::{SensorFault, SensorFaultKind};
use teleop_core::Error;

fn compiler() -> Option<String> {
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".to_string());
    let ok = Command::new(&cc)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    ok.then_some(cc)
}

/// A fresh directory for one test's library and log.
fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("teleop-fake-hd-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The fake library built in `dir` with `defines`, and its log's path; `None` without a
/// C compiler.
fn fake_hd(dir: &Path, defines: &[&str]) -> Option<(PathBuf, PathBuf)> {
    let Some(cc) = compiler() else {
        eprintln!("no C compiler: the openhaptics test is skipped");
        return None;
    };
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fake_hd.c");
    let (lib, log) = (dir.join("libHD.so"), dir.join("fake_hd.log"));
    let mut cmd = Command::new(cc);
    cmd.args(["-shared", "-fPIC", "-O1", "-o"])
        .arg(&lib)
        .arg(&src)
        .arg(format!("-DLOG_PATH=\"{}\"", log.display()));
    for d in defines {
        cmd.arg(format!("-D{d}"));
    }
    cmd.args(["-lpthread", "-lm"]);
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    Some((lib, log))
}

/// The fake's record: (q, torque in mN·m) per servo tick, and its closing line.
fn record(log: &Path) -> (Vec<(f64, f64)>, String) {
    let text = std::fs::read_to_string(log).expect("the device was disabled (its log written)");
    let mut rows = Vec::new();
    let mut end = String::new();
    for line in text.lines() {
        if line.starts_with("end ") {
            end = line.to_string();
        } else {
            let mut it = line.split(' ').map(|v| v.parse::<f64>().unwrap());
            rows.push((it.next().unwrap(), it.next().unwrap()));
        }
    }
    (rows, end)
}

fn column<'a>(log: &'a NodeLog, name: &str) -> &'a [f64] {
    let i = log.names.iter().position(|n| *n == name).unwrap();
    &log.columns[i]
}

/// The master of paper_tuned for `duration` s on the library `lib`, talking to a port on
/// 127.0.0.1 that nobody answers; `stop` its stop flag.
fn run_master(lib: &Path, duration: f64, stop: &AtomicBool) -> teleop_core::Result<NodeLog> {
    let mut s = paper_tuned(0);
    s.duration = duration;
    let quiet = UdpSocket::bind("127.0.0.1:0").unwrap();
    let node = NodeSettings::new("127.0.0.1:0".parse().unwrap(), quiet.local_addr().unwrap());
    let hd = HdSettings {
        library: lib.to_path_buf(),
        ..HdSettings::default()
    };
    run_side_hd::<MasterSide>(&s, &node, None, &hd, stop)
}

#[test]
fn the_servo_loop_reads_the_encoder_and_writes_the_torques() {
    let dir = scratch("run");
    let Some((lib, path)) = fake_hd(&dir, &[]) else {
        return;
    };
    let never = AtomicBool::new(false);
    let log = run_master(&lib, 1.0, &never).unwrap();
    assert_eq!(log.stats.backend, "openhaptics");
    assert!(log.fault.is_none(), "{:?}", log.fault);
    assert_eq!(log.stats.ticks_recorded, 1000);
    // The run and the ramp after it, one servo tick each, at about 1 kHz.
    assert_eq!(log.stats.timing.ticks, 1100);
    let median = log.stats.timing.period.quantile_us(0.5).unwrap();
    assert!((700.0..1500.0).contains(&median), "{median}");
    let (rows, end) = record(&path);
    assert_eq!(rows.len(), 1100);
    assert!(end.contains("ticks=1100"), "{end}");
    assert!(
        end.contains("enabled=1") && end.contains("disabled=1"),
        "{end}"
    );
    assert!(end.contains("frames_open=0"), "{end}");
    // Every reading reached the controller, which tracks it; every torque applied was
    // set, in mN·m.
    let (y, q_hat, t_m) = (
        column(&log, "q_m_meas"),
        column(&log, "q_m_hat"),
        column(&log, "t_m"),
    );
    let mut moved = 0.0f64;
    for k in 0..1000 {
        assert_eq!(y[k], rows[k].0, "{k}");
        assert_eq!(t_m[k] * 1e3, rows[k].1, "{k}");
        assert!((q_hat[k] - y[k]).abs() < 0.01, "{k}: {} {}", q_hat[k], y[k]);
        moved = moved.max(y[k].abs());
    }
    assert!(moved > 0.01, "{moved}");
    assert!(t_m.iter().any(|&t| t != 0.0));
    // Nobody answers: the master goes to its safe state after t_max, and says so.
    assert!(
        log.events.iter().any(|e| e.what == "safe:silence"),
        "{:?}",
        log.events
    );
    // Its packets went out through the emulated channel.
    let ch = log.stats.channel.unwrap();
    assert!(ch.sent >= 1000 && log.stats.tx.packets_tx > 50, "{ch:?}");
}

#[test]
fn an_hd_error_is_a_typed_device_fault_and_the_motor_is_off() {
    let dir = scratch("error");
    let Some((lib, path)) = fake_hd(&dir, &["ERROR_AT=300", "ERROR_CODE=0x0302"]) else {
        return;
    };
    let never = AtomicBool::new(false);
    let log = run_master(&lib, 1.0, &never).unwrap();
    let (tick, e) = log.fault.clone().expect("a device fault");
    assert_eq!(tick, 300);
    assert_eq!(
        e,
        Error::Safety {
            side: "master",
            why: Safety::Device {
                code: 0x302,
                internal: -7
            }
        }
    );
    assert!(e.to_string().contains("HD_COMM_ERROR"), "{e}");
    // Stopped from the next tick: the ramp, then the device released.
    assert_eq!(log.stats.stop_tick, Some(301));
    let (rows, end) = record(&path);
    assert_eq!(rows.len(), 401);
    assert!(end.contains("disabled=1"), "{end}");
    assert!(rows[300..].iter().all(|&(_, t)| t == 0.0));
    assert!(column(&log, "q_m_meas")[300].is_nan());
}

#[test]
fn a_stop_request_ramps_down_and_releases_the_device() {
    let dir = scratch("stop");
    let Some((lib, path)) = fake_hd(&dir, &[]) else {
        return;
    };
    let stop = AtomicBool::new(false);
    let log = std::thread::scope(|scope| {
        scope.spawn(|| {
            std::thread::sleep(std::time::Duration::from_millis(300));
            stop.store(true, Ordering::Relaxed);
        });
        run_master(&lib, 5.0, &stop).unwrap()
    });
    let k = log.stats.stop_tick.expect("stopped");
    assert!((100..2000).contains(&k), "{k}");
    assert_eq!(log.stats.timing.ticks, k + 100);
    let (rows, end) = record(&path);
    assert_eq!(rows.len() as u64, k + 100);
    assert!(
        end.contains("disabled=1") && end.contains("frames_open=0"),
        "{end}"
    );
}

#[test]
fn a_device_or_library_that_cannot_be_opened_is_a_config_error() {
    let dir = scratch("init");
    let Some((lib, path)) = fake_hd(&dir, &["INIT_FAIL=1"]) else {
        return;
    };
    let never = AtomicBool::new(false);
    match run_master(&lib, 1.0, &never) {
        Err(Error::Config { field, reason, .. }) => {
            assert_eq!(field, "device");
            assert!(reason.contains("hdInitDevice") && reason.contains("HD_DEVICE_FAULT"));
        }
        other => panic!("{other:?}"),
    }
    // Never initialised: never disabled either (no log).
    assert!(!path.exists());
    match run_master(&dir.join("missing.so"), 1.0, &never) {
        Err(Error::Config { field, .. }) => assert_eq!(field, "hd_library"),
        other => panic!("{other:?}"),
    }
    // A shared library without the HD functions.
    let empty = dir.join("empty.c");
    std::fs::write(&empty, "int nothing_here(void) { return 0; }\n").unwrap();
    let so = dir.join("libempty.so");
    let ok = Command::new(compiler().unwrap())
        .args(["-shared", "-fPIC", "-o"])
        .arg(&so)
        .arg(&empty)
        .status()
        .unwrap();
    assert!(ok.success());
    match run_master(&so, 1.0, &never) {
        Err(Error::Config { field, reason, .. }) => {
            assert_eq!(field, "hd_library");
            assert!(reason.contains("hdInitDevice"), "{reason}");
        }
        other => panic!("{other:?}"),
    }
    // dt other than HD's 1 ms.
    let mut s = paper_tuned(0);
    s.dt = 2e-3;
    let node = NodeSettings::new(
        "127.0.0.1:0".parse().unwrap(),
        "127.0.0.1:9".parse().unwrap(),
    );
    let hd = HdSettings {
        library: lib,
        ..HdSettings::default()
    };
    match run_side_hd::<MasterSide>(&s, &node, None, &hd, &never) {
        Err(Error::Config { field, .. }) => assert_eq!(field, "dt"),
        other => panic!("{other:?}"),
    }
    // A sensor fault, which only a simulated joint injects: refused, not dropped (before
    // the library is opened).
    let mut s = paper_tuned(0);
    s.slave_sensor = vec![SensorFault {
        start: 1.0,
        end: 2.0,
        kind: SensorFaultKind::Nan,
    }];
    match run_side_hd::<SlaveSide>(&s, &node, None, &hd, &never) {
        Err(Error::Config { field, reason, .. }) => {
            assert_eq!(field, "slave_device.fault");
            assert!(reason.contains("simulated device"), "{reason}");
        }
        other => panic!("{other:?}"),
    }
}
