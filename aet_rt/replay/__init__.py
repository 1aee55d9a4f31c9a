"""``aet-replay``: re-run the runtime stack from a recording's inputs and compare its outputs, bit for bit."""

from aet_rt.replay.errors import NotReplayable, RecordingUnreadable, ReplayError
from aet_rt.replay.reader import Recording, read_recording
from aet_rt.replay.run import ReplayResult, replay

__all__ = [
           "NotReplayable",
           "Recording",
           "RecordingUnreadable",
           "ReplayError",
           "ReplayResult",
           "read_recording",
           "replay",
]
