"""Track file reader/writer, re-exported for other parts (owner: vision/track_file.py).

Units: t s, x m, y m, theta rad (tank frame); see amoebot.vision.track_file for the layout.
"""

from amoebot.vision.track_file import COLUMNS, UNITS, Track, read_track, write_track

__all__ = ["COLUMNS", "UNITS", "Track", "read_track", "write_track"]
