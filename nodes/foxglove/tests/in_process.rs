//! The node's body in this process, fed frames through `gradeflow_core::testing`, with a
//! real Foxglove WebSocket client on loopback (the SDK's protocol messages over
//! tungstenite): what a subscribed client receives, and what stops the node.

use foxglove::Decode;
use foxglove::messages::{PointCloud, RawImage};
use foxglove::ws_protocol::JsonMessage;
use foxglove::ws_protocol::client::{Subscribe, Subscription};
use foxglove::ws_protocol::server::ServerMessage;
use gradeflow_core::error::ExitClass;
use gradeflow_core::prelude::*;
use gradeflow_core::testing::{NodeTest, fixed};
use gradeflow_foxglove::{Server, contract, run};
use std::collections::BTreeMap;
use std::net::TcpStream;
use std::time::{Duration, Instant};
use tungstenite::client::IntoClientRequest;
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

const H: usize = 4;
const W: usize = 6;
const DEPTH: [u64; 2] = [H as u64, W as u64];
/// fx, fy, cx, cy of the point cloud view.
const K: [f32; 4] = [5.0, 4.0, 3.0, 2.0];

fn meta(frame_id: u64) -> FrameMeta {
    FrameMeta {
        frame_id,
        // A time of day, as a camera stamps it.
        acq_time_ns: 1_700_000_000_123_456_789 + frame_id * 100_000_000,
        flags: 0,
    }
}

fn connect(port: u16) -> WebSocket<MaybeTlsStream<TcpStream>> {
    let mut req = format!("ws://127.0.0.1:{port}")
        .into_client_request()
        .unwrap();
    req.headers_mut()
        .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let (mut ws, resp) = tungstenite::connect(req).expect("the server listens once started");
    assert_eq!(resp.headers()["Sec-WebSocket-Protocol"], "foxglove.sdk.v1");
    if let MaybeTlsStream::Plain(tcp) = ws.get_mut() {
        tcp.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    }
    ws
}

/// One message a client received: its topic, log time and payload.
struct Received {
    topic: String,
    log_time: u64,
    data: Vec<u8>,
}

/// A client that subscribes to `topics` as they are advertised and returns the first
/// `count` messages it receives on them.
fn client(port: u16, topics: &[&str], count: usize) -> std::thread::JoinHandle<Vec<Received>> {
    let topics: Vec<String> = topics.iter().map(|t| t.to_string()).collect();
    std::thread::spawn(move || {
        let mut ws = connect(port);
        let mut subscribed: BTreeMap<u32, String> = BTreeMap::new();
        let mut received = vec![];
        while received.len() < count {
            let msg = ws.read().expect("a message within 10 s");
            let parsed = match &msg {
                Message::Text(t) => ServerMessage::parse_json(t),
                Message::Binary(b) => ServerMessage::parse_binary(b),
                _ => continue,
            }
            .expect("a foxglove.sdk.v1 message");
            match parsed {
                ServerMessage::Advertise(a) => {
                    let mut subs = vec![];
                    for ch in a
                        .channels
                        .iter()
                        .filter(|c| topics.iter().any(|t| *t == c.topic))
                    {
                        let id = subscribed.len() as u32;
                        subscribed.insert(id, ch.topic.to_string());
                        subs.push(Subscription::new(id, ch.id));
                    }
                    if !subs.is_empty() {
                        let sub = Subscribe::new(subs);
                        ws.send(Message::text(sub.to_string())).unwrap();
                    }
                }
                ServerMessage::MessageData(m) => received.push(Received {
                    topic: subscribed[&m.subscription_id].clone(),
                    log_time: m.log_time,
                    data: m.data.to_vec(),
                }),
                _ => {}
            }
        }
        let _ = ws.close(None);
        received
    })
}

