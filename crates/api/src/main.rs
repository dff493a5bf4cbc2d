//! The `overtop` command: parses arguments and wires the library crates together.

mod admin;
mod cli;
mod geometry;
mod run;

fn main() -> std::process::ExitCode {
    cli::main()
}
