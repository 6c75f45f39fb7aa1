//! The golden cases' xwr options (`golden.json`: `window`, `size`) as a [`Config`]; shared by
//! the golden test and the benchmark example, which run the same cases.

use gradeflow_fft::{AxisOptions, Config};
use serde_json::Value;

/// The xwr `window=` / `size=` options of a case as a [`Config`].
pub fn config(case: &Value) -> Config {
    let opts = |axis: &str| AxisOptions {
        // A bool applies to every axis; in a dict, missing axes are unwindowed (as in xwr).
        window: match &case["window"] {
            Value::Bool(b) => *b,
            per_axis => per_axis[axis].as_bool().unwrap_or(false),
        },
        size: case["size"][axis].as_u64().map(|v| v as usize),
    };
    Config {
        range: opts("range"),
        doppler: opts("doppler"),
        elevation: opts("elevation"),
        azimuth: opts("azimuth"),
    }
}
