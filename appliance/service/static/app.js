// Framewright status page: everything is served by the box (no CDN); live updates over SSE.
"use strict";
const $ = (id) => document.getElementById(id);
const API = "/v1";
let status = null;
let pendingConfirm = null;
let loggedIn = false;
const onRefresh = [];  // other panels (updates.js) re-read with the status

function requestId() {
  const bytes = new Uint8Array(12);
  crypto.getRandomValues(bytes);
  return "tap-" + Array.from(bytes, (b) => b.toString(16).padStart(2, "0")).join("");
}

function text(el, value) { el.textContent = value; return el; }

function render() {
  if (!status) return;
  text($("title"), status.site + " - " + status.wall_name);
  const h = $("health");
  text(h, status.health); h.className = "badge " + status.health;
  const total = status.components.length, done = status.installed.length;
  text($("progress-text"), `cycle ${status.cycle}: ${done} of ${total} installed` +
       (status.done ? " - frame complete" : ""));
  $("progress-bar").style.width = (100 * done / Math.max(1, total)) + "%";
  const cal = status.calibration;
  text($("calibration"), cal ? `camera pose: calibrated from the markers (${cal.source}), ` +
       `error ${Number(cal.error_in).toFixed(2)} in, ${new Date(cal.created * 1000).toLocaleString()}`
       : "camera pose: not calibrated yet");
  text($("frontier"), status.frontier.length ? status.frontier.join(", ") : "-");
  const att = $("attention");
  const notes = Object.values(status.attention || {});
  att.hidden = notes.length === 0;
  att.replaceChildren(...notes.map((n) => text(document.createElement("p"), n)));
  renderRobots();
  renderStops();
  renderComponents();
}

// what acknowledging a robot's stop means, by its mode (the box refuses it, with the
// reason, while the fault has not cleared)
const ACK_FOR_MODE = {protective_stop: "unlock_protective_stop", emergency_stop: "reset_fault",
                      fault: "reset_fault", lost: "reset_fault", disconnected: "reset_fault"};

function ackButton(target, action, label) {
  const button = document.createElement("button");
  button.className = "ack";
  button.dataset.target = target;
  button.dataset.action = action;
  text(button, label);
  button.addEventListener("click", () => acknowledge(target, action, button));
  return button;
}

function renderStops() {
  const robots = status.robots || {};
  const stops = robots.stops || [], held = robots.held_members || [];
  $("stops-panel").hidden = stops.length === 0 && held.length === 0;
  $("stops").replaceChildren(...stops.map((s) => {
    const li = document.createElement("li");
    li.dataset.robot = s.robot;
    const label = text(document.createElement("span"), `${s.robot}: ${s.reason}` +
      (s.mode ? ` [${s.mode}]` : ""));
    label.className = "reason";
    li.append(label);
    if (!s.cleared && ACK_FOR_MODE[s.mode]) {
      li.append(ackButton(s.robot, ACK_FOR_MODE[s.mode], "Acknowledge: reset " + s.robot));
    } else if (!s.component) {
      li.append(ackButton(s.robot, "resume", "Acknowledge: let " + s.robot + " move again"));
    }
    return li;
  }));
  $("held-members").replaceChildren(...held.map((h) => {
    const li = document.createElement("li");
    li.dataset.component = h.component_id;
    li.append(text(document.createElement("span"), `${h.component_id} held by ` +
      `${h.robots.join(" + ")}: ${h.reason}`),
      ackButton(h.component_id, "lower_together", "Acknowledge: lower it together"),
      ackButton(h.component_id, "member_taken", "Member taken by the crew"));
    return li;
  }));
}

async function acknowledge(target, action, button) {
  if (button) button.disabled = true;
  const r = await fetch(API + "/acknowledge", {method: "POST",
    headers: {"Content-Type": "application/json"}, credentials: "same-origin",
    body: JSON.stringify({target, action})});
  const reply = await r.json().catch(() => ({error: r.statusText}));
  if (r.status === 401) {
    showLogin(true);
    text($("ack-msg"), "Enter the crew PIN to acknowledge.");
  } else if (r.ok) {
    text($("ack-msg"), `Acknowledged by ${reply.by}: ${action} ${target} (${reply.outcome})`);
  } else {
    text($("ack-msg"), reply.error || "refused");
  }
  if (button) button.disabled = false;
  refresh();
}

function renderRobots() {
  const list = $("robots");
  const robots = (status.robots && status.robots.robots) || status.robots || {};
  const entries = Array.isArray(robots) ? robots.map((r) => [r.name, r]) : Object.entries(robots);
  const items = entries.map(([name, r]) => {
    const li = document.createElement("li");
    const what = typeof r === "object" && r !== null ?
      [r.action || r.state || (r.busy ? "working" : "idle"), r.component || r.task || ""]
        .filter(Boolean).join(" ") : String(r);
    const waits = (r && r.waiting) || [];
    const people = waits.length ? ` (a person is in its way: ${waits.map((w) => w.components.join(", "))
      .join("; ")})` : "";
    return text(li, `${name}: ${what}` + (r && r.fault ? ` (fault: ${r.fault})` : "") + people);
  });
  if (!items.length) items.push(text(document.createElement("li"), "no robot data yet"));
  list.replaceChildren(...items);
}

