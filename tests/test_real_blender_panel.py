"""The Silhouette panel used as a user uses it, in the real Blender 4.3 UI (Xvfb, Mesa llvmpipe).

One session on blend_scenes/demo.blend (as Blender 4.3 writes it), with the packaged extension
installed and enabled by the startup script (``extensions.package_install_files``, as *Install from
Disk* does):

1. ``n`` over the 3D Viewport opens the sidebar; a click on its *Silhouette* tab opens the panel
   (the tabs are found in a screenshot by the theme's tab colours, each is clicked in turn until
   ``active_panel_category`` says Silhouette).
2. The Bake button is found in a screenshot: the only band of the theme's operator-button colour
   (``wcol_tool.inner``) as wide as the panel.  Before it is clicked, Ctrl+C over it must copy
   ``bpy.ops.silhouette_bake.bake()``, Blender's own word for what the pointer is on.  Then it is
   clicked with xdotool.
3. The bake is watched (``window_manager.silhouette_bake``, screenshot while it runs) and its
   image must equal a pip-bpy (Blender 5.0.1) bake of the same file and settings within 1e-5.
4. A second, longer bake is started with the button and cancelled with Esc over the 3D Viewport:
   no new image, the first image unchanged, no attribute, no file in its OpenEXR folder.

Screenshots (whole screen and the panel cropped) go to out/real_blender_screenshots/, named in the
test summary.  ``SILHOUETTE_BAKE_UPDATE_SCREENSHOTS=1`` also copies the panel after the bake to
docs/screenshots/silhouette_panel.png (the README's picture); otherwise the tracked file is left
alone, since every run's timings differ.
"""
from __future__ import annotations

import json
import os
import shutil
import time

import numpy as np
import pytest

from tests.real_blender_support import MARKS as pytestmark  # noqa: F401
from tests.real_blender_support import remaining_seconds
from tests.real_blender_support import (
    PIP_END,
    REAL_END,
    ROOT,
    SCREENSHOTS,
    VERSIONS_PY,
    assert_versions,
    note_in_summary,
    run_pip,
)
from tools import real_blender

DOCS_SCREENSHOT = ROOT / "docs" / "screenshots" / "silhouette_panel.png"
TARGET = "Suzanne"  # demo.blend's selected, active object
#: The panel's settings for the first bake: about 3 s (one thread, so as long on any machine of
#: this speed however many cores it has; 640 x 640 since neighbouring texels share the core's
#: search, which made 384 x 384 finish before the screenshot); the rest are the defaults.
FIRST = {"use_ao": True, "width": 640, "height": 640, "threads": 1}
#: The second bake, cancelled: long enough to press Esc while it runs. Its default bounces make it
#: the one bake in Blender 4.3 that runs the bounce pass (its albedo bake and cache) before it is
#: cancelled: tests/test_real_blender_batch.py's shard test bakes direct light and counts on this.
SECOND = {"use_irradiance": True, "width": 1024, "height": 1024, "write_exr": True}

INSTALL = """
import bpy, os
assert bpy.ops.extensions.package_install_files(
    filepath=os.environ["SB_ZIP"], repo="user_default", enable_on_install=True) == {"FINISHED"}
"""

PIP_BAKE = VERSIONS_PY + r"""
import json, sys
import bpy
import numpy as np
import addon

blend, target, settings, out = sys.argv[1], sys.argv[2], json.loads(sys.argv[3]), sys.argv[4]
bpy.ops.wm.open_mainfile(filepath=blend)
addon.register()
props = bpy.context.scene.silhouette_bake
for name, value in settings.items():
    setattr(props, name, value)
assert bpy.context.view_layer.objects.active.name == target
result = sorted(bpy.ops.silhouette_bake.bake())
image = bpy.data.images[target + "_ao"]
pixels = np.empty(image.size[0] * image.size[1] * 4, np.float32)
image.pixels.foreach_get(pixels)
np.save(out, pixels)
print("RESULT " + json.dumps({"versions": VERSIONS, "result": result, "size": list(image.size)}))
"""

