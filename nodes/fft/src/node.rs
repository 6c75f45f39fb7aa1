//! The `gradeflow-fft` node: its [`contract`], and its body [`run`], which plans a
//! [`Processor`] for the frame shape — at start when the graph declares the input shape,
//! else on the first frame (and again only if the shape changes) — and writes each frame's
//! representation straight into the output's sample.

use crate::{
    AxisOptions, Complex32, Config, FftError, Magnitude, Processor, RX, Representation, TX,
};
use gradeflow_core::graph::{Dim, OutputSpec};
use gradeflow_core::prelude::*;
use gradeflow_core::shape::{Symbolic, fit};

/// The node's params; the contract refuses negative sizes.
#[derive(Params)]
pub struct FftParams {
    /// unit-mean Hann window on range before its FFT
    #[param(default = false)]
    pub range_window: bool,
    /// unit-mean Hann window on Doppler before its FFT
    #[param(default = false)]
    pub doppler_window: bool,
    /// unit-mean Hann window on elevation and azimuth before its FFT
    #[param(default = false)]
    pub angle_window: bool,
    /// zero-pad range to this many bins (0 = no padding)
    #[param(default = 0, min = 0)]
    pub range_size: usize,
    /// zero-pad Doppler to this many bins (0 = no padding)
    #[param(default = 0, min = 0)]
    pub doppler_size: usize,
    /// zero-pad elevation (2 rows) to this many bins (0 = no padding)
    #[param(default = 0, min = 0)]
    pub elevation_size: usize,
    /// zero-pad azimuth (8 columns) to this many bins (0 = no padding)
    #[param(default = 0, min = 0)]
    pub azimuth_size: usize,
    /// "linear": scale·|X| (GRADE); "sqrt": scale·sqrt(|X|) (GRT)
    #[param(default = "linear", one_of = ["linear", "sqrt"])]
    pub magnitude: String,
    /// multiplies the magnitude channel
    #[param(default = 1e-3, above = 0)]
    pub scale: f64,
}

/// What the node accepts and produces.
pub fn contract() -> Contract {
    Contract::new(
        "gradeflow-fft",
        "AWR1843Boost range/Doppler/angle FFTs to a magnitude-phase spectrum",
    )
    .params::<FftParams>()
    .input(PortContract::new("raw").dtype(DType::C32).shape(vec![
        sym("D"),
        fixed(TX),
        fixed(RX),
        sym("R"),
    ]))
    .output(PortContract::new("spectrum").dtype(DType::F32).shape(vec![
        sym("D"),
        sym("E"),
        sym("A"),
        sym("R"),
        fixed(2),
    ]))
}

/// Turn every frame of `raw` into its spectrum on `spectrum`, until `raw` ends.
pub fn run(ctx: &mut NodeContext) -> Result<()> {
    let p: FftParams = ctx.params()?;
    let config = config(&p);
    let repr = representation(&p)?;
    let out = ctx.output("spectrum")?;
    let mut fft = match declared_input(ctx) {
        Some([chirps, samples]) => Some(Fft::new(chirps, samples, &config, out.spec())?),
        None => None,
    };
    let mut inputs = ctx.inputs()?;
    while let Some(set) = inputs.recv()? {
        let x = set.get("raw")?;
        let [chirps, samples] = frame_dims(x.shape())?;
        let fft = match &mut fft {
            Some(f) if f.frame == [chirps, samples] => f,
            slot => {
                tracing::info!("planning for frames of [{chirps}, {TX}, {RX}, {samples}]");
                slot.insert(Fft::new(chirps, samples, &config, out.spec())?)
            }
        };
        // The SDK checked the payload against the header's shape, from which the
        // processor was planned, so `represent` cannot fail on lengths here; its result
        // is still passed on rather than assumed.
        let frame = x.as_slice::<Complex32>()?;
        let mut written = Ok(());
        out.publish_typed::<f32>(set.meta(), &fft.shape, |dst| {
            written = fft.processor.represent(frame, &repr, dst);
        })?;
        written.map_err(port)?;
    }
    Ok(())
}

fn sym(s: &str) -> Dim {
    Dim::Symbol(s.into())
}

fn fixed(n: usize) -> Dim {
    Dim::Fixed(n as u64)
}

