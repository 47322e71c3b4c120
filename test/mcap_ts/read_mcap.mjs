// Read one .mcap file with the MCAP TypeScript library (as Foxglove does) and print what it
// holds as JSON: profile, per topic its schema, encodings, channel metadata keys, message count
// and the MD5 of its message bytes in file order, its first and last messages decoded with
// Foxglove's ros2msg parser and CDR deserializer, and the Metadata record names.
import { readFileSync } from 'node:fs';
import { createHash } from 'node:crypto';
import { McapStreamReader } from '@mcap/core';
import { loadDecompressHandlers } from '@mcap/support';
import { parse } from '@foxglove/rosmsg';
import { MessageReader } from '@foxglove/rosmsg2-serialization';

const path = process.argv[2];
const reader = new McapStreamReader({ decompressHandlers: await loadDecompressHandlers(),
                                      validateCrcs: true });
reader.append(new Uint8Array(readFileSync(path)));
const out = { profile: null, topics: {}, metadata: [], footer: false };
const schemas = new Map();
const channels = new Map();
const hashes = new Map();
const readers = new Map();  // schema id -> Foxglove's CDR deserializer for its ros2msg text
for (let record; (record = reader.nextRecord()) !== undefined;) {
  switch (record.type) {
    case 'Header': out.profile = record.profile; break;
    case 'Schema': schemas.set(record.id, record); break;
    case 'Channel': channels.set(record.id, record); break;
    case 'Metadata': out.metadata.push(record.name); break;
    case 'Footer': out.footer = true; break;
    case 'Message': {
      const channel = channels.get(record.channelId);
      const schema = schemas.get(channel.schemaId);
      const topic = out.topics[channel.topic] ??= {
        schema: schema.name, schema_encoding: schema.encoding,
        message_encoding: channel.messageEncoding,
        metadata: [...channel.metadata.keys()].sort(), count: 0 };
      topic.count += 1;
      if (!readers.has(schema.id)) {
        readers.set(schema.id, new MessageReader(parse(new TextDecoder().decode(schema.data),
                                                       { ros2: true })));
      }
      const message = readers.get(schema.id).readMessage(record.data);
      topic.last = JSON.parse(JSON.stringify(message, (k, v) =>
        typeof v === 'bigint' ? Number(v) : ArrayBuffer.isView(v) ? Array.from(v) : v));
      topic.first ??= topic.last;
      if (!hashes.has(channel.topic)) hashes.set(channel.topic, createHash('md5'));
      hashes.get(channel.topic).update(record.data);
      break;
    }
    default: break;
  }
}
for (const [topic, hash] of hashes) out.topics[topic].md5 = hash.digest('hex');
if (!reader.done()) { console.error('incomplete MCAP file'); process.exit(1); }
console.log(JSON.stringify(out));
