//! The AWR1843Boost processor: raw frame `[chirps, tx, rx, samples]` to the spectrum
//! `[doppler, elevation, azimuth, range]`.
//!
//! The steps, as in xwr's numpy RSP:
//! 1. range FFT over the samples and Doppler FFT over the chirps, each after an optional
//!    unit-mean Hann window and with optional zero-padding at the end; fftshift on Doppler
//!    only: complex sampling makes every range bin a positive range, so range keeps bin 0
//!    (zero range) first;
//! 2. the MIMO virtual array: a zero-filled 2 × 8 (elevation × azimuth) grid per
//!    (Doppler, range) cell, holding the 12 TX–RX pairs where their phase centres lie;
//! 3. a 2-D FFT over elevation and azimuth (optional window and padding), fftshifted on both
//!    so that zero angle sits in the middle ("image order": increasing elevation index points
//!    down, increasing azimuth index points right).
//!
//! Everything is planned and allocated in [`Processor::new`]; [`Processor::spectrum`] and
//! [`Processor::represent`] run single-threaded without allocating, so one core keeps up
//! with the radar. After the range FFT over the whole frame, the rest runs on blocks of 8
//! range bins that stay in cache: transpose to Doppler-contiguous rows and Doppler FFT,
//! angle transform, then (for the node) the representation, and a store that writes each
//! output run of 8 range bins, one cache line, at once. Where the CPU has AVX2 and FMA, the
//! transposes, GRT's 2 × 8 angle transform and the representation use the kernels of
//! `avx2.rs`; elsewhere the same steps run portably (rustfft for the angle FFTs).

use crate::window::hann;
use crate::{Complex32, FftError, Representation};
use rustfft::{Fft, FftPlanner};
use std::fmt;
use std::sync::Arc;

/// Transmitters of the AWR1843Boost; the frame's tx index 0, 1, 2 is TX1, TX2, TX3 (one
/// chirp each, time-multiplexed in that order).
pub const TX: usize = 3;
/// Receivers of the AWR1843Boost.
pub const RX: usize = 4;
const CHANNELS: usize = TX * RX;
/// Rows and columns of the virtual array before padding.
const ARRAY_ROWS: usize = 2;
const ARRAY_COLS: usize = 8;
/// Where each transmitter's four receivers land in the virtual array, as (elevation row,
/// first azimuth column): TX2 sits half a wavelength above the others, so its four virtual
/// elements form row 0 at columns 2..6; TX1 and TX3, a full array width apart, form row 1.
const PLACEMENT: [(usize, usize); TX] = [(1, 0), (0, 2), (1, 4)];
/// Range bins processed together in the angle stage: enough for the transposed reads and
/// writes to fill whole cache lines, few enough that a block stays in L2.
const RANGE_BLOCK: usize = 8;
#[cfg(target_arch = "x86_64")]
const _: () = assert!(RANGE_BLOCK == crate::avx2::BLOCK);
/// Padding of each row of the block buffers beyond its Doppler bins (one cache line). The
/// store reads 8 rows at once whose distance would otherwise be a multiple of 4 KiB, all
/// in one L1 set: more lines than the cache has ways.
const ROW_PAD: usize = 8;
/// Largest spectrum accepted (2 GiB of complex64), so a typo in a padding param is an error
/// instead of an out-of-memory abort.
const MAX_ELEMENTS: usize = 1 << 28;

/// An axis of the radar cube, for options and error messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axis {
    /// Slow time (chirps), becoming Doppler.
    Doppler,
    /// Elevation (the two rows of the virtual array).
    Elevation,
    /// Azimuth (the eight columns of the virtual array).
    Azimuth,
    /// Fast time (ADC samples), becoming range.
    Range,
}

impl fmt::Display for Axis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Axis::Doppler => "doppler",
            Axis::Elevation => "elevation",
            Axis::Azimuth => "azimuth",
            Axis::Range => "range",
        })
    }
}

