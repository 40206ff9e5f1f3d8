//! `plumb`: the launcher, node runner and tools (see `plumb --help`).

fn main() -> std::process::ExitCode {
    plumb_cli::main()
}
