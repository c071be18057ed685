//! `recorder CONFIG --run-id ID --out DIR`: the recorder process of a loop.
fn main() -> std::process::ExitCode {
    npd_ipc::process_main("recorder", |a| npd_recorder::process::run(a).map(|_| ()))
}
