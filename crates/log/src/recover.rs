//! Rebuilds a finished, indexed log from an unfinished one (a recorder that
//! was killed leaves a file without its summary, footer and end magic, and
//! with a torn last chunk; viewers refuse it).
//!
//! Every complete chunk is decompressed, checked against its CRC and its
//! messages are written again, in file order and with their log times, into
//! a new file with the options of [`crate::write::McapLog`]; metadata and
//! attachments are copied. What cannot be read is skipped and named in the
//! [`Recovery`]; nothing is skipped silently. The new file carries an
//! `npd-recovery` metadata record saying what was done.
//!
//! ```no_run
//! # fn main() -> Result<(), npd_log::error::LogError> {
//! use std::path::Path;
//! let r = npd_log::recover::recover(Path::new("run.unfinished.mcap"), Path::new("run.mcap"))?;
//! println!("{} steps in {} chunks; skipped: {:?}", r.states, r.chunks, r.skipped);
//! # Ok(()) }
//! ```
//!
//! Depends on the format, the error type, the record walk of
//! `scan` and the write options of [`crate::write`]; the reader
//! and the writer never depend on it.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use mcap::records::{Channel, MessageHeader, Metadata, Record};
use mcap::{Attachment, McapError};
use serde::Serialize;

use crate::error::LogError;
use crate::format::{RECOVERY_METADATA_NAME, TOPIC_STEP, meta, v1, v2};
use crate::scan::{self, Item};
use crate::write::{CHUNK_BYTES, ZSTD_LEVEL, write_options};

/// What [`recover`] did.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Recovery {
    /// The unfinished file.
    pub input: PathBuf,
    /// The rebuilt log.
    pub output: PathBuf,
    /// Complete chunks read and rewritten.
    pub chunks: u64,
    /// Messages written.
    pub messages: u64,
    /// `/joint_state` messages (steps) written.
    pub states: u64,
    /// Attachments copied.
    pub attachments: u64,
    /// The file ended inside a record (the torn chunk of a crash): what it
    /// held was lost.
    pub torn_end: bool,
    /// Damage found and skipped, one sentence each (a chunk whose CRC or
    /// compression fails, an attachment whose CRC fails, …).
    pub skipped: Vec<String>,
}

struct SchemaDef {
    name: String,
    encoding: String,
    data: Vec<u8>,
}

struct Rebuild {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    schemas: HashMap<u16, SchemaDef>,
    channels: HashMap<u16, Channel>,
    registered_schemas: BTreeSet<u16>,
    registered_channels: BTreeSet<u16>,
}

impl Rebuild {
    fn mc(&self) -> impl FnOnce(McapError) -> LogError + use<> {
        let path = self.path.clone();
        move |source| LogError::Mcap { path, source }
    }

    fn learn(&mut self, rec: &Record<'_>) {
        match rec {
            Record::Schema { header, data } => {
                self.schemas.entry(header.id).or_insert_with(|| SchemaDef {
                    name: header.name.clone(),
                    encoding: header.encoding.clone(),
                    data: data.to_vec(),
                });
            }
            Record::Channel(c) => {
                self.channels.entry(c.id).or_insert_with(|| c.clone());
            }
            _ => {}
        }
    }

    /// Registers a channel (and its schema) with its first message, so that
    /// no chunk of the new file lacks messages.
    fn ensure_channel(&mut self, id: u16) -> Result<bool, LogError> {
        if self.registered_channels.contains(&id) {
            return Ok(true);
        }
        let Some(ch) = self.channels.get(&id).cloned() else {
            return Ok(false);
        };
        if ch.schema_id != 0 && !self.registered_schemas.contains(&ch.schema_id) {
            let Some(s) = self.schemas.get(&ch.schema_id) else {
                return Ok(false);
            };
            let (name, enc, data) = (s.name.clone(), s.encoding.clone(), s.data.clone());
            let e = self.mc();
            self.writer
                .add_schema_with_id(ch.schema_id, &name, &enc, &data)
                .map_err(e)?;
            self.registered_schemas.insert(ch.schema_id);
        }
        let e = self.mc();
        self.writer
            .add_channel_with_id(
                id,
                ch.schema_id,
                &ch.topic,
                &ch.message_encoding,
                &ch.metadata,
            )
            .map_err(e)?;
        self.registered_channels.insert(id);
        Ok(true)
    }

