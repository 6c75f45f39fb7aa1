//! Comparing the tensors of two recordings frame by frame: how a replay through a changed
//! graph differs from the recording it came from.

use crate::reader::{ReadError, RecordingReader};
use gradeflow_core::tensor::{DType, TensorHeader};
use serde::Serialize;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

/// How one topic of two recordings compares.
#[derive(Debug, Default, Clone, Serialize)]
pub struct TopicComparison {
    /// Frames of the topic in the first recording.
    pub frames_a: u64,
    /// Frames of the topic in the second recording.
    pub frames_b: u64,
    /// Frame ids present in both.
    pub matched: u64,
    /// Matched frames with the same dtype, shape, flags and payload bytes.
    pub identical: u64,
    /// Matched frames whose dtype, shape or flags differ (their elements are not compared).
    pub mismatched: u64,
    /// Elements of matched frames that differ.
    pub elements_differing: u64,
    /// Of those, elements that are NaN (no value, e.g. no depth) in one recording only.
    pub nan_mismatch: u64,
    /// Largest absolute difference over elements that are numbers in both.
    pub max_abs_diff: f64,
    /// Mean absolute difference over the same elements.
    pub mean_abs_diff: f64,
    #[serde(skip)]
    sum_abs_diff: f64,
    #[serde(skip)]
    numbers: u64,
}

impl TopicComparison {
    fn add(&mut self, dtype: Option<DType>, a: &[u8], b: &[u8]) {
        fn each<T: bytemuck::Pod>(
            a: &[u8],
            b: &[u8],
            f: impl Fn(T) -> f64,
            mut g: impl FnMut(f64, f64),
        ) {
            let n = std::mem::size_of::<T>();
            for (x, y) in a.chunks_exact(n).zip(b.chunks_exact(n)) {
                g(
                    f(bytemuck::pod_read_unaligned(x)),
                    f(bytemuck::pod_read_unaligned(y)),
                );
            }
        }
        let mut g = |x: f64, y: f64| match (x.is_nan(), y.is_nan()) {
            (true, true) => {}
            (false, false) => {
                let d = (x - y).abs();
                self.numbers += 1;
                self.sum_abs_diff += d;
                self.max_abs_diff = self.max_abs_diff.max(d);
                self.elements_differing += u64::from(d > 0.0);
            }
            _ => {
                self.nan_mismatch += 1;
                self.elements_differing += 1;
            }
        };
        match dtype {
            Some(DType::U8) => each::<u8>(a, b, f64::from, &mut g),
            Some(DType::U16) => each::<u16>(a, b, f64::from, &mut g),
            Some(DType::I16) => each::<i16>(a, b, f64::from, &mut g),
            Some(DType::I32) => each::<i32>(a, b, f64::from, &mut g),
            Some(DType::U32) => each::<u32>(a, b, f64::from, &mut g),
            Some(DType::U64) => each::<u64>(a, b, |x| x as f64, &mut g),
            Some(DType::F32 | DType::C32) => each::<f32>(a, b, f64::from, &mut g),
            Some(DType::F64) => each::<f64>(a, b, |x| x, &mut g),
            None => {}
        }
        self.mean_abs_diff = self.sum_abs_diff / self.numbers.max(1) as f64;
    }

    /// Whether every matched frame agrees within `tolerance` (no NaN mismatches, same
    /// dtype, shape and flags).
    pub fn within(&self, tolerance: f64) -> bool {
        self.matched > 0
            && self.mismatched == 0
            && self.nan_mismatch == 0
            && self.max_abs_diff <= tolerance
    }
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
        if !same_meta {
            c.mismatched += 1;
        } else if pa[..] == payload[..] {
            c.identical += 1;
        } else {
            c.add(h.dtype(), pa, payload);
        }
    }
    if let Some(t) = rb.truncated() {
        tracing::warn!("{}: {t}", b.display());
    }
    Ok(out)
}
