//! `relnav-live`: the live path as one binary, for a companion computer
//! without Python (docs/live.md).
#![forbid(unsafe_code)]

fn main() {
    let status = relnav_live::cli::main(std::env::args().collect(), &|| false);
    std::process::exit(status);
}
