"""The names syncscan takes and gives, as `typing.Literal` types (lower case, the same spelling
in and out). Use them to annotate code that calls syncscan; at runtime they are plain strings."""

from typing import Literal

__all__ = ["SyncKind", "Interpolation", "LookupMethod", "PushOutcome", "Routed", "WriterState", "PixelFormat"]

#: How a sensor is synchronized: hardware-triggered, software-stamped, or free-running.
SyncKind = Literal["h_synced", "s_synced", "unsynced"]
#: Pose interpolation of a track or fuser (`interpolation=`).
Interpolation = Literal["linear", "cubic"]
#: How a pose lookup was answered (`PoseTrack.lookup(...)["method"]`, `FusedFrame.method`).
LookupMethod = Literal["exact", "linear", "cubic", "extrapolated"]
#: What a pushed pose sample did (`PoseTrack.push`, `Fuser.push_pose`).
PushOutcome = Literal["stored", "replaced", "low_quality", "too_old", "other_sensor"]
#: Where `Fuser.push_message` routed a message.
Routed = Literal["range", "ignored", "pose:stored", "pose:replaced", "pose:low_quality", "pose:too_old",
                 "pose:other_sensor"]
#: A writer's state (`WriterStatus.state`).
WriterState = Literal["alive", "closed", "dead"]
#: Pixel formats of `encode_image` and image messages.
PixelFormat = Literal["mono8", "mono16", "rgb8", "bgr8"]
