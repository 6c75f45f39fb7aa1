#!/usr/bin/env python3
"""Golden vectors for `gradeflow-fft`: xwr's numpy radar signal processing (RSP) for the
TI AWR1843Boost, run on fixed seeded int16 IIQQ frames.

The Rust crate `nodes/fft` is checked against these files (`nodes/fft/tests/golden.rs`), so
its numerics follow the reference implementation GRT was trained with, not our reading of it.

Run from the repository root, in a throw-away virtual environment (nothing is installed
into the system Python):

    python3 -m venv /tmp/xwr && /tmp/xwr/bin/pip install xwr==0.5.1 numpy \
        && /tmp/xwr/bin/python tools/golden/xwr_fft_golden.py

It writes into tests/golden/fft/ (about 7.6 MiB in all):

- `frames_*.npy`: int16 raw frames [batch, chirps, tx=3, rx=4, 2N] in the DCA1000 IIQQ
  layout, seeded noise plus synthetic point targets (so the spectrum has peaks to misplace);
- `spectrum_<case>.npy`: complex64 [batch, doppler, elevation, azimuth, range], the output
  of `xwr.rsp.numpy.AWR1843Boost(window=..., size=...)(frames)` for each case;
- `iq_small.npy`: complex64, `xwr.rsp.iq_from_iiqq` of `frames_small.npy`;
- `golden.json`: the xwr / numpy / pyFFTW versions, the seed, the targets and, per case, the
  frames file, the spectrum file and the exact `window` and `size` options passed to xwr.

The cases: `grt` is GRT's configuration (no window, no padding) on two full-size frames;
`hann_az16` is Hann on every axis with azimuth padded to 16 (the paper-era "az-padded 16"
ablation) on a half-size frame; `hann` is Hann on every axis without padding (the Rust
processor's fast 2 x 8 angle path with windows); `pad_odd` pads every axis, to sizes that
are not powers of two and an odd elevation size (fftshift of odd lengths), with Hann on
range and Doppler only. The smaller frames keep the checked-in files small; the Rust processor takes any
chirp and sample count.

The frames are bit-identical on every run (seeded). The spectra may differ from a previous
run in the last bits, about 5e-8 of the peak: pyFFTW plans its FFTs by measuring, and may
pick a different algorithm each time.
"""

import json
import sys
from importlib import metadata
from pathlib import Path

import numpy as np

from xwr.rsp import iq_from_iiqq
from xwr.rsp.numpy import AWR1843Boost

SEED = 20261214
OUT = Path(__file__).resolve().parents[2] / "tests" / "golden" / "fft"

# Virtual-array position (elevation row, azimuth column) of each (tx, rx) pair of the
# AWR1843Boost, as xwr's `mimo_virtual_array` lays it out: TX2 (tx 1) is the elevated row 0
# at columns 2..5; TX1 (tx 0) and TX3 (tx 2) form row 1.
ROW = {0: 1, 1: 0, 2: 1}
COL0 = {0: 0, 1: 2, 2: 4}

# Point targets: amplitude (ADC counts), range as a fraction of the range axis (cycles per
# sample, so every frame size has them at the same relative range; 13/64 is a whole bin for
# each size, 0.55 falls between bins), Doppler bin (cycles per frame; negative or fractional),
# azimuth and elevation spatial frequency (cycles per element).
TARGETS = [
    {"amplitude": 1500.0, "range_frac": 13 / 64, "doppler_bin": 5.0, "az_freq": 0.125,
     "el_freq": 0.0},
    {"amplitude": 900.0, "range_frac": 0.55, "doppler_bin": -11.3, "az_freq": -0.3,
     "el_freq": 0.25},
]
NOISE_STD = 150.0