/// Window and padding of one axis; xwr's `window={axis: ..}` and `size={axis: ..}`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct AxisOptions {
    /// Apply the unit-mean Hann window before the FFT (less leakage, wider peaks).
    pub window: bool,
    /// Zero-pad the axis at the end to this many bins before the FFT (finer bins, same
    /// resolution); `None` keeps the axis length. Must not be smaller than the axis.
    pub size: Option<usize>,
}

/// Options of every axis. The default (no window, no padding) is GRT's configuration.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Config {
    /// Fast time → range.
    pub range: AxisOptions,
    /// Slow time → Doppler.
    pub doppler: AxisOptions,
    /// Virtual-array rows → elevation (2 before padding).
    pub elevation: AxisOptions,
    /// Virtual-array columns → azimuth (8 before padding).
    pub azimuth: AxisOptions,
}

fn padded(axis: Axis, len: usize, opts: AxisOptions) -> Result<usize, FftError> {
    match opts.size {
        None => Ok(len),
        Some(size) if size < len => Err(FftError::Padding { axis, size, len }),
        Some(size) => Ok(size),
    }
}

fn check_len(what: &'static str, expected: usize, got: usize) -> Result<(), FftError> {
    if expected == got {
        Ok(())
    } else {
        Err(FftError::Length {
            what,
            expected,
            got,
        })
    }
}

/// fftshift as an index map: where bin `i` of an `n`-point FFT goes (numpy's
/// `fftshift(x)[j] = x[(j - n//2) mod n]`, so `j = (i + n//2) mod n`, odd `n` included).
fn shifted(i: usize, n: usize) -> usize {
    (i + n / 2) % n
}

/// A value of `exp(-2πi m / E)`: the elevation transform of the two array rows is
/// `upper + twiddle · lower`, which for the unpadded 2-point FFT is a plain sum and
/// difference, kept exact and multiplication-free.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Twiddle {
    One,
    MinusOne,
    Other(Complex32),
}

impl Twiddle {
    fn new(m: usize, n: usize) -> Twiddle {
        if m == 0 {
            Twiddle::One
        } else if 2 * m == n {
            Twiddle::MinusOne
        } else {
            let (sin, cos) = (-std::f64::consts::TAU * m as f64 / n as f64).sin_cos();
            Twiddle::Other(Complex32::new(cos as f32, sin as f32))
        }
    }
}

/// How the angle transform runs.
enum AngleTransform {
    /// GRT's 2 × 8 array without angle padding, on a CPU with AVX2 and FMA:
    /// [`boost_2x8`](crate::avx2::boost_2x8), vectorised across Doppler bins.
    #[cfg(target_arch = "x86_64")]
    Boost2x8,
    /// Any angle padding: each (Doppler, range) cell is gathered into its grid, its rows
    /// combined into the elevation bins and FFTed over azimuth by rustfft.
    General {
        azimuth_fft: Arc<dyn Fft<f32>>,
        /// Per elevation bin `m` (before fftshift): how the two rows combine.
        twiddles: Vec<Twiddle>,
        /// One block of cells: `[doppler, range in block, elevation, azimuth]`.
        cells: Vec<Complex32>,
    },
}

