"""Output files that never lose work, public for studies and scripts: a destination checked
before the work starts (:func:`output_file`, :func:`output_directory`), files written
atomically (:func:`atomic_write`, :func:`atomic_write_text`, :func:`atomic_write_many`:
a failed write leaves no half-written file), figure formats by suffix
(:func:`figure_format`, :data:`FIGURE_SUFFIXES`) and a study's output folder
(:func:`study_folder`).
"""

from rotoropt._util.output import FIGURE_SUFFIXES as FIGURE_SUFFIXES
from rotoropt._util.output import atomic_write as atomic_write
from rotoropt._util.output import atomic_write_many as atomic_write_many
from rotoropt._util.output import atomic_write_text as atomic_write_text
from rotoropt._util.output import figure_format as figure_format
from rotoropt._util.output import output_directory as output_directory
from rotoropt._util.output import output_file as output_file
from rotoropt._util.output import study_folder as study_folder

__all__ = [
    "FIGURE_SUFFIXES",
    "atomic_write",
    "atomic_write_many",
    "atomic_write_text",
    "figure_format",
    "output_directory",
    "output_file",
    "study_folder",
]