/// Wait until the server sees a subscription to every one of `topics`.
fn wait_watched(server: &Server, topics: &[&str]) {
    let deadline = Instant::now() + Duration::from_secs(10);
    while !topics.iter().all(|t| server.watched().any(|w| w == *t)) {
        assert!(
            Instant::now() < deadline,
            "no client subscribed to {topics:?}"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn depth_frame(id: u64) -> Vec<f32> {
    (0..H * W)
        .map(|i| {
            if i == 7 {
                f32::NAN // no return: no point
            } else {
                1.0 + id as f32 + 0.25 * i as f32
            }
        })
        .collect()
}

#[test]
fn a_subscribed_client_receives_every_frame_in_each_view_at_its_acquisition_time() -> Result<()> {
    const IMAGE: &str = "/node_producer/depth/image";
    const POINTS: &str = "/node_producer/depth/points";
    const JSON: &str = "/node_producer/readings/json";
    let topics = [IMAGE, POINTS, JSON];
    let views: toml::Value = toml::from_str(&format!(
        r#"v = {{ "node_producer/depth" = ["raw_image", {{ kind = "point_cloud", intrinsics = {K:?} }}] }}"#
    ))
    .unwrap();
    let mut test = NodeTest::new(contract())
        .param("port", 0)
        .param("views", views["v"].clone())
        .input("depth", DType::F32, fixed(&DEPTH))
        .input("readings", DType::F32, fixed(&[3]));
    for id in 0..2 {
        test = test
            .feed_slice("depth", meta(id), &DEPTH, &depth_frame(id))
            .feed_slice("readings", meta(id), &[3], &[id as f32, 0.5, -2.0]);
    }
    let mut received = vec![];
    let ran = test.end("depth").end("readings").run(|ctx| {
        let mut server = Server::start(ctx)?;
        // Two frames in each of the three views.
        let viewer = client(server.port(), &topics, 6);
        wait_watched(&server, &topics);
        server.serve(ctx)?;
        received = viewer.join().expect("the client got every message");
        server.stop();
        Ok(())
    })?;
    assert_eq!(ran.stats().frames_in, 4);

    let on =
        |topic: &str| -> Vec<&Received> { received.iter().filter(|r| r.topic == topic).collect() };
    for (id, r) in (0..).zip(on(IMAGE)) {
        assert_eq!(r.log_time, meta(id).acq_time_ns);
        let img = RawImage::decode(&r.data[..]).unwrap();
        assert_eq!(
            (img.width, img.height, img.step),
            (W as u32, H as u32, W as u32 * 4)
        );
        assert_eq!(img.encoding, "32FC1");
        assert_eq!(img.frame_id, "node_producer");
        let stamp = img.timestamp.unwrap();
        assert_eq!(
            u64::from(stamp.sec()) * 1_000_000_000 + u64::from(stamp.nsec()),
            meta(id).acq_time_ns
        );
        let values: Vec<f32> = img
            .data
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
            .collect();
        let want = depth_frame(id);
        assert!(
            values
                .iter()
                .zip(&want)
                .all(|(a, b)| a.to_bits() == b.to_bits())
        );
    }
    for (id, r) in (0..).zip(on(POINTS)) {
        assert_eq!(r.log_time, meta(id).acq_time_ns);
        let cloud = PointCloud::decode(&r.data[..]).unwrap();
        assert_eq!(cloud.point_stride, 12);
        let points: Vec<[f32; 3]> = cloud
            .data
            .chunks_exact(12)
            .map(|p| {
                std::array::from_fn(|c| f32::from_le_bytes(p[4 * c..4 * c + 4].try_into().unwrap()))
            })
            .collect();
        // Every pixel with a return, through its centre: X = (u + ½ − cx)·Z / fx, …
        let [fx, fy, cx, cy] = K;
        let want: Vec<[f32; 3]> = depth_frame(id)
            .iter()
            .enumerate()
            .filter(|(_, z)| z.is_finite())
            .map(|(i, &z)| {
                let (u, v) = ((i % W) as f32 + 0.5, (i / W) as f32 + 0.5);
                [(u - cx) * z / fx, (v - cy) * z / fy, z]
            })
            .collect();
        assert_eq!(points.len(), H * W - 1);
        for (p, q) in points.iter().zip(&want) {
            assert!(
                (0..3).all(|c| (p[c] - q[c]).abs() <= 1e-5 * q[c].abs().max(1.0)),
                "{p:?} vs {q:?}"
            );
        }
    }
    for (id, r) in (0..).zip(on(JSON)) {
        assert_eq!(r.log_time, meta(id).acq_time_ns);
        let doc: serde_json::Value = serde_json::from_slice(&r.data).unwrap();
        assert_eq!(doc["frame_id"], id);
        assert_eq!(doc["shape"], serde_json::json!([3]));
        assert_eq!(doc["values"], serde_json::json!([id as f64, 0.5, -2.0]));
    }
    for topic in topics {
        assert_eq!(on(topic).len(), 2, "{topic}");
    }
    Ok(())
}

#[test]
fn without_a_viewer_every_frame_is_taken_and_the_node_ends_with_its_inputs() -> Result<()> {
    let mut test =
        NodeTest::new(contract())
            .param("port", 0)
            .input("depth", DType::F32, fixed(&DEPTH));
    for id in 0..5 {
        test = test.feed_slice("depth", meta(id), &DEPTH, &depth_frame(id));
    }
    let ran = test.end("depth").run(run)?;
    assert_eq!(ran.stats().frames_in, 5);
    assert_eq!(ran.stats().dropped(), 0);
    Ok(())
}

#[test]
fn views_that_cannot_be_drawn_and_a_port_in_use_stop_the_node() {
    let node = |views: &str| {
        let v: toml::Value = toml::from_str(&format!("v = {views}")).unwrap();
        NodeTest::new(contract())
            .param("port", 0)
            .param("views", v["v"].clone())
            .input("readings", DType::F32, fixed(&[3]))
            .end("readings")
    };
    for (views, want) in [
        (r#"{ "cam/depth" = "raw_image" }"#, "not an input"),
        (
            r#"{ "node_producer/readings" = "raw_image" }"#,
            "needs f32, u8 or u16 [H, W]",
        ),
    ] {
        let Err(e) = node(views).run(run) else {
            panic!("{views} was accepted");
        };
        assert_eq!(e.exit_class(), ExitClass::Configuration, "{e}");
        let message = e.to_string();
        assert!(
            message.contains("param \"views\"") && message.contains(want),
            "{message}"
        );
    }

    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = taken.local_addr().unwrap().port();
    let Err(e) = NodeTest::new(contract())
        .param("port", i64::from(port))
        .input("readings", DType::F32, fixed(&[3]))
        .end("readings")
        .run(run)
    else {
        panic!("a second server started on port {port}");
    };
    // A transport failure, which a restart may get past.
    assert_eq!(e.exit_class(), ExitClass::Failure, "{e}");
    assert!(
        e.to_string().contains(&format!("127.0.0.1:{port}")),
        "{}",
        e.report()
    );
}
