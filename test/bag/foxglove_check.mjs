// Independent check of an MCAP bag with Foxglove's own libraries (@mcap/core, @foxglove/rosmsg,
// @foxglove/rosmsg2-serialization): indexed read with CRC validation, decode every message.
import { readFile } from "node:fs/promises";
import { McapIndexedReader, McapStreamReader } from "@mcap/core";
import { parse } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";

const path = process.argv[2];
const buf = await readFile(path);
const readable = {
  size: async () => BigInt(buf.length),
  read: async (offset, length) => buf.subarray(Number(offset), Number(offset + length)),
};
const reader = await McapIndexedReader.Initialize({ readable });
console.log("profile", reader.header.profile, "schemas", reader.schemasById.size, "channels", reader.channelsById.size,
            "chunks", reader.chunkIndexes.length, "messages", String(reader.statistics?.messageCount));
const readers = new Map();
for (const [id, ch] of reader.channelsById) {
  const schema = reader.schemasById.get(ch.schemaId);
  if (schema.encoding !== "ros2msg" || ch.messageEncoding !== "cdr") throw new Error("encoding " + schema.encoding);
  const defs = parse(new TextDecoder().decode(schema.data), { ros2: true });
  readers.set(id, new MessageReader(defs));
  if (!ch.metadata.get("offered_qos_profiles")) throw new Error("no offered_qos_profiles on " + ch.topic);
}
let n = 0; const counts = {};
let last;
for await (const msg of reader.readMessages({ validateCrcs: true })) {
  last = readers.get(msg.channelId).readMessage(msg.data);
  const topic = reader.channelsById.get(msg.channelId).topic;
  counts[topic] = (counts[topic] ?? 0) + 1; n++;
}
// and the streaming reader (what reads a file front to back) with CRC validation
const stream = new McapStreamReader({ validateCrcs: true });
stream.append(buf);
let records = 0, rec;
while ((rec = stream.nextRecord()) != undefined) records++;
console.log("decoded", n, "stream records", records, "done", stream.done());
console.log(JSON.stringify(counts));
