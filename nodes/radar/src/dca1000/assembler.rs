//! Frames from DCA1000 data packets, placed by their byte counts alone.
//!
//! The card counts the bytes it has sent since recording started, so within one stream a
//! packet's byte count says exactly where its payload goes and frame boundaries are the
//! multiples of the frame size. Sequence numbers are not needed and not used.
//!
//! Each packet, compared with the next expected byte count, is one of:
//! - **in stream**: in order, or ahead by at most [`MAX_FILL_FRAMES`] frames: the gap is
//!   lost packets, zero-filled, and the frames it touches are flagged incomplete;
//! - **late**: behind, but by at most one frame: a reordered or duplicated packet of the
//!   current stream, discarded;
//! - **a break**: further ahead, further behind, or new bytes at byte count 0 (a copy of
//!   the first packet is merely late). A real DCA1000
//!   breaks its stream only when it restarts (stop/start record, power blip), but one
//!   corrupted or hostile datagram looks the same. So a break is held, and decided by the
//!   next packet: if that one carries exactly the bytes after the held packet, the stream
//!   really jumped and the assembler resyncs on it; if the old stream goes on instead, the held packet was stray
//!   and is discarded, and no frame of the old stream is lost to it.
//!
//! On a resync the partly filled frame is abandoned (counted) and the frame boundary is
//! re-anchored on the new stream: after a restart (byte count behind) the card counts from
//! 0 again, so boundaries are the multiples of the frame size, and a restart whose first
//! packets were lost starts with an incomplete frame, as joining a stream mid-frame does;
//! after a forward jump, at the first frame boundary at or after the jump, the bytes before
//! it (the tail of a frame whose start never came) discarded.
//!
//! Frame indices never go backwards and never repeat, so downstream consumers can align on
//! them: the first frame takes the stream's index (byte count / frame size), every later
//! frame the next index, whether it was received, zero-filled or follows a resync. Across a
//! resync they therefore keep counting on instead of following the new stream's byte count.
//!
//! Every datagram is counted in [`CaptureStats`] as placed or discarded for a reason, and
//! every payload byte received either lands in a frame or is counted as discarded; only a
//! break still held when the capture ends is neither.

use super::parse_data_packet;

/// The largest forward gap, in frames, that is zero-filled as lost packets of the same
/// stream. A busy host or an overflowing socket buffer loses packets for milliseconds, a
/// frame or two at GRT's 20 Hz; 4 frames (200 ms) is well beyond that. A larger jump is a
/// new stream (or a corrupt byte count): filling it would publish nothing but zeros, and a
/// single count 2^46 bytes ahead would mean tens of millions of frames.
pub const MAX_FILL_FRAMES: u64 = 4;

/// A frame taken off the stream.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frame {
    /// Position in the capture: increases by one per emitted frame (see the module docs).
    pub index: u64,
    /// Its raw ADC bytes, lost ones zero-filled.
    pub bytes: Vec<u8>,
    /// False when some of its bytes were lost and zero-filled.
    pub complete: bool,
    /// Wall-clock time (ns since the UNIX epoch) its first received packet arrived.
    pub time_ns: u64,
}

/// What the assembler has seen, for the node's statistics.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct CaptureStats {
    /// Datagrams pushed, whatever became of them.
    pub packets: u64,
    /// Payload bytes placed in frames.
    pub bytes: u64,
    /// Shorter than a header, or without payload: discarded.
    pub malformed: u64,
    /// Up to a frame behind: reordered or duplicated packets, discarded.
    pub out_of_order: u64,
    /// Broke the stream and were not continued by the next packet: discarded.
    pub stray: u64,
    /// Payload bytes received but placed in no frame (late, stray, or before the first
    /// frame boundary after a resync).
    pub discarded_bytes: u64,
    /// Bytes zero-filled because their packets never arrived.
    pub lost_bytes: u64,
    /// Frames emitted with every byte.
    pub frames_complete: u64,
    /// Frames emitted with bytes zero-filled.
    pub frames_incomplete: u64,
    /// Resyncs on a byte count that jumped ahead by more than [`MAX_FILL_FRAMES`] frames.
    pub jumps: u64,
    /// Bytes the byte count skipped at those jumps: lost, or never sent at all.
    pub jumped_bytes: u64,
    /// Resyncs on a byte count that went back: the card restarted its stream.
    pub restarts: u64,
    /// Partly filled frames abandoned at a resync.
    pub frames_abandoned: u64,
}

