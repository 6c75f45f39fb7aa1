//! `gradeflow eval` end to end: a small simulated split through the evaluation graph, every
//! method scored on every frame, the tables and plots written; a graph it cannot evaluate is
//! refused with the reason, and so is a paired comparison that names a method it does not score.

use gradeflow_tests::{Scratch, bin, repo_root, serial};
use std::process::{Command, Output, Stdio};

fn gradeflow(s: &Scratch, args: &[&str]) -> Output {
    Command::new(bin("gradeflow"))
        .args(args)
        .current_dir(s.dir.path())
        .stdin(Stdio::null())
        .output()
        .expect("start gradeflow")
}

fn text(out: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

/// `gradeflow ARGS` fails, saying `reason`.
fn refused(s: &Scratch, args: &[&str], reason: &str) {
    let out = gradeflow(s, args);
    assert!(!out.status.success(), "{}", text(&out));
    assert!(text(&out).contains(reason), "{}", text(&out));
}

#[test]
fn eval_scores_every_method_on_every_frame_and_writes_tables_and_plots() {
    let _serial = serial();
    let s = Scratch::new("eval");
    let root = repo_root();
    let sim = gradeflow(
        &s,
        &[
            "simulate",
            "data",
            "--frames",
            "12",
            "--buildings",
            "1",
            "--first-building",
            "1005",
        ],
    );
    assert!(sim.status.success(), "{}", text(&sim));
    let text_in = std::fs::read_to_string(root.join("graphs/eval.toml")).unwrap();
    let graph = s.graph(
        &text_in
            .replace("name = \"eval\"", "name = \"{name}\"")
            .replace("\"../models/", &format!("\"{}/models/", root.display())),
    );
    let graph = graph.to_str().unwrap();
    let out = gradeflow(
        &s,
        &[
            "eval",
            "--graph",
            graph,
            "--data",
            "data",
            "--out",
            "out",
            "--paired",
            "grade:grade_clear_rgb",
        ],
    );
    assert!(out.status.success(), "{}", text(&out));
    let paired = std::fs::read_to_string(s.path("out/paired.csv")).unwrap();
    let all = paired
        .lines()
        .find(|l| l.starts_with("grade,grade_clear_rgb,all,12,"))
        .unwrap_or_else(|| panic!("no paired row over all 12 frames: {paired}"));
    // One building, and its 12 frames are one or more smoke episodes.
    let cells: Vec<&str> = all.split(',').collect();
    assert_eq!(cells[4], "1", "{all}");
    assert!(cells[5].parse::<u64>().unwrap() >= 1, "{all}");
    let mae_ratio: f64 = cells[7].parse().unwrap();
    assert!(mae_ratio > 0.5 && mae_ratio < 2.0, "{all}");
    let csv = std::fs::read_to_string(s.path("out/table.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("method,condition,frames,MAE,AbsRel,SSIM,LPIPS,CD,MHD,GE")
    );
    for method in [
        "cfar",
        "radar_depth",
        "diffusion",
        "grade",
        "grade_clear_rgb",
        "decoded_radar",
        "grade_blank_rgb",
        "grade_overexposed_rgb",
        "grade_noise_rgb",
        "grade_haze_rgb",
        "rgb_depth",
        "refiner",
        "grade_k4",
    ] {
        let all = csv
            .lines()
            .find(|l| l.starts_with(&format!("{method},all,")))
            .unwrap_or_else(|| panic!("no row for {method}: {csv}"));
        let cells: Vec<&str> = all.split(',').collect();
        assert_eq!(cells[2], "12", "{all}");
        assert_eq!(cells[6], "n/a", "no LPIPS network is configured: {all}");
        let mae: f64 = cells[3].parse().unwrap();
        assert!(mae.is_finite() && mae > 0.0, "{all}");
    }
    for plot in [
        "cdf_MAE.png",
        "cdf_CD.svg",
        "MAE_vs_smoke.png",
        "GE_vs_smoke.svg",
    ] {
        assert!(
            std::fs::metadata(s.path(&format!("out/{plot}")))
                .unwrap()
                .len()
                > 1000,
            "{plot}"
        );
    }
    // Means with intervals, one row per method and condition.
    let means = std::fs::read_to_string(s.path("out/means.csv")).unwrap();
    assert!(
        means.lines().any(|l| l.starts_with("grade,all,12,")),
        "{means}"
    );
    // grade_k4's uncertainty, scored; its σ input is not a method.
    let uncertainty = std::fs::read_to_string(s.path("out/uncertainty.csv")).unwrap();
    let k4 = uncertainty
        .lines()
        .find(|l| l.starts_with("grade_k4,all,12,"))
        .unwrap_or_else(|| panic!("no uncertainty row over all 12 frames: {uncertainty}"));
    let spearman: f64 = k4.split(',').nth(3).unwrap().parse().unwrap();
    assert!((-1.0..=1.0).contains(&spearman), "{k4}");
    assert!(!csv.contains("grade_k4_sigma"), "{csv}");
    assert!(
        std::fs::metadata(s.path("out/sparsification_all.png"))
            .unwrap()
            .len()
            > 1000
    );
    let frames = std::fs::read_to_string(s.path("out/frames.jsonl")).unwrap();
    assert_eq!(frames.lines().count(), 12);
    // Every record names its building and episode, from the split.
    assert!(
        frames
            .lines()
            .all(|l| l.contains(r#""building":1005,"#) && l.contains(r#""episode":"#)),
        "{frames}"
    );
    let md = std::fs::read_to_string(s.path("out/table.md")).unwrap();
    assert!(md.contains("| all | 12 | 1 |"), "{md}");
    // The gallery: one PNG per condition present, listed in its index, the kept maps gone.
    let index = std::fs::read_to_string(s.path("out/gallery/index.md")).unwrap();
    let pngs: Vec<&str> = ["clear", "light", "medium", "heavy"]
        .into_iter()
        .filter(|c| index.contains(&format!("({c}.png)")))
        .collect();
    assert!(!pngs.is_empty(), "{index}");
    for c in pngs {
        let png = std::fs::metadata(s.path(&format!("out/gallery/{c}.png"))).unwrap();
        assert!(png.len() > 10_000, "{c}.png");
    }
    assert!(index.contains("building 1005"), "{index}");
    assert!(!s.path("out/gallery/arrays").exists());
    // The committed file alone re-tabulates: the same tables without a run.
    let again = gradeflow(
        &s,
        &[
            "eval",
            "--from-frames",
            "out/frames.jsonl",
            "--out",
            "again",
            "--paired",
            "grade:grade_clear_rgb",
        ],
    );
    assert!(again.status.success(), "{}", text(&again));
    for file in ["table.csv", "table.md", "paired.csv"] {
        assert_eq!(
            std::fs::read_to_string(s.path(&format!("again/{file}"))).unwrap(),
            std::fs::read_to_string(s.path(&format!("out/{file}"))).unwrap(),
            "{file}"
        );
    }

    // The default graph has no dataset node for --data to point at.
    let default = root.join("graph.toml");
    let default = default.to_str().unwrap();
    refused(
        &s,
        &[
            "eval", "--graph", default, "--data", "data", "--out", "out2",
        ],
        "at most one gradeflow-dataset node, which --data needs",
    );
    // A misspelt method is refused before anything is scored.
    refused(
        &s,
        &[
            "eval",
            "--graph",
            graph,
            "--data",
            "data",
            "--out",
            "out3",
            "--paired",
            "grade:grad",
        ],
        "--paired grade:grad: no method `grad` (the graph scores cfar,",
    );
    assert!(!s.path("out3/frames.jsonl").exists());
}
