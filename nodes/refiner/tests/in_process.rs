//! The node's body in this process through `gradeflow_core::testing`, on refiner models
//! written here as ONNX protobufs: an affine map whose output the test knows exactly, and
//! models that break the contract.

use gradeflow_core::prelude::*;
use gradeflow_core::testing::{NodeTest, Run, fixed, refusal};
use gradeflow_refiner::{contract, run, validate};
use prost::Message;
use std::path::{Path, PathBuf};
use tract_onnx::pb::tensor_shape_proto::{Dimension, dimension};
use tract_onnx::pb::{
    GraphProto, ModelProto, NodeProto, OperatorSetIdProto, TensorProto, TensorShapeProto,
    TypeProto, ValueInfoProto, type_proto,
};

const DEPTH: [u64; 2] = [16, 32];

fn value(name: &str, dims: &[i64]) -> ValueInfoProto {
    let dim = dims
        .iter()
        .map(|&d| Dimension {
            value: Some(dimension::Value::DimValue(d)),
            ..Default::default()
        })
        .collect();
    ValueInfoProto {
        name: name.into(),
        r#type: Some(TypeProto {
            value: Some(type_proto::Value::TensorType(type_proto::Tensor {
                elem_type: 1, // FLOAT
                shape: Some(TensorShapeProto { dim }),
            })),
            ..Default::default()
        }),
        ..Default::default()
    }
}

fn scalar(name: &str, v: f32) -> TensorProto {
    TensorProto {
        name: name.into(),
        data_type: 1,
        float_data: vec![v],
        ..Default::default()
    }
}

/// `output = scale · input + offset`, from `input` [1, 1, h, w] to `output` [1, 1, h, w].
fn affine_model(
    dir: &Path,
    input: &str,
    output: &str,
    [h, w]: [i64; 2],
    scale: f32,
    offset: f32,
) -> PathBuf {
    let node = |op: &str, i: &[&str], o: &str| NodeProto {
        name: o.into(),
        op_type: op.into(),
        input: i.iter().map(|s| s.to_string()).collect(),
        output: vec![o.into()],
        ..Default::default()
    };
    let model = ModelProto {
        ir_version: 8,
        opset_import: vec![OperatorSetIdProto {
            domain: String::new(),
            version: 17,
        }],
        graph: Some(GraphProto {
            name: "refiner".into(),
            node: vec![
                node("Mul", &[input, "scale"], "scaled"),
                node("Add", &["scaled", "offset"], output),
            ],
            initializer: vec![scalar("scale", scale), scalar("offset", offset)],
            input: vec![value(input, &[1, 1, h, w])],
            output: vec![value(output, &[1, 1, h, w])],
            ..Default::default()
        }),
        ..Default::default()
    };
    let path = dir.join(format!("{input}-{output}-{h}x{w}.onnx"));
    std::fs::write(&path, model.encode_to_vec()).unwrap();
    path
}

fn node(model: &Path) -> NodeTest {
    NodeTest::new(contract())
        .param("model", model.to_str().unwrap())
        .input("radar_depth", DType::F32, fixed(&DEPTH))
        .output("depth", DType::F32, fixed(&DEPTH))
}

fn start(test: NodeTest) -> Result<Run> {
    test.run_validated(validate, run)
}

fn meta(frame_id: u64) -> FrameMeta {
    FrameMeta {
        frame_id,
        acq_time_ns: 5_000 + frame_id,
        flags: 0,
    }
}

#[test]
fn every_radar_depth_is_refined_by_the_model_with_its_frame_metadata() -> Result<()> {
    let dir = tempfile::tempdir().unwrap();
    let model = affine_model(dir.path(), "radar_depth", "depth", [16, 32], 0.5, 1.0);
    let n = (DEPTH[0] * DEPTH[1]) as usize;
    let frame = |k: u64| -> Vec<f32> { (0..n).map(|i| (i as f32) * 0.01 + k as f32).collect() };
    let ran = start(
        node(&model)
            .feed_slice("radar_depth", meta(3), &DEPTH, &frame(3))
            .feed_slice("radar_depth", meta(4), &DEPTH, &frame(4))
            .end("radar_depth"),
    )?;
    let out = ran.frames("depth")?;
    assert_eq!(out.len(), 2);
    for (got, k) in out.iter().zip([3u64, 4]) {
        assert_eq!(got.meta(), meta(k));
        let want: Vec<f32> = frame(k).iter().map(|d| 0.5 * d + 1.0).collect();
        assert_eq!(got.as_slice::<f32>()?, want.as_slice());
    }
    Ok(())
}

#[test]
fn models_and_ports_that_break_the_contract_are_refused_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let refused = |test: NodeTest| refusal(start(test.end("radar_depth")));
    let wrong_input = affine_model(dir.path(), "spectrum", "depth", [16, 32], 1.0, 0.0);
    assert!(refused(node(&wrong_input)).contains("model"));
    let wrong_output = affine_model(dir.path(), "radar_depth", "disparity", [16, 32], 1.0, 0.0);
    assert!(refused(node(&wrong_output)).contains("model"));
    let other_size = affine_model(dir.path(), "radar_depth", "depth", [8, 32], 1.0, 0.0);
    let message = refused(node(&other_size));
    assert!(message.contains("radar_depth"), "{message}");
    let missing = dir.path().join("absent.onnx");
    assert!(refused(node(&missing)).contains("model"));
}
