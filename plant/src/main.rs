//! `plant CONFIG --run-id ID --out DIR`: the plant process of a loop.
fn main() -> std::process::ExitCode {
    npd_ipc::process_main("plant", |a| npd_plant::process::run(a).map(|_| ()))
}
