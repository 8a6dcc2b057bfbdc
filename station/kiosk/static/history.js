"use strict";
async function loadLogs() {
  const r = await fetch("/api/logs", { credentials: "same-origin" });
  if (r.status === 401) { window.location.href = "/login"; return; }
  const d = await r.json();
  document.getElementById("log-dir").textContent =
    d.log_dir ? "in " + d.log_dir : "recording is off (log_dir is empty)";
  const ul = document.getElementById("logs");
  ul.replaceChildren();
  if (!d.logs.length) {
    const li = document.createElement("li");
    li.textContent = "no logs yet";
    ul.appendChild(li);
  }
  for (const log of d.logs) {
    const li = document.createElement("li");
    const b = document.createElement("button");
    b.className = "log-item";
    const when = new Date(log.modified * 1000).toLocaleString();
    b.textContent = log.name + (log.recording ? "  (recording now)" : "");
    const small = document.createElement("small");
    small.textContent = when + " - " + Math.round(log.bytes / 1024) + " kB";
    b.appendChild(document.createElement("br"));
    b.appendChild(small);
    b.addEventListener("click", () => {
      for (const o of ul.querySelectorAll(".log-item")) o.classList.remove("selected");
      b.classList.add("selected");
      document.getElementById("report").src =
        "/api/logs/" + encodeURIComponent(log.name) + "/report";
    });
    li.appendChild(b);
    ul.appendChild(li);
  }
}
loadLogs();
