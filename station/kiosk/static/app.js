"use strict";
// shelfmate kiosk: polls /api/state and /api/view.jpg, sends commands with the CSRF token.
let csrf = "";
let role = "";
let lastSeq = 0;
let played = 0;
let soundOn = true;
let currentTask = null;
// The task the person last answered (Done / Can't): its buttons stay off until the
// server shows another task, so a late poll cannot offer the same task twice.
let answeredTask = null;
const audioQueue = [];
let audioBusy = false;

const $ = (id) => document.getElementById(id);

async function api(path, body, headers) {
  const opts = {
    method: "POST",
    credentials: "same-origin",
    headers: Object.assign({ "X-CSRF-Token": csrf }, headers || {}),
  };
  if (body instanceof Blob) {
    opts.body = body;
  } else if (body !== undefined) {
    opts.headers["Content-Type"] = "application/json";
    opts.body = JSON.stringify(body);
  }
  const r = await fetch(path, opts);
  if (r.status === 401) { window.location.href = "/login"; throw new Error("401"); }
  const data = await r.json().catch(() => ({}));
  if (!r.ok) throw new Error(typeof data.detail === "string" ? data.detail : "error " + r.status);
  return data;
}

async function init() {
  const r = await fetch("/api/session", { credentials: "same-origin" });
  if (!r.ok) { window.location.href = "/login"; return; }
  const s = await r.json();
  csrf = s.csrf;
  role = s.role;
  $("who").textContent = s.user + " (" + s.role + ")";
  document.body.classList.add("ready");
  played = -1;
  pollState();
  pollView();
}

// --- camera view ----------------------------------------------------------------
function pollView() {
  const img = $("view");
  const next = new Image();
  next.onload = () => { img.src = next.src; setTimeout(pollView, 200); };
  next.onerror = () => setTimeout(pollView, 1000);
  next.src = "/api/view.jpg?t=" + Date.now();
}

// --- state -------------------------------------------------------------------------
async function pollState() {
  try {
    const r = await fetch("/api/state", { credentials: "same-origin" });
    if (r.status === 401) { window.location.href = "/login"; return; }
    if (r.ok) render(await r.json());
  } catch (e) {
    $("status").textContent = "the station does not answer";
  }
  setTimeout(pollState, 300);
}

function render(s) {
  const status = s.stopped ? "STOPPED" : (s.tip ? s.tip + (s.feedback ? ": " + s.feedback : "") : "");
  $("status").textContent = s.running ? status : "the cell is not running";
  $("status").classList.toggle("alarm", s.stopped);
  // null: the arm's state cannot be read, which is not the same as "not moving"
  const unknown = s.arm_moving === null;
  $("arm").hidden = !(s.arm_moving || unknown);
  $("arm").textContent = unknown ? "ARM STATE UNKNOWN" : "ARM MOVING";
  $("arm").classList.toggle("alarm", unknown);
  renderDialogue(s.dialogue);
  renderStop(s);
  renderTask(s);
  renderPlan(s.plan);
  queueAudio(s.audio);
}

function renderDialogue(entries) {
  const ol = $("messages");
  let added = false;
  for (const e of entries) {
    if (e.seq <= lastSeq) continue;
    lastSeq = e.seq;
    const li = document.createElement("li");
    li.className = "msg " + (e.source === "robot" ? "robot" : "person") + " " + e.kind;
    const who = document.createElement("span");
    who.className = "who";
    who.textContent = e.source === "robot" ? (e.kind === "asked" ? "Robot asks" : "Robot")
      : (e.source === "speech" ? "You said" : "You typed");
    const text = document.createElement("span");
    text.className = "text";
    text.textContent = e.text;
    li.append(who, text);
    ol.appendChild(li);
    added = true;
  }
  if (added) ol.scrollTop = ol.scrollHeight;
}

