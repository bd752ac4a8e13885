"""The shipped Foxglove layout for run.mcap: ``pipelines/layouts/stewart.foxglove-layout.json``.

Layout (Foxglove's layout JSON: ``configById`` panel settings, ``layout`` the mosaic tree of panel
ids): a 3D panel on the ``world`` frame with ``/scene`` and ``/tf``; beside it three plots -- actuator
force, leg length, leg rate -- with one line per leg from the steps with valid outputs
(``/legs{held==false}.leg<n>.<field>``, legend in the left sidebar so it covers no curve) and the held
values as grey dots (``/legs{held==true}...``); in the 3D panel a URDF layer of
``/robot_description`` (hidden at first); under the 3D panel the status (flags and held, from
``/status``) beside the event log (``/events``, foxglove.Log).

Import in Foxglove: *Layouts* (top left) -> *Import from file...* -> this file, then open a run.mcap.
Regenerate the file (it is written by this module, never by hand): ``python -m pipelines.foxglove_layout``.
Written as plain JSON in the layout format that Foxglove's *Import from file* reads (``configById`` +
``layout``).  foxglove-sdk (a dependency since it writes the MCAP) has a layout API,
``foxglove.layouts``, but it writes a newer format (``{"version": 1, "content": ...}``, made for
notebooks and the SDK's live server); whether the app imports that from a file could not be
checked here (no Foxglove app and no network), so the shipped file keeps the format known to import.
"""

from __future__ import annotations

import json
from pathlib import Path

from . import record as rec

LAYOUT_FILE = Path(__file__).with_name("layouts") / "stewart.foxglove-layout.json"
#: matplotlib's tab10, the same leg colours as the rrd plots
LEG_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b")
#: held values (steps without valid outputs) in the plots: grey dots
HELD_COLOR = "#9a9a9a"
#: (output name, title) of each plot, top to bottom (the list the rrd blueprint plots too)
PLOTS = rec.PLOTS


def layout() -> dict:
    config: dict[str, dict] = {
        "3D!platform": {
            "followTf": "world",
            "followMode": "follow-pose",
            "scene": {"transforms": {"showLabel": False, "axisScale": 0.3}},
            "cameraState": {"distance": 3.0, "perspective": True, "phi": 60.0, "thetaOffset": 30.0,
                            "targetOffset": [0.0, 0.0, 0.5], "fovy": 45.0, "near": 0.01, "far": 100.0},
            "topics": {"/scene": {"visible": True}},
            "transforms": {},
            # the platform's URDF (/robot_description): its links sit in the /tf frames of the same
            # names; off at first, as /scene draws the same parts coloured by force (the layer's
            # eye icon shows the model)
            "layers": {"platform-urdf": {"layerId": "foxglove.Urdf", "instanceId": "platform-urdf",
                                         "label": "Platform URDF", "visible": False, "sourceType": "topic",
                                         "topic": "/robot_description", "framePrefix": "",
                                         "displayMode": "visual", "order": 1}},
        },
        "RosOut!events": {"searchTerms": [], "minLogLevel": 1, "topicToRender": "/events"},
        # the status always in sight: the flags and whether the outputs are held (1)
        "Plot!status": {
            "title": "Status: flags, held (1)",
            "paths": [{"value": "/status.status", "enabled": True, "timestampMethod": "receiveTime",
                       "label": "status flags", "color": "#c83c3c"},
                      {"value": "/status.discarded", "enabled": True, "timestampMethod": "receiveTime",
                       "label": "held (1)", "color": "#f0aa00"}],
            "showLegend": True, "legendDisplay": "floating", "showXAxisLabels": True, "showYAxisLabels": True,
            "isSynced": True, "xAxisVal": "timestamp",
        },
    }
    for key, title in PLOTS:
        # each leg's line from the steps with its own outputs only; where the FMU held them the
        # held values are grey dots, not a line (they are not that pose's)
        config[f"Plot!{key}"] = {
            "title": title,
            "paths": [{"value": f"/legs{{held==false}}.leg{i + 1}.{key}", "enabled": True,
                       "timestampMethod": "receiveTime", "label": f"leg {i + 1}", "color": LEG_COLORS[i]}
                      for i in range(6)]
            + [{"value": f"/legs{{held==true}}.leg{i + 1}.{key}", "enabled": True, "timestampMethod": "receiveTime",
                "label": f"leg {i + 1} held", "color": HELD_COLOR, "showLine": False, "lineSize": 1.0}
               for i in range(6)],
            "showLegend": True,
            "legendDisplay": "left",
            "showPlotValuesInLegend": False,
            "showXAxisLabels": True,
            "showYAxisLabels": True,
            "isSynced": True,
            "xAxisVal": "timestamp",
            "sidebarDimension": 130,
        }
    plots = _column([f"Plot!{key}" for key, _ in PLOTS])
    return {
        "configById": config,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1.0},
        "layout": {"first": {"first": "3D!platform", "direction": "column", "splitPercentage": 72,
                             "second": {"first": "Plot!status", "second": "RosOut!events", "direction": "row",
                                        "splitPercentage": 40}},
                   "second": plots, "direction": "row", "splitPercentage": 55},
    }


def _column(panels: list[str]) -> str | dict:
    """Mosaic tree stacking ``panels`` top to bottom in equal heights (Foxglove splits in two:
    the first panel takes 1/n of the height, the rest share the remainder)."""
    if len(panels) == 1:
        return panels[0]
    node: dict = {"first": panels[0], "second": _column(panels[1:]), "direction": "column"}
    if len(panels) > 2:
        node["splitPercentage"] = round(100.0 / len(panels), 1)
    return node


def render() -> str:
    return json.dumps(layout(), indent=2) + "\n"


if __name__ == "__main__":
    LAYOUT_FILE.parent.mkdir(exist_ok=True)
    LAYOUT_FILE.write_text(render())
    print(LAYOUT_FILE)
