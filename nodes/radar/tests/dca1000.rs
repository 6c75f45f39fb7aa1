//! Capture against a fake DCA1000 that is a real UDP sender on loopback.

use gradeflow_radar::LaneOrder;
use gradeflow_radar::dca1000::fake::{FakeDca1000, Faults, serve_control};
use gradeflow_radar::dca1000::receiver::CHANNEL_DATAGRAMS;
use gradeflow_radar::dca1000::{
    Assembler, CaptureStats, Control, DATA_HEADER, Datagrams, Frame, bind_data_socket,
    encode_data_packet,
};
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

/// What a capture made of a stream.
struct Received {
    frames: Vec<Frame>,
    stats: CaptureStats,
    /// Datagrams the receive thread dropped.
    dropped: u64,
    span: Duration,
}

/// Receive until the stream has been idle for 300 ms, the way the node does: through
/// [`Datagrams`], doing `work` on each frame (the node converts and publishes it).
fn receive(mut datagrams: Datagrams, mut work: impl FnMut(&Frame)) -> Received {
    let mut a = Assembler::new(FRAME);
    let mut frames = vec![];
    let mut first: Option<Instant> = None;
    let mut last = Instant::now();
    loop {
        match datagrams.recv().unwrap() {
            Some((d, t)) => {
                let now = Instant::now();
                first.get_or_insert(now);
                last = now;
                a.push(d, t, |f| {
                    work(&f);
                    frames.push(f)
                });
            }
            None if first.is_some() && last.elapsed() > Duration::from_millis(300) => break,
            None if first.is_none() && last.elapsed() > Duration::from_secs(5) => break,
            None => {}
        }
    }
    Received {
        frames,
        stats: a.stats,
        dropped: datagrams.dropped(),
        span: first.map_or(Duration::ZERO, |f| last - f),
    }
}

/// A capture socket on loopback, read by a receive thread (or inline), and its address.
fn listen(threaded: bool, recv_buffer: usize) -> (Datagrams, SocketAddr) {
    let socket = bind_data_socket("127.0.0.1:0".parse().unwrap(), recv_buffer).unwrap();
    let addr = socket.local_addr().unwrap();
    let d = if threaded {
        Datagrams::threaded(socket, CHANNEL_DATAGRAMS)
    } else {
        Datagrams::inline(socket)
    };
    (d.unwrap(), addr)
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
    let (datagrams, addr) = listen(true, 16 << 20);
    let rx = std::thread::spawn(move || receive(datagrams, |_| {}));
    let data = frames(n, 42);
    let mut fake = FakeDca1000::new(addr, faults, rate_bps, 7).unwrap();
    let sent = fake.send_frames(data.iter().map(Vec::as_slice)).unwrap();
    let r = rx.join().unwrap();
    (data, r.frames, r.stats, r.span, sent.damaged_frames)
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

fn sent_at(fake: &mut FakeDca1000, frames: &[Vec<u8>]) {
    fake.send_frames(frames.iter().map(Vec::as_slice)).unwrap();
}

fn epoch_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64
}

fn assert_exact(got: &[Frame], want: &[Vec<u8>]) {
    assert_eq!(got.len(), want.len());
    for (i, (f, d)) in got.iter().zip(want).enumerate() {
        assert_eq!(f.index, i as u64, "frame indices go on by one");
        assert!(
            f.complete && &f.bytes == d,
            "frame {i} is not the frame sent"
        );
    }
}