/// The AWR1843Boost radar signal processor for one frame shape and [`Config`].
pub struct Processor {
    chirps: usize,
    samples: usize,
    doppler: usize,
    elevation: usize,
    azimuth: usize,
    range: usize,
    /// With neither a range window nor range padding, the range FFT reads the caller's
    /// frame directly instead of copying it first.
    range_window: Option<Vec<f32>>,
    doppler_window: Option<Vec<f32>>,
    /// Per channel (`tx * RX + rx`): its angle-window weight, if there is an angle window.
    angle_weights: Option<[f32; CHANNELS]>,
    angle: AngleTransform,
    /// The CPU has AVX2 and FMA: the kernels of `avx2.rs` may run.
    #[cfg(target_arch = "x86_64")]
    avx2: bool,
    /// Output offset `(e' * azimuth + a') * range` of elevation bin `m` and azimuth bin `a`
    /// (row-major over `m, a`), fftshift included.
    angle_offsets: Vec<usize>,
    /// Output offset `k' * elevation * azimuth * range` of Doppler FFT bin `k`, fftshift
    /// included.
    doppler_offsets: Vec<usize>,
    range_fft: Arc<dyn Fft<f32>>,
    doppler_fft: Arc<dyn Fft<f32>>,
    /// After the range FFT: `[chirps, channel, range]`.
    range_buf: Vec<Complex32>,
    /// One block of range bins after the Doppler FFT: `[channel, range in block, doppler]`
    /// (transposed so that each Doppler FFT runs over contiguous memory).
    doppler_buf: Vec<Complex32>,
    /// The block's spectrum: `[range in block, elevation, azimuth, doppler]` (FFT order),
    /// each Doppler row `row` values apart (`doppler + ROW_PAD`).
    spectrum_buf: Vec<Complex32>,
    row: usize,
    /// Its representation, when the caller wants that: computed on the contiguous block
    /// (vectorised, in cache) before it is scattered into the output.
    pairs: Vec<[f32; 2]>,
    scratch: Vec<Complex32>,
}

impl fmt::Debug for Processor {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Processor")
            .field("input", &self.input_shape())
            .field("output", &self.output_shape())
            .field("range_window", &self.range_window.is_some())
            .field("doppler_window", &self.doppler_window.is_some())
            .field("angle_window", &self.angle_weights.is_some())
            .finish_non_exhaustive()
    }
}

impl Processor {
    /// Plan the FFTs and allocate every buffer for frames of `chirps × 3 × 4 × samples`.
    pub fn new(chirps: usize, samples: usize, config: &Config) -> Result<Processor, FftError> {
        Processor::build(chirps, samples, config, true)
    }

