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
//! the graph file (outputs, then inputs, each sorted by name, connected or not).

use crate::error::{Context, Error, ErrorKind, Result};
use memmap2::MmapMut;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

const MAGIC: u64 = u64::from_le_bytes(*b"gflowcnt");
const VERSION: u64 = 1;
const HEADER_WORDS: usize = 4;
/// Words per port block.
const WORDS: usize = 8;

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
    HEADER_WORDS + WORDS * (inputs + outputs)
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
        let len_ok = counters.len() == words(inputs, outputs);
        if !len_ok || (0..HEADER_WORDS).any(|i| counters.word(i).load(Ordering::Relaxed) != want[i])
        {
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
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
