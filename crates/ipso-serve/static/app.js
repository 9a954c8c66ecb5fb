// The maze page: draws the layout, takes clicks (start, goal, obstacles), posts a run and
// reads its server-sent events as they arrive, drawing each method's path step by step.
"use strict";

const COLORS = { policy: "#d62728", phr: "#ff7f0e", guided: "#9467bd", ipso: "#2ca02c" };
const NAMES = { policy: "Policy", phr: "PHR", guided: "Guided", ipso: "IPSO" };
const canvas = document.getElementById("maze");
const ctx = canvas.getContext("2d");

const state = {
  maze: null, start: null, goal: null, obstacles: [], runs: {}, order: [],
  abort: null, pressedAt: 0, firstStepMs: null, stepsDrawn: 0, running: false, elites: [],
};
window.ipso = state; // read by the browser test

function cellSize() { return Math.floor(Math.min(canvas.width / state.maze.cols, canvas.height / state.maze.rows)); }
function toXY(pos) { const s = cellSize(); return [(pos[1] + 0.5) * s, (pos[0] + 0.5) * s]; }
function key(c) { return c[0] + "," + c[1]; }
function isObstacle(c) { return state.obstacles.some((o) => key(o) === key(c)); }
function say(text) { document.getElementById("message").textContent = text; }

function draw() {
  const m = state.maze; if (!m) return;
  const s = cellSize();
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  for (let r = 0; r < m.rows; r++) for (let c = 0; c < m.cols; c++) {
    ctx.fillStyle = m.grid[r][c] === "#" ? "#3b3b3b" : "#ffffff";
    ctx.fillRect(c * s, r * s, s, s);
    ctx.strokeStyle = "#e4e4e4"; ctx.strokeRect(c * s, r * s, s, s);
  }
  for (const o of state.obstacles) { ctx.fillStyle = "#8b1a1a"; ctx.fillRect(o[1] * s + 2, o[0] * s + 2, s - 4, s - 4); }
  if (state.goal) { const [x, y] = toXY(state.goal); ctx.strokeStyle = "#1b9e3e"; ctx.lineWidth = 4; ctx.beginPath(); ctx.arc(x, y, s * 0.3, 0, 7); ctx.stroke(); }
  if (state.start) { const [x, y] = toXY(state.start); ctx.fillStyle = "#1f5fbf"; ctx.beginPath(); ctx.arc(x, y, s * 0.2, 0, 7); ctx.fill(); }
  if (document.getElementById("show-elites").checked) { // the last planned call's CEM elites
    ctx.globalAlpha = 0.35; ctx.lineWidth = 1.5;
    for (const e of state.elites) {
      ctx.strokeStyle = COLORS[e.method]; ctx.beginPath();
      e.path.forEach((p, j) => { const [x, y] = toXY(p); if (j === 0) ctx.moveTo(x, y); else ctx.lineTo(x, y); });
      ctx.stroke();
    }
    ctx.globalAlpha = 1;
  }
  state.order.forEach((method, i) => {
    const run = state.runs[method]; if (!run || run.path.length === 0) return;
    const off = (i - (state.order.length - 1) / 2) * 3; // side by side where paths overlap
    ctx.strokeStyle = COLORS[method]; ctx.lineWidth = 3; ctx.beginPath();
    run.path.forEach((p, j) => { const [x, y] = toXY(p); if (j === 0) ctx.moveTo(x + off, y + off); else ctx.lineTo(x + off, y + off); });
    ctx.stroke();
    for (const p of run.switches) { // controller calls in which the planner chose the actions
      const [x, y] = toXY(p); ctx.fillStyle = COLORS[method]; ctx.beginPath();
      ctx.moveTo(x + off, y + off - 7); ctx.lineTo(x + off + 7, y + off); ctx.lineTo(x + off, y + off + 7); ctx.lineTo(x + off - 7, y + off); ctx.closePath(); ctx.fill();
      ctx.strokeStyle = "#000"; ctx.lineWidth = 1; ctx.stroke();
    }
    if (run.end && !run.end.success) { const [x, y] = toXY(run.path[run.path.length - 1]); ctx.strokeStyle = COLORS[method]; ctx.lineWidth = 4; ctx.beginPath(); ctx.moveTo(x - 8, y - 8); ctx.lineTo(x + 8, y + 8); ctx.moveTo(x + 8, y - 8); ctx.lineTo(x - 8, y + 8); ctx.stroke(); }
  });
}

function outcomeText(end) { return end.success ? "reached the goal" : "failed (" + (end.reason || "?") + ")"; }