    /// [`new`](Self::new), optionally refusing the AVX2 angle transform (so the tests can
    /// compare both paths on one machine).
    fn build(
        chirps: usize,
        samples: usize,
        config: &Config,
        allow_avx2: bool,
    ) -> Result<Processor, FftError> {
        if chirps == 0 {
            return Err(FftError::EmptyAxis(Axis::Doppler));
        }
        if samples == 0 {
            return Err(FftError::EmptyAxis(Axis::Range));
        }
        let doppler = padded(Axis::Doppler, chirps, config.doppler)?;
        let elevation = padded(Axis::Elevation, ARRAY_ROWS, config.elevation)?;
        let azimuth = padded(Axis::Azimuth, ARRAY_COLS, config.azimuth)?;
        let range = padded(Axis::Range, samples, config.range)?;
        let too_large = FftError::TooLarge {
            doppler,
            elevation,
            azimuth,
            range,
            max: MAX_ELEMENTS,
        };
        [doppler, elevation, azimuth, range]
            .into_iter()
            .try_fold(1usize, usize::checked_mul)
            .filter(|&n| n <= MAX_ELEMENTS)
            .ok_or(too_large)?;

        let el_window = config.elevation.window.then(|| hann(ARRAY_ROWS));
        let az_window = config.azimuth.window.then(|| hann(ARRAY_COLS));
        let angle_weights = (el_window.is_some() || az_window.is_some()).then(|| {
            std::array::from_fn(|ch| {
                let (row, col) = grid_position(ch);
                el_window.as_ref().map_or(1.0, |w| w[row])
                    * az_window.as_ref().map_or(1.0, |w| w[col])
            })
        });
        let angle_offsets = (0..elevation)
            .flat_map(|m| {
                (0..azimuth)
                    .map(move |a| (shifted(m, elevation) * azimuth + shifted(a, azimuth)) * range)
            })
            .collect();

        // The element limit bounds every buffer: 12 channels < elevation × azimuth (≥ 16),
        // chirps ≤ doppler, and a block is at most the whole range axis.
        let block = RANGE_BLOCK.min(range);
        let block_len = block * elevation * azimuth * doppler;
        let row = doppler + ROW_PAD;
        let mut planner = FftPlanner::new();
        let range_fft = planner.plan_fft_forward(range);
        let doppler_fft = planner.plan_fft_forward(doppler);
        let mut scratch_len = range_fft
            .get_inplace_scratch_len()
            .max(range_fft.get_immutable_scratch_len())
            .max(doppler_fft.get_inplace_scratch_len());
        #[cfg(target_arch = "x86_64")]
        let avx2 = allow_avx2 && crate::avx2::available();
        #[cfg(not(target_arch = "x86_64"))]
        let avx2 = {
            let _ = allow_avx2;
            false
        };
        let fast = avx2.then(|| fast_angle(elevation, azimuth, doppler));
        let angle = match fast.flatten() {
            Some(angle) => angle,
            None => {
                let azimuth_fft = planner.plan_fft_forward(azimuth);
                scratch_len = scratch_len.max(azimuth_fft.get_inplace_scratch_len());
                AngleTransform::General {
                    azimuth_fft,
                    twiddles: (0..elevation).map(|m| Twiddle::new(m, elevation)).collect(),
                    cells: vec![Complex32::ZERO; block_len],
                }
            }
        };
        Ok(Processor {
            chirps,
            samples,
            doppler,
            elevation,
            azimuth,
            range,
            range_window: config.range.window.then(|| hann(samples)),
            doppler_window: config.doppler.window.then(|| hann(chirps)),
            angle_weights,
            angle,
            #[cfg(target_arch = "x86_64")]
            avx2,
            angle_offsets,
            doppler_offsets: (0..doppler)
                .map(|k| shifted(k, doppler) * elevation * azimuth * range)
                .collect(),
            range_fft,
            doppler_fft,
            range_buf: vec![Complex32::ZERO; chirps * CHANNELS * range],
            doppler_buf: vec![Complex32::ZERO; CHANNELS * block * doppler],
            spectrum_buf: vec![Complex32::ZERO; block * elevation * azimuth * row],
            row,
            pairs: vec![[0.0; 2]; block * elevation * azimuth * row],
            scratch: vec![Complex32::ZERO; scratch_len],
        })
    }

    /// Input shape `[chirps, 3, 4, samples]`.
    pub fn input_shape(&self) -> [usize; 4] {
        [self.chirps, TX, RX, self.samples]
    }

    /// Output shape `[doppler, elevation, azimuth, range]`.
    pub fn output_shape(&self) -> [usize; 4] {
        [self.doppler, self.elevation, self.azimuth, self.range]
    }

    /// Complex samples in one input frame.
    pub fn input_len(&self) -> usize {
        self.chirps * CHANNELS * self.samples
    }

    /// Cells in the spectrum (complex values; the representation has two floats each).
    pub fn output_len(&self) -> usize {
        self.doppler * self.elevation * self.azimuth * self.range
    }

    /// The complex spectrum of one frame. `input` is row-major `[chirps, 3, 4, samples]`
    /// (as [`iq_from_iiqq`](crate::iq_from_iiqq) gives it), `out` row-major `[doppler,
    /// elevation, azimuth, range]`.
    pub fn spectrum(&mut self, input: &[Complex32], out: &mut [Complex32]) -> Result<(), FftError> {
        self.check_input(input)?;
        check_len(
            "spectrum [doppler, elevation, azimuth, range]",
            self.output_len(),
            out.len(),
        )?;
        self.range_stage(input);
        for r0 in (0..self.range).step_by(RANGE_BLOCK) {
            let block = RANGE_BLOCK.min(self.range - r0);
            self.transform_block(r0, block);
            let n = block * self.elevation * self.azimuth * self.row;
            #[cfg(target_arch = "x86_64")]
            if self.vector_store(block) {
                let (buf, doppler, angle) = (
                    &self.spectrum_buf[..n],
                    &self.doppler_offsets,
                    &self.angle_offsets,
                );
                // SAFETY: `self.avx2` is set only where `avx2::available()` said the CPU
                // has AVX2 and FMA.
                unsafe { crate::avx2::store_block(buf, out, self.row, doppler, angle, r0) };
                continue;
            }
            self.store(r0, block, &self.spectrum_buf[..n], out);
        }
        Ok(())
    }

