//! A fake DCA1000: a real UDP sender that streams frames the way the card does, injecting
//! loss, reordering, duplicates and truncated packets, restarting its stream or jumping its
//! byte count on demand, and sending arbitrary datagrams; it also answers config commands.
//! Used by the capture tests and by `gradeflow fake-dca1000` to exercise a live graph.

use super::{decode_command, encode_data_packet, encode_reply};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use std::collections::BTreeSet;
use std::io;
use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// The FPGA's payload per packet.
pub const PAYLOAD: usize = 1456;

/// Probabilities per packet.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Faults {
    /// Never sent.
    pub loss: f64,
    /// Held back and sent after the next packet.
    pub reorder: f64,
    /// Sent twice.
    pub duplicate: f64,
    /// Cut to a random shorter length (possibly shorter than the header).
    pub truncate: f64,
}

/// What was sent, so a test can tell which frames had to arrive intact.
#[derive(Debug, Default, Clone)]
pub struct Sent {
    /// Datagrams sent, duplicates included.
    pub packets: u64,
    /// Bytes sent, headers included.
    pub bytes: u64,
    /// Frames that lost data to a fault (loss, reorder or truncation).
    pub damaged_frames: BTreeSet<u64>,
    /// How long sending took.
    pub elapsed: Duration,
}

/// A stand-in for the card's data stream: frames cut into data packets as the FPGA cuts
/// them, sent over UDP with the given faults.
pub struct FakeDca1000 {
    socket: UdpSocket,
    dest: SocketAddr,
    /// The faults applied to each packet.
    pub faults: Faults,
    /// Pace the stream at this many bits per second (`None`: as fast as possible).
    pub rate_bps: Option<f64>,
    rng: Pcg64Mcg,
    seq: u32,
    offset: u64,
}

impl FakeDca1000 {
    /// A card streaming to `dest` with `faults` at `rate_bps`; `seed` fixes which packets
    /// the faults hit.
    pub fn new(
        dest: SocketAddr,
        faults: Faults,
        rate_bps: Option<f64>,
        seed: u64,
    ) -> io::Result<FakeDca1000> {
        let bind: SocketAddr = if dest.is_ipv4() {
            "0.0.0.0:0"
        } else {
            "[::]:0"
        }
        .parse()
        .expect("valid");
        Ok(FakeDca1000 {
            socket: UdpSocket::bind(bind)?,
            dest,
            faults,
            rate_bps,
            rng: Pcg64Mcg::seed_from_u64(seed),
            seq: 1,
            offset: 0,
        })
    }

    /// Stream `frames` (each a raw frame as the radar's LVDS delivers it) back to back.
    pub fn send_frames<'a>(
        &mut self,
        frames: impl IntoIterator<Item = &'a [u8]>,
    ) -> io::Result<Sent> {
        let start = Instant::now();
        let mut sent = Sent::default();
        let mut held: Option<Vec<u8>> = None;
        let mut packet = Vec::with_capacity(PAYLOAD + 16);
        let mut frame_len = None;
        let mut stream: Vec<u8> = vec![];
        for f in frames {
            frame_len.get_or_insert(f.len());
            stream.extend_from_slice(f);
            let whole = stream.len() / PAYLOAD * PAYLOAD;
            self.send_chunks(
                &stream[..whole],
                frame_len.unwrap_or(1),
                &mut packet,
                &mut held,
                &mut sent,
                start,
            )?;
            stream.drain(..whole);
        }
        let rest = std::mem::take(&mut stream);
        self.send_chunks(
            &rest,
            frame_len.unwrap_or(1),
            &mut packet,
            &mut held,
            &mut sent,
            start,
        )?;
        if let Some(p) = held.take() {
            self.socket.send_to(&p, self.dest)?;
        }
        sent.elapsed = start.elapsed();
        Ok(sent)
    }

    /// Start the stream over, as the card does after a stop/start record or a power blip:
    /// sequence number and byte count from the beginning.
    pub fn restart(&mut self) {
        self.seq = 1;
        self.offset = 0;
    }

    /// Move the byte count `bytes` ahead, as if that much had been sent and lost.
    pub fn skip(&mut self, bytes: u64) {
        self.offset += bytes;
    }

    /// Send one datagram as it is (a hostile or corrupted one), outside the stream.
    pub fn send_raw(&self, datagram: &[u8]) -> io::Result<()> {
        self.socket.send_to(datagram, self.dest).map(|_| ())
    }

    fn send_chunks(
        &mut self,
        data: &[u8],
        frame_len: usize,
        packet: &mut Vec<u8>,
        held: &mut Option<Vec<u8>>,
        sent: &mut Sent,
        start: Instant,
    ) -> io::Result<()> {
        for chunk in data.chunks(PAYLOAD) {
            let offset = self.offset;
            self.offset += chunk.len() as u64;
            encode_data_packet(self.seq, offset, chunk, packet);
            self.seq = self.seq.wrapping_add(1);
            let frames =
                offset / frame_len as u64..=(offset + chunk.len() as u64 - 1) / frame_len as u64;
            let f = self.faults;
            let r: f64 = self.rng.random();
            if r < f.loss {
                sent.damaged_frames.extend(frames.clone());
                continue;
            }
            let mut out = packet.clone();
            if r < f.loss + f.truncate {
                out.truncate(self.rng.random_range(0..out.len()));
                sent.damaged_frames.extend(frames.clone());
            }
            self.pace(sent.bytes, start);
            if r >= f.loss + f.truncate && r < f.loss + f.truncate + f.reorder && held.is_none() {
                // The late packet arrives after its successor and is discarded: data lost.
                sent.damaged_frames.extend(frames.clone());
                *held = Some(out);
                continue;
            }
            self.socket.send_to(&out, self.dest)?;
            sent.packets += 1;
            sent.bytes += out.len() as u64;
            if let Some(late) = held.take() {
                self.socket.send_to(&late, self.dest)?;
                sent.packets += 1;
            }
            if self.rng.random::<f64>() < f.duplicate {
                self.socket.send_to(&out, self.dest)?;
                sent.packets += 1;
            }
        }
        Ok(())
    }

    fn pace(&self, bytes: u64, start: Instant) {
        if let Some(bps) = self.rate_bps {
            let due = Duration::from_secs_f64(bytes as f64 * 8.0 / bps);
            let now = start.elapsed();
            if due > now + Duration::from_micros(200) {
                std::thread::sleep(due - now);
            }
        }
    }
}

/// Answer DCA1000 config commands on `socket` (status 0 for well-formed ones) until
/// `stop`; returns the command codes received, in order.
pub fn serve_control(
    socket: UdpSocket,
    stop: Arc<AtomicBool>,
) -> std::thread::JoinHandle<Vec<u16>> {
    std::thread::spawn(move || {
        let _ = socket.set_read_timeout(Some(Duration::from_millis(50)));
        let mut seen = vec![];
        let mut buf = [0u8; 2048];
        while !stop.load(Ordering::Relaxed) {
            let Ok((n, from)) = socket.recv_from(&mut buf) else {
                continue;
            };
            if let Some((cmd, _)) = decode_command(&buf[..n]) {
                seen.push(cmd);
                let _ = socket.send_to(&encode_reply(cmd, 0), from);
            }
        }
        seen
    })
}
