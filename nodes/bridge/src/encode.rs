//! What a bridge publishes for a tensor: the raw message, a ROS 2 image, a PNG preview,
//! JSON. Encoding runs only when someone listens, so these are per-frame costs of a
//! watched output only.

use gradeflow_core::graph::{Dim, OutputSpec};
use gradeflow_core::tensor::{DType, TensorHeader};
use serde::Serialize;
use zenoh::bytes::Encoding;

/// One encoding of a port's tensors, published under a key of its own.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Format {
    /// Our header and the payload bytes (`gradeflow_core::wire`).
    Raw,
    /// `sensor_msgs/msg/Image`, CDR little-endian with its encapsulation header, as
    /// zenoh-bridge-ros2dds forwards DDS samples: depth as `32FC1` metres (REP 118).
    RosImage,
    /// PNG: depth colourised (turbo, near = red, invalid = black), RGB as is.
    Preview,
    /// Metrics documents as they are; small numeric tensors as `{frame_id, shape, values}`.
    Json,
}

/// The schema name raw messages carry in their Zenoh encoding.
pub const TENSOR_SCHEMA: &str = "gradeflow.tensor.v1";
/// Largest tensor published as JSON.
pub const JSON_MAX_ELEMENTS: usize = 4096;

impl Format {
    /// The last chunk of the format's key (`…/image`); `None` for raw, the port's own key.
    pub fn suffix(self) -> Option<&'static str> {
        match self {
            Format::Raw => None,
            Format::RosImage => Some("image"),
            Format::Preview => Some("preview"),
            Format::Json => Some("json"),
        }
    }

    /// The format whose key ends in `s`.
    pub fn from_suffix(s: &str) -> Option<Format> {
        [Format::RosImage, Format::Preview, Format::Json]
            .into_iter()
            .find(|f| f.suffix() == Some(s))
    }

    /// The format a `formats` or `max_hz` param names (`raw`, `image`, `preview`, `json`,
    /// and the aliases `ros_image`, `png`).
    pub fn from_name(s: &str) -> Option<Format> {
        match s {
            "raw" => Some(Format::Raw),
            "image" | "ros_image" => Some(Format::RosImage),
            "preview" | "png" => Some(Format::Preview),
            "json" => Some(Format::Json),
            _ => None,
        }
    }

    /// The Zenoh encoding its samples carry.
    pub fn encoding(self) -> Encoding {
        match self {
            Format::Raw => Encoding::ZENOH_BYTES.with_schema(TENSOR_SCHEMA),
            Format::RosImage => Encoding::APPLICATION_CDR.with_schema("sensor_msgs/msg/Image"),
            Format::Preview => Encoding::IMAGE_PNG,
            Format::Json => Encoding::APPLICATION_JSON,
        }
    }

    /// The formats an output gets without a `formats` entry: raw always; images and
    /// previews for depth maps and RGB; JSON for metrics documents and small tensors.
    pub fn auto(spec: &OutputSpec) -> Vec<Format> {
        let mut f = vec![Format::Raw];
        if image_kind_of(spec.dtype, &spec.shape).is_some() {
            f.extend([Format::RosImage, Format::Preview]);
        }
        let small = spec
            .fixed_bytes()
            .ok()
            .flatten()
            .is_some_and(|b| b / spec.dtype.size() <= JSON_MAX_ELEMENTS);
        let document = spec.dtype == DType::U8 && matches!(spec.shape.as_slice(), [Dim::Symbol(_)]);
        if small || document {
            f.push(Format::Json);
        }
        f
    }

    /// Why this format cannot carry tensors of `spec`, if it cannot.
    pub fn unsupported(self, spec: &OutputSpec) -> Option<String> {
        let ok = match self {
            Format::Raw => true,
            Format::RosImage | Format::Preview => image_kind_of(spec.dtype, &spec.shape).is_some(),
            Format::Json => spec
                .fixed_bytes()
                .ok()
                .flatten()
                .is_none_or(|b| b / spec.dtype.size() <= JSON_MAX_ELEMENTS),
        };
        (!ok).then(|| match self {
            Format::Json => format!("json needs at most {JSON_MAX_ELEMENTS} elements"),
            _ => "image and preview need f32/u16/u8 [H, W] (or [1, H, W]) or u8 [H, W, 3]".into(),
        })
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ImageKind {
    Depth,
    Mono16,
    Mono8,
    Rgb8,
}

fn image_kind_of(dtype: DType, shape: &[Dim]) -> Option<ImageKind> {
    let plane = match shape {
        [_, _] | [Dim::Fixed(1), _, _] => true,
        [_, _, Dim::Fixed(3)] => false,
        _ => return None,
    };
    match (dtype, plane) {
        (DType::F32, true) => Some(ImageKind::Depth),
        (DType::U16, true) => Some(ImageKind::Mono16),
        (DType::U8, true) => Some(ImageKind::Mono8),
        (DType::U8, false) => Some(ImageKind::Rgb8),
        _ => None,
    }
}

/// (kind, height, width) of a received tensor.
fn image_of(header: &TensorHeader) -> Result<(ImageKind, usize, usize), String> {
    let dtype = header.dtype().ok_or("unknown dtype")?;
    let shape: Vec<Dim> = header.shape().iter().map(|&d| Dim::Fixed(d)).collect();
    let kind = image_kind_of(dtype, &shape)
        .ok_or_else(|| format!("{dtype} {:?} is not an image", header.shape()))?;
    let s = header.shape();
    let (h, w) = match s {
        [h, w] | [1, h, w] | [h, w, 3] => (*h as usize, *w as usize),
        _ => unreachable!("image_kind_of checked the rank"),
    };
    Ok((kind, h, w))
}

#[derive(Serialize)]
struct RosTime {
    sec: i32,
    nanosec: u32,
}

#[derive(Serialize)]
struct RosHeader {
    stamp: RosTime,
    frame_id: String,
}

/// `sensor_msgs/msg/Image`, field for field.
#[derive(Serialize)]
struct RosImage<'a> {
    header: RosHeader,
    height: u32,
    width: u32,
    encoding: &'static str,
    is_bigendian: u8,
    step: u32,
    data: &'a [u8],
}

