//! The driver shared by `gradeflow bench ipc` and `gradeflow bench peers`: per size, the
//! transports take turns for `rounds` rounds with new processes each turn; each
//! transport's samples are pooled over the rounds into one row, then ratios are printed.
//!
//! On a small VM where a process pair lands on the vCPUs moves its p50 by up to 2× from
//! one start to the next; pooled over many starts, neither that nor a slow minute decides
//! a figure.

use crate::bench::{Peers, Transport, WARMUP, measure};
use anyhow::{Context, Result, bail};
use gradeflow_bench_protocol::{PeerParams, Role};
use serde::Serialize;
use std::path::Path;

/// One row: a transport at one size.
#[derive(Serialize)]
pub struct Record {
    transport: &'static str,
    bytes: usize,
    /// The sender's pause before each timed message.
    pause_us: u64,
    p50_us: f64,
    p99_us: f64,
    max_us: f64,
    msgs_per_s: f64,
    /// Messages that never arrived, over all rounds.
    lost: u64,
    /// Messages sent, over all rounds.
    sent: u64,
}

/// What a table run measures.
pub struct Plan<'a> {
    /// The command, for the title line.
    pub title: &'a str,
    pub sizes: &'a [usize],
    pub transports: &'a [Transport],
    /// Timed messages per size and transport, over all rounds.
    pub count: u64,
    pub rounds: u64,
    /// The sender's pause before each timed message, at every size.
    pub pause_us: u64,
    pub json: Option<&'a Path>,
}

/// Run the plan, print the table and ratios, write the JSON records.
pub fn run(plan: &Plan, peers: &Peers) -> Result<()> {
    let dir = crate::bench::tempdir()?;
    println!(
        "gradeflow bench {} — {}; load average at start {}",
        plan.title,
        crate::bench::machine(),
        load()
    );
    let per_round = plan.count.div_ceil(plan.rounds);
    println!(
        "wake-up: {:?}; {} timed messages per size and transport after warm-up, {} µs before each at every size, in {} interleaved rounds\n",
        peers.wake,
        per_round * plan.rounds,
        plan.pause_us,
        plan.rounds
    );
    println!(
        "{:<14} {:>10} {:>9} {:>9} {:>9} {:>11}",
        "transport", "bytes", "p50_us", "p99_us", "max_us", "msgs_per_s"
    );
    let mut records = vec![];
    for &bytes in plan.sizes {
        let p = turn(bytes, per_round, plan.pause_us);
        let mut pooled: Vec<Pool> = vec![Default::default(); plan.transports.len()];
        for round in 0..plan.rounds {
            for (i, &t) in plan.transports.iter().enumerate() {
                let tag = format!("{}-{}-{bytes}-{round}", std::process::id(), t.name());
                let result = measure(t, &p, peers, &dir, &tag)
                    .with_context(|| format!("{} at {bytes} bytes", t.name()))?;
                pooled[i].lat.extend(result.latencies_ns);
                pooled[i].bursts.push(result.burst_msgs_per_s);
                pooled[i].lost += result.lost;
                pooled[i].sent += p.total();
            }
        }
        for (&t, pool) in plan.transports.iter().zip(pooled) {
            let r = record(t, &p, pool)?;
            println!(
                "{:<14} {:>10} {:>9.1} {:>9.1} {:>9.1} {:>11.0}",
                r.transport, r.bytes, r.p50_us, r.p99_us, r.max_us, r.msgs_per_s
            );
            if r.lost > 0 {
                println!(
                    "{:>14} {} lost {} of {} messages",
                    "", r.transport, r.lost, r.sent
                );
            }
            records.push(r);
        }
        print_ratios(&records, bytes);
    }
    println!("\nload average at end {}", load());
    let _ = std::fs::remove_dir_all(&dir);
    if let Some(path) = plan.json {
        std::fs::write(path, serde_json::to_string_pretty(&records)?)
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}

/// The receiver's side of one turn of `count` timed messages of `bytes`, each after
/// `pause_us`.
fn turn(bytes: usize, count: u64, pause_us: u64) -> PeerParams {
    PeerParams {
        role: Role::Rx,
        bytes,
        count,
        warmup: WARMUP,
        period_us: pause_us,
        burst: (256 * 1024 * 1024 / bytes as u64).clamp(32, 2000),
    }
}

/// `/proc/loadavg`'s three averages: what else the machine was doing.
fn load() -> String {
    let text = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    text.split_whitespace()
        .take(3)
        .collect::<Vec<_>>()
        .join(" ")
}

/// The ratios of one size, where both transports of a pair ran.
fn print_ratios(records: &[Record], bytes: usize) {
    let p50 = |t: Transport| {
        records
            .iter()
            .find(|r| r.bytes == bytes && r.transport == t.name())
            .map(|r| r.p50_us)
    };
    // (numerator, denominator, label, decimals)
    let pairs = [
        (Transport::Sdk, Transport::Raw, "sdk/raw", 2),
        (Transport::Uds, Transport::Sdk, "socket/sdk", 1),
        (Transport::Python, Transport::Sdk, "python/sdk", 2),
        (
            Transport::DoraPython,
            Transport::Python,
            "dora-python/python",
            1,
        ),
        (Transport::DoraRust, Transport::Sdk, "dora-rust/sdk", 1),
        (Transport::ZenohShm, Transport::Sdk, "zenoh-shm/sdk", 2),
    ];
    let parts: Vec<String> = pairs
        .iter()
        .filter_map(|&(a, b, label, decimals)| {
            let (a, b) = (p50(a)?, p50(b)?);
            Some(format!("{label} p50 = {:.*}×", decimals, a / b))
        })
        .collect();
    if !parts.is_empty() {
        println!("{:>14} {}", "", parts.join(", "));
    }
}

/// One transport's turns at one size, pooled.
#[derive(Clone, Default)]
struct Pool {
    lat: Vec<u64>,
    bursts: Vec<f64>,
    lost: u64,
    sent: u64,
}

/// Latency quantiles of the pooled samples; throughput is the median round's burst.
fn record(t: Transport, p: &PeerParams, pool: Pool) -> Result<Record> {
    let bytes = p.bytes;
    let Pool {
        mut lat,
        mut bursts,
        lost,
        sent,
    } = pool;
    if lat.is_empty() {
        bail!("{} at {bytes} bytes: no messages received", t.name());
    }
    lat.sort_unstable();
    bursts.sort_by(f64::total_cmp);
    let q = |quantile: f64| lat[((lat.len() - 1) as f64 * quantile).round() as usize] as f64 / 1e3;
    Ok(Record {
        transport: t.name(),
        bytes,
        pause_us: p.period_us,
        p50_us: q(0.50),
        p99_us: q(0.99),
        max_us: *lat.last().expect("non-empty") as f64 / 1e3,
        msgs_per_s: bursts[bursts.len() / 2],
        lost,
        sent,
    })
}