impl CaptureStats {
    /// Datagrams discarded whole, for any reason.
    pub fn discarded(&self) -> u64 {
        self.malformed + self.out_of_order + self.stray
    }
}

/// A packet that broke the stream, waiting for the next one to confirm it.
struct Held {
    offset: u64,
    payload: Vec<u8>,
    time_ns: u64,
}

impl Held {
    fn end(&self) -> u64 {
        self.offset + self.payload.len() as u64
    }
}

/// How a packet's byte count relates to the stream being assembled.
enum Fit {
    InStream,
    Late,
    Break,
}

/// Reassembles frames of `frame_bytes` from data packets.
pub struct Assembler {
    frame_bytes: usize,
    /// Stream offset of the frame being filled, once the stream has started.
    frame_start: Option<u64>,
    /// Index the frame being filled will be emitted with.
    frame_index: u64,
    /// Next expected stream offset.
    next: u64,
    current: Vec<u8>,
    complete: bool,
    /// When the first bytes of the current frame arrived.
    frame_time_ns: u64,
    held: Option<Held>,
    /// What it has seen so far.
    pub stats: CaptureStats,
}

impl Assembler {
    /// An assembler of frames of `frame_bytes` bytes (at least one).
    pub fn new(frame_bytes: usize) -> Assembler {
        assert!(frame_bytes > 0, "frames hold at least one byte");
        Assembler {
            frame_bytes,
            frame_start: None,
            frame_index: 0,
            next: 0,
            current: vec![0; frame_bytes],
            complete: true,
            frame_time_ns: 0,
            held: None,
            stats: CaptureStats::default(),
        }
    }

    /// The size of the frames it emits.
    pub fn frame_bytes(&self) -> usize {
        self.frame_bytes
    }

    fn max_fill(&self) -> u64 {
        MAX_FILL_FRAMES * self.frame_bytes as u64
    }

    /// Feed one datagram received at `now_ns`; completed frames (complete or not) are
    /// passed to `emit`: those its payload completes, and at most [`MAX_FILL_FRAMES`]
    /// zero-filled ones, so the work per datagram is bounded whatever its byte count.
    pub fn push(&mut self, datagram: &[u8], now_ns: u64, mut emit: impl FnMut(Frame)) {
        self.stats.packets += 1;
        let p = match parse_data_packet(datagram) {
            Some(p) if !p.payload.is_empty() => p,
            _ => {
                self.stats.malformed += 1;
                return;
            }
        };
        if self.frame_start.is_none() {
            // The stream may be joined mid-frame: that frame's earlier bytes count as lost.
            let fb = self.frame_bytes as u64;
            self.anchor(p.offset / fb * fb, now_ns);
            self.frame_index = p.offset / fb;
        }
        if let Some(held) = self.held.take() {
            // Exactly the next bytes: random or hostile datagrams practically never are.
            if p.offset == held.end() {
                self.resync(&held);
                self.place(held.offset, &held.payload, held.time_ns, &mut emit);
                self.place(p.offset, p.payload, now_ns, &mut emit);
                return;
            }
            self.held = Some(held);
        }
        match self.fit(p.offset, p.payload) {
            Fit::InStream => {
                if let Some(stray) = self.held.take() {
                    self.stats.stray += 1;
                    self.stats.discarded_bytes += stray.payload.len() as u64;
                }
                self.place(p.offset, p.payload, now_ns, &mut emit);
            }
            Fit::Late => {
                self.stats.out_of_order += 1;
                self.stats.discarded_bytes += p.payload.len() as u64;
            }
            Fit::Break => {
                if let Some(stray) = self.held.take() {
                    self.stats.stray += 1;
                    self.stats.discarded_bytes += stray.payload.len() as u64;
                }
                self.held = Some(Held {
                    offset: p.offset,
                    payload: p.payload.to_vec(),
                    time_ns: now_ns,
                });
            }
        }
    }