/// CDR encapsulation header: CDR_LE, no options.
const CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// A ROS 2 image of the tensor, stamped with its acquisition time, in `frame_id`.
pub fn ros_image(header: &TensorHeader, payload: &[u8], frame_id: &str) -> Result<Vec<u8>, String> {
    let (kind, h, w) = image_of(header)?;
    let (encoding, bytes_per_pixel) = match kind {
        ImageKind::Depth => ("32FC1", 4),
        ImageKind::Mono16 => ("16UC1", 2),
        ImageKind::Mono8 => ("mono8", 1),
        ImageKind::Rgb8 => ("rgb8", 3),
    };
    let t = header.acq_time_ns;
    let msg = RosImage {
        header: RosHeader {
            stamp: RosTime {
                sec: (t / 1_000_000_000) as i32,
                nanosec: (t % 1_000_000_000) as u32,
            },
            frame_id: frame_id.to_string(),
        },
        height: h as u32,
        width: w as u32,
        encoding,
        is_bigendian: 0,
        step: (w * bytes_per_pixel) as u32,
        data: payload,
    };
    let body = cdr_encoding::to_vec::<_, byteorder::LittleEndian>(&msg)
        .map_err(|e| format!("CDR encoding failed: {e}"))?;
    let mut out = Vec::with_capacity(4 + body.len());
    out.extend_from_slice(&CDR_LE);
    out.extend_from_slice(&body);
    Ok(out)
}

/// A PNG preview. Depth maps are colourised over [0, `max_depth_m`].
pub fn png_preview(
    header: &TensorHeader,
    payload: &[u8],
    max_depth_m: f32,
) -> Result<Vec<u8>, String> {
    let (kind, h, w) = image_of(header)?;
    let rgb: Vec<u8> = match kind {
        ImageKind::Rgb8 => payload.to_vec(),
        ImageKind::Mono8 => payload.iter().flat_map(|&v| [v, v, v]).collect(),
        ImageKind::Mono16 => {
            let v: &[u16] = bytemuck::try_cast_slice(payload).map_err(|e| e.to_string())?;
            let max = v.iter().copied().max().unwrap_or(1).max(1) as f32;
            v.iter()
                .flat_map(|&x| {
                    let g = (x as f32 / max * 255.0) as u8;
                    [g, g, g]
                })
                .collect()
        }
        ImageKind::Depth => {
            let d: &[f32] = bytemuck::try_cast_slice(payload).map_err(|e| e.to_string())?;
            d.iter()
                .flat_map(|&z| {
                    if !z.is_finite() || z <= 0.0 {
                        return [0, 0, 0];
                    }
                    let t = 1.0 - (z / max_depth_m).clamp(0.0, 1.0);
                    let c = colorous::TURBO.eval_continuous(f64::from(t));
                    [c.r, c.g, c.b]
                })
                .collect()
        }
    };
    if rgb.len() != h * w * 3 {
        return Err(format!("{} bytes for a {h}x{w} image", payload.len()));
    }
    let mut out = vec![];
    image::codecs::png::PngEncoder::new_with_quality(
        &mut out,
        image::codecs::png::CompressionType::Fast,
        image::codecs::png::FilterType::Sub,
    )
    .write_image(&rgb, w as u32, h as u32, image::ExtendedColorType::Rgb8)
    .map_err(|e| format!("PNG encoding failed: {e}"))?;
    Ok(out)
}

use image::ImageEncoder;