    fn message(
        &mut self,
        header: &MessageHeader,
        data: &[u8],
        r: &mut Recovery,
    ) -> Result<(), LogError> {
        if !self.ensure_channel(header.channel_id)? {
            r.skipped.push(format!(
                "a message on channel {} that the file never defines",
                header.channel_id
            ));
            return Ok(());
        }
        let e = self.mc();
        self.writer
            .write_to_known_channel(header, data)
            .map_err(e)?;
        r.messages += 1;
        let topic = &self.channels[&header.channel_id].topic;
        if topic == TOPIC_STEP || topic == v2::TOPIC_STATE || topic == v1::TOPIC_STATE {
            r.states += 1;
        }
        Ok(())
    }
}

/// Whether the file at `path` is MCAP (`None`: it does not start with the
/// magic) and, if so, finished; reads its first and last 8 bytes only.
pub fn finished_file(path: &Path) -> Result<Option<bool>, LogError> {
    let io = |source| LogError::Io {
        path: path.to_owned(),
        source,
    };
    let file = File::open(path).map_err(io)?;
    Ok(scan::open(file).map_err(io)?.map(|o| o.finished))
}

/// Rewrites every readable chunk of `input` into a finished, indexed MCAP
/// at `output` (which must be another file). Fails only when `input` is not
/// MCAP at all or a file cannot be read or written; damage inside is
/// skipped and listed in [`Recovery::skipped`].
///
/// The log is written beside `output` and renamed onto it when it is
/// complete: a failed recovery leaves `output` as it was, and an `output`
/// that is another name of `input` (a hard link) cannot truncate the input
/// it is reading.
pub fn recover(input: &Path, output: &Path) -> Result<Recovery, LogError> {
    recover_if(input, output, |_| true).map(|r| r.expect("kept whatever it holds"))
}

/// [`recover`], keeping the rebuilt log only when `keep` says so of what
/// was recovered: otherwise `output` is left as it was and `None` comes
/// back. An `output` that is a symlink is written through (its target is
/// replaced); one that is not a regular file is refused.
pub fn recover_if(
    input: &Path,
    output: &Path,
    keep: impl FnOnce(&Recovery) -> bool,
) -> Result<Option<Recovery>, LogError> {
    let target = write_target(output)?;
    if same_file(input, &target) {
        return Err(LogError::Io {
            path: output.to_owned(),
            source: std::io::Error::other("is the input itself"),
        });
    }
    let partial = partial_path(&target);
    let result = rebuild(input, output, &partial).and_then(|r| {
        if !keep(&r) {
            return Ok(None);
        }
        std::fs::rename(&partial, &target)
            .map(|()| Some(r))
            .map_err(|source| LogError::Io {
                path: output.to_owned(),
                source,
            })
    });
    if !matches!(result, Ok(Some(_))) {
        let _ = std::fs::remove_file(&partial);
    }
    result
}

/// The same file by any name: a path, a symlink or a hard link (the same
/// device and inode).
pub fn same_file(a: &Path, b: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (std::fs::metadata(a), std::fs::metadata(b)) {
        (Ok(x), Ok(y)) => (x.dev(), x.ino()) == (y.dev(), y.ino()),
        _ => false,
    }
}

/// Where `output`'s bytes go: itself when new or a regular file, the file a
/// symlink points at; an existing file that is not a regular one (a
/// directory, a device) is refused.
fn write_target(output: &Path) -> Result<PathBuf, LogError> {
    let io = |source| LogError::Io {
        path: output.to_owned(),
        source,
    };
    match std::fs::metadata(output) {
        Err(_) => Ok(output.to_owned()),
        Ok(m) if m.is_file() => output.canonicalize().map_err(io),
        Ok(_) => Err(io(std::io::Error::other("not a regular file"))),
    }
}

/// `DIR/.NAME.partial`, where [`recover`] writes before the rename.
fn partial_path(output: &Path) -> PathBuf {
    let name = output.file_name().unwrap_or_default().to_string_lossy();
    output.with_file_name(format!(".{name}.partial"))
}

