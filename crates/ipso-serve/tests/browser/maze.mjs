// Browser test of `ipso serve`, driving Debian's Chromium through chromedriver's WebDriver
// protocol with Node's own fetch (no npm packages): load the page, place the obstacle on the
// policy's route by clicking its cell, run Policy and IPSO, wait for both, check the outcomes
// the page shows, measure Run -> first animated step, save a screenshot.
// Usage: node maze.mjs URL WEBDRIVER_URL SCREENSHOT_PNG PROFILE_DIR
import { writeFileSync } from "node:fs";

const [url, driver, shot, profile] = process.argv.slice(2);
const call = async (method, path, body) => {
  const r = await fetch(driver + path, { method, headers: { "Content-Type": "application/json" }, body: body && JSON.stringify(body) });
  const j = await r.json();
  if (!r.ok) throw new Error(`${method} ${path}: ${JSON.stringify(j.value)}`);
  return j.value;
};
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
const fail = (msg) => { console.error("FAIL: " + msg); process.exitCode = 1; };

const session = await call("POST", "/session", { capabilities: { alwaysMatch: {
  browserName: "chrome",
  "goog:chromeOptions": { binary: "/usr/bin/chromium", args: [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--disable-background-networking",
    "--disable-component-update", "--disable-sync", "--no-first-run", "--window-size=1280,1000",
    "--user-data-dir=" + profile] } } } });
const S = "/session/" + session.sessionId;
const js = (script, args = []) => call("POST", S + "/execute/sync", { script, args });
const el = async (css) => {
  const v = await call("POST", S + "/element", { using: "css selector", value: css });
  const id = v && (v["element-6066-11e4-a52e-4f735466cecf"] || v.ELEMENT);
  if (!id) throw new Error("no element " + css + ": " + JSON.stringify(v));
  return id;
};
const click = async (css) => call("POST", S + "/element/" + (await el(css)) + "/click", {});
const waitFor = async (script, ms, what) => {
  const t0 = Date.now();
  while (Date.now() - t0 < ms) { if (await js(script)) return Date.now() - t0; await sleep(20); }
  throw new Error("timed out waiting for " + what);
};

try {
  await call("POST", S + "/url", { url });
  await waitFor("return document.body.dataset.ready === '1'", 10000, "the page to load");
  // The preset's obstacle cell (the demo's Figure-1 scene) lies on the policy's route from the
  // page's start to its goal: click its centre on the canvas.
  const cell = await js("return window.ipso.maze.preset.obstacles[0]");
  const at = await js(`const c = document.getElementById('maze'); const r = c.getBoundingClientRect();
    const s = Math.floor(Math.min(c.width / window.ipso.maze.cols, c.height / window.ipso.maze.rows));
    return [Math.round(r.left + (arguments[0][1] + 0.5) * s), Math.round(r.top + (arguments[0][0] + 0.5) * s)];`, [cell]);
  await call("POST", S + "/actions", { actions: [{ type: "pointer", id: "mouse", parameters: { pointerType: "mouse" }, actions: [
    { type: "pointerMove", x: at[0], y: at[1], origin: "viewport" }, { type: "pointerDown", button: 0 }, { type: "pointerUp", button: 0 }] }] });
  const obstacles = await js("return JSON.stringify(window.ipso.obstacles)");
  if (obstacles !== JSON.stringify([cell])) fail("the click placed obstacles " + obstacles + ", not " + JSON.stringify([cell]));
  // Show CEM's elites, then one Run of Policy and IPSO from the same start (they are computed
  // one after the other and streamed as they go).
  await click("#show-elites");
  await click("#run-policy-ipso");
  await waitFor("return window.ipso.stepsDrawn > 0", 10000, "the first step");
  const first = await js("return window.ipso.firstStepMs");
  await waitFor("const r = window.ipso.runs; return !window.ipso.running && ['policy', 'ipso'].every((m) => r[m] && (r[m].end || r[m].error))", 120000, "both runs' ends");
  const perMethod = await js("const r = window.ipso.runs; return [r.policy.firstStepMs, r.ipso.firstStepMs]");
  const shown = await js("return document.querySelector('#results').innerText");
  console.log("page shows:\n" + shown);
  console.log(`time from Run to the first animated maze step: ${first.toFixed(0)} ms ` +
    `(Policy's first step ${perMethod[0].toFixed(0)} ms, IPSO's ${perMethod[1].toFixed(0)} ms: its first call plans)`);
  if (!(first <= 500)) fail("the first step appeared later than 0.5 s after Run");
  if (!/Policy\s+failed \(obstacle\)/.test(shown)) fail("Policy's outcome is not 'failed (obstacle)'");
  if (!/IPSO\s+reached the goal/.test(shown)) fail("IPSO's outcome is not 'reached the goal'");
  if (!(await js("return window.ipso.elites.length > 0"))) fail("no CEM elites drawn");
  writeFileSync(shot, Buffer.from(await call("GET", S + "/screenshot"), "base64"));
  // The PushT view: load its scene, run the policy (up to 300 steps) and read the row it shows.
  await click("#tab-pusht");
  await waitFor("return document.body.dataset.pushtReady === '1'", 10000, "the PushT scene");
  await click('#pusht-runs button[data-methods="policy"]');
  await waitFor("const r = window.ipsoPushT.runs.policy; return !window.ipsoPushT.running && r && (r.end || r.error)", 120000, "the PushT policy run's end");
  const row = await js("return document.querySelector('#pusht-results').innerText");
  console.log("PushT view shows:\n" + row);
  if (!/Policy\s+(reached the goal|failed \()[^\n]*\d+ % \(\d+ %\)/.test(row)) fail("the PushT row shows no outcome and coverage");
  if (!(await js("return window.ipsoPushT.runs.policy.trail.length > 1"))) fail("no PushT states drawn");
  if (process.env.IPSO_PUSHT_SHOT) writeFileSync(process.env.IPSO_PUSHT_SHOT, Buffer.from(await call("GET", S + "/screenshot"), "base64"));
} catch (e) { fail(e.message); }
finally { await call("DELETE", S).catch(() => {}); }
