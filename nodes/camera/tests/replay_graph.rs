//! Camera replay in a real graph: images matched to radar timestamps within 50 ms.

use gradeflow_tests::*;
use std::time::Duration;

#[test]
fn replayed_images_keep_the_radar_frame_ids_and_unmatched_frames_are_skipped() {
    let _serial = serial();
    let s = Scratch::new("camreplay");
    let images = s.path("images");
    std::fs::create_dir(&images).unwrap();
    let image_ts: Vec<f64> = (0..10).map(|i| 100.0 + i as f64 / 40.0).collect();
    for i in 0..10 {
        image::RgbImage::from_pixel(64, 32, image::Rgb([i * 20, 5, 5]))
            .save(images.join(format!("{i:04}.png")))
            .unwrap();
    }
    let bytes = |ts: &[f64]| ts.iter().flat_map(|t| t.to_le_bytes()).collect::<Vec<u8>>();
    std::fs::write(images.join("ts"), bytes(&image_ts)).unwrap();
    // Radar at 20 Hz for 0.45 s; images end at 0.225 s, so frames 6–9 have none within 50 ms.
    let radar_ts: Vec<f64> = (0..10).map(|i| 100.0 + i as f64 * 0.05).collect();
    std::fs::write(s.path("radar_ts"), bytes(&radar_ts)).unwrap();
    let graph = s.graph(
        r#"
[graph]
name = "{name}"

[[node]]
id = "camera"
exec = "gradeflow-camera"
params = { mode = "replay", path = "images", radar_ts = "radar_ts", width = 128, height = 64, speed = 0.0 }
[node.outputs.rgb]
dtype = "u8"
shape = [64, 128, 3]

[[node]]
id = "sink"
exec = "gradeflow-sink"
params = { report = "{dir}/report.json" }
inputs = { rgb = "camera/rgb" }
"#,
    );
    let mut run = start_run(&s, &graph, &[]);
    assert!(
        wait_for(&mut run, Duration::from_secs(20)).success(),
        "{}",
        log(&s)
    );
    let report = s.json("report.json");
    eprintln!("{}\n{}", log(&s), s.json("summary.json"));
    let rgb = &report["inputs"]["rgb"];
    assert_eq!(
        (
            rgb["frames"].as_u64(),
            rgb["first_frame"].as_u64(),
            rgb["last_frame"].as_u64()
        ),
        (Some(6), Some(0), Some(5)),
        "{report}"
    );
    assert!(
        log(&s).contains("10 radar frames, 4 without an image"),
        "{}",
        log(&s)
    );
}
