//! The `gradeflow-replay` node, [`contract`] and [`run`]: a recording as a source. It
//! stands in for a recorded node (its own id, or `node`) and publishes, on each output the
//! graph declares, the tensors recorded for that port — payload, frame id and flags
//! bit-exact — at the recorded pace × `speed` (0: as fast as consumers take them),
//! optionally looping, or one frame per line written to the `step` file (a FIFO).

use crate::reader::RecordingReader;
use gradeflow_core::prelude::*;
use std::collections::HashMap;
use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// The replay's params.
#[derive(Params)]
pub struct ReplayParams {
    /// the MCAP recording (relative to the graph file)
    #[param(path)]
    pub path: PathBuf,
    /// the recorded node to stand in for (default: this node's id)
    #[param(default)]
    pub node: String,
    /// 1 = recorded speed, 2 = twice as fast, 0 = as fast as consumers take frames
    #[param(min = 0.0, default = 1.0)]
    pub speed: f64,
    /// start over at the end (frame ids keep counting)
    #[param(default = false)]
    pub r#loop: bool,
    /// a file or FIFO: each line read releases the next frame
    #[param(path, need_not_exist)]
    pub step: Option<PathBuf>,
    /// shift acquisition times to the replay's clock (false: keep the recorded ones)
    #[param(default = true)]
    pub retime: bool,
}

/// What the replay produces: any outputs, each the recorded port of the same name.
pub fn contract() -> Contract {
    Contract::new(
        "gradeflow-replay",
        "replays recorded tensors from an MCAP file in place of the node that made them",
    )
    .any_outputs()
    .params::<ReplayParams>()
}

/// Lines of the step file, read on a thread so that waiting for one stays responsive to a
/// stop request.
fn step_lines(path: PathBuf) -> mpsc::Receiver<()> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let file = match std::fs::File::open(&path) {
            Ok(f) => f,
            Err(e) => {
                tracing::error!("cannot open step file {}: {e}", path.display());
                return;
            }
        };
        for line in std::io::BufReader::new(file).lines() {
            if line.is_err() || tx.send(()).is_err() {
                return;
            }
        }
    });
    rx
}