    /// The node's output for one frame: the spectrum of `input` written as `repr` into
    /// `out` (`[doppler, elevation, azimuth, range, 2]`) with no complex spectrum in between.
    pub fn represent(
        &mut self,
        input: &[Complex32],
        repr: &Representation,
        out: &mut [f32],
    ) -> Result<(), FftError> {
        self.check_input(input)?;
        // No overflow: the spectrum has at most MAX_ELEMENTS cells.
        let what = "representation [doppler, elevation, azimuth, range, 2]";
        check_len(what, 2 * self.output_len(), out.len())?;
        let (out, _) = out.as_chunks_mut::<2>();
        self.range_stage(input);
        for r0 in (0..self.range).step_by(RANGE_BLOCK) {
            let block = RANGE_BLOCK.min(self.range - r0);
            self.transform_block(r0, block);
            let n = block * self.elevation * self.azimuth * self.row;
            #[cfg(target_arch = "x86_64")]
            if self.vector_store(block) {
                let (buf, doppler, angle) = (
                    &self.spectrum_buf[..n],
                    &self.doppler_offsets,
                    &self.angle_offsets,
                );
                // SAFETY: `self.avx2` is set only where `avx2::available()` said the CPU
                // has AVX2 and FMA.
                unsafe {
                    crate::avx2::represent_block(repr, buf, out, self.row, doppler, angle, r0);
                }
                continue;
            }
            // The padding goes through too (zeros, never stored): one call, whole registers.
            repr.write_pairs(&self.spectrum_buf[..n], &mut self.pairs[..n]);
            self.store(r0, block, &self.pairs[..n], out);
        }
        Ok(())
    }

    /// Whether the AVX2 store (and representation) can take this block: a full one, and
    /// Doppler bins in pairs.
    #[cfg(target_arch = "x86_64")]
    fn vector_store(&self, block: usize) -> bool {
        self.avx2 && block == crate::avx2::BLOCK && self.doppler.is_multiple_of(2)
    }

    fn check_input(&self, input: &[Complex32]) -> Result<(), FftError> {
        check_len(
            "input frame [chirps, 3, 4, samples]",
            self.input_len(),
            input.len(),
        )
    }

    /// Range FFT of every (chirp, channel) row, after the range window and zero-padding if
    /// any (xwr multiplies the range window first; the Doppler window, applied later, is
    /// linear along another axis, so the order does not matter beyond rounding).
    fn range_stage(&mut self, input: &[Complex32]) {
        if self.range_window.is_none() && self.range == self.samples {
            self.range_fft.process_immutable_with_scratch(
                input,
                &mut self.range_buf,
                &mut self.scratch,
            );
            return;
        }
        let rows = input
            .chunks_exact(self.samples)
            .zip(self.range_buf.chunks_exact_mut(self.range));
        for (src, dst) in rows {
            let (head, pad) = dst.split_at_mut(self.samples);
            match &self.range_window {
                Some(w) => {
                    for ((o, &x), &w) in head.iter_mut().zip(src).zip(w) {
                        *o = x * w;
                    }
                }
                None => head.copy_from_slice(src),
            }
            pad.fill(Complex32::ZERO);
        }
        self.range_fft
            .process_with_scratch(&mut self.range_buf, &mut self.scratch);
    }

