//! Per-tick latency of the estimators, the controllers and the whole simulated system
//! (criterion, stable Rust): `cargo bench -p teleop-core --bench tick`.
//!
//! The controllers run in a closed exchange (`exchange.rs`): the master's and the slave's
//! step are timed alone with `iter_custom` (the exchange's own bookkeeping excluded), and
//! together.

#[path = "exchange.rs"]
mod exchange;

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, Criterion};
use exchange::Exchange;
use nalgebra::Vector1;
use teleop_core::control::link::Controller;
use teleop_core::estimation::delay_observer::{AnyDelayObserver, DelayObserverSettings};
use teleop_core::estimation::ieaob::{PhantomJoint1Ieaob, Side};
use teleop_core::model::PhantomJoint1;
use teleop_core::scenario::tuned_observers;
use teleop_core::sim::scenarios::paper_tuned;
use teleop_core::sim::system::System;

fn warm_exchange() -> Exchange {
    let mut x = Exchange::new();
    for _ in 0..2000 {
        x.tick();
    }
    x
}

fn ieaob(c: &mut Criterion) {
    // The slave's observer on the slave's own readings and torques of the exchange.
    let mut x = warm_exchange();
    let mut data = Vec::with_capacity(20_000);
    for _ in 0..20_000 {
        let (y_m, y_s, pm, ps) = x.inputs();
        let (_, f) = x.master.step(y_m, pm.as_ref()).unwrap();
        let (t, b) = x.slave.step(y_s, ps.as_ref()).unwrap();
        data.push((y_s, t));
        x.sent(f, b);
    }
    let mut o = PhantomJoint1Ieaob::new(
        PhantomJoint1::default(),
        Side::Slave,
        tuned_observers()[1].settings(Side::Slave, 1e-3),
    )
    .unwrap();
    let mut k = 0usize;
    c.bench_function("ieaob_step", |b| {
        b.iter(|| {
            let (y, u) = data[k % data.len()];
            k += 1;
            black_box(*o.step(&Vector1::new(y), &Vector1::new(u)).unwrap());
        })
    });
}

fn delay_observer(c: &mut Criterion) {
    let mut s = DelayObserverSettings::new(2);
    s.r = 1e-4;
    let mut o = AnyDelayObserver::new(&s).unwrap();
    let mut hist = [0.0_f64; 111];
    let mut k = 0usize;
    c.bench_function("delay_observer_step", |b| {
        b.iter(|| {
            k += 1;
            let u = 0.3 * (k as f64 * 2e-3).sin();
            let y = hist[k % hist.len()];
            hist[k % hist.len()] = u;
            black_box(o.step(u, y).unwrap());
        })
    });
}

/// `iters` ticks of the exchange, returning the time spent in `which` of them.
fn timed(x: &mut Exchange, iters: u64, which: u8) -> Duration {
    let mut total = Duration::ZERO;
    for _ in 0..iters {
        let (y_m, y_s, pm, ps) = x.inputs();
        let t0 = Instant::now();
        let (_, f) = black_box(x.master.step(y_m, pm.as_ref()).unwrap());
        let t1 = Instant::now();
        let (_, b) = black_box(x.slave.step(y_s, ps.as_ref()).unwrap());
        let t2 = Instant::now();
        total += match which {
            0 => t1 - t0,
            1 => t2 - t1,
            _ => t2 - t0,
        };
        x.sent(f, b);
    }
    total
}

fn controllers(c: &mut Criterion) {
    let mut group = c.benchmark_group("controllers");
    for (name, which) in [
        ("master_tick", 0),
        ("slave_tick", 1),
        ("master_plus_slave_tick", 2),
    ] {
        let mut x = warm_exchange();
        group.bench_function(name, |b| b.iter_custom(|iters| timed(&mut x, iters, which)));
    }
    group.finish();
}

fn system(c: &mut Criterion) {
    let mut s = paper_tuned(0);
    s.duration = 1e6;
    let mut sys = System::new(&s).unwrap();
    for _ in 0..1000 {
        sys.tick().unwrap();
    }
    c.bench_function("system_tick", |b| b.iter(|| black_box(sys.tick().unwrap())));
}

/// A small Monte-Carlo batch as `run_many_with` runs it: 4 seeds of `paper_tuned` cut to
/// 2 s, on one thread, nothing recorded, bare and scored. Per run of the full 18 s
/// scenario, multiply by 9; 10 000 of them on two cores: by 10 000 · 9 / (4 · 2).
fn batch(c: &mut Criterion) {
    use teleop_core::sim::score::ScoreSettings;
    use teleop_core::sim::system::{run_many_with, RunOptions};
    let settings: Vec<_> = (0..4)
        .map(|seed| {
            let mut s = paper_tuned(seed);
            s.duration = 2.0;
            s
        })
        .collect();
    let mut group = c.benchmark_group("batch_4x2s");
    group.sample_size(10);
    for (name, scores) in [("bare", None), ("scored", Some(ScoreSettings::default()))] {
        let options = RunOptions {
            record: false,
            scores,
        };
        group.bench_function(name, |b| {
            b.iter(|| black_box(run_many_with(&settings, 1, &options, &mut || false)))
        });
    }
    group.finish();
}

criterion_group!(benches, ieaob, delay_observer, controllers, system, batch);
criterion_main!(benches);
