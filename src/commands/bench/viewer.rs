//! A viewer for `npd bench --live`: a Foxglove WebSocket client (subprotocol
//! `foxglove.sdk.v1`, as Foxglove and Lichtblick connect) that subscribes to
//! every channel the live view advertises and counts the messages it gets,
//! so that the loop is measured with the live view actually serving.

use std::net::TcpListener;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use tungstenite::Message;
use tungstenite::client::IntoClientRequest;

/// A free local address for one live view.
pub fn free_addr() -> std::io::Result<String> {
    let l = TcpListener::bind("127.0.0.1:0")?;
    Ok(l.local_addr()?.to_string())
}

/// The client's thread.
pub struct Viewer {
    stop: Arc<AtomicBool>,
    thread: JoinHandle<u64>,
}

impl Viewer {
    /// Connects to `addr` as soon as it serves (retrying until stopped).
    pub fn start(addr: &str) -> Viewer {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let url = format!("ws://{addr}");
        let thread = std::thread::spawn(move || watch(&url, &flag));
        Viewer { stop, thread }
    }

    /// Stops the client; the messages it received.
    pub fn finish(self) -> u64 {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.join().unwrap_or(0)
    }
}

fn watch(url: &str, stop: &AtomicBool) -> u64 {
    let mut ws = loop {
        if stop.load(Ordering::Relaxed) {
            return 0;
        }
        let Ok(mut req) = url.into_client_request() else {
            return 0;
        };
        if let Ok(p) = "foxglove.sdk.v1".parse() {
            req.headers_mut().insert("Sec-WebSocket-Protocol", p);
        }
        match tungstenite::connect(req) {
            Ok((ws, _)) => break ws,
            Err(_) => std::thread::sleep(Duration::from_millis(20)),
        }
    };
    if let tungstenite::stream::MaybeTlsStream::Plain(s) = ws.get_mut() {
        let _ = s.set_read_timeout(Some(Duration::from_millis(200)));
    }
    let (mut received, mut next_id) = (0u64, 1u64);
    while !stop.load(Ordering::Relaxed) {
        match ws.read() {
            Ok(Message::Text(t)) => {
                let Ok(v) = serde_json::from_str::<serde_json::Value>(&t) else {
                    continue;
                };
                if v["op"] != "advertise" {
                    continue;
                }
                let subs: Vec<serde_json::Value> = v["channels"]
                    .as_array()
                    .into_iter()
                    .flatten()
                    .filter_map(|c| c["id"].as_u64())
                    .map(|channel| {
                        next_id += 1;
                        serde_json::json!({"id": next_id, "channelId": channel})
                    })
                    .collect();
                let sub = serde_json::json!({"op": "subscribe", "subscriptions": subs});
                if ws.send(Message::Text(sub.to_string().into())).is_err() {
                    break;
                }
            }
            Ok(Message::Binary(_)) => received += 1,
            Ok(_) => {}
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            // The live view ended with its run.
            Err(_) => break,
        }
    }
    received
}