/// A processor and the output shape it produces, for one frame shape.
struct Fft {
    frame: [usize; 2],
    processor: Processor,
    shape: [u64; 5],
}

impl Fft {
    /// Plan for `[chirps, 3, 4, samples]` and check that the graph declares the output this
    /// produces: padding params and a fixed output shape can disagree, and a mismatch found
    /// only at publish time would name neither.
    fn new(chirps: usize, samples: usize, config: &Config, declared: &OutputSpec) -> Result<Fft> {
        let processor = Processor::new(chirps, samples, config).map_err(|e| match e {
            FftError::Padding { axis, .. } => Error::Param {
                name: format!("{axis}_size"),
                message: e.to_string(),
            },
            e => Error::Port(format!("frames of [{chirps}, {TX}, {RX}, {samples}]: {e}")),
        })?;
        let [d, e, a, r] = processor.output_shape().map(|n| n as u64);
        let shape = [d, e, a, r, 2];
        let fits = fit(&declared.shape, &shape, None, Symbolic::Refused).is_ok();
        // At most 2^28 elements (the processor's limit) × 2 channels × 4 bytes: no overflow.
        let bytes = shape.iter().product::<u64>() * 4;
        if !fits || declared.max_bytes.is_some_and(|m| bytes > m as u64) {
            let dims: Vec<String> = declared.shape.iter().map(Dim::to_string).collect();
            let limit = declared
                .max_bytes
                .map_or(String::new(), |m| format!(" with max_bytes {m}"));
            return Err(Error::Port(format!(
                "output \"spectrum\" is declared [{}]{limit}, but frames of \
                 [{chirps}, {TX}, {RX}, {samples}] with these params give \
                 [doppler, elevation, azimuth, range, 2] = {shape:?} ({bytes} bytes): \
                 fix the graph's output shape or the *_size params",
                dims.join(", "),
            )));
        }
        Ok(Fft {
            frame: [chirps, samples],
            processor,
            shape,
        })
    }
}

fn config(p: &FftParams) -> Config {
    let size = |v: usize| (v != 0).then_some(v);
    // One switch for both angle axes (on the unpadded 2-row elevation axis the window is
    // flat anyway: xwr's hanning(4)[1:-1] is [0.75, 0.75]).
    Config {
        range: AxisOptions {
            window: p.range_window,
            size: size(p.range_size),
        },
        doppler: AxisOptions {
            window: p.doppler_window,
            size: size(p.doppler_size),
        },
        elevation: AxisOptions {
            window: p.angle_window,
            size: size(p.elevation_size),
        },
        azimuth: AxisOptions {
            window: p.angle_window,
            size: size(p.azimuth_size),
        },
    }
}

fn representation(p: &FftParams) -> Result<Representation> {
    let name = &p.magnitude;
    let magnitude = Magnitude::from_name(name).ok_or_else(|| Error::Param {
        name: "magnitude".into(),
        message: format!("{name:?} is neither \"linear\" nor \"sqrt\""),
    })?;
    Ok(Representation {
        magnitude,
        scale: p.scale as f32,
    })
}

/// `[chirps, samples]` when the graph declares the upstream shape of `raw` concretely.
fn declared_input(ctx: &NodeContext) -> Option<[usize; 2]> {
    let dims: Vec<u64> = ctx
        .upstream("raw")?
        .shape
        .iter()
        .map(|d| match d {
            Dim::Fixed(v) => Some(*v),
            Dim::Symbol(_) => None,
        })
        .collect::<Option<_>>()?;
    frame_dims(&dims).ok()
}

/// `[chirps, samples]` of a `[chirps, 3, 4, samples]` frame.
fn frame_dims(shape: &[u64]) -> Result<[usize; 2]> {
    let dim = |v: u64| usize::try_from(v).ok();
    match shape {
        &[d, t, r, n] if t == TX as u64 && r == RX as u64 => match (dim(d), dim(n)) {
            (Some(d), Some(n)) => Ok([d, n]),
            _ => Err(Error::Port(format!("frame shape {shape:?} is too large"))),
        },
        _ => Err(Error::Port(format!(
            "input \"raw\" has shape {shape:?}, expected [chirps, {TX}, {RX}, samples]"
        ))),
    }
}

fn port(e: FftError) -> Error {
    Error::Port(e.to_string())
}
