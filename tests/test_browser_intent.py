"""Browser test of the intent workflow against the real console over the real
(simulated) runtime process: the collection page with the mouse as gaze and space
presses, and the saved CSV matching the presses; the supervisor loading a trained model
file from the console's panel (PUT /api/intent/model over the real core is tested in
tests/test_intent_api.py).

Screenshots go to $GAZEGUIDE_SCREENSHOT_DIR (default: a temp dir).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from viser_input import enter_in_viser_field

from app.intent.recording import read_recording
from app.system.runtime import build_console

pytestmark = [pytest.mark.browser, pytest.mark.slow]

TOKEN = "intent-browser-token"
# one request to the console in the test process: at load 35 one took over 5 s
HTTP_TIMEOUT_S = 30.0


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    """Runs are saved under the working directory's recordings/intent (the default)."""
    d = tmp_path_factory.mktemp("intent_browser")
    mp = pytest.MonkeyPatch()
    mp.chdir(d)
    yield d
    mp.undo()


@pytest.fixture(scope="module")
def console(workdir, sim_runtime, sim_system_config, browser_console_config):
    """The console over the runtime as the demo starts them (conftest.py): every device
    simulated, the shipped intent model."""
    cc = browser_console_config(token=TOKEN)
    c = build_console(sim_system_config, sim_runtime, cc, owns_runtime=False).start()
    yield c
    c.close()


def test_collection_page_records_mouse_gaze_and_presses(
    console, offline_page, screenshot_dir, workdir
):
    external: list[str] = []
    page = offline_page(external, (1280, 720))
    page.goto(f"{console.api_url}/web/collect.html?token={TOKEN}")
    page.get_by_text("gaze source: browser mouse").wait_for()
    page.fill("#participant", "P42")
    page.fill("#width-cm", "34.0")
    page.fill("#height-cm", "19.1")
    page.fill("#distance-cm", "60")
    page.fill("#presses", "3")
    page.screenshot(path=str(screenshot_dir / "collect_setup.png"))
    page.click("#start")
    page.locator(".num").first.wait_for()
    chosen = []
    for k in range(3):
        page.wait_for_function("document.querySelectorAll('.num.chosen').length === 0")
        box = page.locator(".num").nth(k * 2).bounding_box()
        x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
        page.mouse.move(x - 150, y - 80)
        page.mouse.move(x, y, steps=8)  # a saccade to the number, then a fixation
        page.wait_for_timeout(3000)  # 2 s of fixation before each press, with margin
        if k == 0:
            page.screenshot(path=str(screenshot_dir / "collect_looking.png"))
        page.keyboard.press("Space")
        chosen.append((x, y))
        page.wait_for_timeout(300)
        if k == 0:
            page.screenshot(path=str(screenshot_dir / "collect_moved.png"))
    page.wait_for_function("window.ggCollect.saved !== undefined || window.ggCollect.error")
    page.screenshot(path=str(screenshot_dir / "collect_saved.png"))
    run = page.evaluate("window.ggCollect")
    assert run.get("error") is None, run.get("error")
    assert external == [], f"the page fetched from the network: {external}"
    saved = run["saved"]
    csv = Path(saved["csv"])
    if not csv.is_absolute():
        csv = workdir / csv
    assert csv.parent == workdir / "recordings" / "intent"
    rec = read_recording(csv)
    assert rec.sidecar.participant == "P42" and rec.sidecar.screen.width_cm == 34.0
    assert rec.sidecar.screen.width_px == 1280 and rec.sidecar.rate_hz == 60.0
    assert "browser mouse" in rec.sidecar.tracker and not rec.sidecar.synthetic
    # one press row per space press, each the sample nearest the press, gaze on the number
    rows = rec.press_indices
    assert len(rows) == 3 == len(run["presses"]) == saved["n_presses"]
    for row, t_press, (x, y) in zip(rows, run["presses"], chosen, strict=True):
        assert row == int(np.argmin(np.abs(rec.t_s - t_press)))
        assert abs(rec.t_s[row] - t_press) < 0.05
        assert rec.valid[row]
        assert abs(rec.x_px[row] - x) < 2 and abs(rec.y_px[row] - y) < 2
    # the samples are the page's, on its clock, at about the nominal rate
    assert len(rec.t_s) == len(run["t"])
    assert 30 < 1.0 / np.median(np.diff(rec.t_s)) < 70
    # and the recording trains (labels: 2 s of valid samples before each press)
    assert not any("first 2 s" in w for w in saved["warnings"]), saved["warnings"]


def test_console_loads_an_intent_model_from_the_panel(
    console, offline_page, screenshot_dir, tmp_path
):
    """The supervisor loads a model file trained by ``gazeguide intent train`` through
    the panel's upload: the core swaps it in, the status and the panel say which model is
    active with its rate, unit and cross-validated AUC; a broken file is refused by name
    and the active model stays."""
    import json

    import httpx

    from app.cli import main as gazeguide

    recs = tmp_path / "recs"
    assert gazeguide(["intent", "simulate", str(recs), "--sessions", "4", "--seed", "3"]) == 0
    model = tmp_path / "lab_model.json"
    assert gazeguide(["intent", "train", *map(str, sorted(recs.glob("*.csv"))),
                      "-o", str(model)]) == 0  # fmt: skip
    trained = json.loads(model.read_text())
    broken = tmp_path / "broken.json"
    broken.write_text(json.dumps({k: v for k, v in trained.items() if k != "var"}))

    def active() -> dict:
        return httpx.get(console.api_url + "/api/intent/model", timeout=HTTP_TIMEOUT_S).json()

    before = active()
    assert before["synthetic"] is True and before["name"] != "lab_model.json"
    external: list[str] = []
    page = offline_page(external, (1280, 800))
    page.goto(console.viser_url)
    page.get_by_text("Become supervisor").wait_for()
    box = page.locator("form input.mantine-TextInput-input")
    enter_in_viser_field(box, TOKEN)
    page.get_by_text("supervisor", exact=True).first.wait_for()
    upload = page.get_by_role("button", name="Load model file (.json)")
    page.wait_for_function("el => !el.disabled", arg=upload.element_handle())

    def load(path: Path) -> None:
        with page.expect_file_chooser() as chooser:
            upload.click()
        chooser.value.set_files(str(path))

    # a file with a field missing: refused in plain words, nothing swapped
    load(broken)
    page.get_by_text("broken.json refused").wait_for()
    page.get_by_text("field 'var' is missing").wait_for()
    assert active()["name"] == before["name"]
    # the trained file: through the core's queue, reported back from its snapshot
    load(model)
    deadline = time.monotonic() + 60
    while active()["name"] != "lab_model.json":
        assert time.monotonic() < deadline, active()
        time.sleep(0.1)
    info = active()
    assert info["rate_hz"] == 60.0 and info["unit"] == "px"
    assert info["cv_auc"] == pytest.approx(trained["training"]["cv"]["auc"])
    panel = page.get_by_text("intent model: lab_model.json")
    panel.wait_for()
    shown = page.get_by_text(f"CV AUC {info['cv_auc']:.3f}")
    shown.wait_for()
    # the simulated recordings say they are synthetic, and so does the panel
    assert info["synthetic"] is True
    assert "SYNTHETIC" in shown.text_content()
    page.screenshot(path=str(screenshot_dir / "console_intent_model_loaded.png"))
    assert external == [], f"the console fetched from the network: {external}"
    page.context.close()
