use gradeflow_core::prelude::*;

#[derive(Params)]
struct P {
    #[param(path)]
    model: String,
}

fn main() {}
