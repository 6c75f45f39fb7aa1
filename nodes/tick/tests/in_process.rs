//! The node's body in this process, its output captured through `gradeflow_core::testing`.

use gradeflow_core::prelude::*;
use gradeflow_core::testing::NodeTest;
use gradeflow_tick::{contract, run};

fn ticks(ran: &gradeflow_core::testing::Run) -> Result<Vec<u64>> {
    ran.frames("tick")?
        .iter()
        .map(|f| Ok(f.as_slice::<u64>()?[0]))
        .collect()
}

#[test]
fn each_tick_carries_its_frame_id_up_to_the_frame_limit() -> Result<()> {
    let ran = NodeTest::new(contract())
        .param("rate_hz", 0.0)
        .frame_limit(5)
        .run(run)?;
    assert_eq!(ticks(&ran)?, [0, 1, 2, 3, 4]);
    for (id, frame) in ran.frames("tick")?.iter().enumerate() {
        assert_eq!(frame.meta().frame_id, id as u64);
        assert_eq!(frame.shape(), [1]);
        assert!(
            frame.meta().acq_time_ns > 0,
            "a source stamps its acquisition"
        );
    }
    assert!(ran.ended("tick")?);
    assert_eq!(ran.stats().frames_out, 5);
    Ok(())
}

#[test]
fn the_rate_paces_the_ticks() -> Result<()> {
    let start = now_ns();
    // 4 ticks at 100 Hz: the first at once, the last three periods of 10 ms later.
    let ran = NodeTest::new(contract())
        .param("rate_hz", 100.0)
        .frame_limit(4)
        .run(run)?;
    let acq: Vec<u64> = ran
        .frames("tick")?
        .iter()
        .map(|f| f.meta().acq_time_ns)
        .collect();
    assert_eq!(acq.len(), 4);
    assert!(acq.windows(2).all(|p| p[0] < p[1]), "{acq:?}");
    assert!(
        acq[3] - start >= 30_000_000,
        "4 ticks within {} ns",
        acq[3] - start
    );
    Ok(())
}

#[test]
fn a_negative_rate_is_refused_at_start() {
    let refused = NodeTest::new(contract()).param("rate_hz", -1.0).run(run);
    assert!(matches!(refused, Err(Error::Contract(m)) if m.contains("params.rate_hz")));
}
