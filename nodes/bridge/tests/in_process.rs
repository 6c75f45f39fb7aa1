//! Both nodes' bodies in this process, fed frames through `gradeflow_core::testing`, with
//! real Zenoh sessions on loopback in the test: what a monitor and an importing host
//! receive from the export, what the import republishes of what a remote host sends, and
//! the params each refuses.

use gradeflow_bridge::export::{self, Bridge};
use gradeflow_bridge::session::ZenohOptions;
use gradeflow_bridge::{encode, import, keys};
use gradeflow_core::error::ExitClass;
use gradeflow_core::graph::OutputSpec;
use gradeflow_core::prelude::*;
use gradeflow_core::testing::{Delivery, NodeTest, Run, fixed};
use gradeflow_core::wire;
use std::time::{Duration, Instant};
use zenoh::Wait;
use zenoh::qos::CongestionControl;

/// The graph name every in-process test graph has.
const GRAPH: &str = "in-process";
const DEPTH: [u64; 2] = [4, 6];

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free loopback port")
        .port()
}

fn meta(frame_id: u64, flags: u32) -> FrameMeta {
    FrameMeta {
        frame_id,
        acq_time_ns: 1_000_000 + frame_id,
        flags,
    }
}

/// A remote user's session: a client of the peer at `endpoint`, as `gradeflow monitor`
/// and anyone else who reaches an endpoint is.
fn client(endpoint: &str) -> zenoh::Session {
    let mut c = zenoh::Config::default();
    for (k, v) in [
        ("mode", r#""client""#.to_string()),
        ("scouting/multicast/enabled", "false".into()),
        ("connect/endpoints", format!(r#"["{endpoint}"]"#)),
        ("connect/timeout_ms", "5000".into()),
        ("connect/exit_on_failure", "true".into()),
    ] {
        c.insert_json5(k, &v).unwrap();
    }
    zenoh::open(c).wait().expect("the bridge listens once open")
}

/// Wait until some reply to a liveliness query for `key` exists.
fn wait_alive(session: &zenoh::Session, key: &str) {
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let found = session
            .liveliness()
            .get(key)
            .timeout(Duration::from_millis(500))
            .wait()
            .map(|r| r.recv().is_ok_and(|reply| reply.result().is_ok()))
            .unwrap_or(false);
        if found {
            return;
        }
        assert!(Instant::now() < deadline, "no liveliness token {key}");
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn depth_frame(id: u64) -> Vec<f32> {
    (0..24)
        .map(|i| {
            if i == 5 {
                f32::NAN
            } else {
                0.5 * (i as f32 + id as f32)
            }
        })
        .collect()
}

type Subscriber =
    zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>;

/// The payloads of the next `n` samples of `sub`.
fn take(sub: &Subscriber, n: usize) -> Vec<Vec<u8>> {
    (0..n)
        .map(|_| {
            let s = sub.recv_timeout(Duration::from_secs(10)).unwrap();
            s.expect("a sample within 10 s")
                .payload()
                .to_bytes()
                .into_owned()
        })
        .collect()
}

/// Raw samples of `sub` until the end-of-stream, decoded.
fn raw_until_end(sub: &Subscriber) -> Vec<(TensorHeader, Vec<u8>)> {
    let mut got = vec![];
    loop {
        let sample = sub
            .recv_timeout(Duration::from_secs(10))
            .unwrap()
            .expect("a raw sample within 10 s");
        let bytes = sample.payload().to_bytes();
        let (h, payload) = wire::decode(&bytes).expect("a wire message");
        if h.is_end_of_stream() {
            return got;
        }
        got.push((h, payload.to_vec()));
    }
}

#[test]
fn a_monitor_gets_each_format_it_subscribes_to_within_its_rate_and_the_latest_on_query()
-> Result<()> {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let document = OutputSpec {
        dtype: DType::U8,
        shape: vec![Dim::Symbol("N".into())],
        max_bytes: Some(256),
    };
    // The depth's preview coloured over 0–4 m, not the default 11.18 m.
    let range = std::collections::BTreeMap::from([("monitor_producer/depth", 4.0)]);
    let mut test = NodeTest::new(export::contract())
        .id("monitor")
        .param("listen", vec![endpoint.clone()])
        .param("preview_range_m", range)
        .input("depth", DType::F32, fixed(&DEPTH))
        .input_with("doc", document, Delivery::default());
    let docs: Vec<String> = (0..3)
        .map(|i| format!(r#"{{"frame":{i},"ok":true}}"#))
        .collect();
    for id in 0..3 {
        test = test
            .feed_slice("depth", meta(id, 0), &DEPTH, &depth_frame(id))
            .feed(
                "doc",
                meta(id, 0),
                &[docs[id as usize].len() as u64],
                docs[id as usize].as_bytes(),
            );
    }
    let raw = keys::port_key(GRAPH, "monitor_producer/depth");
    let (image, preview) = (format!("{raw}/image"), format!("{raw}/preview"));
    let json = keys::port_key(GRAPH, "monitor_producer/doc") + "/json";
    let watched = [&raw, &image, &preview, &json];

    let mut seen = None;
    let ran = test.end("depth").end("doc").run(|ctx| {
        let mut bridge = Bridge::open(ctx)?;
        let monitor = client(&endpoint);
        let subs: Vec<Subscriber> = watched
            .iter()
            .map(|k| monitor.declare_subscriber(k.as_str()).wait().unwrap())
            .collect();
        let deadline = Instant::now() + Duration::from_secs(10);
        while !watched
            .iter()
            .all(|k| bridge.watched().any(|w| w == k.as_str()))
        {
            assert!(
                Instant::now() < deadline,
                "the bridge never saw the monitor"
            );
            std::thread::sleep(Duration::from_millis(5));
        }
        bridge.serve(ctx)?;

        let raw_frames = raw_until_end(&subs[0]);
        let images = take(&subs[1], 3);
        let jsons = take(&subs[3], 3);
        // The first preview, and any more that came with the rest.
        let first_preview = take(&subs[2], 1).swap_remove(0);
        let previews = 1 + std::iter::from_fn(|| subs[2].try_recv().unwrap()).count();
        let latest: Vec<_> = monitor
            .get(keys::latest_key(&raw))
            .wait()
            .unwrap()
            .iter()
            .map(|r| {
                r.result()
                    .expect("the latest frame")
                    .payload()
                    .to_bytes()
                    .into_owned()
            })
            .collect();
        let status: Vec<serde_json::Value> = monitor
            .get(keys::status_key(GRAPH))
            .wait()
            .unwrap()
            .iter()
            .map(|r| serde_json::from_slice(&r.result().unwrap().payload().to_bytes()).unwrap())
            .collect();
        seen = Some((
            raw_frames,
            images,
            jsons,
            (previews, first_preview),
            latest,
            status,
        ));
        drop(subs);
        let _ = monitor.close().wait();
        bridge.close();
        Ok(())
    })?;
    assert_eq!(ran.stats().frames_in, 6);
    let (raw_frames, images, jsons, (previews, first_preview), latest, status) = seen.unwrap();

    // Raw: every frame, its header as the producer stamped it, its payload as sent.
    assert_eq!(raw_frames.len(), 3);
    for (id, (h, payload)) in (0..).zip(&raw_frames) {
        assert_eq!(
            (h.frame_id, h.acq_time_ns, h.shape()),
            (id, meta(id, 0).acq_time_ns, &DEPTH[..])
        );
        assert_eq!(
            payload.as_slice(),
            bytemuck::cast_slice::<f32, u8>(&depth_frame(id))
        );
    }
    // ROS 2 images: CDR little-endian, the depth as the message's last field.
    for (id, msg) in (0..).zip(&images) {
        assert_eq!(&msg[..4], &[0, 1, 0, 0]);
        let sec = u32::from_le_bytes(msg[4..8].try_into().unwrap());
        let nanosec = u32::from_le_bytes(msg[8..12].try_into().unwrap());
        assert_eq!(
            u64::from(sec) * 1_000_000_000 + u64::from(nanosec),
            meta(id, 0).acq_time_ns
        );
        assert!(msg.ends_with(bytemuck::cast_slice::<f32, u8>(&depth_frame(id))));
    }
    // Documents pass through as they are.
    for (msg, doc) in jsons.iter().zip(&docs) {
        assert_eq!(msg.as_slice(), doc.as_bytes());
    }
    // Previews are limited to 2 Hz by default: of three frames at once, the first, coloured
    // over the port's own range.
    assert_eq!(previews, 1);
    let (h0, payload0) = &raw_frames[0];
    assert_eq!(
        first_preview,
        encode::png_preview(h0, payload0, 4.0).unwrap()
    );
    assert_ne!(
        first_preview,
        encode::png_preview(h0, payload0, 11.18).unwrap()
    );
    // `…/latest` answers the last frame.
    assert_eq!(latest.len(), 1);
    let (h, payload) = wire::decode(&latest[0]).unwrap();
    assert_eq!(h.frame_id, 2);
    assert_eq!(payload, bytemuck::cast_slice::<f32, u8>(&depth_frame(2)));
    // `@status` names this host's nodes.
    assert_eq!(status.len(), 1);
    assert_eq!(status[0]["graph"], GRAPH);
    let nodes: Vec<&str> = status[0]["nodes"]
        .as_object()
        .unwrap()
        .keys()
        .map(String::as_str)
        .collect();
    assert_eq!(nodes, ["monitor", "monitor_producer"]);
    Ok(())
}

#[test]
fn a_link_waits_for_its_importing_host_then_forwards_every_frame_and_the_end() -> Result<()> {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let importers: toml::Value = toml::from_str(r#"x = { "link_producer/x" = ["far"] }"#).unwrap();
    let mut test = NodeTest::new(export::contract())
        .id("link")
        .param("link", true)
        .param("listen", vec![endpoint.clone()])
        .param("importers", importers["x"].clone())
        .input("x", DType::F32, fixed(&[3]));
    for id in 0..20u64 {
        let flags = if id.is_multiple_of(3) {
            flags::DEGRADED
        } else {
            0
        };
        test = test.feed_slice("x", meta(100 + id, flags), &[3], &[id as f32, 1.0, 2.0]);
    }
    const LATE: Duration = Duration::from_millis(300);
    let mut seen = None;
    let ran = test.end("x").run(|ctx| {
        let mut bridge = Bridge::open(ctx)?;
        let at = endpoint.clone();
        // The importing host comes up late, with the session a link's receiving end opens:
        // it subscribes, then announces itself, as `gradeflow-bridge-import` does.
        let importer = std::thread::spawn(move || {
            std::thread::sleep(LATE);
            let options = ZenohOptions {
                connect: vec![at],
                ..ZenohOptions::default()
            };
            let session = options.open_outbound_only().unwrap();
            let sub = session
                .declare_subscriber(keys::port_key(GRAPH, "link_producer/x"))
                .wait()
                .unwrap();
            let _token = session
                .liveliness()
                .declare_token(keys::import_key(GRAPH, "link_producer/x", "far"))
                .wait()
                .unwrap();
            let frames = raw_until_end(&sub);
            let _ = session.close().wait();
            frames
        });
        let start = Instant::now();
        bridge.serve(ctx)?;
        let served = start.elapsed();
        let frames = importer.join().expect("the importer got the end");
        bridge.close();
        seen = Some((served, frames));
        Ok(())
    })?;
    let (served, frames) = seen.unwrap();
    assert!(
        served >= LATE,
        "forwarding began after {served:?}, before the importer was there"
    );
    assert_eq!(frames.len(), 20, "lossless");
    for (i, (h, payload)) in (0u64..).zip(&frames) {
        let flags = if i.is_multiple_of(3) {
            flags::DEGRADED
        } else {
            0
        };
        assert_eq!(
            (h.frame_id, h.acq_time_ns, h.flags, h.seq),
            (100 + i, meta(100 + i, 0).acq_time_ns, flags, i),
            "the producer's header travels"
        );
        assert_eq!(
            payload.as_slice(),
            bytemuck::cast_slice::<f32, u8>(&[i as f32, 1.0, 2.0])
        );
    }
    assert_eq!(ran.stats().dropped(), 0);
    Ok(())
}

/// The error a node stopped with.
fn failed(ran: Result<Run>) -> Error {
    match ran {
        Ok(_) => panic!("the node ran"),
        Err(e) => e,
    }
}

#[test]
fn params_that_name_no_input_format_or_rate_are_refused_as_the_param() {
    let bridge = |key: &str, toml_value: &str| {
        let v: toml::Value = toml::from_str(&format!("v = {toml_value}")).unwrap();
        NodeTest::new(export::contract())
            .param("listen", vec!["tcp/127.0.0.1:0"])
            .param(key, v["v"].clone())
            .input("x", DType::F32, fixed(&[3]))
            .end("x")
            .run(export::run)
    };
    for (key, value, want) in [
        (
            "formats",
            r#"{ "cam/depth" = ["raw"] }"#,
            "is not one of the bridge's inputs",
        ),
        (
            "formats",
            r#"{ "node_producer/x" = ["jpeg"] }"#,
            "unknown format \"jpeg\"",
        ),
        (
            "formats",
            r#"{ "node_producer/x" = ["preview"] }"#,
            "image and preview need",
        ),
        (
            "max_hz",
            r#"{ "node_producer/tensr/json" = 1.0 }"#,
            "is neither a format",
        ),
        (
            "max_hz",
            r#"{ json = 0.0 }"#,
            "json: 0 is not a positive rate",
        ),
        (
            "preview_range_m",
            r#"{ "cam/sigma" = 0.5 }"#,
            "is not one of the bridge's inputs",
        ),
        (
            "preview_range_m",
            r#"{ "node_producer/x" = -1.0 }"#,
            "is not a positive range",
        ),
    ] {
        let e = failed(bridge(key, value));
        let message = e.to_string();
        assert!(
            e.exit_class() == ExitClass::Configuration
                && message.contains(&format!("param {key:?}"))
                && message.contains(want),
            "{key} = {value}: {message}"
        );
    }
    let e = failed(bridge("zenoh_config", r#""no-such-config.json5""#));
    assert_eq!(e.exit_class(), ExitClass::Configuration, "{}", e.report());
    assert!(
        e.to_string().contains("no-such-config.json5"),
        "{}",
        e.report()
    );
}

/// A raw message of the remote producer: `seq` in its sequence, of `dtype` and `shape`.
fn message(seq: u64, frame_id: u64, dtype: DType, shape: &[u64], payload: &[u8]) -> Vec<u8> {
    let mut h = TensorHeader::new(dtype, shape).unwrap();
    h.seq = seq;
    h.frame_id = frame_id;
    h.acq_time_ns = meta(frame_id, 0).acq_time_ns;
    h.flags = if frame_id.is_multiple_of(2) {
        flags::DEGRADED
    } else {
        0
    };
    let mut out = vec![];
    wire::encode(&h, payload, &mut out);
    out
}

fn end(seq: u64, dtype: DType) -> Vec<u8> {
    let mut h = TensorHeader::new(dtype, &[0]).unwrap();
    h.seq = seq;
    h.flags = flags::END_OF_STREAM;
    let mut out = vec![];
    wire::encode(&h, &[], &mut out);
    out
}

#[test]
fn an_import_republishes_remote_frames_under_their_producer_and_counts_what_was_lost() -> Result<()>
{
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    // The producing host: a peer listening where the import connects.
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", r#""peer""#).unwrap();
    c.insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    c.insert_json5("listen/endpoints", &format!(r#"["{endpoint}"]"#))
        .unwrap();
    let producer = zenoh::open(c).wait().unwrap();

    let f32s = |v: [f32; 3]| bytemuck::cast_slice::<f32, u8>(&v).to_vec();
    let sender = producer.clone();
    let send = std::thread::spawn(move || {
        // The import reads a port once its token is up (it subscribes first).
        for port in ["far/x", "far/y"] {
            wait_alive(&sender, &keys::import_key(GRAPH, port, "local"));
        }
        let publisher = |port: &str| {
            sender
                .declare_publisher(keys::port_key(GRAPH, port))
                .congestion_control(CongestionControl::Block)
                .wait()
                .unwrap()
        };
        let (x, y) = (publisher("far/x"), publisher("far/y"));
        for m in [
            message(0, 10, DType::F32, &[3], &f32s([1.0, 2.0, 3.0])),
            message(1, 11, DType::F32, &[3], &f32s([4.0, 5.0, 6.0])),
            // seq 2 lost on the way
            message(3, 13, DType::F32, &[3], &f32s([7.0, 8.0, 9.0])),
            vec![1, 2, 3],                               // no message
            message(4, 14, DType::U8, &[3], &[1, 2, 3]), // not the declared dtype
            message(5, 15, DType::F32, &[4], &[0; 16]),  // not the declared shape
            end(6, DType::F32),
        ] {
            x.put(m).wait().unwrap();
        }
        y.put(message(0, 10, DType::U8, &[2], &[5, 6]))
            .wait()
            .unwrap();
        y.put(end(1, DType::U8)).wait().unwrap();
    });
    let ran = NodeTest::new(import::contract())
        .param("imports", vec!["far/x", "far/y"])
        .param("connect", vec![endpoint.clone()])
        .remote_output("far/x", DType::F32, fixed(&[3]))
        .remote_output("far/y", DType::U8, fixed(&[2]))
        .run(import::run)?;
    send.join().unwrap();
    let _ = producer.close().wait();

    let x = ran.frames("far/x")?;
    assert_eq!(x.len(), 3);
    for (frame, (id, values)) in x.iter().zip([
        (10u64, [1.0, 2.0, 3.0]),
        (11, [4.0, 5.0, 6.0]),
        (13, [7.0, 8.0, 9.0]),
    ]) {
        let flags = if id.is_multiple_of(2) {
            flags::DEGRADED
        } else {
            0
        };
        assert_eq!(
            frame.meta(),
            meta(id, flags),
            "the producer's frame id, time and flags"
        );
        assert_eq!(frame.as_slice::<f32>()?, values);
    }
    let y = ran.frames("far/y")?;
    assert_eq!((y.len(), y[0].bytes()), (1, &[5u8, 6][..]));
    assert!(ran.ended("far/x")? && ran.ended("far/y")?);
    let stats = ran.stats();
    assert_eq!(stats.dropped_remote, 1, "the gap in the sequence");
    assert_eq!(
        stats.dropped_malformed, 3,
        "no message, wrong dtype, wrong shape"
    );
    Ok(())
}

#[test]
fn an_import_of_a_port_no_other_host_declares_is_refused() {
    let e = failed(
        NodeTest::new(import::contract())
            .param("imports", vec!["far/x"])
            .run(import::run),
    );
    assert_eq!(e.exit_class(), ExitClass::Configuration, "{e}");
    assert!(e.to_string().contains("not a node of another host"), "{e}");
    let e = failed(NodeTest::new(import::contract()).run(import::run));
    assert!(e.to_string().contains("imports"), "{e}");
}
