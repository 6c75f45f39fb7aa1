//! The node's body in this process, fed spectra through `gradeflow_core::testing`, on the
//! shipped Stage 1 model and its PyTorch parity tensors (`models/grade-sim/parity`).

use gradeflow_core::prelude::*;
use gradeflow_core::testing::{NodeTest, Run, fixed, refusal};
use gradeflow_onnx::parity::read_npy;
use gradeflow_radar_depth::{contract, run, validate};
use prost::Message;
use std::path::{Path, PathBuf};
use tract_onnx::pb::{AttributeProto, ModelProto, NodeProto};

/// The spectrum the shipped model takes, and the depth it makes.
const SPECTRUM: [u64; 5] = [64, 2, 8, 256, 2];
const DEPTH: [u64; 2] = [128, 256];

/// The repository root: the graph directory the default `model` path is relative to.
fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn parity(file: &str) -> Vec<f32> {
    read_npy(
        &root()
            .join("models/grade-sim/parity/radar_depth")
            .join(file),
    )
    .unwrap()
}

fn meta(frame_id: u64, flags: u32) -> FrameMeta {
    FrameMeta {
        frame_id,
        acq_time_ns: 9_000 + frame_id,
        flags,
    }
}

/// The node as `run_node_validated` starts it: the hook on its entry, then the body.
fn start(test: NodeTest) -> Result<Run> {
    test.run_validated(validate, run)
}

/// The node wired as in `graph.toml`: the fft's spectrum in, `[128, 256]` depth out.
fn node() -> NodeTest {
    NodeTest::new(contract())
        .graph_dir(root())
        .input("spectrum", DType::F32, fixed(&SPECTRUM))
        .output("depth", DType::F32, fixed(&DEPTH))
}

/// max |a − b| / max |b|, the measure the export checked onnxruntime with.
fn relative_error(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().fold(0f32, |m, v| m.max(v.abs())).max(1e-12);
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
        / scale
}

#[test]
fn the_parity_spectrum_gives_pytorchs_depth_with_its_frame_metadata() -> Result<()> {
    let spectrum = parity("in.spectrum.npy");
    let want = parity("out.depth.npy");
    // The default `model` param, resolved against the graph directory.
    let ran = start(
        node()
            .feed_slice(
                "spectrum",
                meta(41, flags::PARTIAL_INPUTS),
                &SPECTRUM,
                &spectrum,
            )
            .end("spectrum"),
    )?;
    let out = ran.frames("depth")?;
    assert_eq!(out.len(), 1);
    assert_eq!(out[0].shape(), DEPTH);
    assert_eq!(out[0].meta(), meta(41, flags::PARTIAL_INPUTS));
    let got = out[0].as_slice::<f32>()?;
    let err = relative_error(got, &want);
    assert!(err <= 1e-4, "max |node − torch| / max |torch| = {err}");
    // The head is sigmoid × 11.18 m: dense metric depth within the radar's range.
    assert!(got.iter().all(|d| (0.0..=11.18).contains(d)));
    assert!(ran.ended("depth")?);
    Ok(())
}

/// The shipped model with a term added to its depth that is 0 for a finite spectrum and NaN
/// for any other: a model that passes non-finite input on. (The shipped one does not:
/// its ReLUs turn NaN into 0, so it makes finite depth of any spectrum.)
fn nan_passing_model(dir: &Path) -> PathBuf {
    let bytes = std::fs::read(root().join("models/grade-sim/radar_depth.onnx")).unwrap();
    let mut m = ModelProto::decode(bytes.as_slice()).unwrap();
    let g = m.graph.as_mut().unwrap();
    for n in &mut g.node {
        for x in &mut n.output {
            if x == "depth" {
                *x = "model_depth".into();
            }
        }
    }
    let node = |op: &str, input: &[&str], output: &str, attribute| NodeProto {
        name: output.into(),
        op_type: op.into(),
        input: input.iter().map(|s| s.to_string()).collect(),
        output: vec![output.into()],
        attribute,
        ..Default::default()
    };
    let scalar = AttributeProto {
        name: "keepdims".into(),
        r#type: 2, // INT
        i: 0,
        ..Default::default()
    };
    g.node
        .push(node("ReduceSum", &["spectrum"], "total", vec![scalar]));
    g.node
        .push(node("Sub", &["total", "total"], "zero_if_finite", vec![]));
    g.node.push(node(
        "Add",
        &["model_depth", "zero_if_finite"],
        "depth",
        vec![],
    ));
    let path = dir.join("nan_passing.onnx");
    std::fs::write(&path, m.encode_to_vec()).unwrap();
    path
}

#[test]
fn non_finite_depth_is_published_flagged_degraded_and_the_next_frame_is_clean() -> Result<()> {
    let dir = tempfile::tempdir().unwrap();
    let model = nan_passing_model(dir.path());
    let good = parity("in.spectrum.npy");
    let mut bad = good.clone();
    bad[123] = f32::NAN;
    let ran = start(
        node()
            .param("model", model.to_str().unwrap())
            .feed_slice("spectrum", meta(0, 0), &SPECTRUM, &bad)
            .feed_slice("spectrum", meta(1, 0), &SPECTRUM, &good)
            .end("spectrum"),
    )?;
    let out = ran.frames("depth")?;
    assert_eq!(out.len(), 2, "a frame with bad depth is still published");
    assert!(out[0].as_slice::<f32>()?.iter().all(|d| d.is_nan()));
    assert_eq!(out[0].meta(), meta(0, flags::DEGRADED));
    // The added term is 0 for a finite spectrum: the shipped model's depth, unflagged.
    assert_eq!(out[1].meta(), meta(1, 0));
    let err = relative_error(out[1].as_slice::<f32>()?, &parity("out.depth.npy"));
    assert!(err <= 1e-4, "max |node − torch| / max |torch| = {err}");
    Ok(())
}

/// The message of a refusal at start.
fn refused(test: NodeTest) -> String {
    refusal(start(test.end("spectrum")))
}

#[test]
fn a_model_or_graph_that_does_not_fit_is_refused_naming_the_key() {
    // Another shipped model: it takes `rgb`, not `spectrum`.
    let other = refused(node().param("model", "models/grade-sim/rgb_depth.onnx"));
    assert!(
        other.contains("param \"model\"") && other.contains("rgb_depth.onnx"),
        "{other}"
    );
    let missing = refused(node().param("model", "models/grade-sim/none.onnx"));
    assert!(
        missing.contains("model") && missing.contains("none.onnx"),
        "{missing}"
    );
    // Ports the model cannot fill or take.
    let output = refused(
        NodeTest::new(contract())
            .graph_dir(root())
            .input("spectrum", DType::F32, fixed(&SPECTRUM))
            .output("depth", DType::F32, fixed(&[64, 128])),
    );
    assert!(
        output.contains("outputs.depth") && output.contains("[128, 256]"),
        "{output}"
    );
    let input = refused(
        NodeTest::new(contract())
            .graph_dir(root())
            .input("spectrum", DType::F32, fixed(&[32, 2, 8, 256, 2]))
            .output("depth", DType::F32, fixed(&DEPTH)),
    );
    assert!(
        input.contains("inputs.spectrum") && input.contains("[64, 2, 8, 256, 2]"),
        "{input}"
    );
}
