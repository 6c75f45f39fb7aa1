//! Foxglove views of tensors, chosen by dtype and shape or per port in graph.toml, the same
//! in recordings and in the live WebSocket view:
//!
//! | tensor | default view | topic |
//! |---|---|---|
//! | `f32 [H, W]` (depth) | `foxglove.RawImage`, `32FC1` | `/<node>/<output>/image` |
//! | `u8 [H, W, 3]` (RGB) | `foxglove.CompressedImage`, PNG (or JPEG) | `/<node>/<output>/image` |
//! | `u8 [H, W]`, `u16 [H, W]` | `foxglove.RawImage`, `mono8` / `16UC1` | `/<node>/<output>/image` |
//! | up to 4096 elements (metrics, readings) | JSON `{frame_id, shape, values, fields}` | `/<node>/<output>/json` |
//! | `f32 [H, W]` + intrinsics, on request | `foxglove.PointCloud` (x, y, z f32) | `/<node>/<output>/points` |
//!
//! A `views` param maps ports to views: a kind (`"raw_image"`, `"compressed_image"`,
//! `"point_cloud"`, `"json"`, `"none"`), a table (`{ kind = "point_cloud", intrinsics =
//! "camera/intrinsics" }`, `{ kind = "compressed_image", format = "jpeg" }`, `{ kind =
//! "json", fields = ["rmse", "mae"] }`) or a list of them.

use foxglove::Encode;
use foxglove::messages::{
    CompressedImage, PackedElementField, PointCloud, RawImage, Timestamp,
    packed_element_field::NumericType,
};
use gradeflow_core::graph::{Dim, OutputSpec};
use gradeflow_core::tensor::{DType, TensorHeader};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};

/// Largest tensor shown as JSON.
pub const JSON_MAX_ELEMENTS: u64 = 4096;

/// The codec of a compressed image view.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageFormat {
    /// Lossless.
    Png,
    /// Lossy and smaller.
    Jpeg,
}

/// Where a point cloud view takes the camera intrinsics from.
#[derive(Debug, Clone, PartialEq)]
pub enum Intrinsics {
    /// fx, fy, cx, cy in pixels.
    Fixed([f32; 4]),
    /// The latest tensor seen on this port (`f32 [4]`, fx, fy, cx, cy).
    Port(String),
}

/// How a tensor is shown in Foxglove.
#[derive(Debug, Clone, PartialEq)]
pub enum ViewKind {
    /// `foxglove.RawImage` of an image or depth map.
    RawImage,
    /// `foxglove.CompressedImage` of a u8 image.
    CompressedImage(ImageFormat),
    /// `foxglove.PointCloud` of a depth map through the camera's intrinsics.
    PointCloud(Intrinsics),
    /// The values as JSON, for small tensors.
    Json {
        /// Names for the values, in order (none: values only).
        fields: Vec<String>,
    },
}

/// One view of a port, on a topic of its own.
#[derive(Debug, Clone)]
pub struct View {
    /// The graph port (`node/output`) shown.
    pub port: String,
    /// The view's topic, `/node/output/image` (or `points`, `json`).
    pub topic: String,
    /// How the port is shown.
    pub kind: ViewKind,
    /// Foxglove frame of reference: the producing node.
    frame: String,
}

/// One entry of the `views` param (serialisable, as the contract states its default).
#[derive(Debug, Deserialize, Serialize)]
#[serde(untagged)]
pub enum ViewsEntry {
    /// One view of the port.
    One(ViewItem),
    /// Several views of the port.
    Many(Vec<ViewItem>),
}

/// One view in the `views` param: a kind's name, or a table with its options.
#[derive(Debug, Deserialize, Serialize)]
#[serde(untagged)]
pub enum ViewItem {
    /// `"raw_image"`, `"compressed_image"`, `"point_cloud"`, `"json"` or `"none"`.
    Kind(String),
    /// `{ kind = …, format = …, intrinsics = …, fields = […] }`.
    Table(ViewTable),
}

/// A view with options: `kind`, and the `format`, `intrinsics` or `fields` it takes.
#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ViewTable {
    kind: String,
    #[serde(default)]
    format: Option<String>,
    #[serde(default)]
    intrinsics: Option<IntrinsicsParam>,
    #[serde(default)]
    fields: Vec<String>,
}