function renderStop(s) {
  $("stopped").hidden = !s.stopped;
  $("stop").classList.toggle("latched", s.stopped);
  $("hazards").textContent = s.hazards.map((h) => h.message).join("; ");
  $("resume-sup").hidden = role !== "supervisor";
  $("resume-form").hidden = role === "supervisor";
}

function sameTask(a, b) {
  return !!a && !!b && a.kind === b.kind && a.box === b.box && a.since_s === b.since_s;
}

function renderTask(s) {
  const t = s.task;
  currentTask = sameTask(t, answeredTask) ? null : t;
  if (t) {
    $("task").textContent = (t.kind === "hold" ? "Hold box " : "Take box ") + t.box +
      (t.kind === "hold" ? " and keep holding it" : " off the shelf");
  } else {
    $("task").textContent = "Nothing for you now.";
  }
  $("task").classList.toggle("active", !!t);
  $("done").disabled = !currentTask;
  $("cant").disabled = !currentTask;
  const ol = $("steps");
  ol.replaceChildren();
  for (const p of s.person_steps) {
    const li = document.createElement("li");
    li.className = p.state;
    li.textContent = (p.action === "hold" ? "hold " : "take ") + "box " + p.box + " - " + p.state;
    ol.appendChild(li);
  }
}

// --- the Box Relations Graph (edge d -> b: d holds up b) -----------------------------
const SVGNS = "http://www.w3.org/2000/svg";
let lastPlanKey = "";

function renderPlan(plan) {
  const key = JSON.stringify(plan);
  if (key === lastPlanKey) return;
  lastPlanKey = key;
  const svg = $("brg");
  svg.replaceChildren();
  $("why").textContent = plan ? (plan.why || "") : "No plan yet.";
  if (!plan) return;
  const nodes = new Set();
  const role = {};
  for (const st of plan.steps) {
    nodes.add(st.box);
    if (st.action === "hold") role[st.box] = "support";
    else if (!(st.box in role)) role[st.box] = st.agent === "robot" ? "robot" : "person";
  }
  for (const [a, b] of plan.edges) { nodes.add(a); nodes.add(b); }
  const level = {};
  const below = {};
  for (const n of nodes) { level[n] = 0; below[n] = []; }
  for (const [a, b] of plan.edges) below[b].push(a);
  for (let i = 0; i < nodes.size; i++) {
    for (const [a, b] of plan.edges) level[b] = Math.max(level[b], level[a] + 1);
  }
  const rows = {};
  for (const n of nodes) (rows[level[n]] = rows[level[n]] || []).push(n);
  const nRows = Object.keys(rows).length || 1;
  const pos = {};
  const dy = Math.min(50, 140 / Math.max(1, nRows - 1 || 1));
  for (const [lv, ns] of Object.entries(rows)) {
    ns.sort((x, y) => x - y);
    ns.forEach((n, i) => {
      pos[n] = { x: (300 * (i + 1)) / (ns.length + 1), y: 150 - Number(lv) * dy };
    });
  }
  const defs = document.createElementNS(SVGNS, "defs");
  const marker = document.createElementNS(SVGNS, "marker");
  marker.setAttribute("id", "arrow");
  marker.setAttribute("viewBox", "0 0 10 10");
  marker.setAttribute("refX", "10"); marker.setAttribute("refY", "5");
  marker.setAttribute("markerWidth", "6"); marker.setAttribute("markerHeight", "6");
  marker.setAttribute("orient", "auto-start-reverse");
  const path = document.createElementNS(SVGNS, "path");
  path.setAttribute("d", "M 0 0 L 10 5 L 0 10 z");
  path.setAttribute("class", "arrowhead");
  marker.appendChild(path); defs.appendChild(marker); svg.appendChild(defs);
  const R = 14;
  for (const [a, b] of plan.edges) {
    const p = pos[a], q = pos[b];
    const len = Math.hypot(q.x - p.x, q.y - p.y) || 1;
    const ux = (q.x - p.x) / len, uy = (q.y - p.y) / len;
    const line = document.createElementNS(SVGNS, "line");
    line.setAttribute("x1", p.x + ux * R); line.setAttribute("y1", p.y + uy * R);
    line.setAttribute("x2", q.x - ux * (R + 2)); line.setAttribute("y2", q.y - uy * (R + 2));
    line.setAttribute("class", "edge");
    line.setAttribute("marker-end", "url(#arrow)");
    svg.appendChild(line);
  }
  for (const n of nodes) {
    const g = document.createElementNS(SVGNS, "g");
    g.setAttribute("class", "node " + (role[n] || "none") + (n === plan.target ? " target" : ""));
    const c = document.createElementNS(SVGNS, "circle");
    c.setAttribute("cx", pos[n].x); c.setAttribute("cy", pos[n].y); c.setAttribute("r", R);
    const t = document.createElementNS(SVGNS, "text");
    t.setAttribute("x", pos[n].x); t.setAttribute("y", pos[n].y + 5);
    t.textContent = String(n);
    g.append(c, t);
    svg.appendChild(g);
  }
}

