"""``aet-run --live``: the recording's channels, served live on the Foxglove WebSocket protocol, plus a 3D scene.

The live view is another sink of the recorder's writer thread, not a second path from the control loop: the
server (the Foxglove SDK's, Rust, its own threads) is bound to the same ``foxglove.Context`` as the MCAP writer,
so every message the writer thread logs goes to the file and to each subscribed client; the loop side is the
recorder's, unchanged (one tuple per message). The writer thread also keeps the latest UAV estimate, arm shape
and tendon set-point it saw, and every :data:`SCENE_PERIOD_S` of runtime builds the scene from them
(:mod:`aet_rt.app.live_scene`) — only while a client is subscribed to it. The scene's channels (``/live/…``) are
kept out of the MCAP file: the recording stays what it was.

Read-only: no capability but ``time`` is advertised (no client publishing, services, parameters or asset
fetching), and the server binds 127.0.0.1 unless told otherwise (docs/security.md, docs/live.md).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import foxglove
import orjson
from foxglove import Capability

from aet_rt.app.live_scene import SceneBuilder
from aet_rt.app.mcap_sink import LIVE_PREFIX
from aet_rt.app.recording import LiveRefused

SCENE_HZ = 30.0
SCENE_PERIOD_S = 1.0 / SCENE_HZ  # of runtime: simulated seconds on the virtual clock
# The live view's own channels: served, not recorded (mcap_sink's channel filter)
SCENE_TOPIC, TF_TOPIC, ARM_TOPIC = f"{LIVE_PREFIX}scene", f"{LIVE_PREFIX}tf", f"{LIVE_PREFIX}arm"
# The desired shape is not a state field (the arm's set-point lives in the loops as ``desired_shape``, and
# publishing it would change every recorded run): the ghost is the shape of the tendon set-point — the
# rate-limited way there that the tension loop tracks — through the calibrated motor map.
ESTIMATE, SHAPE, DESIRED = "/state/uav_estimate", "/state/arm_shape", "/state/tendon_setpoint"
TRACKED = (ESTIMATE, SHAPE, DESIRED)
_JSON_SCHEMA = {"type": "object"}  # Foxglove knows its own schemas by name; a JSON client needs no more


class LiveView:
    """The WebSocket server and the scene it serves (``saw`` runs on the recorder's writer thread)."""

    def __init__(self, scene: SceneBuilder, host: str, port: int, *, name: str = "aet-run") -> None:
        self.context = foxglove.Context()
        self.scene_builder = scene
        try:
            # Time only: a client learns the runtime's clock (simulated time on the virtual clock) and can do
            # nothing else — no ClientPublish, Services, Parameters or ConnectionGraph.
            self.server = foxglove.start_server(name=name, host=host, port=port, context=self.context,
                                                capabilities=[Capability.Time])
        except RuntimeError as exc:
            raise LiveRefused(f"cannot serve the live view on {host}:{port}: {exc}") from exc
        self.host, self.port = host, self.server.port
        meta = {"rate_hz": f"{SCENE_HZ:g}", "clock": "runtime"}
        self._scene = self._json_channel(SCENE_TOPIC, "foxglove.SceneUpdate", meta)
        self._tf = self._json_channel(TF_TOPIC, "foxglove.FrameTransforms", meta)
        # α and β per section in degrees, estimated and desired: what a plot panel cannot compute from w
        self._arm = self._json_channel(ARM_TOPIC, "aet.LiveArm", meta)
        self._latest: dict[str, Any] = {}  # topic -> the last Stamped record the writer thread saw
        # The loops' final desired shape (its tool point is the tip target), read by reference at each scene:
        # set by the recorder when it attaches to the daemon; None until the loops exist.
        self.target: Callable[[], Any] = _nothing
        self._due = -math.inf
        self.scenes = 0  # built and sent
        self.skipped = 0  # due while no client was subscribed: not built
        self._stopped = False

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def _json_channel(self, topic: str, schema: str, meta: dict[str, str]) -> Any:
        return foxglove.Channel(topic, schema=foxglove.Schema(name=schema, encoding="jsonschema",
                                                              data=orjson.dumps(_JSON_SCHEMA)),
                                message_encoding="json", context=self.context, metadata=meta).base

    def track(self, topic: str, write: Callable[[tuple[Any, ...]], None]) -> Callable[[tuple[Any, ...]], None]:
        """``write`` of a state channel, keeping its last record for the scene (the channels in TRACKED)."""
        if topic not in TRACKED:
            return write
        latest, saw = self._latest, self.saw

        def tracked(item: tuple[Any, ...]) -> None:
            write(item)
            latest[topic] = item[2]
            if item[1] >= self._due:
                saw(item[1])
        return tracked

    def saw(self, t: float) -> None:
        """Runtime ``t`` reached the next scene instant: build and send it if anyone looks. The instants stay on
        a grid of SCENE_PERIOD_S (so the rate is SCENE_HZ, not less), restarting after a gap in the data."""
        self._due = self._due + SCENE_PERIOD_S if t < self._due + SCENE_PERIOD_S else t + SCENE_PERIOD_S
        if not (self._scene.has_sinks() or self._tf.has_sinks() or self._arm.has_sinks()):
            self.skipped += 1
            return
        self.publish(t)

    def publish(self, t: float) -> None:
        ns = int(t * 1e9) if t > 0.0 else 0
        estimate, shape, desired = (self._latest.get(topic) for topic in TRACKED)
        if estimate is not None:
            self._tf.log(orjson.dumps(self.scene_builder.transforms(t, estimate.value)), ns)
        builder = self.scene_builder
        shape_w, desired_w = _w(shape), builder.shape_of_tendons(_d(desired))
        scene = builder.scene(t, shape_w, desired_w, _w(self.target()))
        self._scene.log(orjson.dumps(scene), ns)
        self._arm.log(orjson.dumps({"stamp": t, "estimate": angles_deg(shape_w), "desired": angles_deg(desired_w)},
                                   option=orjson.OPT_SERIALIZE_NUMPY), ns)
        self.server.broadcast_time(ns)
        self.scenes += 1

    def stop(self) -> None:
        if not self._stopped:
            self._stopped = True
            self.server.stop()


def _w(cell: Any) -> Any:
    """The shape of a Stamped ArmShape (or an ArmConfiguration), or None while it is not valid."""
    if cell is None or not getattr(cell, "valid", True):
        return None
    return getattr(cell, "value", cell).w


def angles_deg(w: Any) -> dict[str, list[float] | None]:
    """α = |w| and β = atan2(w_y, −w_x) of each section, degrees (docs/arm-model.md); None while unknown."""
    if w is None:
        return {"alpha": None, "beta": None}
    rows = w.tolist()
    return {"alpha": [math.degrees(math.hypot(x, y)) for x, y in rows],
            "beta": [math.degrees(math.atan2(y, -x)) for x, y in rows]}


def _d(cell: Any) -> Any:
    """The motor displacements (m) of a Stamped TendonSetpoint, or None while it is not valid."""
    return cell.value.d_m if cell is not None and cell.valid else None


def _nothing() -> None:
    return None
