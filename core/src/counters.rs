//! Exact frame accounting per port, in a shared-memory file that outlives the node.
//!
//! Statistics published a few times a second lose whatever a node counted between its
//! last record and a SIGKILL, so they cannot balance an edge across restarts. These
//! counters are atomics in a file under `/dev/shm` that the supervisor creates before it
//! starts a node and reads after the node has gone: a count made is never lost. The file
//! lasts for the whole run, so a restarted incarnation counts on where its predecessor
//! stopped and learns the frame id it must resume after. A node started by hand, with no
//! file, counts in its own memory.
//!
//! In the crate, the SDK writes the counters and the supervisor reads them. The module is
//! public for the cross-process tests (`tests/tests/chaos.rs`), which read a node's file.
//!
//! Layout (native-endian u64 words): magic, version, input count, output count, then one
//! block of `WORDS` (8) words per output and per input, in the order of the node's entry in
//! the graph file (outputs, then inputs, each sorted by name, connected or not), then per
//! input a histogram of `LATENCY_BUCKETS` words: how long its frames took from their
//! publication to their delivery to the node ([`latency_bucket`]), which the run summary
//! gives per edge.

use crate::error::{Context, Error, ErrorKind, Result};
use memmap2::MmapMut;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

const MAGIC: u64 = u64::from_le_bytes(*b"gflowcnt");
const VERSION: u64 = 2;
const HEADER_WORDS: usize = 4;
/// Words per port block.
const WORDS: usize = 8;
/// Buckets of an input's latency histogram.
pub const LATENCY_BUCKETS: usize = 64;
/// The upper end of the first latency bucket.
const LATENCY_FLOOR_NS: f64 = 10_000.0;
/// Buckets per doubling of the latency: each is 26 % wide, so a quantile read from the
/// histogram is within 13 % of the true one.
const BUCKETS_PER_OCTAVE: f64 = 3.0;

/// The histogram bucket of a publication-to-delivery latency: 0 below 10 µs, then
/// 2^(1/3)-wide buckets; the last (from about 16 s) holds everything longer.
pub fn latency_bucket(ns: u64) -> usize {
    let ns = ns as f64;
    if ns < LATENCY_FLOOR_NS {
        return 0;
    }
    let b = 1.0 + (BUCKETS_PER_OCTAVE * (ns / LATENCY_FLOOR_NS).log2()).floor();
    (b as usize).min(LATENCY_BUCKETS - 1)
}

/// The latency a bucket stands for (ns): the geometric middle of its bounds.
fn bucket_latency_ns(b: usize) -> f64 {
    match b {
        0 => LATENCY_FLOOR_NS / 2.0,
        b => LATENCY_FLOOR_NS * 2f64.powf((b as f64 - 0.5) / BUCKETS_PER_OCTAVE),
    }
}

/// What an output counts, as word offsets in its block.
#[derive(Debug, Clone, Copy)]
#[repr(usize)]
pub enum OutputCount {
    /// Frames sent (end-of-stream not included).
    Published = 0,
    /// Frame id of the last frame sent, plus one (0: none yet).
    NextFrameId = 1,
    /// Acquisition time of the last frame sent.
    LastAcqNs = 2,
    /// Samples a lossless consumer never got because the producer was stopping.
    Backpressure = 3,
}

/// What an input counts, as word offsets in its block.
#[derive(Debug, Clone, Copy)]
#[repr(usize)]
pub enum InputCount {
    /// Samples taken from the subscriber, end-of-stream not included.
    Received = 0,
    /// Delivered to the node in input sets.
    Delivered = 1,
    /// Lost in a latest-only ring before the node took them (sequence gaps).
    Overflow = 2,
    /// Superseded by a newer frame, or not newer than a frame already taken.
    Stale = 3,
    /// Partner frames never arrived.
    Unmatched = 4,
    /// Past the input's age bound.
    Expired = 5,
    /// Rejected as malformed.
    Malformed = 6,
}

