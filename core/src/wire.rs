//! The tensor message off the shared-memory plane (MCAP recordings, Zenoh links): the
//! 96-byte [`TensorHeader`], little-endian field by field, followed by the payload bytes,
//! the same bytes the producer wrote to shared memory. The layout is documented in
//! [`FORMAT_DOC`].

use crate::tensor::{HEADER_VERSION, MAX_RANK, TensorHeader};

/// Bytes of the encoded header, which precede the payload.
pub const HEADER_BYTES: usize = 96;
/// The layout, for readers outside gradeflow (it is also the MCAP channel schema).
pub const FORMAT_DOC: &str = include_str!("wire_format.txt");

/// Append `header` (little-endian, field by field) and `payload` to `out`.
pub fn encode(header: &TensorHeader, payload: &[u8], out: &mut Vec<u8>) {
    out.reserve(HEADER_BYTES + payload.len());
    out.extend_from_slice(&header.version.to_le_bytes());
    out.push(header.dtype);
    out.push(header.rank);
    out.extend_from_slice(&header.flags.to_le_bytes());
    for d in header.shape {
        out.extend_from_slice(&d.to_le_bytes());
    }
    for v in [
        header.frame_id,
        header.seq,
        header.acq_time_ns,
        header.pub_time_ns,
    ] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out.extend_from_slice(&header.epoch.to_le_bytes());
    out.extend_from_slice(&header.reserved.to_le_bytes());
    out.extend_from_slice(payload);
}

/// Split a tensor message into its header and payload, checking that they agree.
pub fn decode(data: &[u8]) -> Result<(TensorHeader, &[u8]), String> {
    if data.len() < HEADER_BYTES {
        return Err(format!(
            "tensor message of {} bytes is shorter than its {HEADER_BYTES}-byte header",
            data.len()
        ));
    }
    let u16_at = |o: usize| u16::from_le_bytes([data[o], data[o + 1]]);
    let u32_at = |o: usize| u32::from_le_bytes(data[o..o + 4].try_into().expect("4 bytes"));
    let u64_at = |o: usize| u64::from_le_bytes(data[o..o + 8].try_into().expect("8 bytes"));
    let mut shape = [0u64; MAX_RANK];
    for (i, d) in shape.iter_mut().enumerate() {
        *d = u64_at(8 + 8 * i);
    }
    let header = TensorHeader {
        version: u16_at(0),
        dtype: data[2],
        rank: data[3],
        flags: u32_at(4),
        shape,
        frame_id: u64_at(56),
        seq: u64_at(64),
        acq_time_ns: u64_at(72),
        pub_time_ns: u64_at(80),
        epoch: u32_at(88),
        reserved: u32_at(92),
    };
    if header.version != HEADER_VERSION {
        return Err(format!(
            "tensor header version {} (this build reads {HEADER_VERSION})",
            header.version
        ));
    }
    if usize::from(header.rank) > MAX_RANK {
        return Err(format!("tensor rank {} above {MAX_RANK}", header.rank));
    }
    let bytes = header
        .payload_bytes()
        .ok_or_else(|| format!("unknown dtype {} or shape overflow", header.dtype))?;
    let payload = &data[HEADER_BYTES..];
    if payload.len() != bytes {
        return Err(format!(
            "payload of {} bytes, the header describes {bytes}",
            payload.len()
        ));
    }
    Ok((header, payload))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tensor::DType;

    #[test]
    fn encoding_matches_the_in_memory_header_and_round_trips() {
        let mut h = TensorHeader::new(DType::F32, &[2, 3]).unwrap();
        h.frame_id = 7;
        h.seq = 9;
        h.acq_time_ns = 123;
        h.pub_time_ns = 456;
        h.flags = 2;
        h.epoch = 1;
        let payload: Vec<u8> = (0..24).collect();
        let mut out = vec![];
        encode(&h, &payload, &mut out);
        // On this (little-endian) host the encoding is the shared-memory layout itself.
        assert_eq!(&out[..HEADER_BYTES], h.as_bytes());
        let (back, p) = decode(&out).unwrap();
        assert_eq!(back, h);
        assert_eq!(p, &payload[..]);
        assert!(decode(&out[..out.len() - 1]).is_err());
        assert!(decode(&out[..50]).is_err());
    }
}