#[test]
fn a_lone_datagram_2_pow_46_ahead_and_a_card_restart_cost_no_clean_frame() {
    let (datagrams, addr) = listen(true, 16 << 20);
    let rx = std::thread::spawn(move || receive(datagrams, |_| {}));
    let data = frames(15, 11);
    let mut fake = FakeDca1000::new(addr, Faults::default(), Some(200e6), 1).unwrap();
    sent_at(&mut fake, &data[..5]);
    let mut jump = vec![];
    encode_data_packet(1_000_000, 1 << 46, &[0x55; 1456], &mut jump);
    fake.send_raw(&jump).unwrap();
    sent_at(&mut fake, &data[5..10]);
    fake.restart(); // sequence number and byte count from the start again
    let restarted = epoch_ns();
    sent_at(&mut fake, &data[10..]);
    let r = rx.join().unwrap();
    assert_exact(&r.frames, &data);
    let s = r.stats;
    assert_eq!(
        (s.stray, s.restarts, s.jumps, s.frames_abandoned),
        (1, 1, 0, 0),
        "{s:?}"
    );
    assert_eq!(
        (s.out_of_order, s.malformed, s.lost_bytes),
        (0, 0, 0),
        "{s:?}"
    );
    let resumed = r.frames[10].time_ns.saturating_sub(restarted);
    assert!(
        resumed < 1_000_000_000,
        "frames resumed {resumed} ns after the restart"
    );
}

#[test]
fn a_stream_that_jumps_2_pow_46_ahead_is_resynced_and_stays_bit_exact() {
    let (datagrams, addr) = listen(true, 16 << 20);
    let rx = std::thread::spawn(move || receive(datagrams, |_| {}));
    let data = frames(6, 12);
    let mut fake = FakeDca1000::new(addr, Faults::default(), Some(200e6), 2).unwrap();
    sent_at(&mut fake, &data[..3]);
    // Ahead to the first frame boundary past 2^46, where the card's frames go on.
    let fb = FRAME as u64;
    fake.skip((1u64 << 46).div_ceil(fb) * fb - 3 * fb);
    sent_at(&mut fake, &data[3..]);
    let r = rx.join().unwrap();
    assert_exact(&r.frames, &data);
    let s = r.stats;
    assert_eq!((s.jumps, s.restarts, s.lost_bytes), (1, 0, 0), "{s:?}");
}

