"""What a person sees: `stewart view --screenshot` pictures of one run, rendered by rerun's headless
viewer (Mesa's CPU Vulkan driver; .ci/run installs mesa-vulkan-drivers).  The pictures are read as
pixels, with the colours the viewer is told to draw (the leg colours of the plots)."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
#: The README picture's motion (docs/logs.md, Pictures), shorter: beyond the stroke from ~0.3 s.
PICTURE_RUN = ("-t", "sine", "-o", "amplitude=0.03,0.03,0.3,0.05,0.05,0.1", "--duration", "1.5")
#: The plots' leg colours as the viewer is asked to draw them (matplotlib's tab10, legs 1..6).
TAB10 = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75))


@pytest.fixture(scope="module")
def picture_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("logs") / "picture"
    proc = subprocess.run([sys.executable, "-m", "pipelines.cli", "run", *PICTURE_RUN, "--out", str(out), "-q"],
                          cwd=REPO, capture_output=True, text=True, timeout=900, env=dict(os.environ))
    assert proc.returncode == 0, proc.stderr
    return out


def legend_entries(png: Path) -> list[int]:
    """For each of the three plots (the right column, top to bottom) how many of the six leg
    colours appear in its top-right corner -- where the legend sits, above the data (the plot
    ranges keep the curves in the lower half)."""
    from PIL import Image

    rgb = np.asarray(Image.open(png).convert("RGB")).astype(int)
    h, w, _ = rgb.shape
    top, bottom = int(0.04 * h), int(0.97 * h)     # under the top bar, above the time panel
    band = (bottom - top) / 3
    found = []
    for plot in range(3):
        y0 = int(top + plot * band)
        corner = rgb[y0:int(y0 + 0.5 * band), int(0.9 * w):]
        found.append(sum(int((np.abs(corner - np.array(c)).max(axis=2) <= 20).sum() >= 10) for c in TAB10))
    return found


def test_ten_pictures_of_one_time_are_equal_and_show_every_legend(picture_run, tmp_path):
    """The screenshot waits until the viewer holds the whole copy and its picture has settled, so
    ten calls give the same picture, each plot with the six legs in its legend (taken as soon as
    the timeline reached T, 5 of 21 pictures drew the platform at the origin and 19 of 21 had no
    legend on two plots)."""
    from pipelines.screenshot import screenshot

    digests = set()
    for i in range(10):
        png = tmp_path / f"shot{i}.png"
        assert screenshot(picture_run / "run.rrd", png, 1.2) == 1.2
        assert legend_entries(png) == [6, 6, 6], (i, legend_entries(png))
        digests.add(hashlib.sha256(png.read_bytes()).hexdigest())
    assert len(digests) == 1, f"{len(digests)} different pictures of one time"
