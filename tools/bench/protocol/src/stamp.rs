//! The in-payload stamp of the peers whose framework carries no header of ours.
//!
//! dora's zero-copy send takes its metadata when the sample is allocated, before the fill,
//! and Zenoh's attachment is a second buffer; so the peer frameworks' messages carry
//! `STAMP_LEN` bytes (frame id, send time in ns; little-endian u64s) before the payload,
//! written after the fill, where the SDK peers write their header.

/// Bytes of the stamp in front of the payload.
pub const STAMP_LEN: usize = 16;

/// Fill `msg`'s payload (all but the stamp) with the frame's byte, then stamp it.
pub fn fill_and_stamp(msg: &mut [u8], frame_id: u64) {
    msg[STAMP_LEN..].fill(frame_id as u8);
    msg[..8].copy_from_slice(&frame_id.to_le_bytes());
    msg[8..STAMP_LEN].copy_from_slice(&crate::now_ns().to_le_bytes());
}

/// `(frame id, send time)` of a stamped message, or `None` when `msg` is shorter than one.
pub fn read_stamp(msg: &[u8]) -> Option<(u64, u64)> {
    let word = |i: usize| Some(u64::from_le_bytes(msg.get(i..i + 8)?.try_into().ok()?));
    Some((word(0)?, word(8)?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stamp_reads_back_and_payload_holds_the_frame_byte() {
        let mut msg = vec![0u8; STAMP_LEN + 5];
        let before = crate::now_ns();
        fill_and_stamp(&mut msg, 0x1_07);
        let (id, t) = read_stamp(&msg).expect("long enough");
        assert_eq!(id, 0x1_07);
        assert!(t >= before && t <= crate::now_ns());
        assert!(msg[STAMP_LEN..].iter().all(|&b| b == 0x07));
        assert_eq!(read_stamp(&msg[..15]), None);
    }
}
