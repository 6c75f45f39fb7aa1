//! The node's body in this process, fed ground truth and predictions through
//! `gradeflow_core::testing`: per-frame documents against hand-computed metrics, running
//! medians per smoke condition, the `frames` and `report` files, and the refusals.

use gradeflow_core::error::ExitClass;
use gradeflow_core::graph::OutputSpec;
use gradeflow_core::prelude::*;
use gradeflow_core::testing::{NodeTest, Run, fixed};
use gradeflow_eval::FrameRecord;
use gradeflow_metrics::node::{contract, run, validate};
use serde_json::Value;

const H: usize = 16;
const W: usize = 24;
const FRAME: [u64; 2] = [H as u64, W as u64];
/// fx, fy, cx, cy (pixels).
const K: [f32; 4] = [20.0, 20.0, 12.0, 8.0];

fn meta(frame_id: u64) -> FrameMeta {
    FrameMeta {
        frame_id,
        acq_time_ns: 2_000 + frame_id,
        flags: 0,
    }
}

/// A wall 2 m ahead, with no ground truth on the top row (REP 118: NaN).
fn wall() -> Vec<f32> {
    (0..H * W)
        .map(|i| if i < W { f32::NAN } else { 2.0 })
        .collect()
}

fn start(test: NodeTest) -> Result<Run> {
    test.run_validated(validate, run)
}

/// The node with the ground truth of `[h, w]` frames and the `methods` connected, and
/// `smoke` when asked.
fn node(methods: &[&str], smoke: bool) -> NodeTest {
    let mut test = NodeTest::new(contract())
        .input("depth", DType::F32, fixed(&FRAME))
        .input("intrinsics", DType::F32, fixed(&[4]));
    if smoke {
        test = test.input("smoke", DType::F32, fixed(&[2]));
    }
    for m in methods {
        test = test.input(m, DType::F32, fixed(&FRAME));
    }
    test
}

/// Feed one frame: the ground truth, the intrinsics, the smoke reading `[ir, beta]` when
/// given, and each method's prediction.
fn frame(
    mut test: NodeTest,
    id: u64,
    gt: &[f32],
    smoke: Option<[f32; 2]>,
    predictions: &[(&str, &[f32])],
) -> NodeTest {
    test =
        test.feed_slice("depth", meta(id), &FRAME, gt)
            .feed_slice("intrinsics", meta(id), &[4], &K);
    if let Some(s) = smoke {
        test = test.feed_slice("smoke", meta(id), &[2], &s);
    }
    for (m, p) in predictions {
        test = test.feed_slice(m, meta(id), &FRAME, p);
    }
    test
}

fn end(mut test: NodeTest, inputs: &[&str]) -> NodeTest {
    for i in inputs {
        test = test.end(i);
    }
    test
}

fn documents(ran: &Run) -> Vec<Value> {
    ran.frames("metrics")
        .unwrap()
        .iter()
        .map(|f| serde_json::from_slice(f.bytes()).expect("a JSON document"))
        .collect()
}

fn close(v: &Value, want: f64, tol: f64) -> bool {
    v.as_f64().is_some_and(|x| (x - want).abs() <= tol)
}

