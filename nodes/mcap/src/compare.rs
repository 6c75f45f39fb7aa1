//! Comparing the tensors of two recordings frame by frame: how a replay through a changed
//! graph differs from the recording it came from.

use crate::reader::{ReadError, RecordingReader};
use gradeflow_core::tensor::{DType, TensorHeader};
use serde::Serialize;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

#[derive(Debug, Default, Clone, Serialize)]
pub struct TopicComparison {
    /// Frames of the topic in the first and the second recording.
    pub frames_a: u64,
    pub frames_b: u64,
    /// Frame ids present in both.
    pub matched: u64,
    /// Matched frames with the same dtype, shape, flags and payload bytes.
    pub identical: u64,
    /// Largest absolute difference of a matched element (floats; NaN against a number
    /// counts as infinite), 0 when all are identical.
    pub max_abs_diff: f64,
}

/// Compare the tensor topics of `a` and `b` (only `ports`, when given). The first
/// recording's selected tensors are held in memory.
pub fn compare(
    a: &Path,
    b: &Path,
    ports: &[String],
) -> Result<BTreeMap<String, TopicComparison>, ReadError> {
    let wanted = |topic: &str| ports.is_empty() || ports.iter().any(|p| p == topic);
    let mut first: HashMap<(String, u64), (TensorHeader, Vec<u8>)> = HashMap::new();
    let mut out: BTreeMap<String, TopicComparison> = BTreeMap::new();
    let mut ra = RecordingReader::open(a)?;
    while let Some(m) = ra.next_message()? {
        if !m.channel.is_tensor() || !wanted(&m.channel.topic) {
            continue;
        }
        let (h, payload) = m.tensor().map_err(|e| ReadError {
            path: a.to_path_buf(),
            message: format!("topic {:?}: {e}", m.channel.topic),
        })?;
        out.entry(m.channel.topic.clone()).or_default().frames_a += 1;
        first.insert((m.channel.topic.clone(), h.frame_id), (h, payload.to_vec()));
    }
    if let Some(t) = ra.truncated() {
        tracing::warn!("{}: {t}", a.display());
    }
    let mut rb = RecordingReader::open(b)?;
    while let Some(m) = rb.next_message()? {
        if !m.channel.is_tensor() || !wanted(&m.channel.topic) {
            continue;
        }
        let (h, payload) = m.tensor().map_err(|e| ReadError {
            path: b.to_path_buf(),
            message: format!("topic {:?}: {e}", m.channel.topic),
        })?;
        let c = out.entry(m.channel.topic.clone()).or_default();
        c.frames_b += 1;
        let Some((ha, pa)) = first.get(&(m.channel.topic.clone(), h.frame_id)) else {
            continue;
        };
        c.matched += 1;
        let same_meta = ha.dtype == h.dtype && ha.shape() == h.shape() && ha.flags == h.flags;
        if same_meta && pa[..] == payload[..] {
            c.identical += 1;
        } else if same_meta {
            c.max_abs_diff = c.max_abs_diff.max(max_abs_diff(h.dtype(), pa, payload));
        } else {
            c.max_abs_diff = f64::INFINITY;
        }
    }
    if let Some(t) = rb.truncated() {
        tracing::warn!("{}: {t}", b.display());
    }
    Ok(out)
}

fn max_abs_diff(dtype: Option<DType>, a: &[u8], b: &[u8]) -> f64 {
    fn diff<T: bytemuck::Pod>(a: &[u8], b: &[u8], f: impl Fn(T) -> f64) -> f64 {
        let n = std::mem::size_of::<T>();
        a.chunks_exact(n)
            .zip(b.chunks_exact(n))
            .map(|(x, y)| {
                let (x, y) = (
                    f(bytemuck::pod_read_unaligned(x)),
                    f(bytemuck::pod_read_unaligned(y)),
                );
                match (x.is_nan(), y.is_nan()) {
                    (true, true) => 0.0,
                    (false, false) => (x - y).abs(),
                    _ => f64::INFINITY,
                }
            })
            .fold(0.0, f64::max)
    }
    match dtype {
        Some(DType::U8) => diff::<u8>(a, b, f64::from),
        Some(DType::U16) => diff::<u16>(a, b, f64::from),
        Some(DType::I16) => diff::<i16>(a, b, f64::from),
        Some(DType::I32) => diff::<i32>(a, b, f64::from),
        Some(DType::U32) => diff::<u32>(a, b, f64::from),
        Some(DType::U64) => diff::<u64>(a, b, |x| x as f64),
        Some(DType::F32 | DType::C32) => diff::<f32>(a, b, f64::from),
        Some(DType::F64) => diff::<f64>(a, b, |x| x),
        None => f64::INFINITY,
    }
}