// --- spoken replies --------------------------------------------------------------------
function queueAudio(ready) {
  if (played < 0) { played = ready.length ? Math.max(...ready) : 0; return; } // not the backlog
  for (const seq of ready) {
    if (seq > played) { played = seq; if (soundOn) audioQueue.push(seq); }
  }
  playNext();
}

function playNext() {
  if (audioBusy || !audioQueue.length) return;
  audioBusy = true;
  const a = new Audio("/api/audio/" + audioQueue.shift() + ".wav");
  const done = () => { audioBusy = false; playNext(); };
  a.onended = done; a.onerror = done;
  a.play().catch(done);
}

$("sound").addEventListener("click", () => {
  soundOn = !soundOn;
  $("sound").textContent = soundOn ? "Sound on" : "Sound off";
  if (!soundOn) audioQueue.length = 0;
});

// --- inputs ------------------------------------------------------------------------------
async function send(text) {
  try { await api("/api/command", { text }); }
  catch (e) { flash(e.message); }
}

function flash(message) {
  const li = document.createElement("li");
  li.className = "msg system";
  li.textContent = message;
  $("messages").appendChild(li);
  $("messages").scrollTop = $("messages").scrollHeight;
}

for (const b of document.querySelectorAll("[data-say]")) {
  b.addEventListener("click", () => send(b.dataset.say));
}
$("command-form").addEventListener("submit", (ev) => {
  ev.preventDefault();
  const text = $("command").value.trim();
  if (text) { send(text); $("command").value = ""; }
});
$("stop").addEventListener("click", async () => {
  try { await api("/api/stop"); } catch (e) { flash("STOP failed: " + e.message); }
});
$("resume").addEventListener("click", async () => {
  $("resume-error").textContent = "";
  try { await api("/api/resume", {}); } catch (e) { $("resume-error").textContent = e.message; }
});
$("resume-form").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  $("resume-error").textContent = "";
  try {
    await api("/api/resume", { name: $("sup-name").value, password: $("sup-password").value });
    $("sup-password").value = "";
  } catch (e) { $("resume-error").textContent = e.message; }
});
for (const [id, path] of [["done", "/api/task/done"], ["cant", "/api/task/cant"]]) {
  $(id).addEventListener("click", async () => {
    if (!currentTask) return;
    const task = currentTask;
    const box = task.box;
    answeredTask = task;
    currentTask = null;
    $("done").disabled = true;
    $("cant").disabled = true;
    try {
      await api(path, { box, kind: task.kind });
      if (id === "cant") {
        flash("You can't do box " + box + ". If the robot keeps waiting, press STOP; " +
          "a supervisor resumes and it plans again.");
      }
    } catch (e) {
      // Not taken: the next poll offers the buttons again (unless a newer task was
      // answered meanwhile).
      if (answeredTask === task) answeredTask = null;
      flash(e.message);
    }
  });
}
$("logout").addEventListener("click", async () => {
  try { await api("/api/logout"); } catch (e) { /* already out */ }
  window.location.href = "/login";
});