    /// Doppler and angle transforms of range bins `r0..r0 + block`, into `spectrum_buf`.
    fn transform_block(&mut self, r0: usize, block: usize) {
        self.doppler_stage(r0, block);
        let (doppler, cell_len) = (self.doppler, self.elevation * self.azimuth);
        let buf = &self.doppler_buf[..CHANNELS * block * doppler];
        let channel = |ch: usize, ri: usize| &buf[(ch * block + ri) * doppler..][..doppler];
        match &mut self.angle {
            #[cfg(target_arch = "x86_64")]
            AngleTransform::Boost2x8 => {
                let rows = self.spectrum_buf.chunks_exact_mut(cell_len * self.row);
                for (ri, out) in rows.take(block).enumerate() {
                    let channels = std::array::from_fn(|ch| channel(ch, ri));
                    let weights = self.angle_weights.as_ref();
                    // SAFETY: Boost2x8 is chosen only where `avx2::available()` said the
                    // CPU has AVX2 and FMA.
                    unsafe { crate::avx2::boost_2x8(&channels, weights, out, doppler, self.row) };
                }
            }
            AngleTransform::General {
                azimuth_fft,
                twiddles,
                cells,
            } => {
                let cells = &mut cells[..doppler * block * cell_len];
                angle_cells(
                    cells,
                    block,
                    self.azimuth,
                    twiddles,
                    self.angle_weights.as_ref(),
                    &channel,
                );
                azimuth_fft.process_with_scratch(cells, &mut self.scratch);
                // [doppler, range, bin] → [range, bin, doppler], the fast path's layout.
                let out = &mut self.spectrum_buf[..block * cell_len * self.row];
                for (k, group) in cells.chunks_exact(block * cell_len).enumerate() {
                    for (i, &z) in group.iter().enumerate() {
                        out[i * self.row + k] = z;
                    }
                }
            }
        }
    }

    /// Range bins `r0..r0 + block` of every channel, transposed to `[channel, range,
    /// chirp]` with the Doppler window and zero-padding, then the Doppler FFTs. Each
    /// (chirp, channel) row contributes one whole cache line per block.
    fn doppler_stage(&mut self, r0: usize, block: usize) {
        let (chirps, doppler, range) = (self.chirps, self.doppler, self.range);
        let buf = &mut self.doppler_buf[..CHANNELS * block * doppler];
        #[cfg(target_arch = "x86_64")]
        let transposed =
            self.avx2 && block == crate::avx2::BLOCK && chirps.is_multiple_of(crate::avx2::LANES);
        #[cfg(not(target_arch = "x86_64"))]
        let transposed = false;
        #[cfg(target_arch = "x86_64")]
        if transposed {
            for (ch, out) in buf.chunks_exact_mut(block * doppler).enumerate() {
                let window = self.doppler_window.as_deref();
                // SAFETY: `self.avx2` is set only where `avx2::available()` said the CPU has
                // AVX2 and FMA.
                unsafe {
                    crate::avx2::doppler_transpose(
                        &self.range_buf,
                        ch,
                        r0,
                        range,
                        window,
                        out,
                        doppler,
                    );
                }
            }
        }
        for d in (0..chirps).filter(|_| !transposed) {
            let w = self.doppler_window.as_ref().map_or(1.0, |w| w[d]);
            for ch in 0..CHANNELS {
                let src = &self.range_buf[(d * CHANNELS + ch) * range + r0..][..block];
                for (ri, &x) in src.iter().enumerate() {
                    buf[(ch * block + ri) * doppler + d] = x * w;
                }
            }
        }
        if doppler > chirps {
            for row in buf.chunks_exact_mut(doppler) {
                row[chirps..].fill(Complex32::ZERO);
            }
        }
        self.doppler_fft
            .process_with_scratch(buf, &mut self.scratch);
    }

