// Broken copies of a good npd-rt log, each with one fault a viewer shows,
// for the viewer check's self-test: the check must fail on each of them (in
// one of the checks it `breaks`), so a passing check means something.
import { readFileSync, writeFileSync } from "node:fs";
import { McapStreamReader, McapWriter } from "@mcap/core";
import { decompress } from "fzstd";

export const VARIANTS = [
  {
    name: "type-list",
    what: "a JSON type list in /torque's schema (what Studio rejected before)",
    breaks: ["problems", "plots"],
    schema: (topic, schema) => {
      if (topic !== "/torque") return schema;
      const s = JSON.parse(schema);
      const field = "kp" in s.properties ? "kp" : Object.keys(s.properties)[0];
      s.properties[field] = { type: [s.properties[field].type, "null"] };
      return JSON.stringify(s);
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
    what: "every /tf message replaced by the first one (an arm that never moves in 3D)",
    breaks: ["3D"],
    data: (topic, data, firstOfTopic) => (topic === "/tf" ? firstOfTopic : data),
  },
  {
    name: "torn",
    what: "the last 30 % of the file cut off (a writer that died; Studio 1.48 falls back to reading it unindexed, Lichtblick refuses it)",
    breaks: ["opens", "problems"],
    tear: 0.7,
  },
];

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
