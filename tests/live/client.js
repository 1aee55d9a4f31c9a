// An independent client of the Foxglove WebSocket protocol for tests/live/test_live.py: @foxglove/ws-protocol's
// FoxgloveClient over the `ws` package, nothing of ours. It connects to URL, subscribes to the TOPICS as they are
// advertised, decodes every message by its advertised encoding (JSON: JSON.parse; CDR: @foxglove/cdr's reader,
// driven by the channel's ros2msg schema text), and when the server closes (or after TIMEOUT_S) prints one JSON
// report on stdout: the server's capabilities, and per topic the channel, the count, the first and last log
// times (ns, as strings), decode failures and the last decoded message.
//
//   node client.js ws://127.0.0.1:PORT TIMEOUT_S /live/scene /state/arm_shape ...
"use strict";

const { FoxgloveClient } = require("@foxglove/ws-protocol");
const { CdrReader } = require("@foxglove/cdr");
const WebSocket = require("ws");

const [url, timeoutText, ...topics] = process.argv.slice(2);
const report = { url, capabilities: null, advertised: [], topics: {}, errors: [] };
const bySubscription = new Map();
// The foxglove-sdk server (0.30) accepts only the subprotocol's new name, foxglove.sdk.v1; this client package
// (0.8.0) names the same wire protocol foxglove.websocket.v1. Offer both: the server picks the one it speaks.
const SUBPROTOCOLS = ["foxglove.sdk.v1", FoxgloveClient.SUPPORTED_SUBPROTOCOL];

// One ros2msg field line: "float64[4] quaternion  # comment" -> {type, name, length (fixed), sequence}.
function parseSchema(text) {
  const fields = [];
  for (const raw of text.split("\n")) {
    const line = raw.replace(/#.*/, "").trim();
    if (!line) continue;
    const [type, name] = line.split(/\s+/);
    const m = /^(\w+)(\[(\d*)\])?$/.exec(type);
    if (!m) throw new Error(`unsupported field ${line}`);
    fields.push({ base: m[1], name, sequence: m[2] !== undefined && m[3] === "", length: m[3] ? Number(m[3]) : 1 });
  }
  return fields;
}

const READ = {
  float64: (r) => r.float64(),
  float32: (r) => r.float32(),
  int64: (r) => Number(r.int64()),
  uint64: (r) => Number(r.uint64()),
  int32: (r) => r.int32(),
  uint32: (r) => r.uint32(),
  uint8: (r) => r.uint8(),
  int8: (r) => r.int8(),
  bool: (r) => r.uint8() !== 0,
  string: (r) => r.string(),
};

function decodeCdr(fields, data) {
  const reader = new CdrReader(data);
  const out = {};
  for (const f of fields) {
    const read = READ[f.base];
    if (!read) throw new Error(`unsupported type ${f.base}`);
    const n = f.sequence ? reader.sequenceLength() : f.length;
    const values = [];
    for (let i = 0; i < n; i++) values.push(read(reader));
    out[f.name] = f.sequence || f.length > 1 ? values : values[0];
  }
  if (reader.decodedBytes !== data.byteLength) throw new Error(`${data.byteLength - reader.decodedBytes} bytes left`);
  return out;
}

function decoderFor(channel) {
  if (channel.encoding === "json") return (bytes) => JSON.parse(new TextDecoder().decode(bytes));
  if (channel.encoding === "cdr" && channel.schemaEncoding === "ros2msg") {
    const fields = parseSchema(channel.schema);
    return (bytes) => decodeCdr(fields, bytes);
  }
  return null; // protobuf channels (foxglove.Log, PoseInFrame): counted, not decoded here
}

function finish() {
  process.stdout.write(JSON.stringify(report, (k, v) => (typeof v === "bigint" ? v.toString() : v)) + "\n");
  process.exit(0);
}

const client = new FoxgloveClient({ ws: new WebSocket(url, SUBPROTOCOLS) });
client.on("serverInfo", (info) => { report.capabilities = info.capabilities; });
client.on("error", (err) => { report.errors.push(String(err && err.message ? err.message : err)); });
client.on("close", () => finish());
client.on("advertise", (channels) => {
  for (const channel of channels) {
    report.advertised.push(channel.topic);
    if (!topics.includes(channel.topic) || report.topics[channel.topic]) continue;
    const entry = { channel: { ...channel, schema: channel.schema.slice(0, 2000) }, count: 0, first: null,
                    last: null, decodeErrors: 0, firstError: null, lastMessage: null,
                    entityIds: {} };
    report.topics[channel.topic] = entry;
    bySubscription.set(client.subscribe(channel.id), { entry, decode: decoderFor(channel) });
  }
});
client.on("message", ({ subscriptionId, timestamp, data }) => {
  const sub = bySubscription.get(subscriptionId);
  if (!sub) return;
  const { entry, decode } = sub;
  entry.count += 1;
  if (entry.first === null) entry.first = timestamp;
  entry.last = timestamp;
  if (!decode) return;
  try {
    const bytes = new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
    entry.lastMessage = decode(bytes);
    for (const e of (entry.lastMessage && entry.lastMessage.entities) || []) entry.entityIds[e.id] = (entry.entityIds[e.id] || 0) + 1;
  } catch (err) {
    entry.decodeErrors += 1;
    if (entry.firstError === null) entry.firstError = String(err);
  }
});
setTimeout(finish, Number(timeoutText) * 1000);
