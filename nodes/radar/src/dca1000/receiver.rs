//! Datagrams off the capture socket, read inline or by a receive thread.
//!
//! Publishing a frame (converting 786 KB of int16 and writing it to shared memory) takes
//! milliseconds; read inline, the socket is not read meanwhile and the kernel drops what
//! does not fit its receive buffer, uncounted (the assembler sees only the gap). A receive
//! thread owns the socket instead and hands each datagram over a bounded channel, so the
//! socket is read at the rate packets arrive. Should the consumer fall so far behind that
//! the channel is full, the thread drops the datagram and counts it rather than stop
//! reading: the loss stays visible, and the socket is never left unread.

use crossbeam_channel::{Receiver, RecvTimeoutError, Sender, TrySendError};
use gradeflow_core::prelude::now_ns;
use std::io;
use std::net::UdpSocket;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

/// Datagrams the channel holds: 8192 of the card's 1466 bytes are 12 MB, 15 GRT frames,
/// far more than one publish can fall behind. Their buffers are allocated only as needed.
pub const CHANNEL_DATAGRAMS: usize = 8192;

/// How long a read waits before looking for a stop request.
const POLL: Duration = Duration::from_millis(100);

/// The largest UDP payload: a datagram is never cut short on the way in.
const MAX_DATAGRAM: usize = 65536;

struct Datagram {
    bytes: Vec<u8>,
    time_ns: u64,
}

/// The source of a capture's datagrams.
pub struct Datagrams(Source);

enum Source {
    Inline {
        socket: UdpSocket,
        buf: Vec<u8>,
    },
    Threaded {
        datagrams: Receiver<Datagram>,
        /// Emptied buffers going back to the thread.
        recycle: Sender<Vec<u8>>,
        /// The buffer handed out last, recycled on the next call.
        last: Option<Vec<u8>>,
        stop: Arc<AtomicBool>,
        dropped: Arc<AtomicU64>,
        thread: Option<JoinHandle<io::Result<()>>>,
    },
}

impl Datagrams {
    /// Read `socket` in the caller's thread.
    pub fn inline(socket: UdpSocket) -> io::Result<Datagrams> {
        socket.set_read_timeout(Some(POLL))?;
        Ok(Datagrams(Source::Inline {
            socket,
            buf: vec![0; MAX_DATAGRAM],
        }))
    }

    /// Read `socket` on a thread of its own, `capacity` datagrams ahead of the caller.
    pub fn threaded(socket: UdpSocket, capacity: usize) -> io::Result<Datagrams> {
        socket.set_read_timeout(Some(POLL))?;
        let (tx, datagrams) = crossbeam_channel::bounded(capacity);
        let (recycle, pool) = crossbeam_channel::bounded(capacity);
        let stop = Arc::new(AtomicBool::new(false));
        let dropped = Arc::new(AtomicU64::new(0));
        let thread = std::thread::Builder::new()
            .name("dca1000-rx".into())
            .spawn({
                let (stop, dropped) = (stop.clone(), dropped.clone());
                move || receive(&socket, &tx, &pool, &stop, &dropped)
            })?;
        Ok(Datagrams(Source::Threaded {
            datagrams,
            recycle,
            last: None,
            stop,
            dropped,
            thread: Some(thread),
        }))
    }

    /// The next datagram and when it arrived (ns since the UNIX epoch); `None` when none
    /// came for a while, so that the caller can look for a stop request.
    pub fn recv(&mut self) -> io::Result<Option<(&[u8], u64)>> {
        match &mut self.0 {
            Source::Inline { socket, buf } => match socket.recv(buf) {
                Ok(n) => Ok(Some((&buf[..n], now_ns()))),
                Err(e) if is_timeout(&e) => Ok(None),
                Err(e) => Err(e),
            },
            Source::Threaded {
                datagrams,
                recycle,
                last,
                thread,
                ..
            } => {
                if let Some(b) = last.take() {
                    // A full pool only means the thread has spare buffers already.
                    let _ = recycle.try_send(b);
                }
                match datagrams.recv_timeout(POLL) {
                    Ok(d) => {
                        let bytes = last.insert(d.bytes);
                        Ok(Some((bytes.as_slice(), d.time_ns)))
                    }
                    Err(RecvTimeoutError::Timeout) => Ok(None),
                    Err(RecvTimeoutError::Disconnected) => Err(match thread.take() {
                        Some(t) => match t.join() {
                            Ok(Err(e)) => e,
                            _ => io::Error::other("the receive thread ended"),
                        },
                        None => io::Error::other("the receive thread ended"),
                    }),
                }
            }
        }
    }

    /// Datagrams the receive thread dropped because the channel was full (0 inline: there
    /// the kernel drops them, uncounted).
    pub fn dropped(&self) -> u64 {
        match &self.0 {
            Source::Inline { .. } => 0,
            Source::Threaded { dropped, .. } => dropped.load(Ordering::Relaxed),
        }
    }
}

impl Drop for Datagrams {
    fn drop(&mut self) {
        if let Source::Threaded { stop, thread, .. } = &mut self.0 {
            stop.store(true, Ordering::Relaxed);
            if let Some(t) = thread.take() {
                let _ = t.join();
            }
        }
    }
}

fn is_timeout(e: &io::Error) -> bool {
    // A signal interrupts the read too: the caller then sees the stop request.
    matches!(
        e.kind(),
        io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut | io::ErrorKind::Interrupted
    )
}

/// The receive thread: until stopped, or the consumer is gone.
fn receive(
    socket: &UdpSocket,
    tx: &Sender<Datagram>,
    pool: &Receiver<Vec<u8>>,
    stop: &AtomicBool,
    dropped: &AtomicU64,
) -> io::Result<()> {
    let mut scratch = vec![0u8; MAX_DATAGRAM];
    while !stop.load(Ordering::Relaxed) {
        let n = match socket.recv(&mut scratch) {
            Ok(n) => n,
            Err(e) if is_timeout(&e) => continue,
            Err(e) => return Err(e),
        };
        let time_ns = now_ns();
        let mut bytes = pool.try_recv().unwrap_or_default();
        bytes.clear();
        bytes.extend_from_slice(&scratch[..n]);
        match tx.try_send(Datagram { bytes, time_ns }) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) => {
                dropped.fetch_add(1, Ordering::Relaxed);
            }
            Err(TrySendError::Disconnected(_)) => return Ok(()),
        }
    }
    Ok(())
}
