//! `#[derive(Params)]` refuses misuse at compile time, with a message at the mistake.

#[test]
fn misuse_of_the_params_derive_does_not_compile() {
    trybuild::TestCases::new().compile_fail("tests/params_misuse/*.rs");
}
