//! Latency histogram of the master + slave tick (`paper_tuned`'s controllers):
//! `cargo bench -p teleop-core --bench histogram [-- TICKS]` (default 10⁶) prints p50,
//! p99, p99.9 and max. Each tick is timed with `Instant` around the two `step` calls
//! (the timer's own ~20–40 ns are included). Also the target of the instruction-count
//! profile: `TELEOP_PROFILE=1` skips the timing, `TELEOP_PROFILE=system` runs the whole
//! simulated system's tick instead (see docs/performance.md).

#[path = "exchange.rs"]
mod exchange;

use std::hint::black_box;
use std::time::Instant;

use exchange::Exchange;
use teleop_core::control::link::Controller;

fn main() {
    let ticks: usize = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(1_000_000);
    let profile = std::env::var_os("TELEOP_PROFILE").is_some();
    if std::env::var("TELEOP_PROFILE").as_deref() == Ok("system") {
        // The whole simulated system instead (plants, channel, log record).
        let mut s = teleop_core::sim::scenarios::paper_tuned(0);
        s.duration = 1e6;
        let mut sys = teleop_core::sim::system::System::new(&s).unwrap();
        for _ in 0..ticks {
            black_box(sys.tick().unwrap());
        }
        println!("profiled {ticks} system ticks");
        return;
    }
    // `TELEOP_CONSTANT_DELAY=1`: a packet every tick (the VIM's worst case).
    let mut x = if std::env::var_os("TELEOP_CONSTANT_DELAY").is_some() {
        Exchange::constant()
    } else {
        Exchange::new()
    };
    for _ in 0..2000 {
        x.tick();
    }
    if profile {
        for _ in 0..ticks {
            x.tick();
        }
        println!("profiled {ticks} ticks");
        return;
    }
    let mut ns = Vec::with_capacity(ticks);
    for _ in 0..ticks {
        let (y_m, y_s, pm, ps) = x.inputs();
        let t0 = Instant::now();
        let (_, f) = black_box(x.master.step(y_m, pm.as_ref()).unwrap());
        let (_, b) = black_box(x.slave.step(y_s, ps.as_ref()).unwrap());
        let dt = t0.elapsed();
        ns.push(dt.as_nanos() as u64);
        x.sent(f, b);
    }
    ns.sort_unstable();
    let q = |p: f64| ns[((ns.len() as f64 - 1.0) * p).round() as usize];
    println!(
        "{{\"ticks\": {ticks}, \"p50_ns\": {}, \"p99_ns\": {}, \"p999_ns\": {}, \"max_ns\": {}, \"mean_ns\": {:.0}}}",
        q(0.5),
        q(0.99),
        q(0.999),
        ns[ns.len() - 1],
        ns.iter().sum::<u64>() as f64 / ns.len() as f64
    );
}