STATE = """
state = bpy.context.window_manager.silhouette_bake
result = [state.is_baking, state.progress, state.status, sorted(bpy.data.images.keys())]
"""

SAVE_IMAGE = """
import hashlib
import numpy as np
image = bpy.data.images[%(name)r]
pixels = np.empty(image.size[0] * image.size[1] * 4, np.float32)
image.pixels.foreach_get(pixels)
if %(path)r:
    np.save(%(path)r, pixels)
result = {"size": list(image.size), "float": image.is_float, "colorspace": image.colorspace_settings.name,
          "sha256": hashlib.sha256(pixels.tobytes()).hexdigest()}
"""

SIDEBAR_CATEGORY = ("next(r.active_panel_category for r in next(a for a in bpy.context.window_manager.windows[0]"
                    ".screen.areas if a.type == 'VIEW_3D').regions if r.type == 'UI')")

THEME = """
theme = bpy.context.preferences.themes[0]
def rgb(colour):
    return [round(255 * c) for c in list(colour)[:3]]
result = {"tab_active": rgb(theme.view_3d.space.tab_active), "tab_inactive": rgb(theme.view_3d.space.tab_inactive),
          "button": rgb(theme.user_interface.wcol_tool.inner),
          "progress": rgb(theme.user_interface.wcol_progress.item)}
"""


# --------------------------------------------------------------------------- screen helpers

def _poll(what: str, probe, timeout: float, interval: float = 0.05):
    """probe() until it returns something true; fail naming `what` after `timeout` seconds."""
    deadline = time.monotonic() + timeout
    value = probe()
    while not value:
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout} s waiting for {what}")
        time.sleep(interval)
        value = probe()
    return value


def _rgb(ui, png) -> np.ndarray:
    """A screenshot's pixels, (height, width, 3) uint8 (decoded by ImageMagick in the chroot)."""
    raw = real_blender.run_in_chroot(["convert", "png:-", "-depth", "8", "rgb:-"], input=png.read_bytes(),
                                     text=False, timeout=60, network=False, check=True).stdout
    width, height = ui.size
    return np.frombuffer(raw, np.uint8).reshape(height, width, 3)


def _sidebar(ui) -> dict:
    return next(r for r in ui.area("VIEW_3D")["regions"] if r["type"] == "UI")


def _runs(mask: np.ndarray, min_length: int, max_gap: int = 0) -> list[tuple[int, int]]:
    """[start, stop) of the runs of True in a 1-D mask, gaps up to `max_gap` bridged."""
    runs = []
    for index in np.flatnonzero(mask):
        if runs and index - runs[-1][1] <= max_gap:
            runs[-1][1] = index + 1
        else:
            runs.append([index, index + 1])
    return [(a, b) for a, b in runs if b - a >= min_length]