fn rebuild(input: &Path, output: &Path, partial: &Path) -> Result<Recovery, LogError> {
    let iio = |source| LogError::Io {
        path: input.to_owned(),
        source,
    };
    let file = File::open(input).map_err(iio)?;
    let Some(opened) = scan::open(file).map_err(iio)? else {
        return Err(LogError::Mcap {
            path: input.to_owned(),
            source: McapError::BadMagic,
        });
    };
    let mut rb = Rebuild::create(output, partial)?;
    let mut r = Recovery {
        input: input.to_owned(),
        output: output.to_owned(),
        ..Recovery::default()
    };
    for item in opened.walk {
        rb.item(item.map_err(iio)?, &mut r)?;
    }
    rb.finish(&r)?;
    Ok(r)
}

impl Rebuild {
    /// Writes into `file`, and names `output` in errors.
    fn create(output: &Path, file: &Path) -> Result<Rebuild, LogError> {
        let file = File::create(file).map_err(|source| LogError::Io {
            path: output.to_owned(),
            source,
        })?;
        let writer = write_options(CHUNK_BYTES, ZSTD_LEVEL)
            .create(BufWriter::new(file))
            .map_err(|source| LogError::Mcap {
                path: output.to_owned(),
                source,
            })?;
        Ok(Rebuild {
            path: output.to_owned(),
            writer,
            schemas: HashMap::new(),
            channels: HashMap::new(),
            registered_schemas: BTreeSet::new(),
            registered_channels: BTreeSet::new(),
        })
    }

    /// Rewrites one top-level item of the walk, or names what it skipped.
    fn item(&mut self, item: Item, r: &mut Recovery) -> Result<(), LogError> {
        match item {
            Item::TornEnd => r.torn_end = true,
            Item::Bad(e) => r
                .skipped
                .push(format!("a record after chunk {}: {e}", r.chunks)),
            Item::Chunk {
                number,
                start_ns,
                end_ns,
                records,
            } => match records {
                Ok(records) => {
                    r.chunks += 1;
                    for rec in &records {
                        self.learn(rec);
                    }
                    for rec in records {
                        if let Record::Message { header, data } = rec {
                            self.message(&header, &data, r)?;
                        }
                    }
                }
                Err(e) => r.skipped.push(format!(
                    "chunk {number} (log time {start_ns}..{end_ns} ns): {e}"
                )),
            },
            Item::Record(rec) => self.record(rec, r)?,
        }
        Ok(())
    }

    /// A top-level record outside the chunks.
    fn record(&mut self, rec: Record<'_>, r: &mut Recovery) -> Result<(), LogError> {
        match rec {
            rec @ (Record::Schema { .. } | Record::Channel(_)) => self.learn(&rec),
            Record::Message { header, data } => self.message(&header, &data, r)?,
            Record::Metadata(m) if m.name != RECOVERY_METADATA_NAME => {
                let e = self.mc();
                self.writer.write_metadata(&m).map_err(e)?;
            }
            Record::Attachment { header, data, .. } => {
                let e = self.mc();
                self.writer
                    .attach(&Attachment {
                        log_time: header.log_time,
                        create_time: header.create_time,
                        name: header.name,
                        media_type: header.media_type,
                        data,
                    })
                    .map_err(e)?;
                r.attachments += 1;
            }
            _ => {}
        }
        Ok(())
    }

    /// Writes the recovery note, the summary and the footer.
    fn finish(mut self, r: &Recovery) -> Result<(), LogError> {
        use meta::recovery as key;
        let note = BTreeMap::from([
            (key::SOURCE.to_owned(), r.input.display().to_string()),
            (key::CHUNKS.to_owned(), r.chunks.to_string()),
            (key::STEPS.to_owned(), r.states.to_string()),
            (key::TORN_END.to_owned(), r.torn_end.to_string()),
            (key::SKIPPED.to_owned(), r.skipped.join("; ")),
            (key::PROGRAM.to_owned(), "npd recover".to_owned()),
            (
                key::VERSION.to_owned(),
                env!("CARGO_PKG_VERSION").to_owned(),
            ),
        ]);
        let e = self.mc();
        self.writer
            .write_metadata(&Metadata {
                name: RECOVERY_METADATA_NAME.into(),
                metadata: note,
            })
            .map_err(e)?;
        let e = self.mc();
        self.writer.finish().map_err(e)?;
        let mut inner = self.writer.into_inner();
        inner.flush().map_err(|source| LogError::Io {
            path: self.path.clone(),
            source,
        })
    }
}
