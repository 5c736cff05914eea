// A bench log read by the stock TypeScript MCAP stack Foxglove and Lichtblick build on: @mcap/core's
// McapIndexedReader (the summary, chunk indexes, seeking) and McapStreamReader (a file read front to
// back, as for a non-seekable source), @mcap/support's decompression (zstd/lz4 WASM) and protobuf
// schema loading (protobufjs from the FileDescriptorSet, as the viewers decode protobuf channels),
// and ajv for the JSON channels' jsonschema (draft 2020-12, as the bench declares them).
//   node read_mcap.mjs LOG.mcap
// Prints one JSON object: {profile, library, statistics, streamed, topics: {topic: {schema,
// schemaEncoding, messageEncoding, count, sha1, decodeErrors, invalid, firstError, first}},
// metadata: [names], attachments: [names]}. `sha1` hashes the topic's payloads in log-time order.
import { createHash } from "node:crypto";
import { open, readFile } from "node:fs/promises";
import { McapIndexedReader, McapStreamReader } from "@mcap/core";
import { FileHandleReadable } from "@mcap/nodejs";
import { loadDecompressHandlers, protobufFromBinaryDescriptor } from "@mcap/support";
import Ajv2020 from "ajv/dist/2020.js";

const path = process.argv[2];
const decompressHandlers = await loadDecompressHandlers();
const handle = await open(path, "r");
const reader = await McapIndexedReader.Initialize({ readable: new FileHandleReadable(handle), decompressHandlers });
const ajv = new Ajv2020({ strict: false, allErrors: false });
const decoders = new Map();

function decoderFor(channel) {
  if (decoders.has(channel.id)) return decoders.get(channel.id);
  const schema = reader.schemasById.get(channel.schemaId);
  let decode;
  if (channel.messageEncoding === "protobuf") {
    const type = protobufFromBinaryDescriptor(schema.data).lookupType(schema.name);
    decode = (data) => ({ value: type.toObject(type.decode(data), { longs: String, bytes: String }), invalid: null });
  } else if (channel.messageEncoding === "json") {
    const validate = schema && schema.encoding === "jsonschema"
      ? ajv.compile(JSON.parse(new TextDecoder().decode(schema.data))) : null;
    decode = (data) => {
      const value = JSON.parse(new TextDecoder().decode(data));
      const invalid = validate && !validate(value) ? ajv.errorsText(validate.errors) : null;
      return { value, invalid };
    };
  } else {
    decode = () => ({ value: null, invalid: `message encoding ${channel.messageEncoding} not decoded here` });
  }
  decoders.set(channel.id, decode);
  return decode;
}

const topics = {};
for await (const msg of reader.readMessages()) {
  const channel = reader.channelsById.get(msg.channelId);
  const schema = reader.schemasById.get(channel.schemaId);
  const t = (topics[channel.topic] ??= {
    schema: schema?.name ?? null, schemaEncoding: schema?.encoding ?? null,
    messageEncoding: channel.messageEncoding, count: 0, hash: createHash("sha1"),
    decodeErrors: 0, invalid: 0, firstError: null, first: null,
  });
  t.count += 1;
  t.hash.update(msg.data);
  try {
    const { value, invalid } = decoderFor(channel)(msg.data);
    if (t.first === null && channel.messageEncoding === "json") t.first = value;
    if (invalid) {
      t.invalid += 1;
      t.firstError ??= invalid;
    }
  } catch (err) {
    t.decodeErrors += 1;
    t.firstError ??= String(err?.message ?? err);
  }
}
for (const t of Object.values(topics)) {
  t.sha1 = t.hash.digest("hex");
  delete t.hash;
}
const metadata = [];
for await (const m of reader.readMetadata()) metadata.push(m.name);
const attachments = [];
for await (const a of reader.readAttachments()) attachments.push(a.name);

// front to back, as a viewer reads a stream it cannot seek
const stream = new McapStreamReader({ decompressHandlers, validateCrcs: true });
stream.append(new Uint8Array(await readFile(path)));
let streamed = 0;
for (let rec; (rec = stream.nextRecord()) !== undefined;) {
  if (rec.type === "Message") streamed += 1;
}
await handle.close();

const stats = reader.statistics;
process.stdout.write(JSON.stringify({
  profile: reader.header.profile, library: reader.header.library, streamed, streamDone: stream.done(),
  statistics: stats ? { messageCount: String(stats.messageCount), channelCount: stats.channelCount,
    attachmentCount: stats.attachmentCount, metadataCount: stats.metadataCount, chunkCount: stats.chunkCount } : null,
  topics, metadata, attachments,
}));
