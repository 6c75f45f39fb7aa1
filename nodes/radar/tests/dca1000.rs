//! Capture against a fake DCA1000 that is a real UDP sender on loopback.

use gradeflow_radar::dca1000::fake::{FakeDca1000, Faults, serve_control};
use gradeflow_radar::dca1000::{Assembler, CaptureStats, Control, Frame, bind_data_socket};
use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

const FRAME: usize = 64 * 3 * 4 * 512 * 2; // a GRT frame: int16 [64, 3, 4, 512]

fn frames(n: usize, seed: u64) -> Vec<Vec<u8>> {
    let mut x = seed | 1;
    (0..n)
        .map(|_| {
            (0..FRAME)
                .map(|_| {
                    x ^= x << 13;
                    x ^= x >> 7;
                    x ^= x << 17;
                    x as u8
                })
                .collect()
        })
        .collect()
}

/// Receive until the stream has been idle for 300 ms.
fn receive(socket: UdpSocket) -> (Vec<Frame>, CaptureStats, Duration) {
    let mut a = Assembler::new(FRAME);
    let mut out = vec![];
    let mut buf = vec![0u8; 65536];
    let mut first: Option<Instant> = None;
    let mut last = Instant::now();
    loop {
        match socket.recv(&mut buf) {
            Ok(n) => {
                let now = Instant::now();
                first.get_or_insert(now);
                last = now;
                a.push(&buf[..n], 0, |f| out.push(f));
            }
            Err(_) if first.is_some() && last.elapsed() > Duration::from_millis(300) => break,
            Err(_) if first.is_none() && last.elapsed() > Duration::from_secs(5) => break,
            Err(_) => {}
        }
    }
    let span = first.map_or(Duration::ZERO, |f| last - f);
    (out, a.stats, span)
}

fn run(
    n: usize,
    faults: Faults,
    rate_bps: Option<f64>,
) -> (
    Vec<Vec<u8>>,
    Vec<Frame>,
    CaptureStats,
    Duration,
    std::collections::BTreeSet<u64>,
) {
    let socket = bind_data_socket("127.0.0.1:0".parse().unwrap(), 16 << 20).unwrap();
    let addr = socket.local_addr().unwrap();
    let rx = std::thread::spawn(move || receive(socket));
    let data = frames(n, 42);
    let mut fake = FakeDca1000::new(addr, faults, rate_bps, 7).unwrap();
    let sent = fake.send_frames(data.iter().map(Vec::as_slice)).unwrap();
    let (got, stats, span) = rx.join().unwrap();
    (data, got, stats, span, sent.damaged_frames)
}

#[test]
fn faulty_stream_gives_only_exact_or_flagged_frames() {
    let faults = Faults {
        loss: 0.01,
        reorder: 0.01,
        duplicate: 0.02,
        truncate: 0.01,
    };
    let (data, got, stats, _, damaged) = run(30, faults, Some(400e6));
    assert!(
        !damaged.is_empty(),
        "the injector must have damaged something"
    );
    assert!(
        got.len() >= 29,
        "every frame index is emitted: {}",
        got.len()
    );
    for f in &got {
        let i = f.index as usize;
        if f.complete {
            assert_eq!(f.bytes, data[i], "frame {i} claims complete but differs");
        }
        assert_eq!(
            f.complete,
            !damaged.contains(&f.index),
            "frame {i}: complete={} damaged={}",
            f.complete,
            damaged.contains(&f.index)
        );
    }
    assert!(
        stats.out_of_order > 0 && stats.malformed + stats.lost_bytes > 0,
        "{stats:?}"
    );
}

#[test]
fn clean_stream_sustains_more_than_grt_needs() {
    // GRT indoor needs 786,432 B × 20 Hz ≈ 126 Mb/s; the bar is 160 Mb/s. Sent at 320 Mb/s.
    let (data, got, stats, span, _) = run(100, Faults::default(), Some(320e6));
    assert_eq!(got.len(), 100, "{stats:?}");
    assert!(
        got.iter()
            .zip(&data)
            .all(|(f, d)| f.complete && &f.bytes == d),
        "{stats:?}"
    );
    let mbps = stats.bytes as f64 * 8.0 / span.as_secs_f64() / 1e6;
    println!("sustained {mbps:.0} Mb/s over {:.2} s", span.as_secs_f64());
    assert!(mbps >= 160.0, "only {mbps:.0} Mb/s");
}

#[test]
fn control_sequence_configures_and_starts_the_card() {
    let card = UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr: SocketAddr = card.local_addr().unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let server = serve_control(card, stop.clone());
    let control = Control::connect(
        "127.0.0.1:0".parse().unwrap(),
        addr,
        Duration::from_millis(500),
    )
    .unwrap();
    control.start(60).unwrap();
    control.stop().unwrap();
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    assert_eq!(server.join().unwrap(), vec![0x09, 0x03, 0x0B, 0x05, 0x06]);
    // Nobody answering is a clear timeout, not a hang.
    let silent = UdpSocket::bind("127.0.0.1:0").unwrap();
    let c = Control::connect(
        "127.0.0.1:0".parse().unwrap(),
        silent.local_addr().unwrap(),
        Duration::from_millis(100),
    )
    .unwrap();
    let err = c.start(60).unwrap_err().to_string();
    assert!(err.contains("did not answer"), "{err}");
}
