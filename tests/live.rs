//! The live line of `npd run`: shown on a terminal, never in a pipe or with
//! `--json`.

mod common;

use std::path::Path;

use common::*;

/// Runs `npd run ARGS` on a pseudo-terminal (util-linux `script`) and
/// returns (exit status, what the terminal showed).
fn run_on_a_terminal(args: &[&str]) -> (i32, String) {
    let mut cmd = env!("CARGO_BIN_EXE_npd").to_owned();
    for a in args {
        cmd.push_str(&format!(" '{a}'"));
    }
    let o = std::process::Command::new("script")
        .args(["-qfec", &cmd, "/dev/null"])
        .env("COLUMNS", "160")
        .output()
        .expect("script(1) from util-linux runs");
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stdout).into_owned(),
    )
}

fn quiet_config(dir: &Path) -> std::path::PathBuf {
    config_with_runtime(dir, "paper-pd.toml", "watchdog_periods = 1000000")
}

#[test]
fn on_a_terminal_npd_run_shows_steps_misses_and_the_last_seconds_p99() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = quiet_config(dir.path());
    let run_id = format!("livetty{}", std::process::id());
    let out = dir.path().join("out");
    let (code, screen) = run_on_a_terminal(&[
        "run",
        cfg.to_str().unwrap(),
        "--duration",
        "2.5",
        "--run-id",
        &run_id,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{screen}");
    // The line moved while the loop ran: some step count short of the end
    // came with the last second's figures.
    let lines: Vec<&str> = screen
        .split(['\r', '\n'])
        .filter(|l| l.contains("/2500 steps") && l.contains("| misses "))
        .collect();
    assert!(!lines.is_empty(), "{screen}");
    assert!(
        lines
            .iter()
            .any(|l| l.contains("last s p99: wake ") && l.contains(" µs, rt "))
    );
    let counts: Vec<u64> = lines
        .iter()
        .filter_map(|l| {
            l.split("/2500")
                .next()?
                .split_whitespace()
                .last()?
                .parse()
                .ok()
        })
        .collect();
    assert!(counts.iter().any(|&n| n > 0 && n < 2500), "{counts:?}");
    assert!(counts.windows(2).all(|w| w[0] <= w[1]), "{counts:?}");
    // Then the summary, as without a terminal.
    assert!(screen.contains("2500 of 2500 steps"), "{screen}");
    assert_run_left_nothing(&run_id);
}

#[test]
fn nothing_of_it_in_a_pipe_or_with_json() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = quiet_config(dir.path());
    // Piped stdout and stderr.
    let out = dir.path().join("piped");
    let o = npd()
        .args(["run", cfg.to_str().unwrap(), "--duration", "1.5", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    for text in [stdout(&o), stderr(&o)] {
        assert!(!text.contains("/1500 steps"), "{text}");
    }
    assert!(stdout(&o).contains("1500 of 1500 steps"));
    // A terminal, but --json: one JSON object and nothing else.
    let run_id = format!("livejson{}", std::process::id());
    let out = dir.path().join("json");
    let (code, screen) = run_on_a_terminal(&[
        "run",
        cfg.to_str().unwrap(),
        "--duration",
        "1.5",
        "--json",
        "--run-id",
        &run_id,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{screen}");
    assert!(!screen.contains("/1500 steps"), "{screen}");
    let v: serde_json::Value = serde_json::from_str(screen.trim()).unwrap();
    assert_eq!(v["steps_run"], 1500);
    assert_run_left_nothing(&run_id);
}

/// A free TCP port on the loopback (bound, then released for the server).
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

#[test]
fn a_websocket_viewer_receives_the_joint_states_live_at_the_live_rate_and_every_log_record() {
    use std::time::{Duration, Instant};
    use tungstenite::Message;
    use tungstenite::client::IntoClientRequest;

    let dir = tempfile::tempdir().unwrap();
    let cfg = quiet_config(dir.path());
    let run_id = format!("livews{}", std::process::id());
    let addr = format!("127.0.0.1:{}", free_port());
    let mut child = spawn_run(
        &cfg,
        &run_id,
        dir.path(),
        &["--duration", "4", "--live", &addr, "--live-rate", "50"],
    );
    // Connect as Foxglove and Lichtblick do: the foxglove.sdk.v1 subprotocol
    // (the Foxglove WebSocket protocol under its current name).
    let started = Instant::now();
    let mut ws = loop {
        let mut req = format!("ws://{addr}").into_client_request().unwrap();
        req.headers_mut()
            .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
        match tungstenite::connect(req) {
            Ok((ws, _)) => break ws,
            Err(e) => {
                if started.elapsed() > Duration::from_secs(15)
                    || child.try_wait().unwrap().is_some()
                {
                    let _ = child.kill();
                    let (code, _, err) = finish_run(child);
                    let tcp = std::net::TcpStream::connect(&addr).map(|_| ());
                    panic!("no live view on {addr}: {e} (tcp: {tcp:?}); npd run: {code}, {err}");
                }
                std::thread::sleep(Duration::from_millis(50));
            }
        }
    };
    if let tungstenite::stream::MaybeTlsStream::Plain(s) = ws.get_mut() {
        s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    }
    // The server advertises the log's topics with their schemas.
    let mut ids = std::collections::BTreeMap::new();
    let mut schemas = std::collections::BTreeMap::new();
    let topics = [
        "/npd/step",
        "/joint_states",
        "/rosout",
        "/robot_description",
    ];
    while !topics.iter().all(|t| ids.contains_key(*t)) {
        if let Message::Text(t) = ws.read().unwrap() {
            let v: serde_json::Value = serde_json::from_str(&t).unwrap();
            if v["op"] == "advertise" {
                for c in v["channels"].as_array().unwrap() {
                    assert_eq!(c["encoding"], "cdr");
                    assert_eq!(c["schemaEncoding"], "ros2msg");
                    let topic = c["topic"].as_str().unwrap().to_owned();
                    schemas.insert(
                        topic.clone(),
                        common::cdr::Schema::parse(c["schema"].as_str().unwrap()),
                    );
                    ids.insert(topic, c["id"].as_u64().unwrap());
                }
            }
        }
    }
    let subs: Vec<serde_json::Value> = topics
        .iter()
        .enumerate()
        .map(|(i, t)| serde_json::json!({"id": i + 1, "channelId": ids[*t]}))
        .collect();
    let sub = serde_json::json!({"op": "subscribe", "subscriptions": subs});
    ws.send(Message::Text(sub.to_string().into())).unwrap();
    // Everything until the run ends and the server closes the connection.
    let (mut states, mut joint_states, mut logs, mut urdfs) = (Vec::new(), 0, Vec::new(), 0);
    while let Ok(m) = ws.read() {
        let Message::Binary(b) = m else {
            continue;
        };
        // Message data: opcode 1, subscription id (u32), log time (u64), payload.
        assert_eq!(b[0], 1);
        let sub_id = u32::from_le_bytes(b[1..5].try_into().unwrap());
        let time = u64::from_le_bytes(b[5..13].try_into().unwrap());
        let topic = topics[sub_id as usize - 1];
        let v = schemas[topic].decode(&b[13..]);
        match topic {
            "/npd/step" => {
                assert_eq!(v["q"].as_array().unwrap().len(), 2);
                states.push((time, v["seq"].as_u64().unwrap()));
            }
            "/joint_states" => {
                assert_eq!(v["position"].as_array().unwrap().len(), 2);
                joint_states += 1;
            }
            "/rosout" => logs.push((time, v["msg"].as_str().unwrap().to_owned())),
            _ => {
                assert!(v["data"].as_str().unwrap().contains("<robot"));
                urdfs += 1;
            }
        }
    }
    drop(ws);
    let (code, v, err) = finish_run(child);
    assert_eq!(code, 0, "{err}\n{v}");
    assert!(
        err.contains(&format!("live view on ws://{addr} at 50 Hz")),
        "{err}"
    );
    assert!(states.len() >= 50, "a second or more of states: {states:?}");
    assert!(joint_states > 0, "the 3D arm's joint states arrive too");
    assert!(
        urdfs > 0,
        "the URDF, written once before the viewer came, is sent again to it"
    );

    // What the log holds, read with the mcap crate: from the first state the
    // viewer received to the last, the viewer got exactly the first
    // /npd/step of every 20 ms of log time; and every /rosout record from
    // the first it got (its subscription's start) to the end of the run.
    let bytes = std::fs::read(dir.path().join("run.mcap")).unwrap();
    let (first, last) = (states[0].0, states.last().unwrap().0);
    let (mut want_states, mut want_logs, mut slot) = (Vec::new(), Vec::new(), None);
    for (topic, log_time, v) in common::cdr::messages(&bytes) {
        match topic.as_str() {
            "/npd/step" => {
                let s = log_time / 20_000_000;
                if slot != Some(s) && (first..=last).contains(&log_time) {
                    want_states.push((log_time, v["seq"].as_u64().unwrap()));
                }
                slot = Some(s);
            }
            "/rosout" => want_logs.push((log_time, v["msg"].as_str().unwrap().to_owned())),
            _ => {}
        }
    }
    assert_eq!(states, want_states, "the first state of each 20 ms");
    assert!(
        want_logs.last().is_some_and(|(_, m)| m.starts_with("stop")),
        "{want_logs:?}"
    );
    let from = want_logs
        .iter()
        .position(|l| Some(l) == logs.first())
        .unwrap_or_else(|| panic!("the viewer's first /rosout record is in the log: {logs:?}"));
    assert!(
        want_logs[..from].iter().all(|l| l.0 < first),
        "none missed since the first state: {logs:?}"
    );
    assert_eq!(logs, want_logs[from..], "every /rosout record");
    assert_run_left_nothing(&run_id);
}

#[test]
fn a_live_rate_that_is_not_positive_or_without_live_is_refused() {
    for (args, says) in [
        (
            vec!["--live", "127.0.0.1:0", "--live-rate", "0"],
            "positive number of Hz",
        ),
        (
            vec!["--live", "127.0.0.1:0", "--live-rate", "fast"],
            "positive number of Hz",
        ),
        (vec!["--live-rate", "50"], "--live"),
    ] {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out");
        let o = npd()
            .args(["run", config("paper-pd.toml").to_str().unwrap()])
            .args(&args)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(says), "{args:?}: {}", stderr(&o));
        assert!(!out.exists(), "{args:?}");
    }
}

#[test]
fn a_bad_live_address_is_refused_before_anything_starts() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = npd()
        .args([
            "run",
            config("paper-pd.toml").to_str().unwrap(),
            "--live",
            "localhost",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("expected HOST:PORT"), "{}", stderr(&o));
    assert!(!out.join("run.mcap").exists());
}
