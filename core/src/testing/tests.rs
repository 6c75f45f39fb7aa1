//! The harness itself: params, alignment, end-of-stream and malformed frames behave as in
//! a real run.

use super::{Delivery, NodeTest, fixed};
use crate::contract::{Contract, ParamContract, PortContract};
use crate::error::{Error, ErrorKind, Result};
use crate::graph::{AlignPolicy, OutputSpec, Overflow};
use crate::node::{FrameMeta, NodeContext};
use crate::tensor::DType;

fn meta(frame_id: u64) -> FrameMeta {
    FrameMeta {
        frame_id,
        acq_time_ns: 0,
        flags: 0,
    }
}

/// Publishes each set's frame id, times `factor`, on `out`.
fn pair_contract() -> Contract {
    let id = || PortContract::new("x").dtype(DType::U64).shape(fixed(&[1]));
    Contract::new("pair", "frame ids of aligned sets")
        .param(ParamContract::int("factor").default(1).min(1.0))
        .input(PortContract {
            name: "a".into(),
            ..id()
        })
        .input(
            PortContract {
                name: "b".into(),
                ..id()
            }
            .optional(),
        )
        .output(PortContract {
            name: "out".into(),
            ..id()
        })
}

fn pair(ctx: &mut NodeContext) -> Result<()> {
    let factor: u64 = ctx.param("factor")?;
    let out = ctx.output("out")?;
    let mut inputs = ctx.inputs()?;
    while let Some(set) = inputs.recv()? {
        out.publish_slice(set.meta(), &[1], &[set.frame_id() * factor])?;
    }
    Ok(())
}

fn ids(run: &super::Run) -> Vec<u64> {
    let frames = run.frames("out").unwrap();
    frames
        .iter()
        .map(|f| f.as_slice::<u64>().unwrap()[0])
        .collect()
}

#[test]
fn params_take_their_defaults_and_are_checked_as_at_a_real_start() {
    let fed = |t: NodeTest| t.feed_slice("a", meta(4), &[1], &[0u64]).end("a");
    let run = fed(NodeTest::new(pair_contract())).run(pair).unwrap();
    assert_eq!(ids(&run), [4]);
    let run = fed(NodeTest::new(pair_contract()).param("factor", 3))
        .run(pair)
        .unwrap();
    assert_eq!(ids(&run), [12]);
    let refused = fed(NodeTest::new(pair_contract()).param("factor", 0)).run(pair);
    let Err(Error::Contract(message)) = refused else {
        panic!("a param out of range must be refused");
    };
    assert!(message.contains("node.node.params.factor"), "{message}");
    assert!(message.contains("must be ≥ 1, got 0"), "{message}");
    let unknown = fed(NodeTest::new(pair_contract()).param("fctor", 2)).run(pair);
    assert!(matches!(unknown, Err(Error::Contract(m)) if m.contains("unknown param")));
}

#[test]
fn several_inputs_are_aligned_by_the_real_policy() {
    let run = NodeTest::new(pair_contract())
        .input("b", DType::U64, fixed(&[1]))
        .feed_slice("a", meta(1), &[1], &[0u64])
        .feed_slice("a", meta(2), &[1], &[0u64])
        .feed_slice("a", meta(3), &[1], &[0u64])
        .feed_slice("b", meta(2), &[1], &[0u64])
        .feed_slice("b", meta(3), &[1], &[0u64])
        .end("a")
        .end("b")
        .run(pair)
        .unwrap();
    assert_eq!(ids(&run), [2, 3]);
    assert!(run.ended("out").unwrap());
    let stats = run.stats();
    assert_eq!((stats.frames_in, stats.frames_out), (2, 2));
    assert_eq!(stats.dropped_unmatched, 1, "frame 1 of a has no partner");
    assert_eq!(stats.finished, 1);
}

#[test]
fn a_partial_policy_delivers_what_arrived_after_the_timeout() {
    let run = NodeTest::new(pair_contract())
        .input("b", DType::U64, fixed(&[1]))
        .align(5, AlignPolicy::Partial)
        .feed_slice("a", meta(1), &[1], &[0u64])
        .end("a")
        .end("b")
        .run(|ctx| {
            let mut inputs = ctx.inputs()?;
            let set = inputs.recv()?.expect("a partial set");
            assert!(set.try_get("b").is_none());
            assert_ne!(set.meta().flags & crate::tensor::flags::PARTIAL_INPUTS, 0);
            assert!(inputs.recv()?.is_none());
            Ok(())
        })
        .unwrap();
    assert_eq!(run.stats().frames_in, 1);
}

#[test]
fn fed_frames_without_an_end_fail_instead_of_waiting_forever() {
    let result = NodeTest::new(pair_contract())
        .feed_slice("a", meta(1), &[1], &[0u64])
        .run(pair);
    let Err(e @ Error::Failed { .. }) = result else {
        panic!("expected a configuration error");
    };
    assert_eq!(e.kind(), ErrorKind::Configuration);
    let message = e.to_string();
    assert!(message.contains("inputs a ran out"), "{message}");
}