    fn fit(&self, offset: u64, payload: &[u8]) -> Fit {
        if offset >= self.next {
            if offset - self.next <= self.max_fill() {
                Fit::InStream
            } else {
                Fit::Break
            }
        } else if self.next - offset > self.frame_bytes as u64
            || (offset == 0 && !self.already_placed(offset, payload))
        {
            // Byte count 0 starts a stream: new bytes there are a restart even before the
            // old stream got a frame further.
            Fit::Break
        } else {
            Fit::Late
        }
    }

    /// Whether `payload` at `offset` is a copy of bytes the current frame already holds.
    fn already_placed(&self, offset: u64, payload: &[u8]) -> bool {
        let start = self.frame_start.expect("started");
        offset >= start
            && offset + payload.len() as u64 <= self.next
            && self.current[(offset - start) as usize..][..payload.len()] == *payload
    }

    /// Start a new stream at the held packet, which the next packet has confirmed.
    fn resync(&mut self, held: &Held) {
        let fb = self.frame_bytes as u64;
        if self.next > self.frame_start.expect("started") {
            self.stats.frames_abandoned += 1;
        }
        if held.offset < self.next {
            self.stats.restarts += 1;
            self.anchor(held.offset / fb * fb, held.time_ns);
        } else {
            self.stats.jumps += 1;
            self.stats.jumped_bytes += held.offset - self.next;
            self.anchor(held.offset.div_ceil(fb) * fb, held.time_ns);
            // Expect the tail before the boundary, so that its packets are not taken as late.
            self.next = held.offset;
        }
    }

    /// Begin an empty frame at stream offset `start`; it keeps the index it would have had.
    fn anchor(&mut self, start: u64, now_ns: u64) {
        self.frame_start = Some(start);
        self.next = start;
        self.current.fill(0);
        self.complete = true;
        self.frame_time_ns = now_ns;
    }

    /// Put an in-stream payload in place: bytes before the frame being filled (only ever
    /// the tail before a boundary re-anchored after a jump) are discarded, a gap from the
    /// expected offset to it is zero-filled.
    fn place(
        &mut self,
        mut offset: u64,
        mut payload: &[u8],
        now_ns: u64,
        emit: &mut impl FnMut(Frame),
    ) {
        let start = self.frame_start.expect("started");
        if offset < start {
            let skip = (start - offset).min(payload.len() as u64) as usize;
            self.stats.discarded_bytes += skip as u64;
            payload = &payload[skip..];
            offset += skip as u64;
            self.next = self.next.max(offset);
        }
        if payload.is_empty() {
            return;
        }
        self.stats.bytes += payload.len() as u64;
        let from = self.next.max(start);
        if offset > from {
            self.stats.lost_bytes += offset - from;
            self.mark_gap(from, offset, emit);
        }
        while !payload.is_empty() {
            let within = (offset - self.frame_start.expect("started")) as usize;
            let n = payload.len().min(self.frame_bytes - within);
            self.current[within..within + n].copy_from_slice(&payload[..n]);
            offset += n as u64;
            payload = &payload[n..];
            if within + n == self.frame_bytes {
                self.finish_frame(emit);
                self.frame_time_ns = now_ns;
            }
        }
        self.next = offset;
    }

    /// Zero-fill [from, to) and flag the frames it touches; whole lost frames are emitted
    /// as incomplete so every frame index is accounted for.
    fn mark_gap(&mut self, from: u64, to: u64, emit: &mut impl FnMut(Frame)) {
        let mut at = from;
        while at < to {
            let within = (at - self.frame_start.expect("started")) as usize;
            let n = ((to - at) as usize).min(self.frame_bytes - within);
            self.current[within..within + n].fill(0);
            self.complete = false;
            at += n as u64;
            if within + n == self.frame_bytes {
                self.finish_frame(emit);
            }
        }
    }