def synth_frames(rng: np.random.Generator, batch: int, chirps: int, samples: int) -> np.ndarray:
    """Seeded complex noise plus point targets, quantised to int16 IIQQ."""
    d = np.arange(chirps)[:, None, None, None]
    n = np.arange(samples)[None, None, None, :]
    z = rng.normal(0, NOISE_STD, (batch, chirps, 3, 4, samples)) + 1j * rng.normal(
        0, NOISE_STD, (batch, chirps, 3, 4, samples)
    )
    for t in TARGETS:
        col = np.array([[COL0[tx] + rx for rx in range(4)] for tx in range(3)])[None, :, :, None]
        row = np.array([[ROW[tx]] * 4 for tx in range(3)])[None, :, :, None]
        phase = 2 * np.pi * (
            t["range_frac"] * n
            + t["doppler_bin"] * d / chirps
            + t["az_freq"] * col
            + t["el_freq"] * row
        )
        z = z + t["amplitude"] * np.exp(1j * phase)[None]
    zi = np.round(z.real).astype(np.int16)
    zq = np.round(z.imag).astype(np.int16)
    # DCA1000 lane order Q0 Q1 I0 I1 Q2 Q3 I2 I3 ...: z[2k] = x[4k+2] + j x[4k],
    # z[2k+1] = x[4k+3] + j x[4k+1].
    raw = np.empty((batch, chirps, 3, 4, 2 * samples), dtype=np.int16)
    raw[..., 0::4] = zq[..., 0::2]
    raw[..., 1::4] = zq[..., 1::2]
    raw[..., 2::4] = zi[..., 0::2]
    raw[..., 3::4] = zi[..., 1::2]
    # The layout above must be the one xwr reads, or every golden vector is meaningless.
    back = iq_from_iiqq(raw)
    assert np.array_equal(back.real, zi) and np.array_equal(back.imag, zq)
    return raw


CASES = [
    {"name": "grt", "frames": "frames_grt", "window": False, "size": {}},
    {"name": "hann_az16", "frames": "frames_mid", "window": True, "size": {"azimuth": 16}},
    {"name": "hann", "frames": "frames_small", "window": True, "size": {}},
    {
        "name": "pad_odd",
        "frames": "frames_small",
        "window": {"range": True, "doppler": True, "elevation": False, "azimuth": False},
        "size": {"range": 96, "doppler": 24, "elevation": 3, "azimuth": 12},
    },
]


def main() -> int:
    OUT.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(SEED)
    frames = {
        "frames_grt": synth_frames(rng, 2, 64, 256),
        "frames_mid": synth_frames(rng, 1, 32, 128),
        "frames_small": synth_frames(rng, 1, 16, 64),
    }
    for name, raw in frames.items():
        np.save(OUT / f"{name}.npy", raw)
    np.save(OUT / "iq_small.npy", iq_from_iiqq(frames["frames_small"]).astype(np.complex64))

    cases = []
    for case in CASES:
        rsp = AWR1843Boost(window=case["window"], size=case["size"])
        spectrum = rsp(frames[case["frames"]])
        assert spectrum.dtype == np.complex64
        file = f"spectrum_{case['name']}.npy"
        np.save(OUT / file, spectrum)
        cases.append({**case, "frames": f"{case['frames']}.npy", "spectrum": file,
                      "shape": list(spectrum.shape)})
        print(f"{case['name']}: {frames[case['frames']].shape} -> {spectrum.shape}")

    meta = {
        "generator": "tools/golden/xwr_fft_golden.py",
        "xwr": metadata.version("xwr"),
        "numpy": np.__version__,
        "pyfftw": metadata.version("pyfftw"),
        "python": sys.version.split()[0],
        "rsp": "xwr.rsp.numpy.AWR1843Boost",
        "seed": SEED,
        "noise_std": NOISE_STD,
        "targets": TARGETS,
        "iq": {"frames": "frames_small.npy", "iq": "iq_small.npy",
               "function": "xwr.rsp.iq_from_iiqq (sample_swap=False)"},
        "cases": cases,
    }
    (OUT / "golden.json").write_text(json.dumps(meta, indent=2) + "\n")
    total = sum(p.stat().st_size for p in OUT.iterdir())
    print(f"wrote {OUT} ({total / 2**20:.2f} MiB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