#[test]
fn a_malformed_frame_is_counted_and_not_delivered() {
    let run = NodeTest::new(pair_contract())
        .feed_slice("a", meta(1), &[2], &[0u64, 0])
        .feed("a", meta(2), &[1], &[0; 4])
        .feed_slice("a", meta(3), &[1], &[0u64])
        .end("a")
        .run(pair)
        .unwrap();
    assert_eq!(ids(&run), [3]);
    assert_eq!(
        run.stats().dropped_malformed,
        2,
        "wrong shape, short payload"
    );
}

#[test]
fn a_latest_only_input_takes_the_newest_frame() {
    let latest = Delivery {
        queue: 1,
        overflow: Overflow::Latest,
        max_age_ms: None,
    };
    let producer = OutputSpec {
        dtype: DType::U64,
        shape: fixed(&[1]),
        max_bytes: None,
    };
    let mut test = NodeTest::new(pair_contract()).input_with("a", producer, latest);
    for id in 0..5 {
        test = test.feed_slice("a", meta(id), &[1], &[0u64]);
    }
    let run = test.end("a").run(pair).unwrap();
    // Fed all at once, the newest wins and every older frame is counted as dropped.
    assert_eq!(ids(&run), [4]);
    assert_eq!(run.stats().dropped(), 4);
}

#[test]
fn what_a_node_leaves_unwritten_shows() {
    let contract = Contract::new("lazy", "writes half its output")
        .output(PortContract::new("out").dtype(DType::U8).shape(fixed(&[4])));
    let run = NodeTest::new(contract)
        .run(|ctx| {
            let out = ctx.output("out")?;
            out.publish(meta(0), &[4], |buf| buf[..2].fill(7))
        })
        .unwrap();
    assert_eq!(run.frames("out").unwrap()[0].bytes(), [7, 7, 0xff, 0xff]);
}

#[test]
fn a_source_stops_at_the_frame_limit() {
    let contract = Contract::new("count", "counts").output(
        PortContract::new("out")
            .dtype(DType::U64)
            .shape(fixed(&[1])),
    );
    let run = NodeTest::new(contract)
        .frame_limit(3)
        .run(|ctx| {
            let out = ctx.output("out")?;
            let mut pacer = ctx.pacer(0.0);
            while let Some(meta) = ctx.next_frame(&mut pacer) {
                out.publish_slice(meta, &[1], &[meta.frame_id])?;
            }
            Ok(())
        })
        .unwrap();
    assert_eq!(ids(&run), [0, 1, 2]);
    assert!(run.ended("out").unwrap());
    assert!(run.frames("nope").is_err());
}

/// Republishes each frame of `in` on behalf of the remote producer of `far/x`, as the
/// receiving end of a multi-host link does.
fn relay(ctx: &mut NodeContext) -> Result<()> {
    let out = ctx.remote_output("far/x")?;
    let mut inputs = ctx.inputs()?;
    while let Some(set) = inputs.recv()? {
        let x = set.get("in")?;
        out.publish(set.meta(), x.shape(), |b| b.copy_from_slice(x.bytes()))?;
    }
    Ok(())
}

#[test]
fn a_node_publishes_for_a_remote_producer_only_where_the_view_declares_one() -> Result<()> {
    let contract = || {
        Contract::new("relay", "republishes for a remote producer")
            .input(PortContract::new("in").dtype(DType::U8).shape(fixed(&[2])))
    };
    let run = NodeTest::new(contract())
        .remote_output("far/x", DType::U8, fixed(&[2]))
        .feed("in", meta(4), &[2], &[7, 8])
        .end("in")
        .run(relay)?;
    let out = run.frames("far/x")?;
    assert_eq!(out.len(), 1);
    assert_eq!((out[0].meta(), out[0].bytes()), (meta(4), &[7u8, 8][..]));
    // The harness sends end-of-stream on it as on the node's own outputs.
    assert!(run.ended("far/x")?);

    // Without the declaration there is no such node of another host.
    let local = NodeTest::new(contract()).end("in").run(relay);
    assert!(
        matches!(&local, Err(Error::Port(m)) if m.contains("not a node of another host")),
        "{:?}",
        local.err()
    );
    Ok(())
}

#[test]
fn an_optional_output_can_be_left_out_of_the_graph() {
    let contract = Contract::new("maybe", "an optional second output")
        .output(PortContract::new("out").dtype(DType::U8).shape(fixed(&[1])))
        .output(
            PortContract::new("extra")
                .dtype(DType::U8)
                .shape(fixed(&[1]))
                .optional(),
        );
    let declared = |ctx: &mut NodeContext| -> Result<()> {
        let out = ctx.output("out")?;
        let has_extra = ctx.spec().outputs.contains_key("extra");
        out.publish_slice(meta(0), &[1], &[u8::from(has_extra)])
    };
    let both = NodeTest::new(contract.clone()).run(declared).unwrap();
    assert_eq!(both.frames("out").unwrap()[0].bytes(), [1]);
    let one = NodeTest::new(contract)
        .without_output("extra")
        .run(declared)
        .unwrap();
    assert_eq!(one.frames("out").unwrap()[0].bytes(), [0]);
    assert!(one.frames("extra").is_err(), "not in the test's graph");
}
