// The PushT view: draws a reset seed's scene, lets the obstacle disc be dragged, posts a run
// and draws each method's rollout from the states the server streams (agent, block, coverage).
"use strict";

(() => {
  const COLORS = { policy: "#d62728", ipso: "#2ca02c" };
  const NAMES = { policy: "Policy", ipso: "IPSO" };
  const canvas = document.getElementById("pusht");
  const ctx = canvas.getContext("2d");
  const ui = (id) => document.getElementById(id);
  const pt = { scene: null, obstacle: null, runs: {}, order: [], current: null, abort: null, running: false, drag: false };
  window.ipsoPushT = pt; // read by tests

  const scale = () => canvas.width / pt.scene.world_size;
  const say = (text) => { ui("pusht-message").textContent = text; };
  const hasObstacle = () => ui("pusht-has-obstacle").checked && pt.obstacle;

  function poly(boxes, fill, stroke) {
    const k = scale();
    for (const b of boxes) {
      ctx.beginPath(); b.forEach((p, i) => { if (i === 0) ctx.moveTo(p[0] * k, p[1] * k); else ctx.lineTo(p[0] * k, p[1] * k); });
      ctx.closePath(); if (fill) { ctx.fillStyle = fill; ctx.fill(); } if (stroke) { ctx.strokeStyle = stroke; ctx.lineWidth = 1.5; ctx.stroke(); }
    }
  }
  function disc(c, r, fill) { const k = scale(); ctx.fillStyle = fill; ctx.beginPath(); ctx.arc(c[0] * k, c[1] * k, r * k, 0, 7); ctx.fill(); }

  function draw() {
    const s = pt.scene; if (!s) return;
    const k = scale();
    ctx.fillStyle = "#ffffff"; ctx.fillRect(0, 0, canvas.width, canvas.height);
    poly(s.goal, "rgba(60, 180, 90, 0.35)", "#3c9a5a");
    if (hasObstacle()) disc(pt.obstacle.center, pt.obstacle.radius, "#8b1a1a");
    if (pt.order.length === 0) { poly(s.block, "rgba(120, 120, 140, 0.8)", "#555"); disc(s.agent, s.agent_radius, "#1f5fbf"); }
    for (const m of pt.order) {
      const run = pt.runs[m]; if (!run.last) continue;
      const live = m === pt.current;
      ctx.strokeStyle = COLORS[m]; ctx.lineWidth = 2; ctx.beginPath();
      run.trail.forEach((p, i) => { if (i === 0) ctx.moveTo(p[0] * k, p[1] * k); else ctx.lineTo(p[0] * k, p[1] * k); });
      ctx.stroke();
      ctx.globalAlpha = live ? 0.85 : 0.4;
      poly(run.last.block, "rgba(120, 120, 140, 0.8)", COLORS[m]);
      disc(run.last.agent, s.agent_radius, COLORS[m]);
      ctx.globalAlpha = 1;
    }
  }

  function outcome(run) {
    if (run.error) return "error: " + run.error;
    if (!run.end) return "running…";
    if (run.end.success) return "reached the goal";
    return "failed (" + (run.end.reason || "?") + (run.end.contact ? ", " + run.end.contact : "") + ")";
  }

  function renderResults() {
    const body = ui("pusht-results"); body.textContent = "";
    for (const m of pt.order) {
      const run = pt.runs[m]; const tr = document.createElement("tr"); tr.id = "pusht-result-" + m;
      const planned = run.calls.filter((c) => c.planned);
      const planS = planned.reduce((a, c) => a + c.wall_s, 0);
      const cov = run.end ? run.end.final_coverage : run.coverage;
      const maxCov = run.end ? run.end.max_coverage : run.maxCoverage;
      const cells = [NAMES[m], outcome(run), String(run.end ? run.end.steps : run.steps),
        run.calls.length + " (" + planned.length + ")",
        (100 * cov).toFixed(0) + " % (" + (100 * maxCov).toFixed(0) + " %)",
        run.calls.length ? planS.toFixed(1) + " s" : ""];
      cells.forEach((text, i) => {
        const td = document.createElement("td"); td.textContent = text;
        if (i === 1) td.className = "outcome " + (run.end ? (run.end.success ? "ok" : "fail") : "");
        tr.appendChild(td);
      });
      body.appendChild(tr);
    }
  }

  function onEvent(name, data) {
    const run = data.method ? pt.runs[data.method] : null;
    if (name === "begin") { pt.current = data.method; run.last = { agent: data.agent, block: data.block }; run.trail = [data.agent]; run.coverage = data.coverage; }
    else if (name === "step") {
      run.last = data; run.trail.push(data.agent); run.steps = data.index;
      run.coverage = data.coverage; run.maxCoverage = Math.max(run.maxCoverage, data.coverage);
    } else if (name === "call") run.calls.push(data);
    else if (name === "end") run.end = data;
    else if (name === "error") { if (run) run.error = data.message; say(data.message); }
    draw(); renderResults();
  }

  function setRunning(on) {
    pt.running = on;
    document.querySelectorAll("#pusht-runs button[data-methods]").forEach((b) => { b.disabled = on; });
    ui("pusht-cancel").disabled = !on;
  }

  async function run(methods) {
    if (pt.running || !pt.scene) return;
    say("");
    for (const m of methods) pt.runs[m] = { last: null, trail: [], calls: [], steps: 0, coverage: 0, maxCoverage: 0, end: null, error: null };
    pt.order = Object.keys(NAMES).filter((m) => pt.runs[m]);
    setRunning(true); draw(); renderResults();
    pt.abort = new AbortController();
    try {
      const body = { client: clientId, seed: pt.scene.seed, methods, obstacle: hasObstacle() ? pt.obstacle : null };
      const err = await streamRun("/api/pusht/run", body, pt.abort.signal, onEvent);
      if (err) say(err);
    } catch (e) { say(e.name === "AbortError" ? "cancelled" : String(e)); }
    finally { setRunning(false); pt.abort = null; pt.current = null; draw(); renderResults(); }
  }

  function clearRuns() { pt.runs = {}; pt.order = []; renderResults(); draw(); }

  async function load(seed) {
    const r = await fetch("/api/pusht?seed=" + encodeURIComponent(seed));
    const v = await r.json();
    if (!r.ok) { say(v.error); return; }
    pt.scene = v; pt.obstacle = v.obstacle ? { center: v.obstacle.center.slice(), radius: v.obstacle.radius } : { center: [256, 256], radius: 20 };
    say(""); clearRuns();
    document.body.dataset.pushtReady = "1";
  }

  function worldAt(ev) { const r = canvas.getBoundingClientRect(); const k = scale(); return [(ev.clientX - r.left) / k, (ev.clientY - r.top) / k]; }
  canvas.addEventListener("mousedown", (ev) => {
    if (!pt.scene || pt.running || !ui("pusht-has-obstacle").checked) return;
    pt.drag = true; pt.obstacle.center = worldAt(ev); clearRuns();
  });
  canvas.addEventListener("mousemove", (ev) => { if (pt.drag) { pt.obstacle.center = worldAt(ev); draw(); } });
  window.addEventListener("mouseup", () => { pt.drag = false; });

  ui("pusht-load").addEventListener("click", () => load(ui("pusht-seed").value || "0"));
  ui("pusht-seed").addEventListener("change", () => load(ui("pusht-seed").value || "0"));
  ui("pusht-protocol").addEventListener("click", () => load(pt.scene ? pt.scene.seed : 0));
  ui("pusht-has-obstacle").addEventListener("change", clearRuns);
  ui("pusht-cancel").addEventListener("click", () => { if (pt.abort) pt.abort.abort(); });
  document.querySelectorAll("#pusht-runs button[data-methods]").forEach((b) => b.addEventListener("click", () => run(b.dataset.methods.split(","))));
  window.addEventListener("ipso-view", (e) => { if (e.detail === "pusht" && !pt.scene) load(ui("pusht-seed").value || "0"); });
})();