    fn finish_frame(&mut self, emit: &mut impl FnMut(Frame)) {
        let start = self.frame_start.expect("started");
        let frame = Frame {
            index: self.frame_index,
            bytes: std::mem::replace(&mut self.current, vec![0; self.frame_bytes]),
            complete: self.complete,
            time_ns: self.frame_time_ns,
        };
        if frame.complete {
            self.stats.frames_complete += 1;
        } else {
            self.stats.frames_incomplete += 1;
        }
        emit(frame);
        self.frame_start = Some(start + self.frame_bytes as u64);
        self.frame_index += 1;
        self.complete = true;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dca1000::{DATA_HEADER as DATA_HEADER_LEN, encode_data_packet};

    fn packet(seq: u32, offset: u64, payload: &[u8]) -> Vec<u8> {
        let mut p = vec![];
        encode_data_packet(seq, offset, payload, &mut p);
        p
    }

    /// The packets of `stream` sent from byte count `base`, `size` bytes each.
    fn packets_from(stream: &[u8], size: usize, base: u64) -> Vec<Vec<u8>> {
        stream
            .chunks(size)
            .enumerate()
            .map(|(i, chunk)| packet(i as u32, base + (i * size) as u64, chunk))
            .collect()
    }

    fn packets(stream: &[u8], size: usize) -> Vec<Vec<u8>> {
        packets_from(stream, size, 0)
    }

    fn pattern(len: usize, seed: u32) -> Vec<u8> {
        (0..len as u32)
            .map(|i| (i.wrapping_mul(7).wrapping_add(seed) % 251) as u8)
            .collect()
    }

    fn assemble(frame: usize, pkts: &[Vec<u8>]) -> (Vec<Frame>, CaptureStats) {
        let mut a = Assembler::new(frame);
        let mut frames = vec![];
        for p in pkts {
            a.push(p, 0, |f| frames.push(f));
        }
        (frames, a.stats)
    }

    fn indices(frames: &[Frame]) -> Vec<u64> {
        frames.iter().map(|f| f.index).collect()
    }

    #[test]
    fn in_order_stream_gives_exact_frames_even_across_packet_boundaries() {
        let stream: Vec<u8> = (0..1000u32).map(|i| (i * 7 % 251) as u8).collect();
        let (frames, stats) = assemble(100, &packets(&stream, 33));
        assert_eq!(frames.len(), 10);
        for (i, f) in frames.iter().enumerate() {
            assert!(f.complete);
            assert_eq!(f.index, i as u64);
            assert_eq!(f.bytes, stream[i * 100..(i + 1) * 100]);
        }
        assert_eq!(stats.frames_complete, 10);
    }

    #[test]
    fn lost_packets_are_zero_filled_and_flagged() {
        let stream = vec![9u8; 400];
        let mut pkts = packets(&stream, 50);
        pkts.remove(3); // bytes 150..200 of frame 1
        let (frames, stats) = assemble(100, &pkts);
        assert_eq!(
            frames.iter().map(|f| f.complete).collect::<Vec<_>>(),
            vec![true, false, true, true]
        );
        assert_eq!(&frames[1].bytes[50..], &[0u8; 50]);
        assert_eq!(stats.lost_bytes, 50);
    }

    #[test]
    fn a_whole_lost_frame_is_still_emitted_as_incomplete() {
        let stream = vec![1u8; 500];
        let pkts: Vec<_> = packets(&stream, 50)
            .into_iter()
            .enumerate()
            .filter(|(i, _)| !(2..6).contains(i))
            .map(|(_, p)| p)
            .collect();
        let (frames, _) = assemble(100, &pkts);
        assert_eq!(
            frames.iter().map(|f| f.index).collect::<Vec<_>>(),
            vec![0, 1, 2, 3, 4]
        );
        assert_eq!(frames.iter().filter(|f| !f.complete).count(), 2);
    }

    #[test]
    fn reordered_duplicated_and_short_packets_are_discarded_and_counted() {
        let stream = vec![3u8; 300];
        let mut pkts = packets(&stream, 50);
        pkts.swap(1, 2);
        pkts.insert(4, pkts[3].clone());
        pkts.insert(0, vec![1, 2, 3]);
        let (frames, stats) = assemble(100, &pkts);
        assert_eq!(stats.malformed, 1);
        assert_eq!(stats.out_of_order, 2, "{stats:?}");
        assert_eq!(frames.len(), 3);
        assert!(
            !frames[0].complete,
            "the reordered packet's bytes were lost"
        );
    }

    #[test]
    fn a_stream_joined_mid_frame_starts_with_an_incomplete_frame() {
        let stream: Vec<u8> = (0..600).map(|i| i as u8).collect();
        let pkts = packets(&stream, 50);
        let (frames, _) = assemble(100, &pkts[3..]);
        assert_eq!(frames[0].index, 1);
        assert!(!frames[0].complete);
        assert!(frames[1].complete && frames[1].bytes == stream[200..300]);
    }

    #[test]
    fn a_lone_datagram_2_pow_46_ahead_is_stray_and_costs_no_frame() {
        let stream = pattern(1000, 1);
        let mut pkts = packets(&stream, 50);
        pkts.insert(5, packet(99, 1 << 46, &[7; 50]));
        let (frames, stats) = assemble(100, &pkts);
        assert_eq!(indices(&frames), (0..10).collect::<Vec<_>>());
        for (i, f) in frames.iter().enumerate() {
            assert!(
                f.complete && f.bytes == stream[i * 100..(i + 1) * 100],
                "frame {i}"
            );
        }
        assert_eq!(
            (stats.stray, stats.jumps, stats.lost_bytes),
            (1, 0, 0),
            "{stats:?}"
        );
        assert_eq!(stats.discarded_bytes, 50);
    }

    #[test]
    fn a_stream_that_jumps_2_pow_46_ahead_is_resynced_at_the_next_frame_boundary() {
        let before = pattern(250, 2);
        let after = pattern(1000, 3);
        let jump = 1u64 << 46; // not a multiple of 100: the first bytes end a frame
        let mut pkts = packets(&before, 50);
        pkts.extend(packets_from(&after, 50, jump));
        let (frames, stats) = assemble(100, &pkts);
        // Frames 0 and 1, frame 2 (half filled) abandoned, then the new stream's whole
        // frames: its first 4 bytes are the tail of a frame that never started.
        let boundary = (jump.div_ceil(100) * 100 - jump) as usize;
        assert!(boundary > 0 && boundary < 50, "{boundary}");
        let whole = (after.len() - boundary) / 100;
        assert_eq!(indices(&frames), (0..2 + whole as u64).collect::<Vec<_>>());
        for (k, f) in frames[2..].iter().enumerate() {
            let from = boundary + k * 100;
            assert!(
                f.complete && f.bytes == after[from..from + 100],
                "frame {k}"
            );
        }
        assert_eq!(
            (
                stats.jumps,
                stats.restarts,
                stats.frames_abandoned,
                stats.lost_bytes
            ),
            (1, 0, 1, 0),
            "{stats:?}"
        );
        assert_eq!(stats.discarded_bytes, boundary as u64);
        assert_eq!(stats.bytes, (before.len() + after.len() - boundary) as u64);
    }

    #[test]
    fn gaps_up_to_max_fill_frames_are_zero_filled_and_longer_ones_resync() {
        let stream = pattern(100 * 20, 4);
        let fill = MAX_FILL_FRAMES as usize * 100;
        // Lose exactly MAX_FILL_FRAMES frames of bytes from offset 150: zero-filled.
        let pkts: Vec<_> = packets(&stream, 50)
            .into_iter()
            .enumerate()
            .filter(|(i, _)| !(3..3 + fill / 50).contains(i))
            .map(|(_, p)| p)
            .collect();
        let (frames, stats) = assemble(100, &pkts);
        assert_eq!(frames.len(), 20);
        assert_eq!(stats.lost_bytes, fill as u64);
        assert_eq!(stats.jumps, 0);
        // One packet more lost: a jump; the frame boundary at 600 is where the stream goes on.
        let pkts: Vec<_> = packets(&stream, 50)
            .into_iter()
            .enumerate()
            .filter(|(i, _)| !(3..4 + fill / 50).contains(i))
            .map(|(_, p)| p)
            .collect();
        let (frames, stats) = assemble(100, &pkts);
        assert_eq!((stats.jumps, stats.lost_bytes), (1, 0), "{stats:?}");
        assert_eq!(indices(&frames), (0..15).collect::<Vec<_>>());
        assert!(frames[1].complete && frames[1].bytes == stream[600..700]);
    }

    #[test]
    fn a_card_restart_mid_stream_resyncs_and_frame_indices_keep_counting() {
        let first = pattern(350, 5);
        let second = pattern(500, 6);
        let mut pkts = packets(&first, 50);
        pkts.extend(packets(&second, 50)); // seq and byte count back to 0
        let (frames, stats) = assemble(100, &pkts);
        assert_eq!(indices(&frames), (0..8).collect::<Vec<_>>());
        for (k, f) in frames[3..].iter().enumerate() {
            assert!(
                f.complete && f.bytes == second[k * 100..(k + 1) * 100],
                "frame {k}"
            );
        }
        assert_eq!(
            (
                stats.restarts,
                stats.frames_abandoned,
                stats.out_of_order,
                stats.stray
            ),
            (1, 1, 0, 0),
            "{stats:?}"
        );
    }

    #[test]
    fn a_restart_that_lost_its_first_packets_starts_with_an_incomplete_frame() {
        let first = pattern(400, 7);
        let second = pattern(500, 8);
        let mut pkts = packets(&first, 50);
        pkts.extend(packets(&second, 50).into_iter().skip(3));
        let (frames, stats) = assemble(100, &pkts);
        // The new stream's frame 0 never arrived: its frame 1 follows the old frame 3.
        assert_eq!(indices(&frames), (0..8).collect::<Vec<_>>());
        assert!(!frames[4].complete && frames[4].bytes[..50] == [0; 50]);
        assert_eq!(frames[4].bytes[50..], second[150..200]);
        assert!(frames[5..].iter().all(|f| f.complete));
        assert_eq!(
            (stats.restarts, stats.frames_abandoned),
            (1, 0),
            "{stats:?}"
        );
    }

    #[test]
    fn a_late_copy_of_the_first_packet_is_not_a_restart() {
        let stream = pattern(400, 9);
        let mut pkts = packets(&stream, 50);
        pkts.insert(1, pkts[0].clone()); // duplicated at once: it continues like a restart
        pkts.insert(4, pkts[0].clone()); // and again, arriving in frame 1
        let (frames, stats) = assemble(100, &pkts);
        assert_eq!(frames.len(), 4);
        assert!(frames.iter().all(|f| f.complete), "{stats:?}");
        assert_eq!(
            (stats.restarts, stats.out_of_order, stats.stray),
            (0, 1, 1),
            "{stats:?}"
        );
    }

    #[test]
    fn hostile_datagrams_amid_a_clean_stream_never_cost_a_frame_and_are_all_counted() {
        let stream = pattern(100 * 50, 10);
        let clean = packets(&stream, 50);
        let mut x = 0x9E37_79B9_7F4A_7C15u64;
        let mut rnd = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        let mut pkts = vec![];
        let mut payload_bytes = 0u64;
        let mut malformed = 0;
        for p in &clean {
            pkts.push(p.clone());
            payload_bytes += 50;
            let hostile = match rnd() % 5 {
                0 => vec![],                                           // zero-length
                1 => vec![0xAB; (rnd() % 10) as usize],                // shorter than a header
                2 => packet(rnd() as u32, rnd() >> 16, &[]),           // header only
                3 => packet(0, (1 << 48) - 1, &[1; 1400]),             // the largest count
                _ => (0..rnd() % 1500).map(|_| rnd() as u8).collect(), // random bytes
            };
            if hostile.len() <= DATA_HEADER_LEN {
                malformed += 1;
            } else {
                payload_bytes += (hostile.len() - DATA_HEADER_LEN) as u64;
            }
            pkts.push(hostile);
        }
        // A clean packet last, so that no hostile one is still held at the end.
        pkts.push(packet(0, stream.len() as u64, &[0; 50]));
        payload_bytes += 50;
        let (frames, stats) = assemble(100, &pkts);
        assert_eq!(frames.len(), 50, "{stats:?}");
        for (i, f) in frames.iter().enumerate() {
            assert!(
                f.complete && f.bytes == stream[i * 100..(i + 1) * 100],
                "frame {i}"
            );
        }
        assert_eq!(stats.packets, pkts.len() as u64);
        assert_eq!(stats.malformed, malformed);
        assert_eq!(stats.stray, clean.len() as u64 - malformed, "{stats:?}");
        assert_eq!((stats.jumps, stats.restarts, stats.lost_bytes), (0, 0, 0));
        assert_eq!(stats.bytes + stats.discarded_bytes, payload_bytes);
    }
}