enum Memory {
    Shared(MmapMut),
    Own(Vec<AtomicU64>),
}

/// A node's counters.
pub struct Counters {
    memory: Memory,
    inputs: usize,
    outputs: usize,
}

/// The per-port totals the file held when it was read.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Snapshot {
    /// One block per output, indexed by [`OutputCount`], in the entry's output order (by name).
    pub outputs: Vec<[u64; WORDS]>,
    /// One block per input, indexed by [`InputCount`], in the entry's input order (by name).
    pub inputs: Vec<[u64; WORDS]>,
    /// Per input, its latency histogram ([`latency_bucket`]).
    pub latency: Vec<Vec<u64>>,
}

impl Snapshot {
    /// What output `port` counted; 0 for a port the file does not have.
    pub fn output(&self, port: usize, what: OutputCount) -> u64 {
        self.outputs.get(port).map_or(0, |b| b[what as usize])
    }

    /// What input `port` counted; 0 for a port the file does not have.
    pub fn input(&self, port: usize, what: InputCount) -> u64 {
        self.inputs.get(port).map_or(0, |b| b[what as usize])
    }

    /// The `q` quantile (0–1) of input `port`'s publication-to-delivery latency in
    /// milliseconds, to within 13 %; `None` before its first delivery.
    pub fn latency_quantile_ms(&self, port: usize, q: f64) -> Option<f64> {
        let hist = self.latency.get(port)?;
        let n: u64 = hist.iter().sum();
        if n == 0 {
            return None;
        }
        // The smallest bucket holding at least a fraction q of the samples.
        let rank = ((q * n as f64).ceil() as u64).clamp(1, n);
        let mut seen = 0;
        let b = hist.iter().position(|&c| {
            seen += c;
            seen >= rank
        })?;
        Some(bucket_latency_ns(b) / 1e6)
    }

    /// Frames input `port` took in and had not yet delivered or discarded.
    pub fn held(&self, port: usize) -> u64 {
        use InputCount::*;
        let settled: u64 = [Delivered, Stale, Unmatched, Expired, Malformed]
            .iter()
            .map(|&c| self.input(port, c))
            .sum();
        self.input(port, Received).saturating_sub(settled)
    }
}

fn words(inputs: usize, outputs: usize) -> usize {
    HEADER_WORDS + WORDS * (inputs + outputs) + LATENCY_BUCKETS * inputs
}

impl Counters {
    /// Create (or reset) the file for a node with these port counts.
    pub fn create(path: &Path, inputs: usize, outputs: usize) -> Result<()> {
        let mut header = vec![0u64; words(inputs, outputs)];
        header[..HEADER_WORDS].copy_from_slice(&[MAGIC, VERSION, inputs as u64, outputs as u64]);
        std::fs::write(path, bytemuck::cast_slice::<u64, u8>(&header))
            .with_context(ErrorKind::Io, || {
                format!("cannot create {}", path.display())
            })
    }

    /// Map an existing file, checking that it was laid out for these port counts.
    pub fn open(path: &Path, inputs: usize, outputs: usize) -> Result<Counters> {
        let doing = || format!("counters {}", path.display());
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open(path)
            .with_context(ErrorKind::Io, doing)?;
        // SAFETY: the file is only ever changed through atomics of this module, by one node
        // and read by its supervisor; its length is checked before any word is touched.
        let map = unsafe { MmapMut::map_mut(&file) }.with_context(ErrorKind::Io, doing)?;
        let counters = Counters {
            memory: Memory::Shared(map),
            inputs,
            outputs,
        };
        let want = [MAGIC, VERSION, inputs as u64, outputs as u64];
        let header =
            |i: usize| (counters.len() > i).then(|| counters.word(i).load(Ordering::Relaxed));
        if header(0) == Some(MAGIC) && header(1).is_some_and(|v| v != VERSION) {
            // The supervisor and this node were built from different versions of the core.
            return Err(Error::new(
                ErrorKind::Configuration,
                format!(
                    "{}: laid out by counters version {}, this node reads version {VERSION}: \
                     rebuild the workspace (and a Python node's package: core/python/install.sh)",
                    doing(),
                    header(1).unwrap_or_default()
                ),
            ));
        }
        let len_ok = counters.len() == words(inputs, outputs);
        if !len_ok || (0..HEADER_WORDS).any(|i| header(i) != Some(want[i])) {
            return Err(Error::new(
                ErrorKind::Io,
                format!(
                    "{}: not laid out for {inputs} inputs and {outputs} outputs",
                    doing()
                ),
            ));
        }
        Ok(counters)
    }

