// Run the console page's script (static/index.html) under Node with a minimal DOM, push it one
// status (a "status" Server-Sent Event, as /api/events sends), and print what it shows: the link pill and which elements
// are marked stale. Used by test_link_state.py (no browser needed).
//   node render_page.js INDEX_HTML STATUS_JSON
"use strict";
const fs = require("fs");
const vm = require("vm");

const html = fs.readFileSync(process.argv[2], "utf8");
const status = JSON.parse(process.argv[3]);
const script = html.split("<script>")[1].split("</script>")[0];

function element(id, classes = "") {
  const set = new Set(classes.split(/\s+/).filter(Boolean));
  const el = {id, textContent: "", title: "", dataset: {}, style: {}, value: "0.15", width: 800, height: 400};
  el.classList = {
    add: c => set.add(c),
    remove: c => set.delete(c),
    contains: c => set.has(c),
    toggle: (c, on) => { on = on === undefined ? !set.has(c) : !!on; on ? set.add(c) : set.delete(c); return on; },
  };
  Object.defineProperty(el, "className", {
    get: () => [...set].join(" "),
    set: v => { set.clear(); String(v).split(/\s+/).filter(Boolean).forEach(c => set.add(c)); },
  });
  const noop = () => {};
  el.getContext = () => new Proxy({}, {get: (t, k) => (k in t ? t[k] : noop), set: (t, k, v) => ((t[k] = v), true)});
  el.getBoundingClientRect = () => ({left: 0, top: 0, width: 1, height: 1});
  return el;
}

// the page's elements that carry a class, as written in the HTML (for querySelectorAll(".x"))
const byId = {}, classed = [];
for (const m of html.matchAll(/<\w+([^>]*)>/g)) {
  const id = (m[1].match(/\bid="([^"]*)"/) || [])[1], cls = (m[1].match(/\bclass="([^"]*)"/) || [])[1];
  if (!id && !cls) continue;
  const el = element(id || "", cls || "");
  if (id) byId[id] = el;
  if (cls) classed.push(el);
}
const document = {
  getElementById: id => byId[id] || (byId[id] = element(id)),
  querySelectorAll: sel => classed.filter(el => sel.startsWith(".") && el.classList.contains(sel.slice(1).split("[")[0])),
};
class EventSource {  // the page's push channel: records its listeners, to be fed below
  constructor(url) { this.url = url; this.listeners = {}; this.readyState = 1; EventSource.last = this; }
  addEventListener(kind, fn) { this.listeners[kind] = fn; }
}
EventSource.CLOSED = 2;
const context = vm.createContext({
  EventSource,
  document,
  location: {search: "?token=t"},
  navigator: {},
  URLSearchParams,
  console,
  setInterval: () => 0,
  setTimeout: () => 0,
  addEventListener: () => {},
  fetch: async url => (url.startsWith("/api/status")
    ? {ok: true, json: async () => status}
    : {ok: false, json: async () => ({error: "not here"})}),
});
vm.runInContext(script, context);
if (!EventSource.last.url.startsWith("/api/events?token=")) throw new Error("no event stream: " + EventSource.last.url);
EventSource.last.listeners.status({data: JSON.stringify(status)});
Promise.resolve().then(() => {
  const live = classed.filter(el => el.classList.contains("live"));
  console.log(JSON.stringify({
    conn: byId.conn.textContent,
    conn_class: byId.conn.className,
    conn_title: byId.conn.title,
    live: live.length,
    stale: live.filter(el => el.classList.contains("stale")).map(el => el.id || "header"),
    mode: byId.mode.textContent,
  }));
});
