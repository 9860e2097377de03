//! The `trilimb` command line: [`trilimb::cli::main_with`] with the built-in planners
//! only (a binary of one's own adds planners: `examples/my_planner.rs`).

fn main() -> std::process::ExitCode {
    trilimb::cli::main_with(trilimb::plan::registry::Registry::new())
}