function renderComponents() {
  const list = $("components");
  const installed = new Set(status.installed);
  const frontier = new Set(status.frontier);
  const misplaced = new Set(status.misplaced || []);
  const rank = (c) => misplaced.has(c.component_id) ? -1 : frontier.has(c.component_id) ? 0 :
    installed.has(c.component_id) ? 2 : 1;
  const ordered = status.components.slice().sort((a, b) => rank(a) - rank(b));
  const items = ordered.map((c) => {
    const li = document.createElement("li");
    const on = installed.has(c.component_id);
    const off = misplaced.has(c.component_id);
    const hidden = (status.occluded || {})[c.component_id];
    li.className = off ? "misplaced" : on ? "installed" : "";
    li.dataset.component = c.component_id;
    const label = text(document.createElement("span"), c.component_id +
      (off ? " (misplaced: set it on its mark)" : "") +
      (hidden !== undefined ? " (hidden from the camera" + (hidden ? ", last seen " + hidden : "") + ")" : "") +
      (status.confirmed[c.component_id] ? " (confirmed " + status.confirmed[c.component_id] + ")" : ""));
    label.className = "cid";
    const button = document.createElement("button");
    const action = on ? "removed" : "installed";
    button.className = on ? "remove" : "install";
    button.dataset.action = action;
    text(button, on ? "I removed it" : "I installed it");
    button.addEventListener("click", () => confirm(c.component_id, action, button));
    li.append(label, button);
    return li;
  });
  list.replaceChildren(...items);
}

async function confirm(componentId, action, button) {
  if (button) button.disabled = true;
  const body = {component_id: componentId, action, request_id: requestId()};
  const r = await fetch(API + "/confirm", {method: "POST", headers: {"Content-Type": "application/json"},
                                     body: JSON.stringify(body), credentials: "same-origin"});
  const reply = await r.json().catch(() => ({error: r.statusText}));
  if (r.status === 401) {
    pendingConfirm = [componentId, action];
    showLogin(true);
    text($("confirm-msg"), "Enter the crew PIN to confirm.");
  } else if (r.ok) {
    text($("confirm-msg"), `Stored: ${componentId} ${action}`);
  } else {
    text($("confirm-msg"), reply.error || "not stored");
  }
  if (button) button.disabled = false;
}

function showLogin(needed) {
  loggedIn = !needed;
  document.body.classList.toggle("crew", loggedIn);  // the action buttons show only to the crew
  $("pin-form").hidden = !needed;
  text($("who"), needed ? "read-only view: log in with the crew PIN to confirm, accept or roll back"
                        : "logged in: you can confirm and accept updates");
  if (needed) $("login").scrollIntoView({block: "nearest"});
}

$("pin-form").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  const r = await fetch(API + "/login", {method: "POST", headers: {"Content-Type": "application/json"},
                                   body: JSON.stringify({pin: $("pin").value}), credentials: "same-origin"});
  $("pin").value = "";
  if (!r.ok) { const e = await r.json().catch(() => ({})); text($("who"), e.error || "wrong PIN"); return; }
  showLogin(false);
  if (pendingConfirm) { const [c, a] = pendingConfirm; pendingConfirm = null; await confirm(c, a, null); }
  refresh();
});

function addEvent(ev) {
  if (ev.kind === "cycle") return;
  const d = ev.data || {};
  const li = text(document.createElement("li"),
    new Date((d.created || ev.time) * 1000).toLocaleTimeString() + " " + (d.message || ev.kind));
  li.className = d.severity || "";
  const list = $("events");
  list.prepend(li);
  while (list.children.length > 30) list.lastChild.remove();
}

async function refresh() {
  let r;
  try { r = await fetch(API + "/status", {credentials: "same-origin"}); } catch (e) { return; }
  if (r.status === 401) { showLogin(true); return; }  // reads need a login on this site
  if (r.ok) { status = await r.json(); render(); }
  $("state-img").src = API + "/state.png?c=" + (status ? status.cycle + "-" + status.design_version : Date.now());
  for (const f of onRefresh) f();
}

async function checkSession() {
  const r = await fetch(API + "/session", {credentials: "same-origin"}).catch(() => null);
  if (r && r.ok) showLogin(!(await r.json()).write);
}

let source = null;
function connect() {
  // EventSource resumes with Last-Event-ID (store ids, monotonic across restarts); when the
  // box restarts the page says "reconnecting" and re-reads everything once it is back.
  if (source) source.close();
  source = new EventSource(API + "/events");
  let timer = null;
  source.addEventListener("cycle", () => { if (!timer) timer = setTimeout(() => { timer = null; refresh(); }, 300); });
  for (const kind of ["confirmation", "replan", "fault", "recovered", "attention", "done",
                      "design", "calibration", "resumed", "stopped", "update", "usb", "audit",
                      "acknowledge"]) {
    source.addEventListener(kind, (m) => { const ev = JSON.parse(m.data); if (kind !== "audit") addEvent(ev); refresh(); });
  }
  source.onopen = () => { refresh(); checkSession(); };
  source.onerror = () => {
    const h = $("health"); text(h, "reconnecting"); h.className = "badge fault";
    if (source.readyState === EventSource.CLOSED) setTimeout(connect, 2000);
  };
}

refresh();
checkSession();
connect();
