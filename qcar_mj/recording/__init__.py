"""Rerun recordings: `stream` (recordings and runs streamed into them), `layout` (what is
written where, and the three stored layouts), `scene` (the 3D drawing), `content` (the
markdown documents) and `viewer` (opening files in the Rerun viewer)."""

from qcar_mj.recording.scene import SceneGeometry
from qcar_mj.recording.stream import Recording, RunStream, record_run

__all__ = ["Recording", "RunStream", "SceneGeometry", "record_run"]
