"""Write tools/foxglove/aet-layout.json, the Foxglove layout for ``aet-run --live`` and for its recordings.

Made with the Foxglove SDK's own layout model (``foxglove.layouts``), so the file is what the app expects::

    .venv/bin/python tools/foxglove/make_layout.py          (tests/live checks the file is what this writes)

Panels: the 3D scene (the UAV, the arm estimated and desired, the tip target; following the UAV), plots of the
altitude and of each section's bending angle α (estimated and desired), the event log, and the raw state of the
UAV estimate and the mode events.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import foxglove.layouts as fl

OUT = Path(__file__).with_name("aet-layout.json")


def _plot(title: str, series: list[tuple[str, str]]) -> fl.PlotPanel:
    return fl.PlotPanel(title=title, config=fl.PlotConfig(
        paths=[fl.PlotSeries(value=value, label=label) for value, label in series]))


def layout() -> fl.Layout:
    scene = fl.ThreeDeePanel(title="vehicle and arm", config=fl.ThreeDeeConfig(follow_tf="uav"))
    altitude = _plot("altitude (m, world z up)", [("/state/uav_estimate.position_m[2]", "estimate"),
                                                  ("/state/uav_setpoint.position_m[2]", "set-point")])
    bending = _plot("bending angle α (deg)", [
        *((f"/live/arm.estimate.alpha[{i}]", f"α{i + 1} estimate") for i in range(3)),
        *((f"/live/arm.desired.alpha[{i}]", f"α{i + 1} desired") for i in range(3))])
    plots = fl.SplitContainer(direction="column", items=[fl.SplitItem(content=altitude),
                                                         fl.SplitItem(content=bending)])
    state = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(content=fl.RawMessagesPanel(title="UAV estimate",
                                                 config=fl.RawMessagesConfig(topic_path="/state/uav_estimate"))),
        fl.SplitItem(content=fl.RawMessagesPanel(title="modes",
                                                 config=fl.RawMessagesConfig(topic_path="/events/modes"))),
        fl.SplitItem(content=fl.LogPanel(title="event log", config=fl.LogConfig(topic_to_render="/log")))])
    return fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=2, content=scene), fl.SplitItem(proportion=2, content=plots),
        fl.SplitItem(proportion=1, content=state)]))


def text() -> str:
    return json.dumps(json.loads(layout().to_json()), indent=2) + "\n"


if __name__ == "__main__":
    OUT.write_text(text())
    sys.exit(0)
