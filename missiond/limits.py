"""Every bound on untrusted input, in one place and with its number.

A file, a command payload or a CLI flag is checked against these before the work it asks
for starts (before a file is read, an array allocated, a YAML alias expanded), so that a
hostile input costs bounded memory and time and ends in one ``InputError`` line.
``docs/reliability.md`` lists the same numbers.
"""

from __future__ import annotations

import re

from planners.errors import InputError

# ---------------------------------------------------------------- files
# a mission, a box map, a daemon config, a plan or a journal file: all are small text
MAX_TEXT_FILE_BYTES = 1 << 20            # 1 MiB (the shipped files are below 15 KiB)
# a dense .npz map: compressed occupancy plus two 3-vectors
MAX_NPZ_FILE_BYTES = 256 << 20           # 256 MiB
# an OctoMap .bt tree: 2 bytes per inner node describe its 8 children, so a file of n bytes
# holds at most 4n leaves (about 100 bytes of the reader's memory per byte read, at worst)
MAX_BT_FILE_BYTES = 32 << 20             # 32 MiB
MAX_BT_HEADER_BYTES = 4096               # its text header, up to the 'data' line
# the child process that parses a .bt (missiond.btmap): its address space, CPU and wall time
BT_PARSE_MEMORY_BYTES = 6 << 30          # 6 GiB
BT_PARSE_CPU_S = 60
BT_PARSE_TIMEOUT_S = 90.0

# ---------------------------------------------------------------- parsed text (YAML, JSON)
MAX_YAML_TEXT_CHARS = MAX_TEXT_FILE_BYTES  # also YAML sent inline (``load {"yaml": ...}``)
MAX_NESTING_DEPTH = 64                   # sequences/mappings inside each other
# YAML nodes after alias expansion: an alias counts as the whole subtree it names, so an
# alias bomb (a list of ten aliases of a list of ten aliases ...) is refused at 1e5 nodes
# instead of being walked (10^9 nodes at level 9)
MAX_YAML_NODES = 100_000
MAX_JSON_TEXT_CHARS = 16 << 20           # 16 MiB (a journal's plan.json of 200,000 samples)
# ``map {"npz_b64": ...}``: a dense map sent inline, base64 (the query payload's own bound,
# ``missiond.wire.contract.MAX_PAYLOAD``, is 1 MiB; this is what the verb accepts of it)
MAX_NPZ_B64_CHARS = 1 << 20

# ---------------------------------------------------------------- maps
# the same voxel and memory budget for every map source (YAML boxes, .npz, .bt)
MAX_VOXELS = 200_000_000                 # a bool grid of 200 MB
MAX_MAP_ARRAY_BYTES = 256 << 20          # an .npz occupancy array as stored, before bool
MAX_MAP_VECTOR_LEN = 3                   # ``origin`` and ``resolution`` arrays

# ---------------------------------------------------------------- planner settings
# a mission from the network, or a CLI flag, must not exhaust memory or pin the planner
# thread (PRM memory grows with samples * k_nearest)
PLANNER_LIMITS = {"samples": 200_000, "k_nearest": 100, "smoothing_attempts": 100_000,
                  "seed": 2**32 - 1}
MAX_PLANNER_TIMEOUT_S = 600.0

# ---------------------------------------------------------------- CLI flags
# ``fly --rate-hz``: control steps per simulated second (the simulated flight's work grows
# with it)
MAX_RATE_HZ = 1000.0
# ``experiment --trials`` / ``--attempts``: each trial flies three variants, each attempt
# plans once; and the planner seed trial + 1000 * attempt stays below planner.seed's limit
MAX_TRIALS_OR_ATTEMPTS = 1000
MIN_WAYPOINT_SPACING_M = 0.005


def check_voxels(voxels: float, where: str, what: str) -> None:
    """Refuse a grid of more than ``MAX_VOXELS`` voxels before it is allocated."""
    if not voxels <= MAX_VOXELS:  # also NaN
        raise InputError(f"{where}: {what} gives {voxels:.3g} voxels (limit {MAX_VOXELS:.0e})")


def check_planner_setting(name: str, value: int, where: str) -> None:
    """Refuse a planner setting above its bound (``PLANNER_LIMITS``), from a mission file,
    a command or a CLI flag; ``where`` leads the message (``--samples``, ``m.yaml:13:
    planner.samples``)."""
    most = PLANNER_LIMITS[name]
    if value > most:
        raise InputError(f"{where}: {value} is above the limit {most}")


# what cannot nest, removed before the brackets are counted: strings, and for YAML comments
_JSON_NOISE = re.compile(r'"(?:[^"\\]|\\.)*"|[^\[\]{}"]+')
_YAML_NOISE = re.compile(r"""'[^']*'|"(?:[^"\\]|\\.)*"|(?:^|(?<=\s))#[^\n]*|[^\[\]{}'"#]+|['"#]""")


def _check_bracket_depth(text: str, noise: re.Pattern[str], source: str, max_depth: int) -> None:
    depth = 0
    for ch in noise.sub("", text):
        if ch in "[{":
            depth += 1
            if depth > max_depth:
                raise InputError(f"{source}: nested deeper than {max_depth} levels")
        elif ch in "]}":
            depth -= 1


def check_json_depth(text: str, source: str, max_depth: int = MAX_NESTING_DEPTH) -> None:
    """Refuse JSON text nested deeper than ``max_depth`` (or longer than
    ``MAX_JSON_TEXT_CHARS``) before ``json.loads`` recurses into it: one ``InputError``
    line, never a ``RecursionError``. A linear scan; strings are skipped."""
    if len(text) > MAX_JSON_TEXT_CHARS:
        raise InputError(f"{source}: {len(text)} characters is above the limit "
                         f"{MAX_JSON_TEXT_CHARS}")
    _check_bracket_depth(text, _JSON_NOISE, source, max_depth)


def check_yaml_flow_depth(text: str, source: str, max_depth: int = MAX_NESTING_DEPTH) -> None:
    """A fast refusal of YAML flow collections (``[``, ``{``) nested deeper than
    ``max_depth``, before the scanner looks ahead through them (quadratic in the nesting).
    Quoted strings and comments are skipped; block nesting is counted while composing."""
    _check_bracket_depth(text, _YAML_NOISE, source, max_depth)
