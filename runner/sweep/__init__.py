"""Sweep files: one base problem, named variants and scaling axes, expanded into validated runs.

A sweep file (``sweeps/*.yaml``) is read with ``yaml.safe_load``; every defect is one line
``file:line:column: message`` naming the key or item, raised before any work starts
(``load_sweep`` expands and validates every variant). Example::

    name: scaling                          # default: the file name without .yaml
    description: free text                 # optional, ignored
    problem: problems/hospital.mydsl       # base problem, relative to the sweep file
    search:                                # search settings (every key optional)
      strategy: direct                     # direct | pool
      population: 24                       # default: the problem's `system: evochecker
      generations: 20                      #   population`, else 32; generations: 100
      semantics: kanoa                     # kanoa | kanoa-2022
      allocations: 30                      # pool: allocations drawn (default: the
      orders: 10                           #   problem's `system:` line, else 30); orders: 10
      stall: 8                             # stop once the front is unchanged this long
      time_limit: 60                       # seconds: stop the search with the best front
      jobs: 1                              # processes checking models (not part of the key)
      builder: explicit                    # explicit | prism: how models reach Storm
    seeds: [1, 2]                          # 0..2**32-1, or `repeats: 3` (seeds 1, 2, 3;
                                           #   at most 1000); default [1]
    limits: {time: 120, memory: 2048}      # per variant run: wall seconds, MiB of address
                                           #   space, above what a process starts with
    axes:                                  # default axes of every variant (see below)
      time_available: [60, 100]
    variants:                              # default: one variant named after the problem
      - name: movers-2-rooms               # letters, digits, '.', '_', '-'; unique
        description: free text             # optional, kept in Variant.description
        problem: problems/other.mydsl      # optional: another base problem
        mission: [m1, m2]                  # keep only these mission tasks
        robots: [r1, r2]                   # keep only these robots
        constraints:                       # edits of the problem's constraints
          time_available: 60               # >= 1
          max_idle: 20                     # >= 0, or null: no max idle
          robots_needed: {move: 2}         # per atomic task type, >= 1
          all_deployed: true
          min_success: 0.5                 # in [0, 1], or null
        search: {generations: 10}          # overrides the sweep's search keys one by one
        seeds: [3]                         # or repeats: replaces the sweep's seeds
        limits: {time: 30}                 # overrides the sweep's limits key by key
        axes: {}                           # replaces the sweep's axes ({}: none)

Axes: each axis is a list of values; a variant expands into one problem per combination.

``tasks: {replicate: [1, 2, 4], at: existing | generated, mission: [m3, m4]}``
    Every listed mission task (default: all of the variant's) appears k times: the original and
    copies ``m3_2`` .. ``m3_k``, appended after the originals by copy number. ``at: existing``
    (default) keeps the copy's locations; ``at: generated`` puts copy j in wing j: each
    instance at the twin of its original's location (a subtask whose instances lie at several
    locations cannot be moved: an error).
``robots: {clone: [r3, r4], times: [1, 2, 4], at: existing | generated | [dock1, dock2]}``
    Every listed robot (default: all of the variant's) appears k times: the original and clones
    ``r3_2`` .. ``r3_k`` with the same velocity, capabilities and per-robot task limits (and
    work areas), appended after the robots by clone number. Clones start at the template's start
    (``existing``, default), at the twin of that start in wing j (``generated``), or at the
    listed locations in turn (clone j at item (j - 2) mod n).
``time_available: [60, 100]``, ``max_idle: [10, 20]``
    set that constraint.
``robots_needed: [2, 3]`` or ``{tasks: [move], values: [2, 3]}``
    set ``robots needed`` of these atomic task types (default: every joint type, needing more
    than one robot, of the variant's mission); more than the robots able to do it is an error.
``chain_depth: [1, 2, 3]`` or ``{mission: [m3], values: [1, 2, 3]}``
    depth d turns mission task m of task T (default: every mission task of the variant) into
    ``T_chain<d>``: T done d times, one after the other, as nested ordered compound tasks
    ``T_chain<k> = subtasks [T, T_chain<k-1>] ordered: true`` (``T_chain1`` = T). Instances
    become ``m/0/...`` (first T), ``m/1/0/...`` (second), ...; d = 1 leaves m alone. Mission
    tasks with per-subtask locations (``at [..]``, ``but [..]``) cannot be chained.
``window_width: [5, 10, 20]`` or ``{mission: [m7], values: [5, 10]}``
    width w gives each listed mission task's time window (default: every window of the
    variant's mission, its copies' included) the close E + w, where E is where it opens; a
    listed task without a window is an error.
``retries: [0, 1, 2]`` or ``{tasks: [floor, sanitise], values: [0, 1]}``
    count n gives every robot's capability of these atomic task types (default: all) the
    recovery ``on failure: retry n`` (spec §8; 0: ``continue``); an unknown type is an error.
``combine: product | zip | [[tasks, robots], time_available]``
    product (default) of all axes; zip: all axes advance together (same length); a list of
    groups: the axes of a group are zipped, the groups (and any axis not listed) multiplied.

Within a variant, edits apply in this order: mission and robots subsets, the constraint edits,
then the axes chain_depth, tasks, window_width, robots, retries, robots_needed,
time_available, max_idle. Constraints of the problem that name a removed mission task or robot
are dropped; copies and clones get no ``allocate`` lines. Each combination is validated
(``kanoa.language.validation``); a defect of the edited problem is reported at the sweep key that
made it (``robots``, the axis value, ...) with the problem's own message. Each combination is then
repeated per seed, in order: variants, combinations (first axis or group slowest), seeds.

The edits themselves are kanoa/model/transform.py's (usable without a sweep file).

Generated locations (wings): copy j lives in wing j, a translated copy of the base world on a
grid four wings wide (wing 1 is the world itself). The twin of location L in wing j is ``L_j``,
offset by ((j-1) mod 4 * P_x, (j-1) div 4 * P_y): with W x H the extent of the world's
locations and obstacles and g = max(1, ceil(max(W, H) / 2)), P_x = ceil(W) + g and
P_y = ceil(H) + g (16 and 17 for the hospital). Every distance a twin needs is given as a
path: the base distance of the original locations (given path, else the reverse path; 0 between
a location and its twin) plus the rounded-up distance between the wing offsets. Pairs whose
originals have no given path keep the geometric distance (Euclidean, or roadmap around
obstacles). Generated locations cannot be combined with work areas.

Variant names: ``<variant>-<tag>...-s<seed>``, one tag per axis in file order: ``tasks<k>``,
``robots<k>``, ``t<time available>``, ``idle<max idle>``, ``need<robots needed>``,
``depth<d>``; e.g. ``hospital-tasks2-robots4-t100-s1``. ``Variant.params`` is a JSON-ready
description of everything that determines a run (base problem file and its SHA-256, edits, axis
values, search settings, seed, limits); ``Variant.key`` hashes it, so the same parameters give
the same key across runs (for resuming). YAML anchors and ``<<`` merges work as usual; a key
given twice in one mapping is an error, and so are aliases standing for more than
``runner.files.yaml_file.MAX_ALIAS_VALUES`` values (a YAML bomb).
"""

from __future__ import annotations

from runner.sweep.expand import expand, settings_of
from runner.sweep.model import (
    MAX_REPEATS,
    MAX_SEED,
    Axes,
    Axis,
    Sweep,
    Variant,
    VariantSpec,
    process_address_space_mb,
)
from runner.sweep.read import load_sweep
from runner.sweep.select import dry_run_table, select_variants

__all__ = [
    "MAX_REPEATS",
    "MAX_SEED",
    "Axes",
    "Axis",
    "Sweep",
    "Variant",
    "VariantSpec",
    "dry_run_table",
    "expand",
    "load_sweep",
    "process_address_space_mb",
    "select_variants",
    "settings_of",
]
