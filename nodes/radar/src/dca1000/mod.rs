//! TI DCA1000EVM capture: the UDP data stream and the configuration protocol.
//!
//! Data packets (UDP port 4098): a little-endian u32 sequence number, a 6-byte
//! little-endian count of the bytes sent before this packet, then the payload. Frames are
//! assembled from the byte counts alone (sequence numbers are not needed): a gap means lost
//! packets and is zero-filled with the frame flagged incomplete; a packet whose byte count
//! goes backwards (reordered or duplicated) is discarded. Everything dropped is counted.
//!
//! Config commands (UDP port 4096): `0xA55A`, command, payload length, payload, `0xEEAA`,
//! all little-endian u16; the card answers with header, command, status (0 = OK), footer.

pub mod fake;

use std::io;
use std::net::{SocketAddr, UdpSocket};
use std::time::Duration;

/// Bytes before the payload of a data packet.
pub const DATA_HEADER: usize = 10;
pub const DEFAULT_DATA_PORT: u16 = 4098;
pub const DEFAULT_CONFIG_PORT: u16 = 4096;

/// A parsed data packet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DataPacket<'a> {
    pub seq: u32,
    /// Stream offset of the first payload byte.
    pub offset: u64,
    pub payload: &'a [u8],
}

pub fn parse_data_packet(buf: &[u8]) -> Option<DataPacket<'_>> {
    if buf.len() < DATA_HEADER {
        return None;
    }
    let seq = u32::from_le_bytes(buf[0..4].try_into().ok()?);
    let mut count = [0u8; 8];
    count[..6].copy_from_slice(&buf[4..10]);
    Some(DataPacket {
        seq,
        offset: u64::from_le_bytes(count),
        payload: &buf[DATA_HEADER..],
    })
}

pub fn encode_data_packet(seq: u32, offset: u64, payload: &[u8], out: &mut Vec<u8>) {
    out.clear();
    out.extend_from_slice(&seq.to_le_bytes());
    out.extend_from_slice(&offset.to_le_bytes()[..6]);
    out.extend_from_slice(payload);
}

/// A frame taken off the stream.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frame {
    /// Index of the frame in the stream (offset / frame size).
    pub index: u64,
    pub bytes: Vec<u8>,
    /// False when some of its bytes were lost and zero-filled.
    pub complete: bool,
    /// Wall-clock time (ns since the UNIX epoch) its first received packet arrived.
    pub time_ns: u64,
}

/// What the assembler has seen, for the node's statistics.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct CaptureStats {
    pub packets: u64,
    pub bytes: u64,
    /// Shorter than a header.
    pub malformed: u64,
    /// Byte count went backwards: reordered or duplicated packets, discarded.
    pub out_of_order: u64,
    /// Bytes zero-filled because their packets never arrived.
    pub lost_bytes: u64,
    pub frames_complete: u64,
    pub frames_incomplete: u64,
}

/// Reassembles frames of `frame_bytes` from data packets.
pub struct Assembler {
    frame_bytes: usize,
    /// Stream offset of the frame being filled, once the stream has started.
    frame_start: Option<u64>,
    /// Next expected stream offset.
    next: u64,
    current: Vec<u8>,
    complete: bool,
    /// When the first bytes of the current frame arrived.
    frame_time_ns: u64,
    pub stats: CaptureStats,
}

impl Assembler {
    pub fn new(frame_bytes: usize) -> Assembler {
        Assembler {
            frame_bytes,
            frame_start: None,
            next: 0,
            current: vec![0; frame_bytes],
            complete: true,
            frame_time_ns: 0,
            stats: CaptureStats::default(),
        }
    }

    pub fn frame_bytes(&self) -> usize {
        self.frame_bytes
    }

