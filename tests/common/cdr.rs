//! A reader of the log's messages written for the tests, independently of
//! npd's: it takes each channel's `ros2msg` schema from the file and walks
//! the CDR bytes by it (plain CDR, little endian, primitives aligned to
//! their size from the body's start), into JSON values named as in the
//! schema. It knows the types the log uses, no more.

#![allow(dead_code)]

use std::collections::BTreeMap;

use serde_json::{Map, Value, json};

/// A schema's types: the main one under `""`, each nested one by name.
pub struct Schema {
    types: BTreeMap<String, Vec<(String, String)>>,
}

impl Schema {
    /// Parses a `ros2msg` schema: fields `type name`, constants
    /// (`type NAME=value`) and comments skipped, nested types after a line
    /// of `=` and `MSG: pkg/Type`.
    pub fn parse(text: &str) -> Schema {
        let mut types = BTreeMap::new();
        let mut name = String::new();
        let mut fields = Vec::new();
        for line in text.lines() {
            let line = line.split('#').next().unwrap().trim();
            if line.starts_with("====") {
                types.insert(std::mem::take(&mut name), std::mem::take(&mut fields));
            } else if let Some(n) = line.strip_prefix("MSG: ") {
                name = n.trim().to_owned();
            } else if !line.is_empty() && !line.contains('=') {
                let mut parts = line.split_whitespace();
                let (t, f) = (parts.next().unwrap(), parts.next().unwrap());
                fields.push((t.to_owned(), f.to_owned()));
            }
        }
        types.insert(name, fields);
        Schema { types }
    }

    /// The field names of a type (`""`: the main one).
    pub fn fields(&self, ty: &str) -> Vec<String> {
        self.types[ty].iter().map(|(_, f)| f.clone()).collect()
    }

    /// Decodes a message of the main type.
    pub fn decode(&self, data: &[u8]) -> Value {
        assert_eq!(&data[..2], &[0, 1], "CDR little endian");
        let mut c = Cursor {
            b: &data[4..],
            at: 0,
        };
        let v = self.value(&mut c, "");
        assert!(c.b.len() - c.at < 4, "{} bytes left over", c.b.len() - c.at);
        v
    }

    fn value(&self, c: &mut Cursor, ty: &str) -> Value {
        let fields = self
            .types
            .get(ty)
            .or_else(|| self.types.get(&ty.replace("/msg/", "/")))
            .unwrap_or_else(|| panic!("type {ty:?} is not in the schema"));
        let mut m = Map::new();
        for (t, f) in fields {
            let v = match t.strip_suffix("[]") {
                Some(elem) => {
                    let n = c.uint(4) as usize;
                    Value::Array((0..n).map(|_| self.field(c, elem)).collect())
                }
                None => self.field(c, t),
            };
            m.insert(f.clone(), v);
        }
        Value::Object(m)
    }

    fn field(&self, c: &mut Cursor, t: &str) -> Value {
        match t {
            "bool" => json!(c.uint(1) != 0),
            "uint8" | "byte" => json!(c.uint(1)),
            "uint32" => json!(c.uint(4)),
            "int32" => json!(c.uint(4) as u32 as i32),
            "uint64" => json!(c.uint(8)),
            "int64" => json!(c.uint(8) as i64),
            "float64" => json!(f64::from_bits(c.uint(8))),
            "string" => {
                let n = c.uint(4) as usize;
                let s = &c.b[c.at..c.at + n];
                c.at += n;
                assert_eq!(s.last(), Some(&0), "a string ends with its NUL");
                json!(std::str::from_utf8(&s[..n - 1]).unwrap())
            }
            nested => self.value(c, nested),
        }
    }
}

struct Cursor<'a> {
    b: &'a [u8],
    at: usize,
}

impl Cursor<'_> {
    /// An unsigned little-endian integer of `size` bytes, aligned.
    fn uint(&mut self, size: usize) -> u64 {
        self.at = self.at.div_ceil(size) * size;
        let mut v = 0u64;
        for (i, b) in self.b[self.at..self.at + size].iter().enumerate() {
            v |= u64::from(*b) << (8 * i);
        }
        self.at += size;
        v
    }
}

/// Every message of an MCAP log as (topic, log time, value), in file order,
/// decoded by each channel's schema.
pub fn messages(bytes: &[u8]) -> Vec<(String, u64, Value)> {
    let mut schemas: BTreeMap<u16, Schema> = BTreeMap::new();
    let mut out = Vec::new();
    for m in mcap::MessageStream::new(bytes).unwrap() {
        let m = m.unwrap();
        let s = schemas.entry(m.channel.id).or_insert_with(|| {
            let schema = m
                .channel
                .schema
                .as_ref()
                .expect("every channel has a schema");
            assert_eq!(schema.encoding, "ros2msg");
            assert_eq!(m.channel.message_encoding, "cdr");
            Schema::parse(std::str::from_utf8(&schema.data).unwrap())
        });
        out.push((m.channel.topic.clone(), m.log_time, s.decode(&m.data)));
    }
    out
}
