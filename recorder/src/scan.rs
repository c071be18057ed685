//! A walk over the top-level records of an MCAP file, finished or not, that
//! tells a torn end (a crash) from damage inside the file.
//!
//! The framing (opcode, u64 length, body) is read here; each record is
//! parsed by the mcap crate, and each chunk is decompressed and checked
//! against its CRC whole by the crate's sans-io reader before any of its
//! records is handed out. A damaged chunk is reported and the walk goes on
//! with the next record, so a caller can both refuse it (`read_log`) and
//! skip it (`recover`).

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
pub(crate) enum Item<'a> {
    /// A top-level record other than a chunk, parsed.
    Record(Record<'a>),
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

/// Walks the records of `bytes` (which start with the MCAP magic) up to the
/// end of the data section, or to the torn end of an unfinished file.
pub(crate) struct Walk<'a> {
    bytes: &'a [u8],
    offset: usize,
    chunks: u64,
    done: bool,
}

impl<'a> Walk<'a> {
    /// From the first record of a file (after its magic).
    pub(crate) fn new(bytes: &'a [u8]) -> Walk<'a> {
        Walk::at(bytes, mcap::MAGIC.len())
    }

    /// From a record that starts at `offset` of `bytes`.
    pub(crate) fn at(bytes: &'a [u8], offset: usize) -> Walk<'a> {
        Walk {
            bytes,
            offset,
            chunks: 0,
            done: false,
        }
    }

    /// Where the next record starts: after the last one handed out.
    pub(crate) fn offset(&self) -> usize {
        self.offset
    }
}

impl<'a> Iterator for Walk<'a> {
    type Item = Item<'a>;

    fn next(&mut self) -> Option<Item<'a>> {
        if self.done {
            return None;
        }
        let rest = &self.bytes[self.offset.min(self.bytes.len())..];
        if rest.is_empty() {
            self.done = true;
            return None;
        }
        if rest.len() < 9 {
            self.done = true;
            return Some(Item::TornEnd);
        }
        let op = rest[0];
        let len = u64::from_le_bytes(rest[1..9].try_into().expect("8 bytes"));
        if len == u64::MAX || len > (rest.len() - 9) as u64 {
            self.done = true;
            return Some(Item::TornEnd);
        }
        let end = 9 + len as usize;
        let record = &rest[..end];
        let body = &rest[9..end];
        self.offset += end;
        if op == OP_DATA_END || op == OP_FOOTER {
            self.done = true;
            return None;
        }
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
            return Some(Item::Chunk {
                number: self.chunks,
                start_ns,
                end_ns,
                records: chunk_records(record),
            });
        }
        Some(match mcap::parse_record(op, body) {
            Ok(r) => Item::Record(r),
            Err(e) => Item::Bad(e),
        })
    }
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
