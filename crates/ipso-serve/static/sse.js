// Shared by both views: the page's client id (one run at a time per id) and a reader of a
// run's server-sent event stream from a fetch response (EventSource cannot POST).
"use strict";

const clientId = (crypto.randomUUID ? crypto.randomUUID() : "c" + String(Math.random()).slice(2));

// Read `resp`'s body as server-sent events, calling onEvent(name, data) for each as it arrives.
async function readEvents(resp, onEvent) {
  const reader = resp.body.getReader(); const dec = new TextDecoder(); let buf = "";
  for (;;) {
    const { value, done } = await reader.read(); if (done) break;
    buf += dec.decode(value, { stream: true });
    let cut;
    while ((cut = buf.indexOf("\n\n")) >= 0) {
      const block = buf.slice(0, cut); buf = buf.slice(cut + 2);
      let name = "message", data = "";
      for (const line of block.split("\n")) {
        if (line.startsWith("event:")) name = line.slice(6).trim();
        else if (line.startsWith("data:")) data += line.slice(5).trim();
      }
      if (data) onEvent(name, JSON.parse(data));
    }
  }
}

// POST `body` to `url` and stream its events; returns an error message or null.
async function streamRun(url, body, signal, onEvent) {
  const resp = await fetch(url, {
    method: "POST", headers: { "Content-Type": "application/json" }, signal, body: JSON.stringify(body),
  });
  if (!resp.ok) { const e = await resp.json().catch(() => ({ error: resp.statusText })); return e.error; }
  await readEvents(resp, onEvent);
  return null;
}

// Show one view (maze or pusht) and mark its tab.
function showView(name) {
  for (const v of ["maze", "pusht"]) {
    document.getElementById("view-" + v).hidden = v !== name;
    document.getElementById("tab-" + v).classList.toggle("active", v === name);
  }
  window.dispatchEvent(new CustomEvent("ipso-view", { detail: name }));
}
document.getElementById("tab-maze").addEventListener("click", () => showView("maze"));
document.getElementById("tab-pusht").addEventListener("click", () => showView("pusht"));