/// JSON: a u8 payload that is a JSON document passes through; numbers become
/// `{frame_id, shape, values}`.
pub fn json(header: &TensorHeader, payload: &[u8]) -> Result<Vec<u8>, String> {
    let dtype = header.dtype().ok_or("unknown dtype")?;
    if dtype == DType::U8
        && header.shape().len() == 1
        && serde_json::from_slice::<serde::de::IgnoredAny>(payload).is_ok()
    {
        return Ok(payload.to_vec());
    }
    fn all<T: bytemuck::Pod + Into<serde_json::Value>>(
        p: &[u8],
    ) -> Result<Vec<serde_json::Value>, String> {
        let v: &[T] = bytemuck::try_cast_slice(p).map_err(|e| e.to_string())?;
        Ok(v.iter().map(|&x| x.into()).collect())
    }
    let values = match dtype {
        DType::U8 => all::<u8>(payload)?,
        DType::U16 => all::<u16>(payload)?,
        DType::I16 => all::<i16>(payload)?,
        DType::I32 => all::<i32>(payload)?,
        DType::U32 => all::<u32>(payload)?,
        DType::U64 => all::<u64>(payload)?,
        DType::F32 => all::<f32>(payload)?,
        DType::F64 => all::<f64>(payload)?,
        DType::C32 => all::<f32>(payload)?,
    };
    if values.len() > 2 * JSON_MAX_ELEMENTS {
        return Err(format!("{} values are too many for JSON", values.len()));
    }
    let doc = serde_json::json!({
        "frame_id": header.frame_id,
        "dtype": dtype.name(),
        "shape": header.shape(),
        "values": values,
    });
    Ok(serde_json::to_vec(&doc).expect("JSON values serialise"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn depth_becomes_a_32fc1_ros_image() {
        let mut h = TensorHeader::new(DType::F32, &[2, 3]).unwrap();
        h.acq_time_ns = 5_000_000_123;
        let depth = [1.0f32, 2.0, 3.0, 4.0, f32::NAN, 6.0];
        let msg = ros_image(&h, bytemuck::cast_slice(&depth), "diffusion").unwrap();
        assert_eq!(&msg[..4], &CDR_LE);
        let b = &msg[4..];
        let u32_at = |o: usize| u32::from_le_bytes(b[o..o + 4].try_into().unwrap());
        // stamp (sec, nanosec), frame_id (length incl. NUL, bytes)
        assert_eq!(u32_at(0), 5);
        assert_eq!(u32_at(4), 123);
        assert_eq!(u32_at(8), "diffusion".len() as u32 + 1);
        assert_eq!(&b[12..21], b"diffusion");
        assert_eq!(b[21], 0);
        // aligned to 4: height, width, encoding
        assert_eq!(u32_at(24), 2);
        assert_eq!(u32_at(28), 3);
        assert_eq!(u32_at(32), 6);
        assert_eq!(&b[36..41], b"32FC1");
        // is_bigendian at 42, step aligned to 44, data length, data
        assert_eq!(b[42], 0);
        assert_eq!(u32_at(44), 12);
        assert_eq!(u32_at(48), 24);
        assert_eq!(&b[52..], bytemuck::cast_slice::<f32, u8>(&depth));
    }

    #[test]
    fn previews_are_pngs_with_invalid_depth_black() {
        let h = TensorHeader::new(DType::F32, &[1, 2, 2]).unwrap();
        let depth = [0.5f32, f32::NAN, 5.0, 11.0];
        let png = png_preview(&h, bytemuck::cast_slice(&depth), 11.18).unwrap();
        let img = image::load_from_memory(&png).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (2, 2));
        assert_eq!(img.get_pixel(1, 0).0, [0, 0, 0]);
        assert_ne!(img.get_pixel(0, 0).0, img.get_pixel(1, 1).0);
        let spec = OutputSpec {
            dtype: DType::F32,
            shape: vec![Dim::Fixed(128), Dim::Fixed(256)],
            max_bytes: None,
        };
        assert_eq!(
            Format::auto(&spec),
            vec![Format::Raw, Format::RosImage, Format::Preview]
        );
        assert!(Format::Json.unsupported(&spec).is_some());
    }

    #[test]
    fn json_passes_documents_through_and_lists_numbers() {
        let doc = br#"{"frame":3}"#;
        let h = TensorHeader::new(DType::U8, &[doc.len() as u64]).unwrap();
        assert_eq!(json(&h, doc).unwrap(), doc);
        let mut h = TensorHeader::new(DType::F32, &[2]).unwrap();
        h.frame_id = 9;
        let v: serde_json::Value =
            serde_json::from_slice(&json(&h, bytemuck::cast_slice(&[1.5f32, 2.0])).unwrap())
                .unwrap();
        assert_eq!(v["frame_id"], 9);
        assert_eq!(v["values"][0], 1.5);
    }
}