/// Publish the recorded tensors of every declared output, paced, stepped or as fast as
/// taken, until the recording (or the frame limit) ends or a stop; with `loop`, start
/// over with fresh frame ids.
pub fn run(ctx: &mut NodeContext) -> Result<()> {
    let ReplayParams {
        path,
        node,
        speed,
        r#loop: looping,
        step,
        retime,
    } = ctx.params()?;
    let node = if node.is_empty() {
        ctx.id().to_string()
    } else {
        node
    };
    let steps = step.map(step_lines);

    // recorded port → output
    let mut outputs: HashMap<String, Output> = HashMap::new();
    let names: Vec<String> = ctx.spec().outputs.keys().cloned().collect();
    for name in names {
        outputs.insert(format!("{node}/{name}"), ctx.output(&name)?);
    }
    if outputs.is_empty() {
        return Err(Error::Port(format!(
            "node {:?} declares no outputs to replay",
            ctx.id()
        )));
    }

    let limit = ctx.frame_limit();
    let started = Instant::now();
    // Recorded time (ns) at the start of the current pass, relative to the first frame.
    let mut pass_offset_ns = 0u64;
    let mut frame_offset = 0u64;
    let mut frames = 0u64;
    let mut published = 0u64;
    loop {
        let mut rec = RecordingReader::open(&path).context(ErrorKind::Io, "cannot replay")?;
        let mut first = rec.next_message().context(ErrorKind::Io, "cannot replay")?;
        check_topics(&rec, &path, &outputs)?;
        let mut current_frame: Option<u64> = None;
        let mut frame_acq = 0u64;
        let (mut min_frame, mut max_frame) = (u64::MAX, 0u64);
        let (mut pass_first_acq, mut pass_last_acq) = (None::<u64>, 0u64);
        let mut pass_frames = 0u64;
        while let Some(m) = first
            .take()
            .map(Ok)
            .or_else(|| rec.next_message().transpose())
        {
            let m = m.context(ErrorKind::Io, "cannot replay")?;
            let Some(out) = outputs.get(&m.channel.topic) else {
                continue;
            };
            let (h, payload) = m.tensor().with_context(ErrorKind::Io, || {
                format!("{}: {}", path.display(), m.channel.topic)
            })?;
            if h.dtype() != Some(out.spec().dtype) {
                return Err(Error::Port(format!(
                    "{}: {} was recorded as {}, the graph declares {}",
                    path.display(),
                    m.channel.topic,
                    h.dtype().map_or("?", |d| d.name()),
                    out.spec().dtype
                )));
            }
            // Frame ids rise on every port; the ports of one frame may be interleaved with
            // the next frame's in the file (they reached the recorder together), so a frame
            // starts with its first tensor on any port.
            if current_frame.is_none_or(|f| h.frame_id > f) {
                // A new source frame: the frame limit, pacing and stepping apply here.
                if limit.is_some_and(|n| frames >= n) {
                    return Ok(());
                }
                let pass_base = *pass_first_acq.get_or_insert(h.acq_time_ns);
                let at = pass_offset_ns + h.acq_time_ns.saturating_sub(pass_base);
                if let Some(rx) = &steps {
                    if !wait_step(ctx, rx) {
                        return Ok(());
                    }
                } else if speed > 0.0 {
                    let due = Duration::from_nanos((at as f64 / speed) as u64);
                    if !ctx.sleep(due.saturating_sub(started.elapsed())) {
                        return Ok(());
                    }
                } else if !ctx.running() {
                    return Ok(());
                }
                current_frame = Some(h.frame_id);
                // Retimed, a frame is acquired when it is released, as from a live source.
                frame_acq = now_ns();
                frames += 1;
                pass_frames += 1;
            }
            min_frame = min_frame.min(h.frame_id);
            max_frame = max_frame.max(h.frame_id);
            pass_last_acq = pass_last_acq.max(h.acq_time_ns);
            let acq_time_ns = if retime { frame_acq } else { h.acq_time_ns };
            let meta = FrameMeta {
                frame_id: h.frame_id + frame_offset,
                acq_time_ns,
                flags: h.flags & !flags::END_OF_STREAM,
            };
            out.publish(meta, h.shape(), |buf| buf.copy_from_slice(payload))?;
            published += 1;
        }
        if let Some(t) = rec.truncated() {
            tracing::warn!("{}: {t}", path.display());
        }
        if !looping || pass_frames == 0 {
            break;
        }
        // The next pass follows after one mean frame period, with fresh frame ids.
        let span = pass_last_acq.saturating_sub(pass_first_acq.unwrap_or(pass_last_acq));
        pass_offset_ns += span + span / pass_frames.saturating_sub(1).max(1);
        frame_offset += max_frame - min_frame + 1;
    }
    tracing::info!(
        "replayed {published} tensors of {frames} frames from {}",
        path.display()
    );
    Ok(())
}

/// Wait for the next line of the step file; false on a stop request or when the file ends.
fn wait_step(ctx: &NodeContext, rx: &mpsc::Receiver<()>) -> bool {
    loop {
        match rx.try_recv() {
            Ok(()) => return true,
            Err(mpsc::TryRecvError::Disconnected) => return false,
            Err(mpsc::TryRecvError::Empty) => {
                if !ctx.sleep(Duration::from_millis(20)) {
                    return false;
                }
            }
        }
    }
}

/// Every output must have a recorded topic: the recorder declares its channels before the
/// first message, so they are all known once that is read.
fn check_topics(
    rec: &RecordingReader,
    path: &Path,
    outputs: &HashMap<String, Output>,
) -> Result<()> {
    let recorded: Vec<&str> = rec
        .channels()
        .filter(|c| c.is_tensor())
        .map(|c| c.topic.as_str())
        .collect();
    let mut missing: Vec<&str> = outputs
        .keys()
        .map(String::as_str)
        .filter(|p| !recorded.contains(p))
        .collect();
    if missing.is_empty() {
        return Ok(());
    }
    missing.sort();
    let mut recorded = recorded;
    recorded.sort();
    Err(Error::Port(format!(
        "{} has no recording of {} (it holds: {})",
        path.display(),
        missing.join(", "),
        recorded.join(", ")
    )))
}
