"""Console memory probe (issue #12; SIMULATION): which load makes the console process
grow? The demo's runtime (core process, simulated devices; no recorder) and the console
(viser, panels, HTTP API) run in this process, with one load beside it for
``--minutes``, and the console's memory is sampled every ``--every-s``:

- ``--load none``: nothing connects;
- ``--load hold``: ``--clients`` headless Chromium browsers open the console page and
  keep it open;
- ``--load reload``: the same, each reloading its page every ``--reload-s``;
- ``--load cycle``: ``--clients`` stand-ins for a browser (a viser WebSocket client,
  ``soak_lib/soak_clients.viser_cycler``) connect, get their panel, read for
  ``--hold-s``, close and connect again: a reload without Chromium's CPU cost;
  ``--no-read``: they read nothing (a stalled client);
- ``--load http``: the soak's API fuzzer and authenticated PUT flood, no browser;
- loads joined by commas run together (``--load cycle,http``).

Each sample (``samples``: ``t_s`` from the window's start, 30 s after the load joined):
``rss_mb``; glibc's ``in_use_mb`` / ``free_kept_mb`` / ``mmapped_mb`` / ``arenas``
(``soak_lib/native_memory.py``); ``threads``; viser's ``viser_clients`` and
``broadcast_messages`` (its persistent scene buffer), the console's ``panels``;
``traced_mb`` (Python's own allocations, with ``--tracemalloc``). The summary gives each
figure's growth over the window and ``rss_mb_per_10min`` (least squares over all
samples). ``--trim-at-end``: ``malloc_trim(0)`` after the last sample and the RSS after
it (``rss_after_trim_mb``): growth that a trim gives back was freed memory glibc kept,
not memory in use. ``--tracemalloc`` also gives the ten biggest growths by line.
``--smaps``: each sample also gives the resident MB per kind of mapping
(``rss_by_kind_mb``: glibc's main and thread arenas, thread stacks, other anonymous
memory, files; ``soak_lib/native_memory.mappings``), and each rise of RSS by at least
``--step-mb`` between two samples is listed in ``rss_steps`` with the mappings that grew
or shrank by 256 KiB or more: which mapping holds a step; the summary gives each
kind's slope (``rss_by_kind_mb_per_10min``). ``--glibc-dynamic-thresholds``: the console
without ``app.server.heap.fix_malloc_thresholds`` (glibc's own, rising thresholds), to
compare with.

    .venv/bin/python bench/console_memory.py --json --load cycle --clients 3 --minutes 5
"""

from __future__ import annotations

import argparse
import contextlib
import json
import multiprocessing as mp
import os
import socket
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent / "soak_lib"))

import soak_clients  # noqa: E402
from native_memory import malloc_stats, malloc_trim, mapping_steps, mappings, rss_by_kind  # noqa: E402

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

LOADS = ("none", "hold", "reload", "cycle", "http")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _status_kb(field: str) -> float | None:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return float(line.split()[1])
    return None


def sample(console, traced: bool) -> dict:
    ws = console.viser_server._websock_server
    out = {
        "rss_mb": round(_status_kb("VmRSS") / 1024.0, 1),
        "threads": int(_status_kb("Threads")),
        "viser_clients": len(console.viser_server.get_clients()),
        "broadcast_messages": len(ws._broadcast_buffer.message_from_id),
        "panels": len(console.panels()),
    }
    out.update({k: v for k, v in (malloc_stats() or {}).items() if k != "arena_sizes_mb"})
    if traced:
        out["traced_mb"] = round(tracemalloc.get_traced_memory()[0] / 1048576.0, 1)
    return out


def _load_arg(text: str) -> str:
    names = text.split(",")
    bad = [n for n in names if n not in LOADS]
    if bad or ("hold" in names and "reload" in names):
        raise argparse.ArgumentTypeError(f"loads are {', '.join(LOADS)} (hold or reload)")
    return text


