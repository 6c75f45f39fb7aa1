//! The live view: a real Foxglove WebSocket client (the SDK's protocol messages over a real
//! WebSocket) subscribes to a `gradeflow-foxglove` node and decodes the frames it receives.
//! The subprotocol is `foxglove.sdk.v1`, the current name of `foxglove.websocket.v1` (the
//! same messages), which is what the SDK's server negotiates.

use foxglove::Decode;
use foxglove::messages::RawImage;
use foxglove::ws_protocol::JsonMessage;
use foxglove::ws_protocol::client::{Subscribe, Subscription};
use foxglove::ws_protocol::server::ServerMessage;
use gradeflow_tests::*;
use std::net::TcpStream;
use std::time::{Duration, Instant};
use tungstenite::client::IntoClientRequest;
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

fn connect(port: u16) -> WebSocket<MaybeTlsStream<TcpStream>> {
    let url = format!("ws://127.0.0.1:{port}");
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let mut req = url.as_str().into_client_request().unwrap();
        req.headers_mut()
            .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
        match tungstenite::connect(req) {
            Ok((ws, resp)) => {
                assert_eq!(resp.headers()["Sec-WebSocket-Protocol"], "foxglove.sdk.v1");
                return ws;
            }
            Err(e) => assert!(
                Instant::now() < deadline,
                "no Foxglove server at {url}: {e}"
            ),
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn a_foxglove_client_subscribes_and_decodes_depth_frames() {
    let _serial = serial();
    let s = Scratch::new("foxglove");
    let port = free_port();
    let graph = s.graph(&format!(
        r#"
[graph]
name = "{{name}}"

[[node]]
id = "cam"
exec = "gradeflow-synth"
params = {{ rate_hz = 50.0, dtype = "f32", shape = [24, 40] }}
[node.outputs.tensor]
dtype = "f32"
shape = [24, 40]

[[node]]
id = "view"
exec = "gradeflow-foxglove"
params = {{ port = {port} }}
inputs = {{ depth = {{ from = "cam/tensor", queue = 1, overflow = "latest" }} }}
"#
    ));
    let mut run = start_run(&s, &graph, &["--duration", "30s"]);
    let mut ws = connect(port);
    if let MaybeTlsStream::Plain(tcp) = ws.get_mut() {
        tcp.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    }
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut subscribed = false;
    let mut images = vec![];
    while images.len() < 3 {
        assert!(Instant::now() < deadline, "no frames: {}", log(&s));
        let msg = ws.read().expect("read from the server");
        let parsed = match &msg {
            Message::Text(t) => ServerMessage::parse_json(t),
            Message::Binary(b) => ServerMessage::parse_binary(b),
            _ => continue,
        }
        .expect("a foxglove.sdk.v1 message");
        match parsed {
            ServerMessage::Advertise(a) if !subscribed => {
                let ch = a
                    .channels
                    .iter()
                    .find(|c| c.topic == "/cam/tensor/image")
                    .unwrap_or_else(|| panic!("no depth image channel"));
                assert_eq!(ch.encoding, "protobuf");
                assert_eq!(ch.schema_name, "foxglove.RawImage");
                let sub = Subscribe::new([Subscription::new(7, ch.id)]);
                ws.send(Message::text(sub.to_string())).unwrap();
                subscribed = true;
            }
            ServerMessage::MessageData(m) => {
                assert_eq!(m.subscription_id, 7);
                images.push(RawImage::decode(&m.data[..]).expect("a RawImage"));
            }
            _ => {}
        }
    }
    for img in &images {
        assert_eq!((img.width, img.height), (40, 24));
        assert_eq!(img.encoding, "32FC1");
        assert_eq!(img.step, 40 * 4);
        // gradeflow-synth's payload: the frame id, then every byte frame_id % 251.
        let frame = u64::from_le_bytes(img.data[..8].try_into().unwrap());
        assert!(img.data[8..].iter().all(|b| u64::from(*b) == frame % 251));
        assert_eq!(img.data.len(), 24 * 40 * 4);
    }
    let _ = ws.close(None);
    unsafe { libc::kill(run.id() as i32, libc::SIGINT) };
    assert!(
        wait_for(&mut run, Duration::from_secs(10)).success(),
        "{}",
        log(&s)
    );
}
