"use strict";
document.getElementById("login-form").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  const err = document.getElementById("login-error");
  err.textContent = "";
  const body = {
    name: document.getElementById("name").value,
    password: document.getElementById("password").value,
  };
  try {
    const r = await fetch("/api/login", {
      method: "POST",
      headers: { "Content-Type": "application/json" },
      body: JSON.stringify(body),
      credentials: "same-origin",
    });
    if (!r.ok) {
      const d = await r.json().catch(() => ({}));
      err.textContent = typeof d.detail === "string" ? d.detail : "could not log in";
      return;
    }
    window.location.href = "/";
  } catch (e) {
    err.textContent = "the station does not answer";
  }
});
