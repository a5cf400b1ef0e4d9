"""Size limits on everything a user controls, checked before any work starts.

Each limit is far above any real use (the longest built-in cycle has 1801 samples, the study's sweep 41
ratios) and far below what exhausts memory or runs for hours, so that a typo (`--fr 3:5:1e-12`,
`--speeds 1e8`) is one line at once instead of a hung process. README.md ("Limits") lists them.
"""

MAX_CYCLE_ROWS = 500_000
"""Samples of a driving cycle (about 5.8 days at 1 Hz; the forward run of WLTC at 50 ms has 36 000)."""

MAX_CYCLE_FILE_BYTES = 50_000_000
"""Size of a cycle CSV file, checked before it is read."""

MAX_MEASURED_FILE_BYTES = 200_000_000
"""Size of a measured-run CSV file, checked before it is read (a 10 Hz D3 test of an hour with its hundred
columns is about 30 MB)."""

MAX_CSV_EXTRA_LINES = 10_000
"""Lines of a measured-run CSV besides its data rows (header, `#` comments, blank lines): with
`MAX_CYCLE_ROWS` the line count that refuses a file before it is parsed."""

MAX_CYCLE_STEP_S = 10.0
"""Largest time step between two cycle samples: the backward model holds speed, acceleration and the
battery's state of charge constant over one step, which stops being a driving cycle long before a
step of minutes (a 1e9-s gap drew more than the whole pack). Resample a coarser trace first."""

MAX_RATIOS = 2_000
"""Final ratios in one study (`--fr START:STOP:STEP` or a list)."""

MAX_PROFILES = 10_000
"""Random grade profiles of `twin grades --profiles`."""

MAX_SPEEDS = 100
"""Constant speeds of `twin steady --speeds`."""

MAX_SPEED_KMH = 300.0
"""Largest constant speed of `twin steady` (the van's top speed is under 150 km/h)."""

MAX_REPETITIONS = 10_000
"""Repetitions of `twin range --max-repetitions`."""

MAX_VIDEO_FRAMES = 200_000
"""Frames of one video (111 min at 30 frames/s; a whole WLTC at the default time-lapse has 3600)."""
