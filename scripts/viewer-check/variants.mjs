// Broken copies of a good npd-rt log, each with one fault a viewer shows,
// for the viewer check's self-test: the check must fail on each of them (in
// one of the checks it `breaks`), so a passing check means something.
// Also the reading of a log: its records (@mcap/core's streaming reader) and
// its messages, decoded by the file's own schemas (format 2: CDR by ros2msg
// schemas, with @foxglove/rosmsg and @foxglove/rosmsg2-serialization, the
// parser and reader Foxglove itself uses).
import { readFileSync, writeFileSync } from "node:fs";
import { McapStreamReader, McapWriter } from "@mcap/core";
import { parse } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";
import { decompress } from "fzstd";

/// The line between a ros2msg schema's own definition and each nested type.
const SEPARATOR = "=".repeat(80);

export const VARIANTS = [
  {
    name: "missing-type",
    what: "/joint_states' schema without its nested std_msgs/Header (a ros2msg schema the viewer cannot resolve)",
    breaks: ["problems", "topics", "3D"],
    schema: (topic, schema) => {
      if (topic !== "/joint_states") return schema;
      const header = new RegExp(`${SEPARATOR}\\nMSG: std_msgs/(?:msg/)?Header\\n[^=]*`);
      if (!header.test(schema)) throw new Error("/joint_states' schema has no std_msgs/Header to drop");
      return schema.replace(header, "");
    },
  },
  {
    name: "unknown-type",
    what: "an unknown field type in /npd/step's schema (float65[] kp)",
    breaks: ["problems", "topics", "plots"],
    schema: (topic, schema) => {
      if (topic !== "/npd/step") return schema;
      if (!/^float64\[\] kp\b/m.test(schema)) throw new Error("/npd/step's schema has no float64[] kp");
      return schema.replace(/^float64\[\] kp\b/m, "float65[] kp");
    },
  },
  {
    name: "epoch",
    what: "one message at log time 0 (a timeline that starts in 1970)",
    breaks: ["duration", "plots", "problems"],
    logTime: (t, first) => (first ? 0n : t),
  },
  {
    name: "wall-clock",
    what: "log time squeezed 50x (lockstep stamped with wall-clock time)",
    breaks: ["duration"],
    logTime: (t, _first, t0) => t0 + (t - t0) / 50n,
  },
  {
    name: "still",
    what: "every message that poses the arm (/joint_states, and /tf if the log has it) replaced by its topic's first (an arm that never moves in 3D)",
    breaks: ["3D"],
    data: (topic, data, firstOfTopic) => (ARM_TOPICS.has(topic) ? firstOfTopic : data),
  },
  {
    name: "torn",
    what: "the last 30 % of the file cut off (a writer that died; Studio 1.48 falls back to reading it unindexed, Lichtblick refuses it)",
    breaks: ["opens", "problems"],
    tear: 0.7,
  },
];

/// The topics whose messages pose the arm in a 3D panel.
const ARM_TOPICS = new Set(["/joint_states", "/tf"]);

class FileWritable {
  constructor() {
    this.parts = [];
    this.size = 0n;
  }
  async write(buffer) {
    this.parts.push(Buffer.from(buffer));
    this.size += BigInt(buffer.byteLength);
  }
  position() {
    return this.size;
  }
}

/// Every record of a log, read in file order with @mcap/core's streaming
/// reader (not the indexed reader the viewer uses).
export function readLog(bytes) {
  const reader = new McapStreamReader({
    decompressHandlers: { zstd: (data, size) => decompress(data, new Uint8Array(Number(size))) },
  });
  reader.append(bytes);
  const log = { schemas: new Map(), channels: new Map(), messages: [], metadata: [] };
  for (let record; (record = reader.nextRecord()); ) {
    if (record.type === "Header") log.header = record;
    else if (record.type === "Schema") log.schemas.set(record.id, record);
    else if (record.type === "Channel") log.channels.set(record.id, record);
    else if (record.type === "Message") log.messages.push(record);
    else if (record.type === "Metadata") log.metadata.push(record);
  }
  return log;
}

