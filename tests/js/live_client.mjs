// A Foxglove live-view client built on the npm `@foxglove/ws-protocol` client (the one Foxglove
// Studio and Lichtblick grew out of), for tests/test_foxglove.py.
//
//   node live_client.mjs ws://127.0.0.1:PORT SECONDS
//
// Connects with the client's own subprotocol (`FoxgloveClient.SUPPORTED_SUBPROTOCOL`,
// `foxglove.websocket.v1`), subscribes to every channel the server advertises, listens for
// SECONDS and prints one JSON document on stdout: the negotiated subprotocol, the server info,
// every advertised channel (with its schema) and, per topic, the message count, the first and
// last log times and the first message (base64; the first 3 messages of the latched channels).
// Exits 1 on a protocol or connection error (the client's "error" event, a parse failure).
import wsProtocol from "@foxglove/ws-protocol"; // a CommonJS package: named exports via the default
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;

const [url, secondsArg] = process.argv.slice(2);
if (!url) {
  console.error("usage: node live_client.mjs ws://HOST:PORT [SECONDS]");
  process.exit(2);
}
const seconds = Number(secondsArg ?? "2");

const ws = new WebSocket(url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
const client = new FoxgloveClient({ ws });
const out = { subprotocol: null, serverInfo: null, channels: [], topics: {}, errors: [] };
const bySub = new Map();

const toB64 = (view) => Buffer.from(view.buffer, view.byteOffset, view.byteLength).toString("base64");
const latched = (topic) => topic === "/tf_static" || topic.endsWith(".info");

client.on("open", () => {
  out.subprotocol = ws.protocol;
  setTimeout(() => client.close(), seconds * 1000);
});
client.on("error", (e) => out.errors.push(String(e?.message ?? e)));
client.on("serverInfo", (info) => {
  out.serverInfo = { name: info.name, capabilities: info.capabilities };
});
client.on("advertise", (channels) => {
  for (const ch of channels) {
    out.channels.push({
      id: ch.id,
      topic: ch.topic,
      encoding: ch.encoding,
      schemaName: ch.schemaName,
      schemaEncoding: ch.schemaEncoding ?? null,
      schema: ch.schema,
    });
    bySub.set(client.subscribe(ch.id), ch.topic);
  }
});
client.on("message", ({ subscriptionId, timestamp, data }) => {
  const topic = bySub.get(subscriptionId) ?? `?${subscriptionId}`;
  const t = (out.topics[topic] ??= { count: 0, firstLogTime: null, lastLogTime: null, messages: [] });
  t.count += 1;
  const lt = timestamp.toString();
  t.firstLogTime ??= lt;
  t.lastLogTime = lt;
  if (t.messages.length < (latched(topic) ? 3 : 1)) {
    t.messages.push(toB64(data));
  }
});
client.on("close", () => {
  // Exit once the whole document is written (a pipe is written asynchronously).
  process.stdout.write(JSON.stringify(out) + "\n", () => process.exit(out.errors.length ? 1 : 0));
});
