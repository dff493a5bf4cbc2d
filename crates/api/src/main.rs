//! The `overtop` command: parses arguments and wires the library crates together.

mod cli;

fn main() -> std::process::ExitCode {
    cli::main()
}
