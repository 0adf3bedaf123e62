"use strict";
// Step through a recording's frames and mark each component installed / not installed /
// unclear. Every change is saved to the labels file at once (PUT /api/labels/<frame>).
let session = null, at = 0;
const $ = (id) => document.getElementById(id);

async function start() {
  session = await (await fetch("/api/session")).json();
  $("recording").textContent = `${session.recording} (design ${session.design})`;
  const body = $("components").querySelector("tbody");
  for (const c of session.components) {
    const tr = document.createElement("tr");
    tr.dataset.component = c.component_id;
    const cells = [String(c.index), `${c.component_id} (${c.type})`];
    for (const text of cells) {
      const td = document.createElement("td");
      td.textContent = text;
      tr.append(td);
    }
    for (const value of session.values) {
      const td = document.createElement("td");
      const input = document.createElement("input");
      input.type = "radio";
      input.name = c.component_id;
      input.value = value;
      input.setAttribute("aria-label", `${c.component_id} ${value}`);
      input.addEventListener("change", () => mark(c.component_id, value));
      td.append(input);
      tr.append(td);
    }
    body.append(tr);
  }
  $("prev").addEventListener("click", () => go(at - 1));
  $("next").addEventListener("click", () => go(at + 1));
  $("copy").addEventListener("click", copyPrevious);
  $("all-installed").addEventListener("click", () => markAll("installed"));
  $("all-not").addEventListener("click", () => markAll("not_installed"));
  document.addEventListener("keydown", (e) => {
    if (e.key === "ArrowRight") go(at + 1);
    if (e.key === "ArrowLeft") go(at - 1);
  });
  go(0);
}

function number() { return session.frames[at]; }
function current() { return session.labels[String(number())] || {}; }

function show() {
  const marks = current();
  $("frame").src = `/frame/${number()}.jpg`;
  $("position").textContent = `frame ${number()} (${at + 1} of ${session.frames.length})`;
  for (const tr of $("components").querySelectorAll("tbody tr")) {
    const value = marks[tr.dataset.component] || "";
    tr.className = value;
    for (const input of tr.querySelectorAll("input")) input.checked = input.value === value;
  }
  document.body.dataset.frame = String(number());
}

function go(index) {
  if (index < 0 || index >= session.frames.length) return;
  at = index;
  show();
}

async function save(marks) {
  const n = number();
  const r = await fetch(`/api/labels/${n}`, {method: "PUT", headers: {"Content-Type": "application/json"},
                                           body: JSON.stringify(marks)});
  const reply = await r.json().catch(() => ({}));
  if (r.ok) {
    session.labels[String(n)] = reply.labels;
    $("saved").className = "";
    $("saved").textContent = `saved frame ${n}`;
  } else {
    $("saved").className = "error";
    $("saved").textContent = `not saved: ${reply.detail || r.statusText}`;
  }
  show();
}

function mark(cid, value) { save(Object.assign({}, current(), {[cid]: value})); }

function markAll(value) {
  const marks = {};
  for (const c of session.components) marks[c.component_id] = value;
  save(marks);
}

function copyPrevious() {
  if (at === 0) return;
  save(Object.assign({}, session.labels[String(session.frames[at - 1])] || {}));
}

start();