#[test]
fn each_method_is_scored_on_the_pixels_with_ground_truth() -> Result<()> {
    let gt = wall();
    // Right where there is ground truth, garbage where there is none.
    let perfect: Vec<f32> = gt
        .iter()
        .map(|g| if g.is_nan() { 100.0 } else { *g })
        .collect();
    // One metre too far everywhere.
    let far = vec![3.0f32; H * W];
    let test = frame(
        node(&["perfect", "far"], true),
        5,
        &gt,
        Some([2500.0, 0.05]),
        &[("perfect", &perfect), ("far", &far)],
    );
    let ran = start(end(
        test,
        &["depth", "intrinsics", "smoke", "perfect", "far"],
    ))?;
    let out = ran.frames("metrics")?;
    assert_eq!(out.len(), 1);
    assert_eq!(out[0].meta(), meta(5));
    assert!(ran.ended("metrics")?);
    let doc = &documents(&ran)[0];
    assert_eq!(doc["frame"], 5);
    // IR 2500 is medium smoke (2000 ≤ IR < 4000).
    assert_eq!(doc["condition"], "medium");
    assert!(close(&doc["ir"], 2500.0, 0.0) && close(&doc["beta"], 0.05, 1e-7));

    let p = &doc["methods"]["perfect"];
    assert_eq!(p["valid_pixels"], (H - 1) * W);
    assert_eq!(p["missing_pixels"], 0);
    for k in ["MAE", "AbsRel", "CD", "MHD", "GE"] {
        assert_eq!(p[k], 0.0, "{k} of a perfect prediction");
    }
    assert!(close(&p["SSIM"], 1.0, 1e-12));
    assert_eq!(p["flags"], serde_json::json!([]));
    // No network configured: LPIPS is absent, never estimated.
    assert_eq!(p["LPIPS"], Value::Null);

    let f = &doc["methods"]["far"];
    // |3 − 2| = 1 m on every valid pixel, 1/2 of the truth.
    assert!(close(&f["MAE"], 1.0, 1e-12) && close(&f["AbsRel"], 0.5, 1e-12));
    // Both flat: the same (zero) gradients.
    assert_eq!(f["GE"], 0.0);
    // The clouds lie on planes 1 m apart: no point is nearer than 1 m to the other cloud.
    assert!(f["CD"].as_f64().unwrap() >= 2.0 && f["MHD"].as_f64().unwrap() >= 1.0);
    assert!(f["SSIM"].as_f64().unwrap() < 1.0);
    assert_eq!(f["flags"], serde_json::json!(["constant_prediction"]));

    // The running medians of the frame's condition, one frame in.
    let running = &doc["running"]["far"];
    for group in ["all", "medium"] {
        assert_eq!(running[group]["frames"], 1, "{group}");
        assert!(close(
            &running[group]["metrics"]["MAE"]["median"],
            1.0,
            1e-12
        ));
    }
    assert!(running.get("clear").is_none());
    Ok(())
}

#[test]
fn running_medians_follow_each_condition_and_the_files_hold_every_frame() -> Result<()> {
    let dir = tempfile::tempdir().unwrap();
    let (frames_path, report_path) = (dir.path().join("frames.jsonl"), dir.path().join("r.json"));
    let gt = wall();
    let mut test = node(&["m"], true)
        .param("frames", frames_path.to_str().unwrap())
        .param("report", report_path.to_str().unwrap());
    // MAE 1 m in clear air (IR below 500), 3 m in heavy smoke, then 2 m clear again.
    for (id, (ir, offset)) in [(400.0, 1.0), (5000.0, 3.0), (450.0, 2.0)]
        .into_iter()
        .enumerate()
    {
        let pred: Vec<f32> = gt.iter().map(|g| g + offset).collect();
        test = frame(test, id as u64, &gt, Some([ir, 0.0]), &[("m", &pred)]);
    }
    let ran = start(end(test, &["depth", "intrinsics", "smoke", "m"]))?;
    let docs = documents(&ran);
    assert_eq!(docs.len(), 3);
    let median =
        |doc: &Value, group: &str| doc["running"]["m"][group]["metrics"]["MAE"]["median"].clone();
    assert_eq!(docs[1]["condition"], "heavy");
    assert!(close(&median(&docs[1], "heavy"), 3.0, 1e-9));
    assert!(
        close(&median(&docs[1], "all"), 2.0, 1e-9),
        "median of 1 and 3"
    );
    assert_eq!(docs[2]["condition"], "clear");
    assert_eq!(docs[2]["running"]["m"]["clear"]["frames"], 2);
    assert!(
        close(&median(&docs[2], "clear"), 1.5, 1e-9),
        "median of 1 and 2"
    );
    assert!(
        close(&median(&docs[2], "all"), 2.0, 1e-9),
        "median of 1, 2 and 3"
    );

    // `frames`: one record per frame, the document without its running medians.
    let lines = std::fs::read_to_string(&frames_path).unwrap();
    let records: Vec<FrameRecord> = lines
        .lines()
        .map(|l| FrameRecord::from_line(l).unwrap())
        .collect();
    assert_eq!(records.len(), 3);
    for (r, doc) in records.iter().zip(&docs) {
        let mut without_running = doc.clone();
        without_running.as_object_mut().unwrap().remove("running");
        let published: FrameRecord = serde_json::from_value(without_running).unwrap();
        assert_eq!(r, &published);
    }
    // `report`: the final quartiles of every group with frames (heavy is also smoke).
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(&report_path).unwrap()).unwrap();
    let groups: Vec<&str> = report["m"]
        .as_object()
        .unwrap()
        .keys()
        .map(String::as_str)
        .collect();
    assert_eq!(groups, ["all", "clear", "heavy", "smoke"]);
    assert_eq!(report["m"]["smoke"]["frames"], 1);
    assert!(close(
        &report["m"]["all"]["metrics"]["MAE"]["q1"],
        1.5,
        1e-9
    ));
    Ok(())
}