    /// Scatter a block (`[range in block, elevation, azimuth, doppler]` with rows `row`
    /// apart, complex values or their representation) into the output `[doppler, elevation, azimuth, range]`,
    /// fftshifted: each (Doppler, elevation, azimuth) bin receives the block's run of
    /// consecutive range bins, a whole cache line for a full block.
    fn store<T: Copy>(&self, r0: usize, block: usize, buf: &[T], out: &mut [T]) {
        let cell_len = self.elevation * self.azimuth;
        for (k, &kd) in self.doppler_offsets.iter().enumerate() {
            for (j, &offset) in self.angle_offsets.iter().enumerate() {
                let run = &mut out[kd + offset + r0..][..block];
                for (ri, o) in run.iter_mut().enumerate() {
                    *o = buf[(ri * cell_len + j) * self.row + k];
                }
            }
        }
    }
}

/// The AVX2 angle transform, where it applies: the unpadded 2 × 8 array and whole registers
/// of Doppler bins.
fn fast_angle(elevation: usize, azimuth: usize, doppler: usize) -> Option<AngleTransform> {
    #[cfg(target_arch = "x86_64")]
    if elevation == ARRAY_ROWS
        && azimuth == ARRAY_COLS
        && doppler.is_multiple_of(crate::avx2::LANES)
    {
        return Some(AngleTransform::Boost2x8);
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (elevation, azimuth, doppler);
    None
}

/// Row and column of channel `tx * RX + rx` in the 2 × 8 virtual array.
fn grid_position(ch: usize) -> (usize, usize) {
    let (row, col0) = PLACEMENT[ch / RX];
    (row, col0 + ch % RX)
}

/// The general path's virtual array: for every (Doppler, range) cell of the block, the 12
/// channels placed (and windowed) in the 2 × 8 grid, the rows combined into each elevation
/// bin (`upper + twiddle · lower`, a 2-term DFT: the padded rows are zero) and zero-padded
/// to `azimuth` columns. `cells` is `[doppler, range in block, elevation, azimuth]`.
fn angle_cells<'a>(
    cells: &mut [Complex32],
    block: usize,
    azimuth: usize,
    twiddles: &[Twiddle],
    weights: Option<&[f32; CHANNELS]>,
    channel: &impl Fn(usize, usize) -> &'a [Complex32],
) {
    let cell_len = twiddles.len() * azimuth;
    for ri in 0..block {
        let channels: [&[Complex32]; CHANNELS] = std::array::from_fn(|ch| channel(ch, ri));
        let column = cells.chunks_exact_mut(cell_len).skip(ri).step_by(block);
        for (k, cell) in column.enumerate() {
            let mut grid = [Complex32::ZERO; ARRAY_ROWS * ARRAY_COLS];
            for (ch, values) in channels.iter().enumerate() {
                let (row, col) = grid_position(ch);
                grid[row * ARRAY_COLS + col] = values[k] * weights.map_or(1.0, |w| w[ch]);
            }
            let (upper, lower) = grid.split_at(ARRAY_COLS);
            for (row, tw) in cell.chunks_exact_mut(azimuth).zip(twiddles) {
                let (head, pad) = row.split_at_mut(ARRAY_COLS);
                let pairs = head.iter_mut().zip(upper.iter().zip(lower));
                match *tw {
                    Twiddle::One => pairs.for_each(|(o, (&u, &l))| *o = u + l),
                    Twiddle::MinusOne => pairs.for_each(|(o, (&u, &l))| *o = u - l),
                    Twiddle::Other(t) => pairs.for_each(|(o, (&u, &l))| *o = u + t * l),
                }
                pad.fill(Complex32::ZERO);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fftshift_index_matches_numpy() {
        // numpy.fft.fftshift(arange(n)) for n = 4 and 5: [2 3 0 1], [3 4 0 1 2].
        let inverse = |n: usize| {
            let mut v = vec![0; n];
            for i in 0..n {
                v[shifted(i, n)] = i;
            }
            v
        };
        assert_eq!(inverse(4), [2, 3, 0, 1]);
        assert_eq!(inverse(5), [3, 4, 0, 1, 2]);
        assert_eq!(inverse(1), [0]);
    }

    #[test]
    fn placement_matches_the_boost_array() {
        let at: Vec<(usize, usize)> = (0..CHANNELS).map(grid_position).collect();
        // TX1: row 1, cols 0..4; TX2: row 0, cols 2..6; TX3: row 1, cols 4..8.
        let want = [
            (1, 0),
            (1, 1),
            (1, 2),
            (1, 3),
            (0, 2),
            (0, 3),
            (0, 4),
            (0, 5),
            (1, 4),
            (1, 5),
            (1, 6),
            (1, 7),
        ];
        assert_eq!(at, want);
    }

    /// The AVX2 kernels (angle transform, transposes, store) against the general path, on
    /// every configuration that can take them and shapes that leave partial blocks.
    #[test]
    fn vector_and_general_paths_agree() {
        let window = AxisOptions {
            window: true,
            size: None,
        };
        let configs = [
            Config::default(),
            Config {
                range: window,
                doppler: window,
                ..Config::default()
            },
            Config {
                elevation: window,
                azimuth: window,
                ..Config::default()
            },
            Config {
                doppler: AxisOptions {
                    window: true,
                    size: Some(72),
                },
                range: AxisOptions {
                    window: false,
                    size: Some(260),
                },
                ..Config::default()
            },
        ];
        for (chirps, samples) in [(64, 256), (16, 13), (12, 64)] {
            for config in &configs {
                let input: Vec<Complex32> = (0..chirps * CHANNELS * samples)
                    .map(|i| Complex32::new((i as f32 * 0.013).sin() * 1e3, (i % 97) as f32 - 48.0))
                    .collect();
                let mut fast = Processor::build(chirps, samples, config, true).unwrap();
                let mut general = Processor::build(chirps, samples, config, false).unwrap();
                let n = fast.output_len();
                let (mut a, mut b) = (vec![Complex32::ZERO; n], vec![Complex32::ZERO; n]);
                fast.spectrum(&input, &mut a).unwrap();
                general.spectrum(&input, &mut b).unwrap();
                let peak = b.iter().map(|z| z.norm()).fold(0.0, f32::max);
                let worst = a
                    .iter()
                    .zip(&b)
                    .map(|(x, y)| (x - y).norm())
                    .fold(0.0, f32::max);
                assert!(
                    worst <= 1e-5 * peak,
                    "{chirps}x{samples} {config:?}: {worst} of {peak}"
                );
                let repr = Representation::default();
                let (mut ra, mut rb) = (vec![0f32; 2 * n], vec![0f32; 2 * n]);
                fast.represent(&input, &repr, &mut ra).unwrap();
                general.represent(&input, &repr, &mut rb).unwrap();
                let worst = ra
                    .iter()
                    .step_by(2)
                    .zip(rb.iter().step_by(2))
                    .map(|(x, y)| (x - y).abs())
                    .fold(0.0, f32::max);
                assert!(
                    worst <= 1e-5 * peak * repr.scale,
                    "{chirps}x{samples} {config:?}: {worst}"
                );
            }
        }
    }

    #[test]
    fn shapes_follow_padding() {
        let config = Config {
            range: AxisOptions {
                window: true,
                size: Some(300),
            },
            doppler: AxisOptions {
                window: false,
                size: Some(65),
            },
            elevation: AxisOptions {
                window: false,
                size: Some(3),
            },
            azimuth: AxisOptions {
                window: true,
                size: Some(16),
            },
        };
        let p = Processor::new(64, 256, &config).unwrap();
        assert_eq!(p.input_shape(), [64, 3, 4, 256]);
        assert_eq!(p.output_shape(), [65, 3, 16, 300]);
        let p = Processor::new(64, 256, &Config::default()).unwrap();
        assert_eq!(p.output_shape(), [64, 2, 8, 256]);
    }
}
