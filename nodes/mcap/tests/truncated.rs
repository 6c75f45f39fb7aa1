//! A recording cut off anywhere — a crash, a kill, a full disk — reads back up to its last
//! complete message, and says that it was cut off.

use gradeflow_core::graph::{Dim, OutputSpec};
use gradeflow_core::tensor::{DType, TensorHeader};
use gradeflow_mcap::format;
use gradeflow_mcap::reader::RecordingReader;
use gradeflow_mcap::writer::RecordingWriter;
use std::collections::BTreeMap;
use std::path::Path;

fn spec(shape: &[u64]) -> OutputSpec {
    OutputSpec {
        dtype: DType::F32,
        shape: shape.iter().map(|&d| Dim::Fixed(d)).collect(),
        max_bytes: None,
    }
}

/// A recorded tensor: (port, header, payload).
type Tensor = (String, TensorHeader, Vec<u8>);

/// Tensors of two ports, in writing order.
fn tensors() -> Vec<Tensor> {
    let mut out = vec![];
    for f in 0..8u64 {
        for (port, shape) in [("cam/depth", vec![4u64, 3]), ("cam/k", vec![4])] {
            let mut h = TensorHeader::new(DType::F32, &shape).unwrap();
            h.frame_id = f;
            h.seq = f;
            h.acq_time_ns = 1_000_000_000 + f * 100_000_000;
            h.pub_time_ns = h.acq_time_ns + 5;
            let n = h.payload_bytes().unwrap() / 4;
            let v: Vec<f32> = (0..n).map(|i| (f * 1000 + i as u64) as f32 * 0.5).collect();
            out.push((port.to_string(), h, bytemuck::cast_slice(&v).to_vec()));
        }
    }
    out
}

fn write(path: &Path, finish: bool) -> Vec<Tensor> {
    let ts = tensors();
    let mut w = RecordingWriter::create(path).unwrap();
    w.attach_graph("[graph]\nname = \"t\"\n").unwrap();
    let depth = w.add_tensor_channel("cam/depth", &spec(&[4, 3])).unwrap();
    let k = w.add_tensor_channel("cam/k", &spec(&[4])).unwrap();
    for (port, h, p) in &ts {
        let ch = if port == "cam/depth" { depth } else { k };
        w.write_tensor(ch, h, p, h.pub_time_ns).unwrap();
    }
    if finish {
        w.finish(BTreeMap::new()).unwrap();
    }
    ts
}

fn read_all(path: &Path) -> (Vec<Tensor>, Option<String>) {
    let mut r = RecordingReader::open(path).unwrap();
    let mut out = vec![];
    while let Some(m) = r.next_message().unwrap() {
        let (h, p) = m.tensor().unwrap();
        out.push((m.channel.topic.clone(), h, p.to_vec()));
    }
    (out, r.truncated().map(str::to_string))
}

#[test]
fn a_complete_recording_reads_back_bit_exact() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("rec.mcap");
    let written = write(&path, true);
    let (read, truncated) = read_all(&path);
    assert_eq!(truncated, None);
    assert_eq!(read, written);
}

#[test]
fn a_recording_cut_at_any_byte_reads_up_to_its_last_complete_message() {
    let dir = tempfile::tempdir().unwrap();
    let full = dir.path().join("rec.mcap");
    let written = write(&full, true);
    let bytes = std::fs::read(&full).unwrap();
    let mut last = 0;
    for len in 0..bytes.len() {
        let cut = std::io::Cursor::new(bytes[..len].to_vec());
        let mut r = RecordingReader::new(Path::new("cut.mcap"), cut);
        let mut read = vec![];
        // Never an error, never a panic: a cut-off file just ends.
        while let Some(m) = r
            .next_message()
            .unwrap_or_else(|e| panic!("cut at {len}: {e}"))
        {
            let (h, p) = m.tensor().unwrap();
            read.push((m.channel.topic.clone(), h, p.to_vec()));
        }
        assert!(r.truncated().is_some(), "cut at {len} not reported");
        let k = read.len();
        assert_eq!(read[..], written[..k], "cut at {len}");
        assert!(
            k >= last,
            "cut at {len}: fewer messages than a shorter prefix"
        );
        if k > last {
            // The message just completed ends exactly here: nothing complete is ever lost.
            let (_, h, p) = &written[k - 1];
            let mut encoded = vec![];
            format::encode(h, p, &mut encoded);
            assert!(bytes[..len].ends_with(&encoded), "cut at {len}");
            last = k;
        }
    }
    assert_eq!(last, written.len());
}

#[test]
fn a_recording_that_was_never_finished_keeps_every_message() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("crashed.mcap");
    // Dropped without finish: what a killed recorder leaves (minus its unflushed buffer).
    let written = write(&path, false);
    let (read, truncated) = read_all(&path);
    assert_eq!(read, written);
    assert!(truncated.unwrap().contains("interrupted"));
}

#[test]
fn a_full_disk_stops_the_writer_and_says_so() {
    let dev_full = Path::new("/dev/full");
    if !dev_full.exists() {
        return;
    }
    let mut w = RecordingWriter::create(dev_full).unwrap();
    let ch = w
        .add_tensor_channel("cam/depth", &spec(&[512, 1024]))
        .unwrap();
    let h = TensorHeader::new(DType::F32, &[512, 1024]).unwrap();
    let payload = vec![0u8; 512 * 1024 * 4];
    // Larger than the write buffer, so it reaches the disk at once.
    let e = w.write_tensor(ch, &h, &payload, 1).unwrap_err();
    assert!(e.to_string().contains("/dev/full"), "{e}");
    assert!(w.failed().is_some());
    let again = w.write_tensor(ch, &h, &payload, 2).unwrap_err();
    assert!(
        again.to_string().contains("writing stopped earlier"),
        "{again}"
    );
}
