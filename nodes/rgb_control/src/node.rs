//! The `gradeflow-rgb-control` node: its [`contract`], its validation hook [`validate`]
//! (what `gradeflow check` asks) and its body [`run`]. It publishes, for every frame, a
//! control image in place of the camera image, of the clear image's shape.
//!
//! Inputs: `clear` (the smoke-free image, u8 [H, W, 3]); for `mode = "haze"` also `rgb`
//! (the smoky image) and `smoke` (the split's reading; [2] is the mean transmission).
//! Output `rgb`: the control image.

use crate::{Mode, haze, mode};
use gradeflow_core::prelude::*;

/// The node's params.
#[derive(Params)]
pub struct RgbControlParams {
    /// the control image: blank (all black), overexposed (uniform 200–255), noise (the
    /// clear image plus Gaussian noise of `noise_sigma`), haze (depth-independent haze at
    /// the frame's mean transmission; needs inputs `rgb` and `smoke`)
    #[param(one_of = ["blank", "overexposed", "noise", "haze"])]
    pub mode: String,
    /// the noise's standard deviation in 8-bit codes (mode noise)
    #[param(above = 0.0, max = 1000.0, default = 64.0)]
    pub noise_sigma: f32,
    /// random seed; each frame draws from (seed, frame id)
    #[param(min = 0.0, default = 0)]
    pub seed: u64,
}

/// What the node accepts and produces.
pub fn contract() -> Contract {
    let image = || {
        vec![
            Dim::Symbol("H".into()),
            Dim::Symbol("W".into()),
            Dim::Fixed(3),
        ]
    };
    Contract::new(
        "gradeflow-rgb-control",
        "a control image in place of the camera's: blank, overexposed, noise or depth-independent haze",
    )
    .params::<RgbControlParams>()
    .input(PortContract::new("clear").dtype(DType::U8).shape(image()))
    .input(PortContract::new("rgb").dtype(DType::U8).shape(image()).optional())
    .input(
        PortContract::new("smoke")
            .dtype(DType::F32)
            .shape(vec![Dim::Fixed(3)])
            .optional(),
    )
    .output(PortContract::new("rgb").same_as("clear"))
}

/// The params checked.
pub struct Validated {
    mode: Mode,
    noise_sigma: f32,
    seed: u64,
}

/// Haze needs the smoky image and the smoke reading; the other modes use neither, and a
/// connected one is refused rather than silently ignored.
pub fn validate(entry: &NodeEntry) -> Result<Validated, Refusal> {
    let p: RgbControlParams = entry.params()?;
    let mode = Mode::from_name(&p.mode).expect("one_of checks the name");
    for input in ["rgb", "smoke"] {
        match (mode.needs_smoke(), entry.upstream(input).is_some()) {
            (true, false) => {
                return Err(Refusal::input(
                    input,
                    "mode = \"haze\" needs the smoky image (`rgb`) and the smoke reading (`smoke`)",
                ));
            }
            (false, true) => {
                return Err(Refusal::input(
                    input,
                    format!("mode = \"{}\" uses only `clear`: disconnect it", p.mode),
                ));
            }
            _ => {}
        }
    }
    Ok(Validated {
        mode,
        noise_sigma: p.noise_sigma,
        seed: p.seed,
    })
}

/// Publish every frame's control image until the inputs end.
pub fn run(ctx: &mut NodeContext, v: Validated) -> Result<()> {
    let out = ctx.output("rgb")?;
    let mut inputs = ctx.inputs()?;
    while let Some(set) = inputs.recv()? {
        let clear = set.get("clear")?;
        let shape = clear.shape().to_vec();
        let clear = clear.bytes();
        let mut rng = mode::frame_rng(v.seed, set.frame_id());
        let haze_inputs = if v.mode == Mode::Haze {
            let smoky = set.get("rgb")?;
            if smoky.shape() != shape.as_slice() {
                return Err(Error::Port(format!(
                    "`rgb` is {:?}, `clear` {shape:?}",
                    smoky.shape()
                )));
            }
            let smoke = set.get("smoke")?.as_slice::<f32>()?;
            let &[_, _, transmission] = smoke else {
                return Err(Error::Port(format!(
                    "`smoke` must be [ir, beta, mean transmission], got {} values",
                    smoke.len()
                )));
            };
            Some((smoky.bytes(), transmission))
        } else {
            None
        };
        out.publish(set.meta(), &shape, |buf| match (v.mode, haze_inputs) {
            (Mode::Blank, _) => buf.fill(0),
            (Mode::Overexposed, _) => mode::overexposed_into(&mut rng, buf),
            (Mode::Noise, _) => mode::noisy_into(clear, v.noise_sigma, &mut rng, buf),
            (Mode::Haze, Some((smoky, t))) => haze::haze_into(clear, smoky, t, buf),
            (Mode::Haze, None) => unreachable!("haze inputs are read above"),
        })?;
    }
    Ok(())
}
