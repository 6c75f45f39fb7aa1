use gradeflow_core::prelude::*;

#[derive(Params)]
struct P {
    #[param(default = "fast")]
    rate_hz: f64,
}

fn main() {}
