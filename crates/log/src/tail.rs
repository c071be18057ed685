//! Following a log while its recorder writes it ([`LogTail`]), for a view
//! of a run that touches nothing of the loop (`npd run`'s progress line).
//!
//! A reader: depends on the records, the error type, the record walk of
//! `scan` and the decoding of [`crate::read`]; never on the writer.

use std::collections::{HashMap, VecDeque};
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use mcap::records::Record;

use crate::error::LogError;
use crate::read::{Decoding, LoopTopic, Message};
use crate::records::TimingRecord;
use crate::scan::{Item, Walk};

/// Follows a log while its recorder writes it: each [`LogTail::poll`] reads
/// the chunks completed since the last one (the recorder completes one at
/// least once a second), from where the last poll stopped. For a live view
/// of a run that touches nothing of the loop (`npd run`'s progress line).
#[derive(Debug)]
pub struct LogTail {
    path: PathBuf,
    offset: u64,
    topics: HashMap<u16, Decoding>,
    /// The records of the message being read (kept: no allocation a message).
    decoded: VecDeque<Message>,
}

/// What [`LogTail::poll`] found.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TailUpdate {
    /// The new `/timing` records, in file order.
    pub timings: Vec<TimingRecord>,
    /// The highest `/joint_state` seq among the new messages.
    pub last_state_seq: Option<u64>,
}

impl LogTail {
    /// Follows `path` (which may not exist yet).
    pub fn new(path: &Path) -> LogTail {
        LogTail {
            path: path.to_owned(),
            offset: 0,
            topics: HashMap::new(),
            decoded: VecDeque::new(),
        }
    }

    /// Reads what was completed since the last poll. A chunk still being
    /// written (or torn, or damaged) ends the poll; the next poll starts there.
    pub fn poll(&mut self) -> Result<TailUpdate, LogError> {
        let mut update = TailUpdate::default();
        let Some(bytes) = self.read_new()? else {
            return Ok(update);
        };
        let start = if self.offset == 0 {
            if bytes.len() < 8 {
                return Ok(update);
            }
            mcap::MAGIC.len()
        } else {
            0
        };
        let rest = &bytes[start..];
        let mut walk = Walk::new(rest, rest.len() as u64);
        let mut consumed = start as u64;
        loop {
            let records = match walk.next() {
                Some(Ok(Item::Chunk {
                    records: Ok(records),
                    ..
                })) => records,
                Some(Ok(Item::Record(r))) => vec![r],
                Some(Ok(Item::Bad(_))) => Vec::new(),
                _ => break,
            };
            consumed = start as u64 + walk.offset();
            for r in records {
                self.see(r, &mut update);
            }
        }
        self.offset += consumed;
        Ok(update)
    }

    /// The bytes from where the last poll stopped (`None`: no file yet).
    fn read_new(&self) -> Result<Option<Vec<u8>>, LogError> {
        let io = |source| LogError::Io {
            path: self.path.clone(),
            source,
        };
        let mut file = match File::open(&self.path) {
            Ok(f) => f,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(io(e)),
        };
        let mut bytes = Vec::new();
        file.seek(SeekFrom::Start(self.offset)).map_err(io)?;
        file.read_to_end(&mut bytes).map_err(io)?;
        Ok(Some(bytes))
    }

    fn see(&mut self, r: Record<'_>, update: &mut TailUpdate) {
        match r {
            Record::Channel(c) => {
                if let Some(d) = Decoding::of(&c.topic, &c.message_encoding) {
                    self.topics.insert(c.id, d);
                }
            }
            Record::Message { header, data } => {
                let Some(d) = self.topics.get(&header.channel_id) else {
                    return;
                };
                if !matches!(
                    d.topic(),
                    LoopTopic::Step | LoopTopic::State | LoopTopic::Timing
                ) {
                    return;
                }
                self.decoded.clear();
                if d.decode(header.log_time, &data, &mut self.decoded).is_err() {
                    return;
                }
                for m in self.decoded.drain(..) {
                    match m {
                        Message::Timing(t) => update.timings.push(t),
                        Message::State { record: s, .. } => {
                            update.last_state_seq =
                                Some(update.last_state_seq.map_or(s.seq, |m| m.max(s.seq)));
                        }
                        _ => {}
                    }
                }
            }
            _ => {}
        }
    }
}