/// A point cloud's `intrinsics` in the `views` param.
#[derive(Debug, Deserialize, Serialize)]
#[serde(untagged)]
pub enum IntrinsicsParam {
    /// `[fx, fy, cx, cy]` in pixels.
    Fixed([f32; 4]),
    /// A port (`node/output`) whose latest f32 [4] tensor holds them.
    Port(String),
}

fn image_dims(spec: &OutputSpec) -> Option<(DType, usize)> {
    match (spec.dtype, spec.shape.as_slice()) {
        (d, [_, _]) => Some((d, 1)),
        (d, [_, _, Dim::Fixed(c)]) => Some((d, *c as usize)),
        _ => None,
    }
}

/// The view a port gets without a `views` entry, by dtype and shape.
pub fn auto_view(spec: &OutputSpec) -> Option<ViewKind> {
    match image_dims(spec) {
        Some((DType::F32 | DType::U8 | DType::U16, 1)) => return Some(ViewKind::RawImage),
        Some((DType::U8, 3)) => return Some(ViewKind::CompressedImage(ImageFormat::Png)),
        _ => {}
    }
    match spec.fixed_bytes().ok().flatten() {
        Some(b) if (b / spec.dtype.size()) as u64 <= JSON_MAX_ELEMENTS => {
            Some(ViewKind::Json { fields: vec![] })
        }
        _ => None,
    }
}

fn parse_item(port: &str, spec: &OutputSpec, item: &ViewItem) -> Result<Option<ViewKind>, String> {
    let (kind, table) = match item {
        ViewItem::Kind(k) => (k.as_str(), None),
        ViewItem::Table(t) => (t.kind.as_str(), Some(t)),
    };
    let img = image_dims(spec);
    let bad = |why: &str| Err(format!("views.{port:?}: {kind} {why}"));
    let v = match kind {
        "none" => return Ok(None),
        "raw_image" => match img {
            Some((DType::F32 | DType::U8 | DType::U16, 1) | (DType::U8, 3)) => ViewKind::RawImage,
            _ => return bad("needs f32, u8 or u16 [H, W], or u8 [H, W, 3]"),
        },
        "compressed_image" => {
            if !matches!(img, Some((DType::U8, 1 | 3))) {
                return bad("needs u8 [H, W] or [H, W, 3]");
            }
            match table.and_then(|t| t.format.as_deref()).unwrap_or("png") {
                "png" => ViewKind::CompressedImage(ImageFormat::Png),
                "jpeg" | "jpg" => ViewKind::CompressedImage(ImageFormat::Jpeg),
                f => return bad(&format!("format {f:?} is not png or jpeg")),
            }
        }
        "point_cloud" => {
            if img != Some((DType::F32, 1)) {
                return bad("needs a depth map, f32 [H, W]");
            }
            match table.and_then(|t| t.intrinsics.as_ref()) {
                Some(IntrinsicsParam::Fixed(k)) => ViewKind::PointCloud(Intrinsics::Fixed(*k)),
                Some(IntrinsicsParam::Port(p)) => ViewKind::PointCloud(Intrinsics::Port(p.clone())),
                None => return bad("needs `intrinsics`: [fx, fy, cx, cy] or a port"),
            }
        }
        "json" => match spec.fixed_bytes().ok().flatten() {
            Some(b) if (b / spec.dtype.size()) as u64 <= JSON_MAX_ELEMENTS => ViewKind::Json {
                fields: table.map(|t| t.fields.clone()).unwrap_or_default(),
            },
            _ => {
                return bad(&format!(
                    "needs a fixed shape of at most {JSON_MAX_ELEMENTS} elements"
                ));
            }
        },
        other => {
            return Err(format!(
                "views.{port:?}: unknown view {other:?} (raw_image, compressed_image, point_cloud, json, none)"
            ));
        }
    };
    Ok(Some(v))
}

