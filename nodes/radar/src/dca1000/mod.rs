//! TI DCA1000EVM capture: the UDP data stream and the configuration protocol.
//!
//! Data packets (UDP port 4098): a little-endian u32 sequence number, a 6-byte
//! little-endian count of the bytes sent before this packet, then the payload. Frames are
//! assembled from the byte counts alone ([`assembler`]), from datagrams a receive thread
//! takes off the socket ([`receiver`]).
//!
//! Config commands (UDP port 4096): `0xA55A`, command, payload length, payload, `0xEEAA`,
//! all little-endian u16; the card answers with header, command, status (0 = OK), footer.

pub mod assembler;
pub mod fake;
pub mod monitor;
pub mod receiver;

pub use assembler::{Assembler, CaptureStats, Frame};
pub use receiver::Datagrams;

use std::io;
use std::net::{SocketAddr, UdpSocket};
use std::time::Duration;

/// Bytes before the payload of a data packet.
pub const DATA_HEADER: usize = 10;
/// The host port the card streams its data packets to.
pub const DEFAULT_DATA_PORT: u16 = 4098;
/// The card's (and by default the host's) configuration port.
pub const DEFAULT_CONFIG_PORT: u16 = 4096;

/// A parsed data packet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DataPacket<'a> {
    /// Sequence number, one more per packet the card sends.
    pub seq: u32,
    /// Stream offset of the first payload byte.
    pub offset: u64,
    /// The raw ADC bytes it carries.
    pub payload: &'a [u8],
}

/// A data packet's header and payload; `None` when shorter than the header.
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

/// Write a data packet of `payload` at stream `offset` into `out`, as the card sends it.
pub fn encode_data_packet(seq: u32, offset: u64, payload: &[u8], out: &mut Vec<u8>) {
    out.clear();
    out.extend_from_slice(&seq.to_le_bytes());
    out.extend_from_slice(&offset.to_le_bytes()[..6]);
    out.extend_from_slice(payload);
}

/// A UDP data socket asking for a `recv_buffer`-byte receive buffer, which the kernel caps
/// at `net.core.rmem_max`; [`Datagrams`] sets the read timeout it polls with.
pub fn bind_data_socket(addr: SocketAddr, recv_buffer: usize) -> io::Result<UdpSocket> {
    use socket2::{Domain, Protocol, Socket, Type};
    let socket = Socket::new(Domain::for_address(addr), Type::DGRAM, Some(Protocol::UDP))?;
    socket.set_reuse_address(true)?;
    socket.set_recv_buffer_size(recv_buffer)?;
    socket.bind(&addr.into())?;
    Ok(socket.into())
}

/// DCA1000 configuration commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u16)]
pub enum Command {
    /// Reset the FPGA.
    ResetFpga = 0x01,
    /// Reset the radar board.
    ResetRadar = 0x02,
    /// Set the data format and capture mode.
    ConfigFpga = 0x03,
    /// Start streaming.
    StartRecord = 0x05,
    /// Stop streaming.
    StopRecord = 0x06,
    /// Check that the card answers.
    SystemAlive = 0x09,
    /// Set the packet size and the delay between packets.
    ConfigRecord = 0x0B,
    /// Ask for the FPGA version.
    ReadFpgaVersion = 0x0E,
}

const CMD_HEADER: u16 = 0xA55A;
const CMD_FOOTER: u16 = 0xEEAA;

/// A command packet: header, command, payload length, payload, footer.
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

/// A reply packet to `cmd` with `status` (0 = done), as the card sends it.
pub fn encode_reply(cmd: u16, status: u16) -> [u8; 8] {
    let mut out = [0u8; 8];
    out[0..2].copy_from_slice(&CMD_HEADER.to_le_bytes());
    out[2..4].copy_from_slice(&cmd.to_le_bytes());
    out[4..6].copy_from_slice(&status.to_le_bytes());
    out[6..8].copy_from_slice(&CMD_FOOTER.to_le_bytes());
    out
}

/// Why a command to the card failed, naming the card.
#[derive(Debug, thiserror::Error)]
pub enum ControlError {
    /// The control socket failed.
    #[error("DCA1000 at {addr}: {source}")]
    Io {
        /// The card.
        addr: SocketAddr,
        /// The socket's error.
        source: io::Error,
    },
    /// No reply came.
    #[error("DCA1000 at {addr} did not answer {cmd:?} within {timeout:?}")]
    Timeout {
        /// The card.
        addr: SocketAddr,
        /// The command sent.
        cmd: Command,
        /// How long the reply was waited for.
        timeout: Duration,
    },
    /// The card answered with a non-zero status.
    #[error("DCA1000 at {addr} refused {cmd:?} (status {status})")]
    Refused {
        /// The card.
        addr: SocketAddr,
        /// The command sent.
        cmd: Command,
        /// The status it answered.
        status: u16,
    },
    /// The reply was not a reply packet.
    #[error("DCA1000 at {addr} sent a malformed reply to {cmd:?}")]
    Malformed {
        /// The card.
        addr: SocketAddr,
        /// The command sent.
        cmd: Command,
    },
}

/// The control channel to a DCA1000.
pub struct Control {
    socket: UdpSocket,
    card: SocketAddr,
    timeout: Duration,
}

impl Control {
    /// A control socket bound at `bind` for the card at `card`, waiting `timeout` for
    /// each reply.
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

    /// Send `cmd` and wait for the card to acknowledge it.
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

    /// Stop the card's stream.
    pub fn stop(&self) -> Result<(), ControlError> {
        self.send(Command::StopRecord, &[])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