def _inactive_tabs(pixels: np.ndarray, region: dict, theme: dict) -> list[tuple[int, int]]:
    """Screen (x, y) of the centres of the sidebar's tabs but the open one, top to bottom."""
    x = region["x"] + region["width"] - 8  # inside the tab strip, beside the vertical labels
    column = pixels[region["y"]:region["y"] + region["height"], x]
    assert _runs(np.all(column == theme["tab_active"], axis=1), 12), "no open tab in the sidebar"
    return [(x, region["y"] + (a + b) // 2) for a, b in _runs(np.all(column == theme["tab_inactive"], axis=1), 12)]


def _bake_buttons(pixels: np.ndarray, region: dict, theme: dict) -> list[dict]:
    """Rectangles (screen pixels) drawn in the operator-button colour across most of the panel."""
    x0, y0, width, height = region["x"], region["y"], region["width"], region["height"]
    mask = np.all(pixels[y0:y0 + height, x0:x0 + width] == theme["button"], axis=2)
    wide = mask.sum(axis=1) >= 0.6 * width
    found = []
    for top, bottom in _runs(wide, 16, max_gap=12):  # the label and icon break the rows in between
        columns = np.flatnonzero(mask[top:bottom].any(axis=0))
        found.append({"x": x0 + int(columns[0]), "y": y0 + top, "width": int(columns[-1] - columns[0] + 1),
                      "height": bottom - top})
    return found


def _redraw(ui) -> None:
    """Draw the window now, so that the next screenshot shows the panel for the current settings."""
    ui.exec_python("with context_for('VIEW_3D'):\n    bpy.ops.wm.redraw_timer(type='DRAW_WIN_SWAP', iterations=1)")


def _centre(rect: dict) -> tuple[int, int]:
    return rect["x"] + rect["width"] // 2, rect["y"] + rect["height"] // 2


def _away(ui) -> None:
    """The pointer over the 3D Viewport (no button hovered, and where Esc is pressed)."""
    view = ui.area("VIEW_3D")
    ui.move(view["x"] + view["width"] // 3, view["y"] + view["height"] // 2)


def _shot(ui, name: str, region: dict, shots: dict, whole=None) -> np.ndarray:
    """Save the whole screen as NAME.png (or use `whole`, a screenshot just taken) and the sidebar
    as NAME_panel.png; return the screen's pixels."""
    whole = whole or ui.screenshot(SCREENSHOTS / f"{name}.png")
    cropped = real_blender.run_in_chroot(
        ["convert", "png:-", "-crop", f"{region['width']}x{region['height']}+{region['x']}+{region['y']}",
         "+repage", "-strip", "png:-"], input=whole.read_bytes(), text=False, timeout=60, network=False, check=True)
    shots[name] = SCREENSHOTS / f"{name}_panel.png"
    shots[name].write_bytes(cropped.stdout)
    return _rgb(ui, whole)


def _find_bake_button(ui, region: dict, theme: dict, shots: dict, name: str) -> dict:
    """The Bake button's rectangle, confirmed by Blender: Ctrl+C over it copies its Python command."""
    _away(ui)
    _redraw(ui)
    candidates = []

    def look():
        candidates[:] = _bake_buttons(_shot(ui, name, region, shots), region, theme)
        return candidates

    _poll("the Bake button to be drawn", look, 10, interval=0.2)
    for rect in candidates:
        ui.exec_python("bpy.context.window_manager.clipboard = ''")
        ui.move(*_centre(rect))
        ui.key("ctrl+c")
        deadline = time.monotonic() + 3
        while time.monotonic() < deadline:
            if ui.exec_python("bpy.context.window_manager.clipboard") == "bpy.ops.silhouette_bake.bake()":
                return rect
            time.sleep(0.05)
    pytest.fail(f"no button under {candidates} copies bpy.ops.silhouette_bake.bake(); see {shots[name]}")


def _open_silhouette_tab(ui, theme: dict) -> dict:
    view = ui.area("VIEW_3D")
    ui.move(view["x"] + view["width"] // 2, view["y"] + view["height"] // 2)
    ui.key("n")
    region = _poll("the sidebar to open", lambda: (r := _sidebar(ui))["width"] > 50 and r, 10)
    if ui.exec_python(SIDEBAR_CATEGORY) == "Silhouette":
        return region
    shot = SCREENSHOTS / "sidebar_tabs.png"
    tabs = _inactive_tabs(_rgb(ui, ui.screenshot(shot)), region, theme)
    assert tabs, f"no tabs found in the sidebar of {shot}"
    for x, y in tabs:
        before = ui.exec_python(SIDEBAR_CATEGORY)
        ui.click(x, y)
        deadline = time.monotonic() + 2
        while ui.exec_python(SIDEBAR_CATEGORY) == before and time.monotonic() < deadline:
            time.sleep(0.05)
        if ui.exec_python(SIDEBAR_CATEGORY) == "Silhouette":
            return _sidebar(ui)
    pytest.fail(f"none of the tabs at {tabs} is Silhouette (see {shot})")


def _set(ui, settings: dict) -> None:
    ui.exec_python("props = bpy.context.scene.silhouette_bake\n"
                   + "".join(f"props.{name} = {value!r}\n" for name, value in settings.items()))


def _state(ui) -> list:
    return ui.exec_python(STATE)


def _progress_bar_drawn(pixels: np.ndarray, rect: dict, theme: dict) -> bool:
    band = pixels[rect["y"]:rect["y"] + rect["height"], rect["x"]:rect["x"] + rect["width"]]
    return bool(np.all(band == theme["progress"], axis=2).sum() > 20)


# --------------------------------------------------------------------------- the test

def test_panel_bake_button_progress_result_and_escape(rb_package, rb_scenes, tmp_path):
    timings, started = {}, time.monotonic()
    last = [started]

    def lap(name: str) -> None:  # seconds since the previous lap
        now = time.monotonic()
        timings[name], last[0] = now - last[0], now

    blend = rb_scenes / "demo.blend"
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    for old in SCREENSHOTS.glob("*.png"):
        old.unlink()
    shots = {}
    startup = tmp_path / "startup.py"
    startup.write_text(INSTALL)
    exr_folder = tmp_path / "exr"
    exr_folder.mkdir()

    # The reference: the same file and settings baked with the pip module (Blender 5.0.1).
    reference_path = tmp_path / "reference.npy"
    pip_script = tmp_path / "pip_bake.py"
    pip_script.write_text(PIP_BAKE)
    pip = run_pip(pip_script, [blend, TARGET, json.dumps(FIRST), reference_path])
    assert_versions(pip["versions"], PIP_END)
    assert pip["result"] == ["FINISHED"] and pip["size"] == [FIRST["width"], FIRST["height"]]
    reference = np.load(reference_path)
    lap("pip bpy bake")

    with real_blender.BlenderUI(blend, startup, binds=[str(ROOT), str(tmp_path)],
                                env={"SB_ZIP": str(rb_package)}) as ui:
        lap("UI up")
        versions = ui.exec_python(VERSIONS_PY + "\nresult = VERSIONS")
        assert_versions(versions, REAL_END)
        theme = ui.exec_python(THEME)
        images_at_start = set(_state(ui)[3])
        _set(ui, FIRST)

        # 1. The sidebar's Silhouette tab, and the Bake button in it.
        region = _open_silhouette_tab(ui, theme)
        button = _find_bake_button(ui, region, theme, shots, "before")
        lap("sidebar tab and Bake button found")

        # 2. Press it; watch the progress; a screenshot while it runs.
        ui.click(*_centre(button))
        _poll("the bake to start", lambda: _state(ui)[0], 10)
        seen = []

        def running_with_progress():
            state = _state(ui)
            seen.append(state[1])
            return state[0] and state[1] > 0.05

        _poll("progress while baking", running_with_progress, 30)
        assert "Esc to cancel" in _state(ui)[2]
        _away(ui)
        whole = ui.screenshot(SCREENSHOTS / "during.png")
        assert _state(ui)[0], "the bake ended before the screenshot was taken: make FIRST bigger"
        during = _shot(ui, "during", region, shots, whole)
        assert _progress_bar_drawn(during, button, theme), f"no progress bar in {shots['during']}"
        final = _poll("the bake to finish", lambda: (s := _state(ui)) and not s[0] and s, 120)
        lap("click to bake finished")
        progress = [p for p in seen if 0.0 < p < 1.0]
        assert progress, seen
        plan = ui.exec_python("bpy.context.window_manager.silhouette_bake.plan_text")
        assert plan.startswith("Baked ") and f"Images: {TARGET}_ao" in plan, plan
        assert set(final[3]) == images_at_start | {f"{TARGET}_ao"}

        # 3. The image: the pip module's within 1e-5, and plausible on its own.
        baked_path = tmp_path / "baked.npy"
        image = ui.exec_python(SAVE_IMAGE % {"name": f"{TARGET}_ao", "path": str(baked_path)})
        assert image["size"] == [FIRST["width"], FIRST["height"]] and image["float"]
        assert image["colorspace"] == "Non-Color"
        baked = np.load(baked_path)
        assert baked.shape == reference.shape
        assert float(np.abs(baked - reference).max()) <= 1e-5
        rgba = baked.reshape(-1, 4)
        covered = rgba[:, 3] == 1.0
        assert covered.mean() > 0.2  # Suzanne's UV islands cover a good part of the image
        assert np.isfinite(rgba).all() and rgba[covered, 0].min() >= 0.0 and rgba[covered, 0].max() <= 1.0
        assert 0.3 < float(rgba[covered, 0].mean()) < 1.0  # occluded in places (ears, eyes, the ground)

        _poll("the Bake button back in the panel", lambda: _bake_buttons(_shot(ui, "after", region, shots),
                                                                        region, theme), 10, interval=0.2)

        # 4. A longer bake, cancelled with Esc over the 3D Viewport: nothing written.
        _set(ui, {**SECOND, "exr_directory": str(exr_folder)})
        button = _find_bake_button(ui, region, theme, shots, "before_cancel")
        ui.click(*_centre(button))
        # Its bounce cache comes first, the bar at 0 (the demo's: 12 s on 2 free cores): a wait, not a bound.
        state = _poll("the second bake to report progress", lambda: (s := _state(ui))[0] and s[1] > 0.03 and s, 120)
        first = (time.monotonic(), state[1])
        _away(ui)
        whole = ui.screenshot(SCREENSHOTS / "cancel_during.png")
        assert _state(ui)[0]
        during = _shot(ui, "cancel_during", region, shots, whole)
        assert _progress_bar_drawn(during, button, theme), f"no progress bar in {shots['cancel_during']}"
        lap("checks, second bake started")
        before = _state(ui)
        pressed = time.monotonic()
        ui.key("Escape")
        state = _poll("Esc to stop the bake", lambda: (s := _state(ui)) and not s[0] and s, 10)
        lap("Esc to bake stopped")
        # A same-run ratio, not a duration (polling round trips included: 0.3 s on an idle machine):
        # Esc stops the bake in well under the time it still had to run.
        remaining = remaining_seconds(first, (pressed, before[1]))
        timings["bake left at Esc"] = remaining
        assert before[0] and before[1] > first[1], (first, before)  # still baking, and advancing
        assert timings["Esc to bake stopped"] < 0.5 * remaining, (timings, remaining)
        plan = ui.exec_python("bpy.context.window_manager.silhouette_bake.plan_text")
        assert plan.startswith("Cancelled: Silhouette Bake cancelled; nothing was written"), plan
        assert set(state[3]) == images_at_start | {f"{TARGET}_ao"}  # no Suzanne_irradiance
        after_cancel = ui.exec_python(SAVE_IMAGE % {"name": f"{TARGET}_ao", "path": ""})
        assert after_cancel == image  # the first bake's image, untouched
        attributes = ui.exec_python(f"[a.name for a in bpy.data.objects[{TARGET!r}].data.attributes"
                                    " if a.name.startswith('sb_')]")
        assert attributes == []
        assert sorted(os.listdir(exr_folder)) == []  # no file, not even a staged one
        _shot(ui, "cancelled", region, shots)
        log = ui.log_text()
        assert "Traceback" not in log, log[-3000:]
    lap("checks, closing")
    timings["total"] = time.monotonic() - started

    for name in ("before", "during", "after", "cancel_during", "cancelled"):
        assert shots[name].stat().st_size < 300_000, shots[name]
    if os.environ.get("SILHOUETTE_BAKE_UPDATE_SCREENSHOTS") == "1":
        DOCS_SCREENSHOT.parent.mkdir(exist_ok=True)
        shutil.copyfile(shots["after"], DOCS_SCREENSHOT)
    note_in_summary(f"screenshots of the Silhouette panel: {SCREENSHOTS.relative_to(ROOT)}/ "
                    f"(before, during, after, cancel_during, cancelled; *_panel.png cropped)")
    note_in_summary("panel test timings: " + ", ".join(f"{k} {v:.1f} s" for k, v in timings.items()))
