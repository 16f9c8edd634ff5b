"""Rerun recordings: `stream` (a recording: its runs, documents and stored layout),
`run_stream` (one run streamed block by block), `sinks` (the file and the live viewer:
flushing, failures, the finished file), `file_pump` (the file written from Rerun's pipe),
`layout` (what is written where, and the three stored layouts), `ranges` (y ranges the
viewer labels, and those a study's views share), `thinning` (long runs logged as min/max
envelopes), `scene` (the 3D drawing), `content` (the markdown documents) and `viewer`
(opening files in the Rerun viewer)."""

from qcar_mj.recording.run_stream import RunStream
from qcar_mj.recording.scene import SceneGeometry
from qcar_mj.recording.stream import Recording, record_run

__all__ = ["Recording", "RunStream", "SceneGeometry", "record_run"]
