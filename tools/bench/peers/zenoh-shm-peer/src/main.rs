//! Zenoh shared-memory pub/sub, either side of a `gradeflow bench peers` turn.
//!
//! Two peer-mode sessions on loopback, multicast scouting off: the receiver listens on
//! `--endpoint`, the sender connects to it. The sender allocates each message from its
//! SHM provider's pool, fills and stamps it in place and puts it (Reliable, congestion
//! control Block: the burst is lossless); only a handle crosses the TCP link. The
//! receiver's callback takes the time first, then reads the stamp from the shared buffer
//! without a copy, and reports on stderr any message that came copied instead.

use anyhow::{Context, Result, anyhow, bail};
use clap::Parser;
use gradeflow_bench_protocol::{
    Collector, PeerParams, PeerResult, Role, STAMP_LEN, fill_and_stamp, now_ns, read_stamp,
};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Mutex, mpsc};
use std::time::{Duration, Instant};
use zenoh::qos::{CongestionControl, Reliability};
use zenoh::shm::{BlockOn, GarbageCollect, ShmProviderBuilder};
use zenoh::{Config, Wait};

#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    params: PeerParams,
    /// The receiver's listen endpoint, which the sender connects to (`tcp/127.0.0.1:PORT`).
    #[arg(long)]
    endpoint: String,
    /// The key expression of the turn's messages.
    #[arg(long, default_value = "gradeflow-bench/peers")]
    key: String,
}

/// Messages the sender's pool holds: the sender blocks (never drops) once the receiver
/// holds them all.
const POOL_MESSAGES: usize = 16;
/// How long either side waits for the other before failing the turn.
const PATIENCE: Duration = Duration::from_secs(30);

fn main() -> Result<()> {
    let cli = Cli::parse();
    match cli.params.role {
        Role::Tx => tx(&cli),
        Role::Rx => rx(&cli)?.emit().map_err(Into::into),
    }
}

/// A peer-mode session on loopback that finds its peer only through `endpoint`.
fn session(endpoint: &str, role: Role) -> Result<zenoh::Session> {
    let mut config = Config::default();
    let set = |c: &mut Config, key: &str, value: &str| {
        c.insert_json5(key, value)
            .map_err(|e| anyhow!("zenoh config {key} = {value}: {e}"))
    };
    set(&mut config, "mode", r#""peer""#)?;
    set(&mut config, "scouting/multicast/enabled", "false")?;
    let endpoints = format!(r#"["{endpoint}"]"#);
    match role {
        Role::Rx => set(&mut config, "listen/endpoints", &endpoints)?,
        Role::Tx => {
            set(&mut config, "connect/endpoints", &endpoints)?;
            // The receiver may still be starting: retry every 10 ms, not zenoh's 1 s.
            set(
                &mut config,
                "connect/retry",
                "{ period_init_ms: 10, period_max_ms: 100 }",
            )?;
        }
    }
    zenoh::open(config)
        .wait()
        .map_err(|e| anyhow!("cannot open a zenoh session on {endpoint}: {e}"))
}

fn tx(cli: &Cli) -> Result<()> {
    let p = &cli.params;
    let session = session(&cli.endpoint, Role::Tx)?;
    let len = STAMP_LEN + p.bytes;
    let provider = ShmProviderBuilder::default_backend(POOL_MESSAGES * len.next_multiple_of(4096))
        .wait()
        .map_err(|e| anyhow!("cannot create the SHM provider: {e}"))?;
    let publisher = session
        .declare_publisher(cli.key.clone())
        .reliability(Reliability::Reliable)
        .congestion_control(CongestionControl::Block)
        // No batching: each message goes out at once, zenoh's latency setting.
        .express(true)
        .wait()
        .map_err(|e| anyhow!("cannot declare the publisher: {e}"))?;
    // The receiver's subscriber must be routed to before the first message.
    let deadline = Instant::now() + PATIENCE;
    while !publisher
        .matching_status()
        .wait()
        .is_ok_and(|m| m.matching())
    {
        if Instant::now() > deadline {
            bail!("no subscriber matched {} within {PATIENCE:?}", cli.key);
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    for (i, pause) in p.schedule() {
        if !pause.is_zero() {
            std::thread::sleep(pause);
        }
        let mut msg = provider
            .alloc(len)
            .with_policy::<BlockOn<GarbageCollect>>()
            .wait()
            .map_err(|e| anyhow!("SHM allocation of {len} bytes: {e}"))?;
        fill_and_stamp(&mut msg, i);
        publisher.put(msg).wait().map_err(|e| anyhow!("put: {e}"))?;
    }
    // Let the last messages leave before the session closes.
    session.close().wait().map_err(|e| anyhow!("close: {e}"))?;
    Ok(())
}

fn rx(cli: &Cli) -> Result<PeerResult> {
    // The callback outlives this frame in zenoh's eyes; the process ends with the turn.
    let p: &'static PeerParams = Box::leak(Box::new(cli.params.clone()));
    let session = session(&cli.endpoint, Role::Rx)?;
    // Taken by the callback that records the last message.
    let collector = Mutex::new(Some(Collector::new(p)));
    let (done, finished) = mpsc::sync_channel::<Result<PeerResult>>(1);
    let expected = STAMP_LEN + p.bytes;
    let copied: &'static AtomicU64 = Box::leak(Box::new(AtomicU64::new(0)));
    let on_sample = move |sample: zenoh::sample::Sample| {
        let now = now_ns();
        let payload = sample.payload();
        let verdict = (|| {
            // zenoh may fall back to sending a buffer's bytes (seen once in 16 MiB turns):
            // counted and reported, not hidden.
            if payload.as_shm().is_none() {
                copied.fetch_add(1, Ordering::Relaxed);
            }
            // One shared buffer: borrowed, not copied.
            let msg = payload.to_bytes();
            if msg.len() != expected {
                bail!("a message of {} bytes, expected {expected}", msg.len());
            }
            let (frame, sent) = read_stamp(&msg).context("unstamped message")?;
            let mut c = collector.lock().expect("not poisoned");
            let last = c.as_mut().is_some_and(|c| c.record(frame, sent, now));
            Ok(last.then(|| c.take().expect("present until the last").finish()))
        })();
        match verdict {
            Ok(None) => {}
            Ok(Some(result)) => drop(done.try_send(Ok(result))),
            Err(e) => drop(done.try_send(Err(e))),
        }
    };
    let _subscriber = session
        .declare_subscriber(cli.key.clone())
        .callback(on_sample)
        .wait()
        .map_err(|e| anyhow!("cannot declare the subscriber: {e}"))?;
    let result = finished
        .recv_timeout(PATIENCE + Duration::from_micros(2 * p.total() * p.period_us))
        .context("the sender's messages stopped coming")??;
    let copied = copied.load(Ordering::Relaxed);
    if copied > 0 {
        eprintln!(
            "zenoh-shm: {copied} of {} messages of {} bytes came copied, not in shared memory",
            p.total(),
            p.bytes
        );
    }
    Ok(result)
}