/// The views of `ports` (`node/output` and its declared spec): those named in `views`,
/// and for the others the automatic view when `auto` is set.
pub fn plan(
    ports: &[(String, OutputSpec)],
    views: &BTreeMap<String, ViewsEntry>,
    auto: bool,
) -> Result<Vec<View>, String> {
    if let Some(unknown) = views.keys().find(|k| !ports.iter().any(|(p, _)| p == *k)) {
        let known: Vec<&str> = ports.iter().map(|(p, _)| p.as_str()).collect();
        return Err(format!(
            "views names {unknown:?}, which is not an input (inputs: {})",
            known.join(", ")
        ));
    }
    let mut out = vec![];
    for (port, spec) in ports {
        let kinds: Vec<ViewKind> = match views.get(port) {
            Some(ViewsEntry::One(item)) => parse_item(port, spec, item)?.into_iter().collect(),
            Some(ViewsEntry::Many(items)) => {
                let mut v = vec![];
                for item in items {
                    v.extend(parse_item(port, spec, item)?);
                }
                v
            }
            None if auto => auto_view(spec).into_iter().collect(),
            None => vec![],
        };
        for kind in kinds {
            if let ViewKind::PointCloud(Intrinsics::Port(p)) = &kind
                && !ports.iter().any(|(q, s)| q == p && s.dtype == DType::F32)
            {
                return Err(format!(
                    "views.{port:?}: intrinsics port {p:?} is not an f32 input of this node"
                ));
            }
            let suffix = match kind {
                ViewKind::RawImage | ViewKind::CompressedImage(_) => "image",
                ViewKind::PointCloud(_) => "points",
                ViewKind::Json { .. } => "json",
            };
            out.push(View {
                port: port.clone(),
                topic: format!("/{port}/{suffix}"),
                frame: port.split('/').next().unwrap_or(port).to_string(),
                kind,
            });
        }
    }
    Ok(out)
}

impl View {
    /// The schema of the view's channel.
    pub fn schema(&self) -> foxglove::Schema {
        match &self.kind {
            ViewKind::RawImage => RawImage::get_schema(),
            ViewKind::CompressedImage(_) => CompressedImage::get_schema(),
            ViewKind::PointCloud(_) => PointCloud::get_schema(),
            ViewKind::Json { .. } => Some(foxglove::Schema::new(
                "gradeflow.TensorValues",
                "jsonschema",
                JSON_SCHEMA.as_bytes().to_vec(),
            )),
        }
        .expect("well-known schemas have one")
    }

    /// The encoding of the view's messages: `json`, else `protobuf`.
    pub fn message_encoding(&self) -> &'static str {
        match self.kind {
            ViewKind::Json { .. } => "json",
            _ => "protobuf",
        }
    }
}

const JSON_SCHEMA: &str = r#"{
  "title": "gradeflow.TensorValues",
  "description": "A small gradeflow tensor (metrics, sensor readings) as numbers",
  "type": "object",
  "properties": {
    "frame_id": {"type": "integer", "description": "source frame index"},
    "acq_time_ns": {"type": "integer", "description": "acquisition time, ns since the UNIX epoch"},
    "flags": {"type": "integer", "description": "1 INCOMPLETE, 2 DEGRADED, 8 PARTIAL_INPUTS"},
    "shape": {"type": "array", "items": {"type": "integer"}},
    "values": {"type": "array", "description": "elements in row-major order; c32 as [re, im]; NaN as null"},
    "fields": {"type": "object", "description": "values by name, when the view names them"}
  }
}"#;

/// Renders views; remembers the latest intrinsics for point clouds.
#[derive(Default)]
pub struct Renderer {
    intrinsics: HashMap<String, [f32; 4]>,
    buf: Vec<u8>,
}