// --- push to talk: microphone -> 16 kHz mono 16-bit WAV -> /api/speech --------------------
let rec = null;

async function startTalk() {
  if (rec) return;
  $("talk").classList.add("on");
  $("talk").textContent = "Listening...";
  try {
    // No noise suppression or gain control: they distort speech for the recogniser.
    const stream = await navigator.mediaDevices.getUserMedia({
      audio: { channelCount: 1, echoCancellation: false, noiseSuppression: false, autoGainControl: false },
    });
    const ctx = new AudioContext();
    const src = ctx.createMediaStreamSource(stream);
    const proc = ctx.createScriptProcessor(4096, 1, 1);
    const chunks = [];
    let samples = 0;
    proc.onaudioprocess = (e) => {
      chunks.push(new Float32Array(e.inputBuffer.getChannelData(0)));
      samples += e.inputBuffer.length;
      $("talk").dataset.seconds = (samples / ctx.sampleRate).toFixed(2); // for tests
    };
    src.connect(proc);
    proc.connect(ctx.destination);
    rec = { stream, ctx, proc, chunks };
  } catch (e) {
    flash("no microphone: " + e.message);
    stopTalkUi();
  }
}

function stopTalkUi() {
  $("talk").classList.remove("on");
  $("talk").textContent = "Hold to talk";
}

async function endTalk() {
  const r = rec;
  rec = null;
  stopTalkUi();
  if (!r) return;
  r.proc.disconnect();
  r.stream.getTracks().forEach((t) => t.stop());
  const rate = r.ctx.sampleRate;
  await r.ctx.close();
  const wav = encodeWav(downsample(r.chunks, rate, 16000), 16000);
  $("talk").dataset.seconds = "0";
  try {
    const res = await api("/api/speech", wav, { "Content-Type": "audio/wav" });
    if (!res.understood) flash("Not understood (" + res.reason + ")");
  } catch (e) { flash("speech: " + e.message); }
}

function downsample(chunks, rate, target) {
  let n = 0;
  for (const c of chunks) n += c.length;
  const all = new Float32Array(n);
  let o = 0;
  for (const c of chunks) { all.set(c, o); o += c.length; }
  const ratio = rate / target;
  const out = new Float32Array(Math.floor(n / ratio));
  for (let i = 0; i < out.length; i++) {
    const a = Math.floor(i * ratio), b = Math.min(n, Math.floor((i + 1) * ratio));
    let s = 0;
    for (let j = a; j < b; j++) s += all[j];
    out[i] = b > a ? s / (b - a) : 0;
  }
  return out;
}

function encodeWav(x, rate) {
  const buf = new ArrayBuffer(44 + x.length * 2);
  const v = new DataView(buf);
  const str = (off, s) => { for (let i = 0; i < s.length; i++) v.setUint8(off + i, s.charCodeAt(i)); };
  str(0, "RIFF"); v.setUint32(4, 36 + x.length * 2, true); str(8, "WAVE");
  str(12, "fmt "); v.setUint32(16, 16, true); v.setUint16(20, 1, true); v.setUint16(22, 1, true);
  v.setUint32(24, rate, true); v.setUint32(28, rate * 2, true); v.setUint16(32, 2, true);
  v.setUint16(34, 16, true); str(36, "data"); v.setUint32(40, x.length * 2, true);
  for (let i = 0; i < x.length; i++) {
    const s = Math.max(-1, Math.min(1, x[i]));
    v.setInt16(44 + i * 2, s < 0 ? s * 0x8000 : s * 0x7fff, true);
  }
  return new Blob([buf], { type: "audio/wav" });
}

const talk = $("talk");
talk.addEventListener("pointerdown", (e) => { e.preventDefault(); startTalk(); });
talk.addEventListener("pointerup", endTalk);
talk.addEventListener("pointerleave", () => { if (rec) endTalk(); });

init();
