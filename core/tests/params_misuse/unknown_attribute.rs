use gradeflow_core::prelude::*;

#[derive(Params)]
struct P {
    #[param(default = 1.0, minimum = 0.0)]
    rate_hz: f64,
}

fn main() {}