    /// Counters in the node's own memory (no supervisor).
    pub fn in_memory(inputs: usize, outputs: usize) -> Counters {
        Counters {
            memory: Memory::Own(
                (0..words(inputs, outputs))
                    .map(|_| AtomicU64::new(0))
                    .collect(),
            ),
            inputs,
            outputs,
        }
    }

    /// Read a file that a node may still be writing.
    pub fn read(path: &Path, inputs: usize, outputs: usize) -> Result<Snapshot> {
        Ok(Counters::open(path, inputs, outputs)?.snapshot())
    }

    fn len(&self) -> usize {
        match &self.memory {
            Memory::Shared(m) => m.len() / 8,
            Memory::Own(v) => v.len(),
        }
    }

    fn word(&self, i: usize) -> &AtomicU64 {
        match &self.memory {
            Memory::Shared(m) => {
                assert!(i < m.len() / 8);
                // SAFETY: in bounds (above), and the map is page-aligned, so every word is
                // aligned for AtomicU64.
                unsafe { &*(m.as_ptr() as *const AtomicU64).add(i) }
            }
            Memory::Own(v) => &v[i],
        }
    }

    fn output_word(&self, port: usize, what: OutputCount) -> &AtomicU64 {
        assert!(port < self.outputs);
        self.word(HEADER_WORDS + WORDS * port + what as usize)
    }

    fn input_word(&self, port: usize, what: InputCount) -> &AtomicU64 {
        assert!(port < self.inputs);
        self.word(HEADER_WORDS + WORDS * (self.outputs + port) + what as usize)
    }

    /// Add `n` to what output `port` counts (a relaxed atomic add, visible to the supervisor).
    pub fn add_output(&self, port: usize, what: OutputCount, n: u64) {
        self.output_word(port, what).fetch_add(n, Ordering::Relaxed);
    }

    /// Overwrite a gauge of output `port` ([`OutputCount::NextFrameId`],
    /// [`OutputCount::LastAcqNs`]).
    pub fn set_output(&self, port: usize, what: OutputCount, v: u64) {
        self.output_word(port, what).store(v, Ordering::Relaxed);
    }

    fn latency_word(&self, port: usize, bucket: usize) -> &AtomicU64 {
        assert!(port < self.inputs && bucket < LATENCY_BUCKETS);
        let start = HEADER_WORDS + WORDS * (self.outputs + self.inputs);
        self.word(start + LATENCY_BUCKETS * port + bucket)
    }

    /// Count a frame of input `port` delivered `ns` after its publication.
    pub fn add_latency(&self, port: usize, ns: u64) {
        self.latency_word(port, latency_bucket(ns))
            .fetch_add(1, Ordering::Relaxed);
    }

    /// Add `n` to what input `port` counts (nothing is written for `n == 0`).
    pub fn add_input(&self, port: usize, what: InputCount, n: u64) {
        if n > 0 {
            self.input_word(port, what).fetch_add(n, Ordering::Relaxed);
        }
    }