#[test]
fn without_smoke_frames_are_clear_and_a_missing_prediction_is_left_out() -> Result<()> {
    let gt = wall();
    let near: Vec<f32> = gt.iter().map(|g| g - 0.5).collect();
    // Frame 1 has no `b`: with the `partial` policy the set comes without it.
    let test = frame(
        node(&["a", "b"], false),
        0,
        &gt,
        None,
        &[("a", &near), ("b", &near)],
    );
    let test = frame(test, 1, &gt, None, &[("a", &near)])
        .align(20, gradeflow_core::graph::AlignPolicy::Partial);
    let ran = start(end(test, &["depth", "intrinsics", "a", "b"]))?;
    let docs = documents(&ran);
    assert_eq!(docs.len(), 2);
    for doc in &docs {
        assert_eq!(doc["condition"], "clear");
        assert_eq!(doc["ir"], Value::Null);
        assert!(close(&doc["methods"]["a"]["MAE"], 0.5, 1e-9));
    }
    assert!(docs[0]["methods"].get("b").is_some());
    assert!(docs[1]["methods"].get("b").is_none(), "{}", docs[1]);
    assert_eq!(
        ran.frames("metrics")?[1].meta().flags,
        flags::PARTIAL_INPUTS
    );
    Ok(())
}

/// The error of a node that stops, and whether it is a configuration error.
/// Two methods with the same prediction, whose error grows along each row: `a`'s σ ranks
/// the errors exactly, `b`'s backwards. Each σ input is scored for its method and is no
/// method itself.
#[test]
fn an_uncertainty_is_scored_by_how_it_ranks_its_methods_errors() -> Result<()> {
    let gt = wall();
    let column = |i: usize| (i % W) as f32;
    let pred: Vec<f32> = gt
        .iter()
        .enumerate()
        .map(|(i, g)| {
            if g.is_nan() {
                2.0
            } else {
                g + column(i) / W as f32
            }
        })
        .collect();
    let exact: Vec<f32> = (0..H * W).map(column).collect();
    let backwards: Vec<f32> = (0..H * W).map(|i| W as f32 - column(i)).collect();
    let sigmas = std::collections::BTreeMap::from([("a", "a_sigma"), ("b", "b_sigma")]);
    let inputs = ["depth", "intrinsics", "a", "b", "a_sigma", "b_sigma"];
    let test = frame(
        node(&["a", "b", "a_sigma", "b_sigma"], false).param("uncertainty", sigmas),
        0,
        &gt,
        None,
        &[
            ("a", &pred),
            ("b", &pred),
            ("a_sigma", &exact),
            ("b_sigma", &backwards),
        ],
    );
    let ran = start(end(test, &inputs))?;
    let doc = &documents(&ran)[0];
    let methods = doc["methods"].as_object().unwrap();
    assert_eq!(
        methods.keys().collect::<Vec<_>>(),
        ["a", "b"],
        "σ inputs are not methods"
    );
    let record: FrameRecord = serde_json::from_value(doc.clone()).unwrap();
    let [a, b] = ["a", "b"].map(|m| record.methods[m].uncertainty.clone().unwrap());
    assert!((a.spearman - 1.0).abs() < 1e-9 && (b.spearman + 1.0).abs() < 1e-9);
    assert!(
        a.ause() < 1e-9,
        "an exact ranking is the oracle: {}",
        a.ause()
    );
    assert!(b.ause() > b.ause_random());
    // Errors c/W for c = 0..W on every valid row: the full MAE is (W − 1) / 2W.
    let full = (W - 1) as f64 / (2 * W) as f64;
    assert!((a.mae_at_coverage(1.0) - full).abs() < 1e-6);
    assert!(a.mae_at_coverage(0.5) < 0.55 * full && b.mae_at_coverage(0.5) > 1.45 * full);
    Ok(())
}

#[test]
fn an_uncertainty_of_no_method_or_of_no_input_is_refused_naming_the_param() {
    for (sigmas, says) in [
        (("c", "a_sigma"), "`c` is not a method input"),
        (("a", "nowhere"), "`nowhere` is not connected"),
    ] {
        let test = node(&["a", "a_sigma"], false)
            .param("uncertainty", std::collections::BTreeMap::from([sigmas]));
        let (message, configuration) =
            failed(start(end(test, &["depth", "intrinsics", "a", "a_sigma"])));
        assert!(
            configuration && message.contains("param \"uncertainty\"") && message.contains(says),
            "{message}"
        );
    }
}

fn failed(ran: Result<Run>) -> (String, bool) {
    match ran {
        Ok(_) => panic!("the node ran"),
        Err(e) => (e.to_string(), e.exit_class() == ExitClass::Configuration),
    }
}

