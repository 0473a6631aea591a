//! The `tfstl` command-line tool: a thin layer over the `tfstl_tools` library.
use clap::Parser;

/// tfstl host tools.
#[derive(Parser)]
#[command(name = "tfstl", version, about)]
enum Cli {}

fn main() {
    let _ = Cli::parse();
}
