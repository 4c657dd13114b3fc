"""The mounting sheet: where each sensor goes, which way it points, and how to calibrate.

``write_sheet(source, out)`` takes a bundle or a selection JSON and writes one self-contained
HTML page (the figure embedded): the body front and back, its outline drawn from the
skeleton's segment capsules, each chosen sensor at its site with its axes and its name; a
table of the sites with their segment, zone, device profile and sensor frame; and the
calibration steps.  ``print_pdf`` renders the page in headless Chromium and prints it.
"""

from __future__ import annotations

import base64
import html
import io
import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from placement.core.errors import InputError
from placement.core.sites import SitePool

#: sensor axes drawn on the figure, m
AXIS_M = 0.1
STEPS = (
    "Strap each sensor on at its site, its axes as drawn (x red, y green, z blue; on the skin "
    "z points out of it).",
    "Optional: hold one sensor still for 3 s with its axes along your body's (x to your left, "
    "y up, z forward) and record it (the reference: it gives the heading).",
    "Stand in a T-pose (arms straight out to the sides, palms down, feet together) and hold "
    "still for 3 s while every sensor records.",
    "imuopt calibrate BUNDLE tpose.csv [--reference ref.csv] --out calibration.json (with the "
    "recording's conventions: --quat-order, --acc-units, --acc-frame, --gravity, --up).",
    "Record; then imuopt predict BUNDLE session.csv --calibration calibration.json.",
)


#: what every selection JSON holds (a calibration file, say, has sites but no config)
SELECTION_KEYS = ("sites", "config")


def sheet_sites(source: str | Path) -> tuple[SitePool, list[str], str, dict[str, str]]:
    """``(pool, sites, title, profile per site)`` of a bundle folder or a selection JSON."""
    from placement.body.pools import known_sites, pool_from_spec
    from placement.body.sensor_profiles import parse_sensor_spec

    path = Path(source)
    if (path / "bundle.json").is_file() or path.name == "bundle.json":
        from placement.deploy import load_bundle
        from placement.deploy.predict import site_pool

        bundle = load_bundle(path)
        pool, sites, run = site_pool(bundle), list(bundle.sites), bundle.run
        title = f"bundle {path.resolve().name if path.is_dir() else path.parent.name}"
    elif path.suffix == ".json" and path.is_file():
        try:
            raw = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise InputError(f"{path} is not JSON ({exc})") from None
        missing = [k for k in SELECTION_KEYS if not isinstance(raw, dict) or k not in raw]
        if missing:
            raise InputError(
                f"{path} is not a selection (it lacks {', '.join(missing)}): draw a sheet "
                f"from a selection-*.json that `imuopt select` wrote, or from a bundle folder"
            )
        config = raw["config"] if isinstance(raw["config"], dict) else {}
        sites, run = list(raw["sites"]), config.get("run") or {}
        spec = (run.get("problem") or {}).get("pool")
        pool = pool_from_spec(spec) if isinstance(spec, str) else known_sites(sites)
        if pool is None:
            raise InputError(f"{path}: its sites are not the built-in body's; draw a bundle")
        title = f"selection {path.stem}"
    else:
        raise InputError(f"{str(source)!r} is neither a bundle folder nor a selection JSON")
    sensors = (run.get("data") or {}).get("sensors")
    names = parse_sensor_spec(sensors) if isinstance(sensors, str) else {}
    default = names.get("*", "ideal (synthetic)" if sensors is None else "custom")
    return pool, sites, title, {s: names.get(s, default) for s in sites}


def mounting_figure(pool: SitePool, sites: list[str]) -> bytes:
    """PNG bytes: the body front and back (its segments' capsules as the outline) with every
    chosen sensor at its site, its axes and its name."""
    import torch

    from placement.body.skeleton import Skeleton
    from placement.plotting import body_outline, new_figure

    body = Skeleton()
    rest = body.rest_joints()
    chosen = pool.subset(sites)
    points = rest[list(chosen.joints)] + body.site_offsets(chosen)
    axes = torch.as_tensor(body.mount_rotations(chosen)).numpy()
    facing = np.array([0.0 if s.surface is None else s.surface[3] for s in chosen])
    fig = new_figure(figsize=(10.0, 4.4))
    panels = fig.subplots(1, 2)
    low, high = rest[:, 1].min() - 0.12, rest[:, 1].max() + 0.2
    for ax, view in zip(panels, ("front", "back")):
        ax.set_aspect("equal")
        ax.set_xlim(-1.15, 1.15)
        ax.set_ylim(low, high)
        ax.set_axis_off()
        ax.set_title("front (facing you)" if view == "front" else "back (from behind)",
                     fontsize=9)  # fmt: skip
    fig.tight_layout()
    for ax, view in zip(panels, ("front", "back")):
        sign = 1.0 if view == "front" else -1.0
        body_outline(ax, body, rest, sign)
        for i, site in enumerate(chosen):
            if (view == "front" and facing[i] < 0) or (view == "back" and facing[i] > 0):
                continue
            _sensor(ax, points[i] * [sign, 1, 1], axes[i] * [[sign], [1], [1]], site.name)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120)
    return buf.getvalue()


