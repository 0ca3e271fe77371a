//! The `dafc` command line.

fn main() {
    std::process::exit(dafc::cli::main());
}
