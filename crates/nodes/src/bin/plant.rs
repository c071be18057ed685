//! `plant CONFIG --run-id ID --out DIR`: the plant process of a loop.
fn main() -> std::process::ExitCode {
    npd_nodes::shell::process_main("plant", |a| npd_nodes::plant::run(a).map(|_| ()))
}
