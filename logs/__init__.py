"""Flight logs: MCAP channels and their schemas, the writer, ``curiosity log summary`` and the
Foxglove layout. Callers decide what to log; ``logs`` decides only how, and imports none of the
packages above it.

| module           | holds                                                                 |
|------------------|-----------------------------------------------------------------------|
| ``schemas``      | the channels of DESIGN §5 (``CHANNELS``) and their JSON schemas       |
| ``records``      | pure builders of each channel's message, checking what callers pass   |
| ``writer``       | ``MissionLog``: the chunked MCAP file, flushed at least once a second |
| ``reader``       | ``read_log``: a log read back, whole or cut short by a crash          |
| ``summary``      | the mission's figures (ITB_t, ITB_u, time ratios) and the AP plot     |
| ``files``        | ``atomic_write``                                                      |

``LAYOUT_PATH`` is the Foxglove layout shipped with the package (Layouts → Import from file):
the camera image with its annotations, the vehicle on a map, AP and step plots, the step
records and the log lines.
"""
from pathlib import Path

LAYOUT_PATH = Path(__file__).with_name("foxglove_layout.json")
