// Design updates on the status page: pending designs to accept, any stored one to re-activate.
"use strict";
(() => {
  const list = $("update-list");

  function describe(e) {
    const what = e.kind === "design" ? `design ${e.version || "(configured)"} ${e.frame_id || ""}` : e.kind;
    const from = e.origin ? ` from ${e.origin}` : "";
    if (e.status === "refused") return `refused${from}: ${e.problem || ""}`;
    const who = e.accepted_by ? `, accepted by ${e.accepted_by}` : "";
    return `${what}${from}: ${e.status}${e.good ? ", good" : ""}${who}`;
  }

  async function act(path, label) {
    const r = await fetch(API + path, {method: "POST", credentials: "same-origin"});
    const reply = await r.json().catch(() => ({}));
    if (r.status === 401) { showLogin(true); text($("update-msg"), "Log in with the crew PIN first."); return; }
    text($("update-msg"), r.ok ? `${label}: switching at the next safe point` : (reply.error || "refused"));
    refreshUpdates();
  }

  function button(label, cls, path) {
    const b = text(document.createElement("button"), label);
    b.type = "button"; b.className = cls; b.dataset.path = path;
    b.addEventListener("click", () => act(path, label));
    return b;
  }

  async function refreshUpdates() {
    const r = await fetch(API + "/updates", {credentials: "same-origin"}).catch(() => null);
    if (!r || !r.ok) return;
    const data = await r.json();
    const entries = data.entries.slice(0, 12);
    $("updates").hidden = entries.length === 0;
    list.replaceChildren(...entries.map((e) => {
      const li = text(document.createElement("li"), describe(e) + " ");
      li.className = "update " + e.status; li.dataset.entry = e.id;
      if (e.status === "pending") {
        li.append(button("Accept", "install accept", `/updates/${e.id}/accept`),
                  button("Decline", "remove", `/updates/${e.id}/decline`));
      } else if (e.status === "inactive" && e.kind === "design") {
        li.append(button("Use this version", "install", `/updates/${e.id}/accept`));
      }
      return li;
    }));
  }

  $("rollback").addEventListener("click", () => act("/updates/rollback", "Roll back"));
  onRefresh.push(refreshUpdates);
  refreshUpdates();
})();
