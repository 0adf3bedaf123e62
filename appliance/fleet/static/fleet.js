"use strict";
// The fleet page: the cells the broker has heard from, a page of them at a time (the server
// sends one page, not the whole fleet), refreshed every two seconds.
const cellsEl = document.getElementById("cells");
const brokerEl = document.getElementById("broker");
const emptyEl = document.getElementById("empty");
const rangeEl = document.getElementById("range");
const PAGE = 50;
let offset = 0, total = 0;
document.getElementById("prev").onclick = () => { offset = Math.max(0, offset - PAGE); refresh(); };
document.getElementById("next").onclick = () => {
  if (offset + PAGE < total) { offset += PAGE; refresh(); }
};

function el(tag, cls, text) {
  const node = document.createElement(tag);
  if (cls) node.className = cls;
  if (text !== undefined && text !== null) node.textContent = String(text);
  return node;
}

function cellCard(c) {
  const state = !c.online ? "offline" : c.stale ? "stale" : "online";
  const card = el("section", "cell " + state);
  card.id = "cell-" + c.site + "-" + c.cell;
  card.dataset.online = String(c.online);
  const top = el("div", "top");
  top.appendChild(el("h2", null, c.site + " / " + c.cell));
  top.appendChild(el("span", "badge " + state, state));
  card.appendChild(top);
  const total = c.total || 0, done = c.installed || 0;
  card.appendChild(el("div", "design", (c.wall_name || c.design || "no design yet") +
    (c.design_version ? " (v" + c.design_version + ")" : "")));
  const bar = el("div", "bar"), fill = el("div");
  fill.style.width = (total ? Math.round(100 * done / total) : 0) + "%";
  bar.appendChild(fill);
  card.appendChild(bar);
  const progress = el("div", "progress", done + " / " + total + " installed" + (c.done ? ", complete" : ""));
  progress.dataset.installed = String(done);
  card.appendChild(progress);
  const health = el("div", "meta");
  if (!c.online) health.appendChild(document.createTextNode("last known: "));
  health.appendChild(el("span", "badge " + (c.health || ""), c.health || "unknown"));
  health.appendChild(document.createTextNode(" cycle " + (c.cycle ?? "-") +
    (c.last_seen_s !== null ? ", heard " + c.last_seen_s + " s ago" : "")));
  card.appendChild(health);
  for (const [part, why] of Object.entries(c.attention || {})) {
    card.appendChild(el("div", "meta", part + ": " + why));
  }
  const list = el("ul", "events");
  for (const e of (c.events || []).slice(0, 5)) {
    list.appendChild(el("li", e.severity || "", (e.message || e.kind || "") +
      (e.component_id ? " " + e.component_id + " " + (e.action || "") : "")));
  }
  card.appendChild(list);
  return card;
}

async function refresh() {
  try {
    const reply = await fetch("/cells?offset=" + offset + "&limit=" + PAGE, {cache: "no-store"});
    const body = await reply.json();
    total = body.total;
    rangeEl.textContent = total ? (offset + 1) + "-" + (offset + body.cells.length) + " of " + total : "";
    brokerEl.textContent = body.broker_connected ? "broker connected" : "broker unreachable";
    brokerEl.className = "badge " + (body.broker_connected ? "ok" : "fault");
    emptyEl.hidden = body.cells.length > 0;
    cellsEl.replaceChildren(...body.cells.map(cellCard));
  } catch (err) {
    brokerEl.textContent = "page offline";
    brokerEl.className = "badge fault";
  }
}

refresh();
setInterval(refresh, 2000);
