//! A walk over the top-level records of an MCAP file, finished or not, that
//! tells a torn end (a crash) from damage inside the file.
//!
//! The framing (opcode, u64 length, body) is read here, one record at a
//! time from a reader (a file is never held whole in memory: only the
//! record being read, a chunk at most); each record is parsed by the mcap
//! crate, and each chunk is decompressed and checked against its CRC whole
//! by the crate's sans-io reader before any of its records is handed out. A
//! damaged chunk is reported and the walk goes on with the next record, so
//! a caller can both refuse it (`read_log`) and skip it (`recover`).
//!
//! Knows MCAP framing only: depends on nothing else in the crate (not even
//! the format), and the reader, the tail and recovery depend on it.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};

use mcap::McapError;
use mcap::records::Record;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

/// Opcode of a chunk record.
const OP_CHUNK: u8 = 0x06;
/// Opcode of the data end record.
const OP_DATA_END: u8 = 0x0F;
/// Opcode of the footer record.
const OP_FOOTER: u8 = 0x02;
/// No record inside a chunk of ours comes near this; a damaged length field
/// must not make the reader allocate what it claims.
const RECORD_LIMIT: usize = 256 << 20;

/// One step of the walk.
pub(crate) enum Item {
    /// A top-level record other than a chunk, parsed.
    Record(Record<'static>),
    /// A chunk (numbered from 1) and its records, or why they cannot be read.
    Chunk {
        number: u64,
        start_ns: u64,
        end_ns: u64,
        records: Result<Vec<Record<'static>>, McapError>,
    },
    /// A complete top-level record whose content is bad (an attachment CRC, …).
    Bad(McapError),
    /// The file ends inside a record, or with the placeholder header of a
    /// chunk its writer never finished: what a crash leaves.
    TornEnd,
}

/// Walks the records read from `src` (which starts at a record, after the
/// file's magic), of which `len` bytes are there, up to the end of the data
/// section or to the torn end of an unfinished file. Yields an I/O error
/// once and ends if the reader fails.
pub(crate) struct Walk<R> {
    src: R,
    len: u64,
    offset: u64,
    chunks: u64,
    done: bool,
    /// The record being read (reused: the largest record's size at most).
    buf: Vec<u8>,
}

impl<R: Read> Walk<R> {
    /// From the first record of `src`, of which `len` bytes can be read.
    pub(crate) fn new(src: R, len: u64) -> Walk<R> {
        Walk {
            src,
            len,
            offset: 0,
            chunks: 0,
            done: false,
            buf: Vec::new(),
        }
    }

    /// Bytes of `src` before the next record: after the last one handed out.
    pub(crate) fn offset(&self) -> u64 {
        self.offset
    }

    fn step(&mut self) -> std::io::Result<Option<Item>> {
        let rest = self.len.saturating_sub(self.offset);
        if rest == 0 {
            return Ok(None);
        }
        if rest < 9 {
            return Ok(Some(Item::TornEnd));
        }
        let mut head = [0u8; 9];
        self.src.read_exact(&mut head)?;
        let op = head[0];
        let len = u64::from_le_bytes(head[1..9].try_into().expect("8 bytes"));
        if len == u64::MAX || len > rest - 9 {
            return Ok(Some(Item::TornEnd));
        }
        if op == OP_DATA_END || op == OP_FOOTER {
            self.offset += 9 + len;
            return Ok(None);
        }
        // A length that passed the check above is within the file.
        self.buf.clear();
        self.buf.extend_from_slice(&head);
        let body_len = usize::try_from(len).map_err(std::io::Error::other)?;
        self.buf.resize(9 + body_len, 0);
        self.src.read_exact(&mut self.buf[9..])?;
        self.offset += 9 + len;
        let body = &self.buf[9..];
        if op == OP_CHUNK {
            self.chunks += 1;
            let (start_ns, end_ns) = if body.len() >= 16 {
                (
                    u64::from_le_bytes(body[0..8].try_into().expect("8 bytes")),
                    u64::from_le_bytes(body[8..16].try_into().expect("8 bytes")),
                )
            } else {
                (0, 0)
            };
            return Ok(Some(Item::Chunk {
                number: self.chunks,
                start_ns,
                end_ns,
                records: chunk_records(&self.buf),
            }));
        }
        Ok(Some(match mcap::parse_record(op, body) {
            Ok(r) => Item::Record(r.into_owned()),
            Err(e) => Item::Bad(e),
        }))
    }
}

impl<R: Read> Iterator for Walk<R> {
    type Item = std::io::Result<Item>;

    fn next(&mut self) -> Option<std::io::Result<Item>> {
        if self.done {
            return None;
        }
        let item = self.step();
        match &item {
            Ok(Some(Item::TornEnd)) | Ok(None) | Err(_) => self.done = true,
            Ok(Some(_)) => {}
        }
        item.transpose()
    }
}

/// Whether `bytes` end with the MCAP magic (a file its writer finished).
pub(crate) fn is_finished(bytes: &[u8]) -> bool {
    bytes.len() >= 16 && &bytes[bytes.len() - 8..] == mcap::MAGIC
}

/// An MCAP file opened for a walk: whether it is finished (ends with the
/// magic), and a buffered reader at its first record.
pub(crate) struct Opened {
    /// It ends with the MCAP magic (its writer finished it).
    pub(crate) finished: bool,
    /// The walk over its records.
    pub(crate) walk: Walk<std::io::BufReader<File>>,
}

/// Opens `file` for a walk. `Ok(None)`: it does not start with the MCAP magic.
pub(crate) fn open(mut file: File) -> std::io::Result<Option<Opened>> {
    let len = file.metadata()?.len();
    let magic = mcap::MAGIC.len() as u64;
    if len < magic {
        return Ok(None);
    }
    let mut head = [0u8; 8];
    file.read_exact(&mut head)?;
    if head != *mcap::MAGIC {
        return Ok(None);
    }
    let finished = len >= 2 * magic && {
        let mut tail = [0u8; 8];
        file.seek(SeekFrom::Start(len - magic))?;
        file.read_exact(&mut tail)?;
        tail == *mcap::MAGIC
    };
    file.seek(SeekFrom::Start(magic))?;
    Ok(Some(Opened {
        finished,
        walk: Walk::new(
            std::io::BufReader::with_capacity(1 << 16, file),
            len - magic,
        ),
    }))
}

/// The records of one whole chunk record (opcode and length included),
/// after its CRC is checked.
fn chunk_records(record: &[u8]) -> Result<Vec<Record<'static>>, McapError> {
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_prevalidate_chunk_crcs(true)
            .with_record_length_limit(RECORD_LIMIT),
    );
    let mut input = record;
    let mut out = Vec::new();
    while let Some(event) = reader.next_event() {
        match event? {
            LinearReadEvent::ReadRequest(n) => {
                let k = n.min(input.len());
                reader.insert(k).copy_from_slice(&input[..k]);
                reader.notify_read(k);
                input = &input[k..];
            }
            LinearReadEvent::Record { data, opcode } => {
                out.push(mcap::parse_record(opcode, data)?.into_owned());
            }
        }
    }
    Ok(out)
}
