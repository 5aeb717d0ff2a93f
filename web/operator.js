// gazeguide operator screen: camera image + gaze + target; a person at the browser can
// be the operator (mouse = gaze, drag / keys / gamepad = stylus). No dependencies.
"use strict";
(() => {
  const params = new URLSearchParams(location.search);
  const token = params.get("token") || sessionStorage.getItem("gg_token") || "";
  if (token) sessionStorage.setItem("gg_token", token);
  const canvas = document.getElementById("view");
  const ctx = canvas.getContext("2d");
  const el = (id) => document.getElementById(id);
  // exposed for tests and the latency bench
  const gg = (window.__gg = { telemetry: null, gazeLog: [], errors: [], authed: false });
  let image = null; // ImageBitmap of the latest camera frame
  // gaze and target are in camera-image px (camera_size_px, e.g. 640 x 480); the JPEG
  // may be smaller (the console renders it at reduced size) and is scaled to fit
  let imgW = 640, imgH = 480;
  let ws = null;
  let dirty = true; // redraw only when something changed: a busy page slows everything

  function layout() {
    // image px -> canvas px: fit, centred
    const cw = canvas.width, ch = canvas.height;
    const s = Math.min(cw / imgW, ch / imgH);
    return { s, ox: (cw - imgW * s) / 2, oy: (ch - imgH * s) / 2 };
  }

  function draw() {
    requestAnimationFrame(draw);
    if (!dirty) return;
    dirty = false;
    const dpr = window.devicePixelRatio || 1;
    const w = Math.round(canvas.clientWidth * dpr), h = Math.round(canvas.clientHeight * dpr);
    if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
    ctx.fillStyle = "#111"; ctx.fillRect(0, 0, w, h);
    const { s, ox, oy } = layout();
    if (image) ctx.drawImage(image, ox, oy, imgW * s, imgH * s);
    const t = gg.telemetry;
    if (t) {
      if (t.target_px) {
        const [x, y] = t.target_px, X = ox + x * s, Y = oy + y * s;
        ctx.strokeStyle = "#ff3b30"; ctx.lineWidth = 3 * dpr;
        ctx.beginPath(); ctx.moveTo(X - 12 * dpr, Y); ctx.lineTo(X + 12 * dpr, Y);
        ctx.moveTo(X, Y - 12 * dpr); ctx.lineTo(X, Y + 12 * dpr); ctx.stroke();
      }
      if (t.gaze_px) {
        const [x, y] = t.gaze_px;
        ctx.strokeStyle = "#34c759"; ctx.lineWidth = 3 * dpr;
        ctx.beginPath(); ctx.arc(ox + x * s, oy + y * s, 14 * dpr, 0, 2 * Math.PI); ctx.stroke();
      }
    }
  }
  window.addEventListener("resize", () => { dirty = true; });

  async function pollCamera() {
    try {
      const r = await fetch("/api/camera.jpg", { cache: "no-store" });
      if (r.ok) {
        const bmp = await createImageBitmap(await r.blob());
        image = bmp; dirty = true;
      }
    } catch (e) { /* server restarting: keep the last frame */ }
    setTimeout(pollCamera, 100);
  }

  function onTelemetry(t) {
    gg.telemetry = t;
    dirty = true;
    if (t.camera_size_px) { imgW = t.camera_size_px[0]; imgH = t.camera_size_px[1]; }
    if (t.gaze_px) gg.gazeLog.push([Date.now() / 1000, t.gaze_px[0], t.gaze_px[1]]);
    if (gg.gazeLog.length > 2000) gg.gazeLog.splice(0, 1000);
    el("sim").hidden = !t.simulated;
    el("estop").hidden = !t.estop;
    const f = t.force_norm_n || 0;
    el("force-bar").style.width = Math.min(100, (f / 1.0) * 100) + "%";
    el("force-text").textContent = f.toFixed(2) + " N";
    showOperator(t.operator);
    showTrial(t);
  }

  // ---- the trial and faults, as the supervisor's console shows them ----
  const OUTCOME = {
    succeeded: "succeeded", failed: "failed", stopped: "stopped by the supervisor",
    aborted: "aborted (not counted as a failure)",
  };
  function showTrial(t) {
    const st = t.trial_state;
    let text = `trial ${t.trial_number}: ${st}`;
    if (st === "running" || st === "paused") text += ` (${(t.trial_elapsed_s || 0).toFixed(1)} s)`;
    if (st === "paused") text += " - e-stop: waiting for the supervisor";
    el("trial-state").textContent = text;
    el("trial").className = st;
    const done = OUTCOME[st];
    el("trial-outcome").textContent = done
      ? `outcome: ${done}${t.failure_reason ? " - " + t.failure_reason : ""}` : "";
    const faults = t.faults_plain || [];
    const list = el("faults");
    const shown = faults.join("\n");
    if (list.dataset.shown !== shown) {
      list.dataset.shown = shown;
      list.replaceChildren(...faults.map((f) => {
        const li = document.createElement("li"); li.textContent = f; return li;
      }));
    }
    list.hidden = faults.length === 0;
  }

  // ---- who operates: the simulated eye and hand, or the person at this screen ----
  let operatorKind = null;
  function showOperator(kind) {
    if (kind === operatorKind) return;
    operatorKind = kind;
    const take = el("take");
    if (kind === "person") {
      el("operator").textContent = "operator: a person (mouse = gaze)";
      take.textContent = "Hand back to the simulated operator";
      take.className = "person";
    } else if (kind === "simulated") {
      el("operator").textContent = "operator: simulated";
      take.textContent = "Take control";
      take.className = "";
    } else {
      el("operator").textContent = "";
    }
    take.hidden = !(gg.authed && (kind === "person" || kind === "simulated"));
  }
  el("take").addEventListener("click", async (ev) => {
    // give the focus back: space is the gripper's key, never this button's
    ev.currentTarget.blur();
    const kind = operatorKind === "person" ? "simulated" : "person";
    try {
      const r = await fetch("/api/operator", {
        method: "POST",
        headers: { "Content-Type": "application/json", Authorization: `Bearer ${token}` },
        body: JSON.stringify({ kind }),
      });
      if (!r.ok) gg.errors.push(await r.text());
    } catch (e) { gg.errors.push(String(e)); }
  });

  function connect() {
    const proto = location.protocol === "https:" ? "wss" : "ws";
    ws = new WebSocket(`${proto}://${location.host}/api/stream`);
    ws.onopen = () => {
      el("conn").textContent = "live";
      if (token) ws.send(JSON.stringify({ type: "auth", token }));
      else el("role").textContent = "view only (open with ?token=... to operate)";
    };
    ws.onmessage = (ev) => {
      const m = JSON.parse(ev.data);
      if (m.type === "telemetry") onTelemetry(m);
      else if (m.type === "auth") {
        gg.authed = m.ok;
        el("role").textContent = m.ok ? `may operate (${m.role})` : "token refused: view only";
        const k = operatorKind; operatorKind = undefined; showOperator(k);
      } else if (m.type === "error") gg.errors.push(m.detail);
    };
    ws.onclose = () => { el("conn").textContent = "reconnecting..."; setTimeout(connect, 500); };
  }

  function send(msg) {
    if (ws && ws.readyState === 1 && gg.authed) ws.send(JSON.stringify({ type: "operator_input", ...msg }));
  }

  // ---- the person as operator ----
  let lastGazeSend = 0;
  canvas.addEventListener("pointermove", (ev) => {
    const dpr = window.devicePixelRatio || 1;
    const { s, ox, oy } = layout();
    const x = (ev.offsetX * dpr - ox) / s, y = (ev.offsetY * dpr - oy) / s;
    if (dragging) {
      // drag: stylus x right / y up (device frame), 0.2 mm per screen px
      const k = 0.0002;
      send({ stylus_delta_device_m: [clamp(ev.movementX * k), clamp(-ev.movementY * k), 0] });
    }
    const inside = x >= 0 && y >= 0 && x <= imgW && y <= imgH;
    mouseGaze = inside ? { gaze_x_px: x, gaze_y_px: y } : null;
    const now = performance.now();
    if (inside && now - lastGazeSend > 15) {
      lastGazeSend = now;
      send(mouseGaze);
    }
  });
  // A still mouse sends no pointermove, but the runtime counts gaze as lost 0.5 s after
  // the last sample (a still mouse and a gone one look alike there): resend the last
  // position at 30 Hz while the pointer is over the image, and stop when it leaves.
  let mouseGaze = null;
  canvas.addEventListener("pointerleave", () => { mouseGaze = null; });
  let dragging = false;
  canvas.addEventListener("pointerdown", () => { dragging = true; });
  window.addEventListener("pointerup", () => { dragging = false; });
  canvas.addEventListener("wheel", (ev) => {
    send({ stylus_delta_device_m: [0, 0, clamp(ev.deltaY * 0.00005)] });
  });
  const clamp = (v) => Math.max(-0.05, Math.min(0.05, v));
  const keys = new Set();
  window.addEventListener("keydown", (ev) => {
    if (ev.key === " ") ev.preventDefault(); // no button press, no page scroll
    keys.add(ev.key.toLowerCase());
    if (ev.key === " " && !ev.repeat) send({ close: true });
  });
  window.addEventListener("keyup", (ev) => {
    keys.delete(ev.key.toLowerCase());
    if (ev.key === " ") send({ close: false });
  });
  setInterval(() => {
    // keys and gamepad: 5 cm/s in the device frame, sent at 30 Hz
    const v = 0.05 / 30;
    let dx = 0, dy = 0, dz = 0;
    if (keys.has("d") || keys.has("arrowright")) dx += v;
    if (keys.has("a") || keys.has("arrowleft")) dx -= v;
    if (keys.has("w") || keys.has("arrowup")) dy += v;
    if (keys.has("s") || keys.has("arrowdown")) dy -= v;
    if (keys.has("e")) dz += v;
    if (keys.has("q")) dz -= v;
    for (const gp of (navigator.getGamepads ? navigator.getGamepads() : [])) {
      if (!gp) continue;
      const dead = (a) => (Math.abs(a) > 0.15 ? a : 0);
      dx += dead(gp.axes[0] || 0) * v; dy -= dead(gp.axes[1] || 0) * v;
      dz += dead(gp.axes[3] || 0) * v;
    }
    if (dx || dy || dz) send({ stylus_delta_device_m: [dx, dy, dz] });
    if (mouseGaze && performance.now() - lastGazeSend > 30) {
      lastGazeSend = performance.now();
      send(mouseGaze);
    }
  }, 1000 / 30);

  connect();
  pollCamera();
  requestAnimationFrame(draw);
})();