def _sensor(ax, p: np.ndarray, frame: np.ndarray, name: str) -> None:
    """A sensor at ``p`` with its x, y, z axes (columns of ``frame``) and its name."""
    for a, colour in enumerate(("tab:red", "tab:green", "tab:blue")):
        d = frame[:, a] * AXIS_M
        arrow = {"arrowstyle": "-|>", "color": colour, "lw": 1.4}
        ax.annotate("", xy=(p[0] + d[0], p[1] + d[1]), xytext=(p[0], p[1]), arrowprops=arrow,
                    zorder=4)  # fmt: skip
    ax.plot(p[0], p[1], "o", color="k", ms=4, zorder=5)
    # the label away from the body: outwards beside the trunk and legs, above an arm
    if abs(p[0]) > 0.45:
        offset, ha = (0, 14), "center"
    else:
        offset, ha = ((-8, -12), "right") if p[0] < 0 else ((8, -12), "left")
    ax.annotate(name, (p[0], p[1]), xytext=offset, textcoords="offset points", fontsize=7,
                ha=ha, zorder=6)  # fmt: skip


def write_sheet(source: str | Path, out: str | Path) -> Path:
    """The mounting sheet of a bundle or selection as one self-contained HTML file."""
    from placement.body.pools import zone_members

    pool, sites, title, profiles = sheet_sites(source)
    png = base64.b64encode(mounting_figure(pool, sites)).decode()
    zones = {s: z for z, members in zone_members(pool).items() for s in members}
    rows = []
    from placement.body.surface import SEGMENT_OF_JOINT
    from placement.core.sites import JOINT_NAMES

    for s in sites:
        site = pool[pool.index(s)]
        frame = "skin: z out of it, x along the bone" if site.surface else "the segment's axes"
        segment = SEGMENT_OF_JOINT[site.joint].name if site.surface else JOINT_NAMES[site.joint]
        cells = (s, segment, zones.get(s, "-"), profiles[s], frame)
        rows.append("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in cells) + "</tr>")
    steps = "".join(f"<li>{html.escape(step)}</li>" for step in STEPS)
    page = f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>Mounting sheet: {html.escape(title)}</title>
<style>body{{font-family:sans-serif;margin:1.5em;max-width:60em}}
table{{border-collapse:collapse}}td,th{{border:1px solid #bbb;padding:.25em .6em;
font-size:.9em}}img{{max-width:100%}}@media print{{body{{margin:0}}}}</style></head><body>
<h1>Mounting sheet</h1><p>{html.escape(title)}: {len(sites)} sensors.</p>
<img src="data:image/png;base64,{png}" alt="The body front and back with each sensor at its site">
<h2>Sites</h2><table><tr><th>site</th><th>segment</th><th>zone</th><th>device</th>
<th>sensor frame</th></tr>{"".join(rows)}</table>
<h2>Calibration</h2><ol>{steps}</ol></body></html>
"""
    out = Path(out)
    out.write_text(page)
    return out


def headless_chromium():
    """A headless Chromium driven by selenium (Debian's ``chromium`` and
    ``chromium-driver``)."""
    driver_path = next((p for p in ("/usr/bin/chromedriver", shutil.which("chromedriver"))
                        if p and Path(p).exists()), None)  # fmt: skip
    if driver_path is None or shutil.which("chromium") is None:
        raise InputError("printing the sheet needs Chromium: apt install chromium chromium-driver")
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        raise InputError("printing the sheet needs selenium: pip install selenium") from None
    options = webdriver.ChromeOptions()
    options.binary_location = shutil.which("chromium")
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage"):
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(driver_path), options=options)


def print_pdf(page: str | Path, pdf: str | Path) -> dict[str, Any]:
    """Render ``page`` in headless Chromium, print it to ``pdf``; returns the console errors
    and whether the figure loaded."""
    driver = headless_chromium()
    try:
        driver.get(Path(page).resolve().as_uri())
        errors = [e["message"] for e in driver.get_log("browser") if e["level"] == "SEVERE"]
        loaded = driver.execute_script(
            "return Array.from(document.images).every(i => i.complete && i.naturalWidth > 0)"
        )
        Path(pdf).write_bytes(base64.b64decode(driver.print_page()))
    finally:
        driver.quit()
    return {"console_errors": errors, "images_loaded": bool(loaded)}
