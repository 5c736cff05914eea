// The stock Foxglove WebSocket client, used as a viewer would use it: FoxgloveClient from
// @foxglove/ws-protocol on a `ws` socket offering FoxgloveClient.SUPPORTED_SUBPROTOCOL
// ("foxglove.websocket.v1"), subscribing to every channel the server advertises.
//   node client.mjs ws://127.0.0.1:PORT [LIMIT_S]
// Prints one JSON object when the server closes the connection (or after LIMIT_S seconds):
// {subprotocol, serverInfo, channels, messages: [[topic, log time ns, sha1 of payload]], errors, closed}
import { createHash } from "node:crypto";
import wsProtocol from "@foxglove/ws-protocol";
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;

const url = process.argv[2];
const limitS = Number(process.argv[3] ?? 60);
const ws = new WebSocket(url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
const client = new FoxgloveClient({ ws });
const subs = new Map();
const out = { subprotocol: null, serverInfo: null, channels: [], messages: [], errors: [], closed: null };

client.on("open", () => {
  out.subprotocol = ws.protocol;
  process.stderr.write(`open ${ws.protocol}\n`);
});
client.on("serverInfo", (info) => { out.serverInfo = info; });
client.on("advertise", (channels) => {
  for (const ch of channels) {
    out.channels.push(ch);
    subs.set(client.subscribe(ch.id), ch);
  }
  process.stderr.write(`subscribed ${subs.size}\n`);
});
client.on("message", ({ subscriptionId, timestamp, data }) => {
  const ch = subs.get(subscriptionId);
  const bytes = new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
  out.messages.push([ch ? ch.topic : null, timestamp.toString(), createHash("sha1").update(bytes).digest("hex")]);
});
client.on("error", (err) => { out.errors.push(String(err?.message ?? err)); });
client.on("close", (event) => finish(`close ${event?.code ?? ""}`));
const timer = setTimeout(() => finish("timeout"), limitS * 1000);

let finished = false;
function finish(reason) {  // once: "close" may come again (or the timer) before the write is flushed
  if (finished) return;
  finished = true;
  clearTimeout(timer);
  out.closed = reason;
  process.stdout.write(JSON.stringify(out), () => process.exit(0));
}
