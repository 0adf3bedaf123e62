"""A labelled recording as a dataset `eval pss` scores: one frame folder per labelled frame.

Truth per frame: the components labelled installed; those labelled unclear or not labelled
at all are listed under ``unscored`` and left out of that frame's accuracy.
"""

from __future__ import annotations

from pathlib import Path

from appliance.camera.frame import write_frame_dir
from appliance.design.model import Design
from appliance.errors import BadInputError
from appliance.label.session import read_labels, recording_frames

SCORED = ("installed", "not_installed")


def labelled_dataset(design: Design, recording: Path, labels_path: Path, out_dir: Path,
                     setting: str = "indoor") -> int:
    """Write every labelled frame of the recording to ``out_dir``; the number written."""
    if not labels_path.is_file():
        raise BadInputError(labels_path, "no such labels file")
    labels = read_labels(labels_path, design)
    if not labels.frames:
        raise BadInputError(labels_path, "labels no frame")
    ids = design.ids()
    written = 0
    for number, frame in recording_frames(recording):
        marks = labels.frames.get(str(number))
        if not marks or not any(v in SCORED for v in marks.values()):
            continue  # nothing in it can be scored
        frame.truth = {"installed": [c for c in ids if marks.get(c) == "installed"],
                       "unscored": [c for c in ids if marks.get(c) not in SCORED],
                       "setting": setting, "clutter": False, "labelled": True,
                       "frame_number": number}
        write_frame_dir(frame, out_dir / f"{number:06d}")
        written += 1
    if not written:
        raise BadInputError(labels_path, f"none of its frame numbers is in {recording.name}")
    return written