    /// Feed one datagram received at `now_ns`; completed frames (complete or not) are
    /// passed to `emit`.
    pub fn push(&mut self, datagram: &[u8], now_ns: u64, mut emit: impl FnMut(Frame)) {
        self.stats.packets += 1;
        let Some(p) = parse_data_packet(datagram) else {
            self.stats.malformed += 1;
            return;
        };
        if self.frame_start.is_none() {
            // The stream may be joined mid-frame: that frame's earlier bytes count as lost.
            let fb = self.frame_bytes as u64;
            self.frame_start = Some(p.offset / fb * fb);
            self.next = p.offset / fb * fb;
            self.frame_time_ns = now_ns;
        }
        if p.offset < self.next {
            self.stats.out_of_order += 1;
            return;
        }
        self.stats.bytes += p.payload.len() as u64;
        if p.offset > self.next {
            self.stats.lost_bytes += p.offset - self.next;
            self.mark_gap(self.next, p.offset, &mut emit);
        }
        let mut offset = p.offset;
        let mut payload = p.payload;
        while !payload.is_empty() {
            let fstart = self.frame_start.expect("started");
            let within = (offset - fstart) as usize;
            let n = payload.len().min(self.frame_bytes - within);
            self.current[within..within + n].copy_from_slice(&payload[..n]);
            offset += n as u64;
            payload = &payload[n..];
            if within + n == self.frame_bytes {
                self.finish_frame(&mut emit);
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
            let fstart = self.frame_start.expect("started");
            let within = (at - fstart) as usize;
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
            index: start / self.frame_bytes as u64,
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
        self.complete = true;
    }
}

/// A UDP data socket with a receive buffer large enough for ~20 frames of bursts.
pub fn bind_data_socket(addr: SocketAddr, recv_buffer: usize) -> io::Result<UdpSocket> {
    use socket2::{Domain, Protocol, Socket, Type};
    let socket = Socket::new(Domain::for_address(addr), Type::DGRAM, Some(Protocol::UDP))?;
    socket.set_reuse_address(true)?;
    socket.set_recv_buffer_size(recv_buffer)?;
    socket.bind(&addr.into())?;
    let socket: UdpSocket = socket.into();
    socket.set_read_timeout(Some(Duration::from_millis(100)))?;
    Ok(socket)
}

/// DCA1000 configuration commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u16)]
pub enum Command {
    ResetFpga = 0x01,
    ResetRadar = 0x02,
    ConfigFpga = 0x03,
    StartRecord = 0x05,
    StopRecord = 0x06,
    SystemAlive = 0x09,
    ConfigRecord = 0x0B,
    ReadFpgaVersion = 0x0E,
}

const CMD_HEADER: u16 = 0xA55A;
const CMD_FOOTER: u16 = 0xEEAA;

pub fn encode_command(cmd: Command, payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(8 + payload.len());
    out.extend_from_slice(&CMD_HEADER.to_le_bytes());
    out.extend_from_slice(&(cmd as u16).to_le_bytes());
    out.extend_from_slice(&(payload.len() as u16).to_le_bytes());
    out.extend_from_slice(payload);
    out.extend_from_slice(&CMD_FOOTER.to_le_bytes());
    out
}

/// `(command, payload)` of a well-formed command packet.
pub fn decode_command(buf: &[u8]) -> Option<(u16, &[u8])> {
    let u16_at = |i: usize| buf.get(i..i + 2).map(|b| u16::from_le_bytes([b[0], b[1]]));
    if u16_at(0)? != CMD_HEADER {
        return None;
    }
    let cmd = u16_at(2)?;
    let len = usize::from(u16_at(4)?);
    let payload = buf.get(6..6 + len)?;
    (u16_at(6 + len)? == CMD_FOOTER && buf.len() == 8 + len).then_some((cmd, payload))
}

/// `(command, status)` of a reply: header, command, status, footer.
pub fn decode_reply(buf: &[u8]) -> Option<(u16, u16)> {
    let u = |i: usize| u16::from_le_bytes([buf[i], buf[i + 1]]);
    (buf.len() == 8 && u(0) == CMD_HEADER && u(6) == CMD_FOOTER).then(|| (u(2), u(4)))
}

pub fn encode_reply(cmd: u16, status: u16) -> [u8; 8] {
    let mut out = [0u8; 8];
    out[0..2].copy_from_slice(&CMD_HEADER.to_le_bytes());
    out[2..4].copy_from_slice(&cmd.to_le_bytes());
    out[4..6].copy_from_slice(&status.to_le_bytes());
    out[6..8].copy_from_slice(&CMD_FOOTER.to_le_bytes());
    out
}

#[derive(Debug, thiserror::Error)]
pub enum ControlError {
    #[error("DCA1000 at {addr}: {source}")]
    Io { addr: SocketAddr, source: io::Error },
    #[error("DCA1000 at {addr} did not answer {cmd:?} within {timeout:?}")]
    Timeout {
        addr: SocketAddr,
        cmd: Command,
        timeout: Duration,
    },
    #[error("DCA1000 at {addr} refused {cmd:?} (status {status})")]
    Refused {
        addr: SocketAddr,
        cmd: Command,
        status: u16,
    },
    #[error("DCA1000 at {addr} sent a malformed reply to {cmd:?}")]
    Malformed { addr: SocketAddr, cmd: Command },
}

/// The control channel to a DCA1000.
pub struct Control {
    socket: UdpSocket,
    card: SocketAddr,
    timeout: Duration,
}

impl Control {
    pub fn connect(
        bind: SocketAddr,
        card: SocketAddr,
        timeout: Duration,
    ) -> Result<Control, ControlError> {
        let io = |source| ControlError::Io { addr: card, source };
        let socket = UdpSocket::bind(bind).map_err(io)?;
        socket.set_read_timeout(Some(timeout)).map_err(io)?;
        Ok(Control {
            socket,
            card,
            timeout,
        })
    }

    pub fn send(&self, cmd: Command, payload: &[u8]) -> Result<(), ControlError> {
        let addr = self.card;
        self.socket
            .send_to(&encode_command(cmd, payload), addr)
            .map_err(|source| ControlError::Io { addr, source })?;
        let mut buf = [0u8; 64];
        let n = match self.socket.recv(&mut buf) {
            Ok(n) => n,
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                ) =>
            {
                return Err(ControlError::Timeout {
                    addr,
                    cmd,
                    timeout: self.timeout,
                });
            }
            Err(source) => return Err(ControlError::Io { addr, source }),
        };
        match decode_reply(&buf[..n]) {
            Some((c, 0)) if c == cmd as u16 => Ok(()),
            Some((c, status)) if c == cmd as u16 => {
                Err(ControlError::Refused { addr, cmd, status })
            }
            _ => Err(ControlError::Malformed { addr, cmd }),
        }
    }

    /// The start-up sequence: raw mode, 2-lane LVDS, 16-bit, ethernet capture, packets of
    /// 1470 bytes with `packet_delay_us` between them, then start recording.
    pub fn start(&self, packet_delay_us: u16) -> Result<(), ControlError> {
        self.send(Command::SystemAlive, &[])?;
        self.send(Command::ConfigFpga, &[1, 2, 1, 2, 3, 30])?;
        let delay = (u32::from(packet_delay_us) * 1000 / 8) as u16; // 8 ns FPGA clock
        let mut rec = Vec::new();
        rec.extend_from_slice(&1470u16.to_le_bytes());
        rec.extend_from_slice(&delay.to_le_bytes());
        rec.extend_from_slice(&0u16.to_le_bytes());
        self.send(Command::ConfigRecord, &rec)?;
        self.send(Command::StartRecord, &[])
    }

    pub fn stop(&self) -> Result<(), ControlError> {
        self.send(Command::StopRecord, &[])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn packets(stream: &[u8], size: usize) -> Vec<Vec<u8>> {
        let mut out = vec![];
        for (i, chunk) in stream.chunks(size).enumerate() {
            let mut p = vec![];
            encode_data_packet(i as u32, (i * size) as u64, chunk, &mut p);
            out.push(p);
        }
        out
    }

    fn assemble(frame: usize, pkts: &[Vec<u8>]) -> (Vec<Frame>, CaptureStats) {
        let mut a = Assembler::new(frame);
        let mut frames = vec![];
        for p in pkts {
            a.push(p, 0, |f| frames.push(f));
        }
        (frames, a.stats)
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
    fn commands_round_trip_and_malformed_ones_are_refused() {
        let c = encode_command(Command::ConfigRecord, &[1, 2, 3, 4]);
        assert_eq!(decode_command(&c), Some((0x0B, &[1u8, 2, 3, 4][..])));
        assert_eq!(decode_command(&c[..c.len() - 1]), None);
        let mut bad = c.clone();
        bad[0] = 0;
        assert_eq!(decode_command(&bad), None);
        assert_eq!(decode_reply(&encode_reply(0x05, 3)), Some((0x05, 3)));
        assert_eq!(decode_reply(&c), None);
    }
}
