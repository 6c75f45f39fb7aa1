use gradeflow_core::prelude::*;

#[derive(Params)]
struct P(f64);

fn main() {}