def _loads(args, console, ctx, stop, out, ready) -> list:
    url, vport, aport = console.viser_url, console.viser_port, console.api_port
    n, procs = args.clients, []
    loads = args.load.split(",")
    if "hold" in loads or "reload" in loads:
        reload_s = args.reload_s if "reload" in loads else 0.0
        for i in range(n):
            procs.append(
                ctx.Process(
                    target=soak_clients.browser,
                    args=(url, stop, out, ready, reload_s),
                    name=f"b{i}",
                )
            )
    if "cycle" in loads:
        for i in range(n):
            procs.append(
                ctx.Process(
                    target=soak_clients.viser_cycler,
                    args=(vport, stop, out, ready, args.hold_s, not args.no_read),
                    name=f"c{i}",
                )
            )
    if "http" in loads:
        procs.append(ctx.Process(target=soak_clients.fuzz, args=(aport, stop, out, 20.0)))
        procs.append(ctx.Process(target=soak_clients.put_flood, args=(aport, stop, out)))
    return procs  # fmt: skip


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--load", type=_load_arg, default="cycle", help=", ".join(LOADS))
    ap.add_argument("--clients", type=int, default=1)
    ap.add_argument("--minutes", type=float, default=5.0)
    ap.add_argument("--every-s", type=float, default=15.0)
    ap.add_argument("--reload-s", type=float, default=20.0)
    ap.add_argument("--hold-s", type=float, default=5.0)
    ap.add_argument("--no-read", action="store_true")
    ap.add_argument("--tracemalloc", action="store_true")
    ap.add_argument("--trim-at-end", action="store_true")
    ap.add_argument("--smaps", action="store_true")
    ap.add_argument("--step-mb", type=float, default=1.0)
    ap.add_argument("--glibc-dynamic-thresholds", action="store_true")
    args = ap.parse_args()

    from app.server import heap
    from app.server.console import ConsoleConfig
    from app.system.config import load_system_config
    from app.system.runtime import build_console, start_runtime

    cfg = load_system_config(None, ["runtime.recording.enabled=false"])
    ctx = mp.get_context("spawn")
    stop, out, ready = ctx.Event(), ctx.Queue(), ctx.Queue()
    result: dict = {"simulation": True, "label": "SIMULATION", **vars(args)}
    handle = console = None
    procs: list = []
    samples: list[dict] = []
    top: list = []
    steps: list[dict] = []
    last_maps: list[dict] = []
    try:
        if args.glibc_dynamic_thresholds:  # the console as before the thresholds were fixed
            heap.fix_malloc_thresholds = lambda: False
        handle = start_runtime(cfg, trial_monitor=False)
        ccfg = ConsoleConfig(estop_port=0, viser_port=_free_port(), api_port=_free_port(),
                             token=soak_clients.TOKEN)  # fmt: skip
        with contextlib.redirect_stdout(sys.stderr):  # viser's banner: stdout is the JSON's
            console = build_console(cfg, handle, ccfg, owns_runtime=False).start()
        saved = list(sys.path)  # cv2's folder on sys.path shadows typing in a spawned child
        sys.path[:] = [x for x in sys.path if not x.rstrip("/").endswith("cv2")]
        try:
            procs = _loads(args, console, ctx, stop, out, ready)
            for p in procs:
                p.start()
        finally:
            sys.path[:] = saved
        joined = []
        n_ready = sum(1 for p in procs if p.name[:1] in "bc")
        t_join = time.monotonic() + 120.0
        while len(joined) < n_ready and time.monotonic() < t_join:
            with contextlib.suppress(Exception):
                joined.append(ready.get(timeout=0.5))
        result["joined"] = joined
        time.sleep(30.0)  # start-up (first page loads, first panels) is not growth
        if args.tracemalloc:
            tracemalloc.start(10)
            first_snap = tracemalloc.take_snapshot()
        t0 = time.monotonic()
        t_end = t0 + 60.0 * args.minutes
        next_s = t0
        while True:
            now = time.monotonic()
            if now >= next_s:
                row = {"t_s": round(now - t0, 1), **sample(console, args.tracemalloc)}
                if args.smaps:
                    maps = mappings()
                    row["rss_by_kind_mb"] = rss_by_kind(maps)
                    if samples and row["rss_mb"] - samples[-1]["rss_mb"] >= args.step_mb:
                        steps.append({"t_s": row["t_s"],
                                      "rss_mb": [samples[-1]["rss_mb"], row["rss_mb"]],
                                      "mappings": mapping_steps(last_maps, maps)})  # fmt: skip
                    last_maps = maps
                samples.append(row)
                next_s += args.every_s
            if now >= t_end:
                break
            time.sleep(min(1.0, max(0.0, min(next_s, t_end) - now)))
        if args.tracemalloc:
            diff = tracemalloc.take_snapshot().compare_to(first_snap, "lineno")
            top = [{"where": str(d.traceback[0]), "size_diff_kb": round(d.size_diff / 1024, 1),
                    "count_diff": d.count_diff} for d in diff[:10]]  # fmt: skip
            tracemalloc.stop()
        if args.trim_at_end:
            before = sample(console, False)["rss_mb"]
            result["trimmed"] = malloc_trim()
            result["rss_before_trim_mb"] = before
            result["rss_after_trim_mb"] = sample(console, False)["rss_mb"]
        stop.set()
        result["clients_report"] = soak_clients.collect_reports(out, len(procs))
    finally:
        soak_clients.stop_processes(procs, stop)
        if console is not None:
            with contextlib.suppress(Exception), contextlib.redirect_stdout(sys.stderr):
                console.close()
        if handle is not None:
            handle.close()
    result["samples"] = samples
    if args.smaps:
        result["rss_steps"] = steps
    if len(samples) >= 2:
        first, last = samples[0], samples[-1]
        result["growth"] = {k: round(last[k] - first[k], 1) for k in first
                            if k != "t_s" and isinstance(first[k], int | float)}  # fmt: skip
        t = np.array([s["t_s"] for s in samples])
        v = np.array([s["rss_mb"] for s in samples])
        result["rss_mb_per_10min"] = round(600.0 * float(np.polyfit(t, v, 1)[0]), 2)
        if args.smaps:
            kinds = {k for s in samples for k in s["rss_by_kind_mb"]}
            result["rss_by_kind_mb_per_10min"] = {
                k: round(600.0 * float(np.polyfit(t, [s["rss_by_kind_mb"].get(k, 0.0)
                                                      for s in samples], 1)[0]), 2)
                for k in sorted(kinds)
            }  # fmt: skip
    result["tracemalloc_top"] = top
    result["load_1min_at_end"] = round(os.getloadavg()[0], 2)
    print(json.dumps(result) if args.json else json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