fn timestamp(ns: u64) -> Timestamp {
    Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

impl Renderer {
    /// Note a tensor that arrived on `port`, in case a point cloud needs it as intrinsics.
    pub fn observe(&mut self, port: &str, header: &TensorHeader, payload: &[u8]) {
        if header.dtype() == Some(DType::F32) && header.shape() == [4] {
            let v: &[f32] = bytemuck::cast_slice(payload);
            self.intrinsics
                .insert(port.to_string(), [v[0], v[1], v[2], v[3]]);
        }
    }

    /// The encoded message of `view` for this tensor; `None` when it cannot be drawn yet
    /// (a point cloud before its intrinsics arrived).
    pub fn render(
        &mut self,
        view: &View,
        header: &TensorHeader,
        payload: &[u8],
    ) -> Result<Option<Vec<u8>>, String> {
        let shape = header.shape();
        let stamp = Some(timestamp(header.acq_time_ns));
        let frame_id = view.frame.clone();
        let (h, w) = match shape {
            [h, w, ..] => (*h as u32, *w as u32),
            _ => (0, 0),
        };
        let channels = shape.get(2).copied().unwrap_or(1) as u32;
        self.buf.clear();
        match &view.kind {
            ViewKind::RawImage => {
                let (encoding, elem) = match (header.dtype(), channels) {
                    (Some(DType::F32), 1) => ("32FC1", 4),
                    (Some(DType::U16), 1) => ("16UC1", 2),
                    (Some(DType::U8), 1) => ("mono8", 1),
                    (Some(DType::U8), 3) => ("rgb8", 1),
                    (d, c) => return Err(format!("no raw image encoding for {d:?} x {c}")),
                };
                RawImage {
                    timestamp: stamp,
                    frame_id,
                    width: w,
                    height: h,
                    encoding: encoding.into(),
                    step: w * channels * elem,
                    data: foxglove::bytes::Bytes::copy_from_slice(payload),
                }
                .encode(&mut self.buf)
                .map_err(|e| e.to_string())?;
            }
            ViewKind::CompressedImage(format) => {
                let color = if channels == 3 {
                    image::ExtendedColorType::Rgb8
                } else {
                    image::ExtendedColorType::L8
                };
                let mut data = vec![];
                let (name, result) = match format {
                    ImageFormat::Png => (
                        "png",
                        image::ImageEncoder::write_image(
                            image::codecs::png::PngEncoder::new_with_quality(
                                &mut data,
                                image::codecs::png::CompressionType::Fast,
                                image::codecs::png::FilterType::Sub,
                            ),
                            payload,
                            w,
                            h,
                            color,
                        ),
                    ),
                    ImageFormat::Jpeg => (
                        "jpeg",
                        image::ImageEncoder::write_image(
                            image::codecs::jpeg::JpegEncoder::new_with_quality(&mut data, 90),
                            payload,
                            w,
                            h,
                            color,
                        ),
                    ),
                };
                result.map_err(|e| format!("cannot encode {name}: {e}"))?;
                CompressedImage {
                    timestamp: stamp,
                    frame_id,
                    data: data.into(),
                    format: name.into(),
                }
                .encode(&mut self.buf)
                .map_err(|e| e.to_string())?;
            }
            ViewKind::PointCloud(k) => {
                let [fx, fy, cx, cy] = match k {
                    Intrinsics::Fixed(k) => *k,
                    Intrinsics::Port(p) => match self.intrinsics.get(p) {
                        Some(k) => *k,
                        None => return Ok(None),
                    },
                };
                let depth: &[f32] =
                    bytemuck::try_cast_slice(payload).map_err(|e| format!("depth payload: {e}"))?;
                let mut data = Vec::with_capacity(depth.len() * 12);
                for (i, &z) in depth.iter().enumerate() {
                    if !z.is_finite() || z <= 0.0 {
                        continue;
                    }
                    // Pixel centres; the camera frame is x right, y down, z forward.
                    let u = (i % w as usize) as f32 + 0.5;
                    let v = (i / w as usize) as f32 + 0.5;
                    for c in [(u - cx) * z / fx, (v - cy) * z / fy, z] {
                        data.extend_from_slice(&c.to_le_bytes());
                    }
                }
                let field = |name: &str, offset| PackedElementField {
                    name: name.into(),
                    offset,
                    r#type: NumericType::Float32 as i32,
                };
                PointCloud {
                    timestamp: stamp,
                    frame_id,
                    pose: None,
                    point_stride: 12,
                    fields: vec![field("x", 0), field("y", 4), field("z", 8)],
                    data: data.into(),
                }
                .encode(&mut self.buf)
                .map_err(|e| e.to_string())?;
            }
            ViewKind::Json { fields } => {
                let values = json_values(header, payload)?;
                let mut msg = serde_json::json!({
                    "frame_id": header.frame_id,
                    "acq_time_ns": header.acq_time_ns,
                    "flags": header.flags,
                    "shape": shape,
                });
                if !fields.is_empty() {
                    let named: serde_json::Map<String, serde_json::Value> =
                        fields.iter().cloned().zip(values.iter().cloned()).collect();
                    msg["fields"] = named.into();
                }
                msg["values"] = values.into();
                serde_json::to_writer(&mut self.buf, &msg).map_err(|e| e.to_string())?;
            }
        }
        Ok(Some(std::mem::take(&mut self.buf)))
    }
}

fn json_values(header: &TensorHeader, payload: &[u8]) -> Result<Vec<serde_json::Value>, String> {
    use serde_json::Value;
    fn all<T: bytemuck::Pod>(p: &[u8], f: impl Fn(T) -> Value) -> Vec<Value> {
        p.chunks_exact(std::mem::size_of::<T>())
            .map(|c| f(bytemuck::pod_read_unaligned(c)))
            .collect()
    }
    let num = |x: f64| serde_json::Number::from_f64(x).map_or(Value::Null, Value::Number);
    Ok(match header.dtype() {
        Some(DType::U8) => all::<u8>(payload, |x| x.into()),
        Some(DType::U16) => all::<u16>(payload, |x| x.into()),
        Some(DType::I16) => all::<i16>(payload, |x| x.into()),
        Some(DType::I32) => all::<i32>(payload, |x| x.into()),
        Some(DType::U32) => all::<u32>(payload, |x| x.into()),
        Some(DType::U64) => all::<u64>(payload, |x| x.into()),
        Some(DType::F32) => all::<f32>(payload, |x| num(f64::from(x))),
        Some(DType::F64) => all::<f64>(payload, num),
        Some(DType::C32) => all::<[f32; 2]>(payload, |[re, im]| {
            Value::Array(vec![num(f64::from(re)), num(f64::from(im))])
        }),
        None => return Err(format!("unknown dtype {}", header.dtype)),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use foxglove::Decode;

    fn spec(dtype: DType, shape: &[u64]) -> OutputSpec {
        OutputSpec {
            dtype,
            shape: shape.iter().map(|&d| Dim::Fixed(d)).collect(),
            max_bytes: None,
        }
    }

    #[test]
    fn default_views_follow_dtype_and_shape() {
        assert_eq!(
            auto_view(&spec(DType::F32, &[128, 256])),
            Some(ViewKind::RawImage)
        );
        assert_eq!(
            auto_view(&spec(DType::U8, &[128, 256, 3])),
            Some(ViewKind::CompressedImage(ImageFormat::Png))
        );
        assert_eq!(
            auto_view(&spec(DType::F32, &[3])),
            Some(ViewKind::Json { fields: vec![] })
        );
        assert_eq!(auto_view(&spec(DType::C32, &[64, 3, 4, 256])), None);
    }

    #[test]
    fn depth_renders_as_32fc1_and_back_projects_to_points() {
        let ports = vec![
            ("cam/depth".to_string(), spec(DType::F32, &[2, 2])),
            ("cam/k".to_string(), spec(DType::F32, &[4])),
        ];
        let views: BTreeMap<String, ViewsEntry> = toml::from_str(
            r#""cam/depth" = ["raw_image", { kind = "point_cloud", intrinsics = "cam/k" }]
               "cam/k" = "none""#,
        )
        .unwrap();
        let plan = plan(&ports, &views, true).unwrap();
        assert_eq!(plan.len(), 2);
        let depth = [1.0f32, f32::NAN, 2.0, 4.0];
        let h = TensorHeader::new(DType::F32, &[2, 2]).unwrap();
        let mut r = Renderer::default();
        let img = r
            .render(&plan[0], &h, bytemuck::cast_slice(&depth))
            .unwrap()
            .unwrap();
        let img = RawImage::decode(&img[..]).unwrap();
        assert_eq!((img.width, img.height, img.step), (2, 2, 8));
        assert_eq!(img.encoding, "32FC1");
        assert_eq!(&img.data[..], bytemuck::cast_slice::<f32, u8>(&depth));
        // No intrinsics yet: no cloud.
        assert!(
            r.render(&plan[1], &h, bytemuck::cast_slice(&depth))
                .unwrap()
                .is_none()
        );
        let k = [1.0f32, 1.0, 1.0, 1.0];
        r.observe(
            "cam/k",
            &TensorHeader::new(DType::F32, &[4]).unwrap(),
            bytemuck::cast_slice(&k),
        );
        let pc = r
            .render(&plan[1], &h, bytemuck::cast_slice(&depth))
            .unwrap()
            .unwrap();
        let pc = PointCloud::decode(&pc[..]).unwrap();
        let xyz: Vec<f32> = pc
            .data
            .chunks(4)
            .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
            .collect();
        // Three valid pixels; pixel (u=0.5, v=1.5) at z = 2: x = -1, y = 1.
        assert_eq!(xyz.len(), 9);
        assert_eq!(&xyz[3..6], &[-1.0, 1.0, 2.0]);
    }

    #[test]
    fn bad_views_name_the_port() {
        let ports = vec![("a/b".to_string(), spec(DType::C32, &[64]))];
        let views: BTreeMap<String, ViewsEntry> = toml::from_str(r#""a/b" = "raw_image""#).unwrap();
        assert!(plan(&ports, &views, true).unwrap_err().contains("\"a/b\""));
        let views: BTreeMap<String, ViewsEntry> = toml::from_str(r#""x/y" = "json""#).unwrap();
        assert!(
            plan(&ports, &views, true)
                .unwrap_err()
                .contains("not an input")
        );
    }
}