    /// Every port's counts now, word by word (each word read atomically, the set not at once).
    pub fn snapshot(&self) -> Snapshot {
        let block = |start: usize| {
            let mut b = [0u64; WORDS];
            for (k, w) in b.iter_mut().enumerate() {
                *w = self.word(start + k).load(Ordering::Relaxed);
            }
            b
        };
        Snapshot {
            outputs: (0..self.outputs)
                .map(|p| block(HEADER_WORDS + WORDS * p))
                .collect(),
            inputs: (0..self.inputs)
                .map(|p| block(HEADER_WORDS + WORDS * (self.outputs + p)))
                .collect(),
            latency: (0..self.inputs)
                .map(|p| {
                    (0..LATENCY_BUCKETS)
                        .map(|b| self.latency_word(p, b).load(Ordering::Relaxed))
                        .collect()
                })
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_of_another_version_is_refused_saying_so() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("n.counters");
        Counters::create(&path, 1, 1).unwrap();
        let mut bytes = std::fs::read(&path).unwrap();
        bytes[8..16].copy_from_slice(&1u64.to_ne_bytes());
        std::fs::write(&path, bytes).unwrap();
        let err = Counters::open(&path, 1, 1)
            .err()
            .expect("refused")
            .to_string();
        assert!(
            err.contains("counters version 1") && err.contains("rebuild"),
            "{err}"
        );
    }

    #[test]
    fn latency_quantiles_come_back_within_the_bucket_width() {
        let c = Counters::in_memory(2, 0);
        // 1,000 latencies spread from 50 µs to 500 ms, on input 1 only.
        let lat: Vec<u64> = (0..1000).map(|i| 50_000 + i * 500_000).collect();
        for &ns in &lat {
            c.add_latency(1, ns);
        }
        let s = c.snapshot();
        assert_eq!(
            s.latency_quantile_ms(0, 0.5),
            None,
            "nothing delivered on input 0"
        );
        for q in [0.01, 0.5, 0.9, 0.99] {
            let truth = lat[((q * 1000.0) as usize).min(999)] as f64 / 1e6;
            let got = s.latency_quantile_ms(1, q).unwrap();
            assert!(
                (got / truth - 1.0).abs() < 0.13,
                "q {q}: {got} ms, truly {truth} ms"
            );
        }
    }

    #[test]
    fn latency_buckets_cover_microseconds_to_seconds() {
        assert_eq!(latency_bucket(0), 0);
        assert_eq!(latency_bucket(9_999), 0);
        assert_eq!(latency_bucket(10_000), 1);
        assert_eq!(latency_bucket(20_000), 4, "three buckets per doubling");
        assert!(
            latency_bucket(10_000_000_000) < LATENCY_BUCKETS - 1,
            "10 s is resolved"
        );
        assert_eq!(latency_bucket(u64::MAX), LATENCY_BUCKETS - 1);
        for b in 1..LATENCY_BUCKETS - 1 {
            assert_eq!(
                latency_bucket(bucket_latency_ns(b) as u64),
                b,
                "bucket {b}'s middle"
            );
        }
    }

    #[test]
    fn counts_made_through_one_mapping_are_read_through_another() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("n.counters");
        Counters::create(&path, 2, 1).unwrap();
        let node = Counters::open(&path, 2, 1).unwrap();
        node.add_output(0, OutputCount::Published, 3);
        node.set_output(0, OutputCount::NextFrameId, 42);
        node.add_input(1, InputCount::Received, 5);
        node.add_input(1, InputCount::Delivered, 3);
        node.add_input(1, InputCount::Unmatched, 1);
        let s = Counters::read(&path, 2, 1).unwrap();
        assert_eq!(s.output(0, OutputCount::Published), 3);
        assert_eq!(s.output(0, OutputCount::NextFrameId), 42);
        assert_eq!(s.input(1, InputCount::Received), 5);
        assert_eq!(s.held(1), 1);
        assert_eq!(s.held(0), 0);
    }

    #[test]
    fn a_file_laid_out_for_other_ports_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("n.counters");
        Counters::create(&path, 2, 1).unwrap();
        assert!(Counters::open(&path, 1, 2).is_err());
        std::fs::write(&path, b"not counters").unwrap();
        assert!(Counters::open(&path, 2, 1).is_err());
    }
}
