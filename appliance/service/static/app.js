// Framewright status page: everything is served by the box (no CDN); live updates over SSE.
"use strict";
const $ = (id) => document.getElementById(id);
let status = null;
let pendingConfirm = null;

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
  text($("frontier"), status.frontier.length ? status.frontier.join(", ") : "-");
  const att = $("attention");
  const notes = Object.values(status.attention || {});
  att.hidden = notes.length === 0;
  att.replaceChildren(...notes.map((n) => text(document.createElement("p"), n)));
  renderRobots();
  renderComponents();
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
    return text(li, `${name}: ${what}` + (r && r.fault ? ` (fault: ${r.fault})` : ""));
  });
  if (!items.length) items.push(text(document.createElement("li"), "no robot data yet"));
  list.replaceChildren(...items);
}

function renderComponents() {
  const list = $("components");
  const installed = new Set(status.installed);
  const frontier = new Set(status.frontier);
  const rank = (c) => frontier.has(c.component_id) ? 0 : installed.has(c.component_id) ? 2 : 1;
  const ordered = status.components.slice().sort((a, b) => rank(a) - rank(b));
  const items = ordered.map((c) => {
    const li = document.createElement("li");
    const on = installed.has(c.component_id);
    li.className = on ? "installed" : "";
    li.dataset.component = c.component_id;
    const label = text(document.createElement("span"), c.component_id +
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
  const r = await fetch("/confirm", {method: "POST", headers: {"Content-Type": "application/json"},
                                     body: JSON.stringify(body), credentials: "same-origin"});
  const reply = await r.json().catch(() => ({error: r.statusText}));
  if (r.status === 401) {
    pendingConfirm = [componentId, action];
    $("pin-form").hidden = false;
    text($("confirm-msg"), "Enter the crew PIN to confirm.");
  } else if (r.ok) {
    text($("confirm-msg"), `Stored: ${componentId} ${action}`);
  } else {
    text($("confirm-msg"), reply.error || "not stored");
  }
  if (button) button.disabled = false;
}

$("pin-form").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  const r = await fetch("/login", {method: "POST", headers: {"Content-Type": "application/json"},
                                   body: JSON.stringify({pin: $("pin").value}), credentials: "same-origin"});
  $("pin").value = "";
  if (!r.ok) { const e = await r.json().catch(() => ({})); text($("confirm-msg"), e.error || "wrong PIN"); return; }
  $("pin-form").hidden = true;
  if (pendingConfirm) { const [c, a] = pendingConfirm; pendingConfirm = null; await confirm(c, a, null); }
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
  const r = await fetch("/status", {credentials: "same-origin"});
  if (r.ok) { status = await r.json(); render(); }
  $("state-img").src = "/state.png?c=" + (status ? status.cycle : Date.now());
}

function connect() {
  const source = new EventSource("/events");
  let timer = null;
  source.addEventListener("cycle", () => { if (!timer) timer = setTimeout(() => { timer = null; refresh(); }, 300); });
  for (const kind of ["confirmation", "replan", "fault", "recovered", "attention", "done",
                      "design", "calibration", "resumed", "stopped"]) {
    source.addEventListener(kind, (m) => { addEvent(JSON.parse(m.data)); refresh(); });
  }
  source.onerror = () => { const h = $("health"); text(h, "offline"); h.className = "badge fault"; };
}

refresh();
connect();
