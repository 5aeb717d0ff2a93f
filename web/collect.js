// Intent-model data collection (SPEC 3). Two gaze sources (GET /api/intent/collection):
// - "browser" (the demo's): the mouse is the gaze and the page is the tracker, so samples
//   and presses are both on its own monotonic clock (performance.now, s); the run is
//   saved at the end in one request (POST /api/intent/recordings);
// - "server": the server records the configured eye tracker; the page only reports the
//   presses, which the server stamps on the tracker's clock (/api/intent/collection/...).
// Saving needs the supervisor's (or operator's) token.
(() => {
  "use strict";
  const params = new URLSearchParams(location.search);
  const token = params.get("token") || sessionStorage.getItem("gg_token") || "";
  if (token) sessionStorage.setItem("gg_token", token);
  const el = (id) => document.getElementById(id);
  const COLOURS = ["#e6194b", "#3cb44b", "#ffe119", "#4363d8", "#f58231", "#911eb4",
                   "#46f0f0", "#f032e6", "#bcf60c"];
  let source = null;
  const run = { t: [], x: [], y: [], valid: [], presses: [] };
  let mouse = null;  // last mouse position (page px) or null when outside
  let timer = null;
  let target = 12;
  let busy = false;  // a number is moving to the centre
  let numbers = [];
  window.ggCollect = run;  // read-only view for tests and debugging

  function say(text, error) {
    const r = el("result");
    r.hidden = false;
    r.textContent = text;
    r.classList.toggle("error", !!error);
  }

  async function loadSource() {
    try {
      const r = await fetch("/api/intent/collection", { cache: "no-store" });
      source = await r.json();
    } catch (e) {
      el("source").textContent = "cannot reach the console: " + e;
      el("start").disabled = true;
      return;
    }
    el("source").textContent = `gaze source: ${source.tracker} (${source.gaze_source}, ` +
      `${source.rate_hz} Hz)`;
    el("auth").textContent = token ? "" : "open with ?token=... (the supervisor's or " +
      "operator's token) to be allowed to save";
  }

  async function post(path, body) {
    const r = await fetch(path, {
      method: "POST",
      headers: { "Content-Type": "application/json", Authorization: `Bearer ${token}` },
      body: body === undefined ? undefined : JSON.stringify(body),
    });
    let m = {};
    try { m = await r.json(); } catch (e) { m = { detail: String(e) }; }
    if (!r.ok) {
      const detail = typeof m.detail === "string" ? m.detail : JSON.stringify(m.detail);
      throw new Error(`${r.status}: ${detail}`);
    }
    return m;
  }

  const num = (id) => (el(id).value === "" ? null : Number(el(id).value));
  const screen = () => ({ width_px: innerWidth, height_px: innerHeight, width_cm: num("width-cm"),
                          height_cm: num("height-cm"), distance_cm: num("distance-cm") });

  function layout() {
    const stage = el("stage");
    stage.replaceChildren();
    const w = innerWidth, h = innerHeight;
    const order = [1, 2, 3, 4, 5, 6, 7, 8, 9].sort(() => Math.random() - 0.5);
    numbers = [];
    for (let i = 0; i < 3; i++) {
      for (let j = 0; j < 3; j++) {
        const k = numbers.length;
        const x = w * (0.2 + 0.3 * j) + (Math.random() - 0.5) * 0.12 * w;
        const y = h * (0.2 + 0.3 * i) + (Math.random() - 0.5) * 0.12 * h;
        const d = document.createElement("div");
        d.className = "num";
        d.textContent = String(order[k]);
        d.style.color = COLOURS[(order[k] - 1) % COLOURS.length];
        d.style.left = `${x}px`;
        d.style.top = `${y}px`;
        stage.appendChild(d);
        numbers.push({ x, y, div: d });
      }
    }
  }

  function sample() {
    const t = performance.now() / 1000;
    if (run.t.length && t <= run.t[run.t.length - 1]) return;  // strictly increasing
    const ok = mouse !== null && document.visibilityState === "visible";
    run.t.push(t);
    run.x.push(ok ? mouse.x : null);
    run.y.push(ok ? mouse.y : null);
    run.valid.push(ok);
  }

  function press(tStamp) {
    if (busy) return;
    if (source.gaze_source === "server") {
      post("/api/intent/collection/press").then((m) => run.presses.push(m.t_s))
        .catch((e) => say("press not recorded: " + e.message, true));
    } else {
      run.presses.push(tStamp);
    }
    el("count").textContent = String(Number(el("count").textContent) + 1);
    // the number looked at (nearest the gaze) moves to the centre
    if (mouse) {
      let best = numbers[0], bestD = Infinity;
      for (const n of numbers) {
        const d = Math.hypot(n.x - mouse.x, n.y - mouse.y);
        if (d < bestD) { best = n; bestD = d; }
      }
      best.div.classList.add("chosen");
      best.div.style.left = `${innerWidth / 2}px`;
      best.div.style.top = `${innerHeight / 2}px`;
      for (const n of numbers) if (n !== best) n.div.style.opacity = "0.15";
    }
    busy = true;
    setTimeout(() => {
      busy = false;
      if (Number(el("count").textContent) >= target) finish();
      else layout();
    }, 1000);
  }

  async function finish() {
    if (timer === null) return;
    clearInterval(timer);
    timer = null;
    el("stage").hidden = true;
    el("hud").hidden = true;
    el("setup").hidden = false;  // ready for the next run
    if (document.fullscreenElement) document.exitFullscreen().catch(() => {});
    say("saving...");
    try {
      const m = source.gaze_source === "server"
        ? await post("/api/intent/collection/stop")
        : await post("/api/intent/recordings", {
          participant: el("participant").value, tracker: source.tracker,
          rate_hz: source.rate_hz, screen: screen(), notes: el("notes").value,
          t_s: run.t, x_px: run.x, y_px: run.y, valid: run.valid, presses_t_s: run.presses,
        });
      const warn = m.warnings.length ? "\nwarnings:\n- " + m.warnings.join("\n- ") : "";
      say(`saved ${m.csv}\n(${m.n_samples} samples, ${m.n_presses} presses)${warn}`);
      window.ggCollect.saved = m;
    } catch (e) {
      say("not saved (" + e.message + ")", true);
      window.ggCollect.error = e.message;
    }
  }

  el("setup").addEventListener("submit", async (ev) => {
    ev.preventDefault();
    target = Math.max(1, Number(el("presses").value) || 12);
    for (const k of ["t", "x", "y", "valid", "presses"]) run[k].length = 0;  // a new run
    delete run.saved;
    delete run.error;
    el("count").textContent = "0";
    if (source.gaze_source === "server") {
      try {
        await post("/api/intent/collection/start", { participant: el("participant").value,
          screen: screen(), notes: el("notes").value });
      } catch (e) {
        say("cannot start (" + e.message + ")", true);
        return;
      }
    }
    el("setup").hidden = true;
    el("result").hidden = true;
    el("stage").hidden = false;
    el("hud").hidden = false;
    document.documentElement.requestFullscreen?.().catch(() => {});
    layout();
    // the browser source samples the mouse; a server source needs no page samples
    timer = setInterval(source.gaze_source === "browser" ? sample : () => {},
                        1000 / source.rate_hz);
  });
  addEventListener("mousemove", (ev) => { mouse = { x: ev.clientX, y: ev.clientY }; });
  document.addEventListener("mouseleave", () => { mouse = null; });
  addEventListener("blur", () => { mouse = null; });
  addEventListener("keydown", (ev) => {
    if (timer === null) return;
    if (ev.code === "Space" && !ev.repeat) {
      ev.preventDefault();
      press(ev.timeStamp / 1000);  // the event's time, on the samples' clock
    } else if (ev.key === "Escape") {
      finish();
    }
  });
  loadSource();
})();