function renderResults() {
  const body = document.getElementById("results"); body.textContent = "";
  for (const method of state.order) {
    const run = state.runs[method]; const tr = document.createElement("tr"); tr.id = "result-" + method;
    const planned = run.calls.filter((c) => c.planned);
    const planS = planned.reduce((a, c) => a + c.wall_s, 0);
    const maxMs = run.calls.reduce((a, c) => Math.max(a, c.wall_s * 1000), 0);
    const cells = [
      '<span class="swatch" style="background:' + COLORS[method] + '"></span>' + NAMES[method],
      run.error ? "error: " + run.error : run.end ? outcomeText(run.end) : "running…",
      String(run.end ? run.end.steps : run.path.length - 1),
      run.calls.length + " (" + planned.length + ")",
      run.calls.length ? planS.toFixed(2) + " s (slowest call " + maxMs.toFixed(0) + " ms)" : "",
    ];
    cells.forEach((html, i) => { const td = document.createElement("td"); td.innerHTML = html; if (i === 1) { td.className = "outcome " + (run.end ? (run.end.success ? "ok" : "fail") : ""); } tr.appendChild(td); });
    body.appendChild(tr);
  }
  document.getElementById("timing").textContent = state.firstStepMs === null ? "" : "first step drawn " + state.firstStepMs.toFixed(0) + " ms after Run";
}

function setRunning(on) {
  state.running = on;
  document.querySelectorAll("#runs button").forEach((b) => { b.disabled = on; });
  document.getElementById("cancel").disabled = !on;
}

function onEvent(name, data) {
  const run = data.method ? state.runs[data.method] : null;
  if (name === "begin") { run.path = [data.start]; }
  else if (name === "step") {
    run.path.push(data.pos); state.stepsDrawn++;
    const ms = performance.now() - state.pressedAt;
    if (state.firstStepMs === null) state.firstStepMs = ms;
    if (run.firstStepMs === null) run.firstStepMs = ms;
  } else if (name === "call") {
    run.calls.push(data); if (data.planned) run.switches.push(data.pos);
    if (data.elites) state.elites = data.elites.map((path) => ({ method: data.method, path }));
  }
  else if (name === "end") { run.end = data; }
  else if (name === "error") { if (run) run.error = data.message; say(data.message); }
  draw(); renderResults();
}

async function startRun(methods) {
  if (state.running) return;
  if (!state.start || !state.goal) { say("set a start and a goal first"); return; }
  // Runs of other methods on this scene stay drawn; a scene change clears them all.
  say(""); state.firstStepMs = null; state.stepsDrawn = 0;
  for (const m of methods) state.runs[m] = { path: [], calls: [], switches: [], end: null, error: null, firstStepMs: null };
  state.order = Object.keys(NAMES).filter((m) => state.runs[m]);
  state.pressedAt = performance.now();
  setRunning(true); draw(); renderResults();
  state.abort = new AbortController(); state.elites = [];
  try {
    const body = { client: clientId, start: state.start, goal: state.goal, obstacles: state.obstacles, methods,
      elites: document.getElementById("show-elites").checked };
    const err = await streamRun("/api/maze/run", body, state.abort.signal, onEvent);
    if (err) say(err);
  } catch (e) { if (e.name !== "AbortError") say(String(e)); else say("cancelled"); }
  finally { setRunning(false); state.abort = null; renderResults(); }
}

canvas.addEventListener("click", (ev) => {
  if (!state.maze || state.running) return;
  const rect = canvas.getBoundingClientRect(); const s = cellSize();
  const c = [Math.floor((ev.clientY - rect.top) / s), Math.floor((ev.clientX - rect.left) / s)];
  if (c[0] >= state.maze.rows || c[1] >= state.maze.cols || state.maze.grid[c[0]][c[1]] === "#") { say("that is a wall"); return; }
  const tool = document.querySelector('input[name="tool"]:checked').value;
  say("");
  if (tool === "start") { state.start = c; state.obstacles = state.obstacles.filter((o) => key(o) !== key(c)); }
  else if (tool === "goal") { state.goal = c; state.obstacles = state.obstacles.filter((o) => key(o) !== key(c)); }
  else if (isObstacle(c)) { state.obstacles = state.obstacles.filter((o) => key(o) !== key(c)); }
  else if (state.start && key(c) === key(state.start) || state.goal && key(c) === key(state.goal)) { say("not on the start or the goal"); return; }
  else if (state.obstacles.length >= state.maze.limits.max_obstacles) { say("at most " + state.maze.limits.max_obstacles + " obstacles"); return; }
  else { state.obstacles.push(c); }
  state.runs = {}; state.order = []; state.elites = []; renderResults(); draw();
});

document.getElementById("preset").addEventListener("click", () => {
  const p = state.maze.preset; state.start = p.start; state.goal = p.goal; state.obstacles = p.obstacles.map((o) => o.slice());
  state.runs = {}; state.order = []; say(""); renderResults(); draw();
});
document.getElementById("clear").addEventListener("click", () => { state.obstacles = []; state.runs = {}; state.order = []; renderResults(); draw(); });
document.getElementById("show-elites").addEventListener("change", draw);
document.getElementById("cancel").addEventListener("click", () => { if (state.abort) state.abort.abort(); });
document.querySelectorAll("#runs button").forEach((b) => b.addEventListener("click", () => startRun(b.dataset.methods.split(","))));

fetch("/api/maze").then((r) => r.json()).then((m) => {
  state.maze = m; const s = Math.floor(Math.min(492 / m.cols, 420 / m.rows));
  canvas.width = s * m.cols; canvas.height = s * m.rows;
  state.start = m.preset.start; state.goal = m.preset.goal; draw();
  document.body.dataset.ready = "1";
});