#[test]
fn missing_ground_truth_or_methods_and_bad_frames_stop_the_node_naming_them() {
    let no_truth = NodeTest::new(contract())
        .input("intrinsics", DType::F32, fixed(&[4]))
        .input("m", DType::F32, fixed(&FRAME));
    let (message, configuration) = failed(start(end(no_truth, &["intrinsics", "m"])));
    assert!(
        configuration && message.contains("inputs.depth"),
        "{message}"
    );
    let (message, _) = failed(start(end(node(&[], false), &["depth", "intrinsics"])));
    assert!(message.contains("no prediction connected"), "{message}");

    let gt = wall();
    // Intrinsics with a zero focal length.
    let test = node(&["m"], false)
        .feed_slice("depth", meta(0), &FRAME, &gt)
        .feed_slice("intrinsics", meta(0), &[4], &[0.0f32, 20.0, 12.0, 8.0])
        .feed_slice("m", meta(0), &FRAME, &gt);
    let (message, configuration) = failed(start(end(test, &["depth", "intrinsics", "m"])));
    assert!(
        configuration && message.contains("`intrinsics`"),
        "{message}"
    );
    // A prediction of another size than the ground truth.
    let test = NodeTest::new(contract())
        .input("depth", DType::F32, fixed(&FRAME))
        .input("intrinsics", DType::F32, fixed(&[4]))
        .input("m", DType::F32, fixed(&[8, 8]))
        .feed_slice("depth", meta(0), &FRAME, &gt)
        .feed_slice("intrinsics", meta(0), &[4], &K)
        .feed_slice("m", meta(0), &[8, 8], &[1.0f32; 64]);
    let (message, _) = failed(start(end(test, &["depth", "intrinsics", "m"])));
    assert!(message.contains("prediction `m` is [8, 8]"), "{message}");
    // A document larger than the output's segment.
    let small = OutputSpec {
        dtype: DType::U8,
        shape: vec![Dim::Symbol("N".into())],
        max_bytes: Some(256),
    };
    let test =
        frame(node(&["m"], false), 0, &gt, None, &[("m", &gt)]).output_with("metrics", small);
    let (message, _) = failed(start(end(test, &["depth", "intrinsics", "m"])));
    assert!(
        message.contains("exceeds the output's max_bytes 256"),
        "{message}"
    );
}

#[cfg(feature = "lpips")]
#[test]
fn lpips_is_the_configured_networks_distance_between_the_normalised_depths() -> Result<()> {
    #[derive(serde::Deserialize)]
    struct Case {
        a: Vec<f64>,
        b: Vec<f64>,
        lpips: f64,
    }
    #[derive(serde::Deserialize)]
    struct Golden {
        cases: Vec<Case>,
    }
    let golden: Golden =
        serde_json::from_str(&std::fs::read_to_string("tests/golden/lpips.json").unwrap()).unwrap();
    let c = &golden.cases[0];
    // Depths whose normalisation by the default range (11.18 m) are the package's images.
    let metres = |x: &[f64]| -> Vec<f32> { x.iter().map(|v| (v * 11.18) as f32).collect() };
    let (gt, pred) = (metres(&c.a), metres(&c.b));
    let size = [32, 64];
    let test = NodeTest::new(contract())
        .param("lpips", "tests/golden/lpips_tiny.onnx")
        .input("depth", DType::F32, fixed(&size))
        .input("intrinsics", DType::F32, fixed(&[4]))
        .input("m", DType::F32, fixed(&size))
        .feed_slice("depth", meta(0), &size, &gt)
        .feed_slice("intrinsics", meta(0), &[4], &[40.0f32, 40.0, 32.0, 16.0])
        .feed_slice("m", meta(0), &size, &pred);
    let ran = start(end(test, &["depth", "intrinsics", "m"]))?;
    let got = documents(&ran)[0]["methods"]["m"]["LPIPS"]
        .as_f64()
        .unwrap();
    assert!(
        (got - c.lpips).abs() <= 1e-4 * c.lpips,
        "LPIPS {got}, the lpips package {}",
        c.lpips
    );
    // A network without LPIPS's inputs is refused as the param's.
    let other = NodeTest::new(contract())
        .param("lpips", "../../models/grade-sim/vae_encoder.onnx")
        .input("depth", DType::F32, fixed(&size))
        .input("intrinsics", DType::F32, fixed(&[4]))
        .input("m", DType::F32, fixed(&size));
    let (message, configuration) = failed(start(end(other, &["depth", "intrinsics", "m"])));
    assert!(
        configuration && message.contains("param \"lpips\"") && message.contains("`in0`"),
        "{message}"
    );
    Ok(())
}