#[test]
fn hostile_datagrams_never_panic_never_cost_a_clean_frame_and_are_all_counted() {
    let (datagrams, addr) = listen(true, 16 << 20);
    let rx = std::thread::spawn(move || receive(datagrams, |_| {}));
    let data = frames(6, 13);
    let mut fake = FakeDca1000::new(addr, Faults::default(), Some(200e6), 3).unwrap();
    let mut sent = fake
        .send_frames(data[..3].iter().map(Vec::as_slice))
        .unwrap()
        .packets;
    let mut x = 0x2545_F491_4F6C_DD1Du64;
    let mut rnd = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    };
    let (mut malformed, mut hostile) = (0, 0);
    for i in 0..3000u32 {
        let mut p = vec![];
        match i % 6 {
            0 => {}                                                          // zero-length
            1 => p.resize((rnd() % DATA_HEADER as u64) as usize, 0xA5),      // a runt
            2 => encode_data_packet(rnd() as u32, rnd() >> 16, &[], &mut p), // header only
            3 => encode_data_packet(0, (1 << 48) - 1, &[1; 1456], &mut p),   // the largest count
            4 => encode_data_packet(0, 0, &[2; 1456], &mut p),               // a lone "restart"
            _ => p = (0..rnd() % 1500).map(|_| rnd() as u8).collect(),       // random bytes
        }
        if p.len() <= DATA_HEADER {
            malformed += 1;
        }
        hostile += 1;
        fake.send_raw(&p).unwrap();
        if i % 64 == 0 {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    sent += hostile;
    sent += fake
        .send_frames(data[3..].iter().map(Vec::as_slice))
        .unwrap()
        .packets;
    let r = rx.join().unwrap();
    assert_exact(&r.frames, &data);
    let s = r.stats;
    assert_eq!(
        s.packets + r.dropped,
        sent,
        "every datagram is counted: {s:?}"
    );
    assert_eq!(s.malformed, malformed, "{s:?}");
    assert_eq!(s.stray, hostile - malformed, "{s:?}");
    assert_eq!((s.jumps, s.restarts, s.lost_bytes), (0, 0, 0), "{s:?}");
}

/// Three rounds of (round, receive buffer, threaded): the node's buffer and Linux's usual
/// default cap, inline and threaded.
fn rounds() -> impl Iterator<Item = (u32, usize, bool)> {
    (1..=3).flat_map(|r| {
        [16 << 20, 212_992]
            .into_iter()
            .flat_map(move |b| [false, true].map(|t| (r, b, t)))
    })
}

/// What the node does with each frame before it can read on: int16 words to complex
/// samples, written out (to shared memory, in the node).
fn publish_like(f: &Frame, words: &mut [i16], out: &mut [num_complex::Complex32]) {
    for (o, b) in words.iter_mut().zip(f.bytes.chunks_exact(2)) {
        *o = i16::from_le_bytes([b[0], b[1]]);
    }
    LaneOrder::QFirst.to_complex(words, out).unwrap();
    std::hint::black_box(out);
}

/// Packet loss at full rate, read inline and by the receive thread, with the receive
/// buffer the node asks for and with Linux's usual default cap (`net.core.rmem_max`
/// 212992). A measurement, not a pass/fail bar: run it explicitly with
/// `cargo test --release --workspace --test dca1000 -- --ignored --nocapture loss_rate`.
#[test]
#[ignore]
fn loss_rate_inline_and_with_the_receive_thread() {
    let n = 200;
    let data = frames(n, 14);
    println!(
        "| round | receive | buffer asked | frames incomplete | bytes lost | dropped | Mb/s |"
    );
    println!("|---|---|---|---|---|---|---|");
    // Rounds take turns, so that a burst of load elsewhere on the machine hits all of them.
    for (round, recv_buffer, threaded) in rounds() {
        let (datagrams, addr) = listen(threaded, recv_buffer);
        let rx = std::thread::spawn(move || {
            let mut words = vec![0i16; FRAME / 2];
            let mut out = vec![num_complex::Complex32::new(0.0, 0.0); FRAME / 4];
            receive(datagrams, |f| publish_like(f, &mut words, &mut out))
        });
        let mut fake = FakeDca1000::new(addr, Faults::default(), Some(320e6), 4).unwrap();
        let sent = fake.send_frames(data.iter().map(Vec::as_slice)).unwrap();
        let r = rx.join().unwrap();
        let s = r.stats;
        for f in r.frames.iter().filter(|f| f.complete) {
            assert_eq!(f.bytes, data[f.index as usize], "frame {}", f.index);
        }
        // Whatever was lost, the frames are accounted for by consecutive indices, and
        // complete ones are the frames sent.
        assert!(
            r.frames
                .iter()
                .enumerate()
                .all(|(i, f)| f.index == i as u64)
        );
        assert!(s.bytes <= sent.bytes, "{s:?}");
        let incomplete = s.frames_incomplete + (n as u64 - r.frames.len() as u64);
        let lost = sent.bytes - sent.packets * DATA_HEADER as u64 - s.bytes;
        println!(
            "| {round} | {} | {} KiB | {incomplete} of {n} | {:.3} % | {} | {:.0} |",
            if threaded { "thread" } else { "inline" },
            recv_buffer >> 10,
            lost as f64 * 100.0 / (n * FRAME) as f64,
            r.dropped,
            sent.bytes as f64 * 8.0 / sent.elapsed.as_secs_f64() / 1e6,
        );
    }
}

#[test]
fn a_full_channel_costs_counted_drops_and_the_receive_thread_stops_promptly() {
    let socket = bind_data_socket("127.0.0.1:0".parse().unwrap(), 1 << 20).unwrap();
    let addr = socket.local_addr().unwrap();
    let mut datagrams = Datagrams::threaded(socket, 8).unwrap();
    let card = UdpSocket::bind("127.0.0.1:0").unwrap();
    for i in 0..100u8 {
        card.send_to(&[i; 100], addr).unwrap();
    }
    // Nobody reads meanwhile: the thread takes all 100 off the socket, 8 fit the channel.
    std::thread::sleep(Duration::from_millis(300));
    let mut got = vec![];
    while let Some((d, _)) = datagrams.recv().unwrap() {
        got.push(d[0]);
    }
    assert_eq!(got, (0..8).collect::<Vec<u8>>());
    assert_eq!(datagrams.dropped(), 92);
    let t = Instant::now();
    drop(datagrams);
    assert!(
        t.elapsed() < Duration::from_millis(500),
        "{:?}",
        t.elapsed()
    );
}