/// A decoder of `log`'s messages: message record -> object, by the schema
/// of its channel. CDR with a ros2msg schema is read by Foxglove's own
/// parser and reader (uint64/int64 come as BigInt, float64[] as
/// Float64Array); every byte of a message must be read. A schema that does
/// not parse, or a message that does not read, throws with its topic.
export function decoderOf(log) {
  const readers = new Map();
  const readerOf = (channelId) => {
    if (!readers.has(channelId)) {
      const c = log.channels.get(channelId);
      const s = log.schemas.get(c?.schemaId);
      if (!c || !s) throw new Error(`channel ${channelId}: no channel or schema`);
      if (c.messageEncoding !== "cdr" || s.encoding !== "ros2msg") {
        throw new Error(`${c.topic}: message encoding ${c.messageEncoding} with a ${s.encoding} schema, not cdr with ros2msg`);
      }
      try {
        readers.set(channelId, { topic: c.topic, reader: new MessageReader(parse(new TextDecoder().decode(s.data), { ros2: true })) });
      } catch (err) {
        throw new Error(`${c.topic}: schema ${s.name} does not parse: ${err.message ?? err}`);
      }
    }
    return readers.get(channelId);
  };
  return (m) => {
    const { topic, reader } = readerOf(m.channelId);
    let msg;
    try {
      msg = reader.readMessage(m.data);
    } catch (err) {
      throw new Error(`${topic}: a message at ${m.logTime} does not read: ${err.message ?? err}`);
    }
    if (reader.lastReadHadTrailingBytes()) {
      throw new Error(`${topic}: a message at ${m.logTime} has ${m.data.length - reader.lastReadByteLength()} bytes after its fields`);
    }
    return msg;
  };
}

/// Reads `input`, applies `variant`, writes `output`.
export async function writeVariant(input, output, variant) {
  const bytes = readFileSync(input);
  if (variant.tear) {
    writeFileSync(output, bytes.subarray(0, Math.floor(bytes.length * variant.tear)));
    return;
  }
  const { header, schemas, channels, messages, metadata } = readLog(bytes);
  const out = new FileWritable();
  const writer = new McapWriter({ writable: out, chunkSize: 256 * 1024 });
  await writer.start({ profile: header?.profile ?? "", library: "npd-rt viewer check (broken copy)" });
  const schemaIds = new Map();
  const channelIds = new Map();
  for (const c of channels.values()) {
    const s = schemas.get(c.schemaId);
    let data = new TextDecoder().decode(s.data);
    if (variant.schema) data = variant.schema(c.topic, data);
    if (!schemaIds.has(s.id)) {
      schemaIds.set(
        s.id,
        await writer.registerSchema({ name: s.name, encoding: s.encoding, data: new TextEncoder().encode(data) }),
      );
    }
    channelIds.set(
      c.id,
      await writer.registerChannel({
        topic: c.topic,
        schemaId: schemaIds.get(s.id),
        messageEncoding: c.messageEncoding,
        metadata: c.metadata,
      }),
    );
  }
  const t0 = messages.reduce((m, r) => (r.logTime < m ? r.logTime : m), messages[0].logTime);
  const firsts = new Map();
  for (const [i, m] of messages.entries()) {
    const logTime = variant.logTime ? variant.logTime(m.logTime, i === 0, t0) : m.logTime;
    if (!firsts.has(m.channelId)) firsts.set(m.channelId, m.data);
    const data = variant.data
      ? variant.data(channels.get(m.channelId).topic, m.data, firsts.get(m.channelId))
      : m.data;
    await writer.addMessage({ ...m, channelId: channelIds.get(m.channelId), logTime, data });
  }
  for (const m of metadata) await writer.addMetadata({ name: m.name, metadata: m.metadata });
  await writer.end();
  writeFileSync(output, Buffer.concat(out.parts));
}
