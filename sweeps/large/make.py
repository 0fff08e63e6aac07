"""Writes the problems of sweeps/large.yaml: the hospital's floor grown to 24, 36 and 48 rooms.

    python sweeps/large/make.py                  # rewrites floor24.mydsl ... floor48.mydsl
    python sweeps/large/make.py fronts [SECONDS] # long searches into floorN-front.csv

    python sweeps/large/make.py merge NAME FRONT.csv ... # add other searches' fronts
    python sweeps/large/make.py exact NAME [SECONDS]     # the exact front, where it is proven

`exact` runs the exact strategy (kanoa/exact/certified.py: constraint programming) and writes its
front as NAME-front.csv only when it proves the front complete (floor6: 7 points in 150-300 s).

`fronts` builds the best-known reference fronts of the sweep: per floor, a search with twice
the default population, a stall rule of 20 generations, up to 20 polishes of its front
(kanoa/search/local/pareto_local.py) and at most SECONDS (default 600; such searches now end by their stall
rule after 40-160 s, 2-4 times a default search), seed 101, merged with the points the file
already holds (so a rerun only adds);
`merge` adds the points of other searches of the same problem (a `pareto.csv` of `kanoa
solve`, say). The first line says how many searches it merges.

The floor is a grid of rooms, six to a row and 6 apart (5 between rows), with the robots' docks
in a corridor across its middle; no distances are given, so travel is the straight line. The
corner rooms and those beside them hold objects that two movers shift jointly (the hospital's
`move`); every other room has a patient (notify, then floor and sanitise back to back). As in the
hospital, most cleaners are careful (p 0.99) and one in four is twice as fast and less reliable
(p 0.90-0.95). Movers may also notify patients, which links them to the cleaners: the mission
is one connected part. The farthest room is within 45 of every dock: every robot can reach
every room in the time available.

tests/test_large_sweep.py checks that the committed files are what this script writes.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent
COLUMNS = 6
DX, DY = 6.0, 5.0


@dataclass(frozen=True)
class Floor:
    rooms: int
    moves: int  # rooms holding an object to move jointly; the rest have patients
    movers: int
    cleaners: int  # one in four of them fast
    time_available: int


FLOORS = {
    "floor6": Floor(rooms=6, moves=1, movers=2, cleaners=4, time_available=150),
    "floor12": Floor(rooms=12, moves=4, movers=2, cleaners=4, time_available=150),
    "floor24": Floor(rooms=24, moves=4, movers=2, cleaners=8, time_available=150),
    "floor36": Floor(rooms=36, moves=6, movers=4, cleaners=12, time_available=150),
    "floor48": Floor(rooms=48, moves=8, movers=4, cleaners=16, time_available=150),
}


def _rooms(n: int) -> list[tuple[float, float]]:
    rows = n // COLUMNS
    out = []
    for r in range(rows):
        # a corridor of docks lies between the middle rows
        y = r * DY + (4.0 if r >= rows // 2 else 0.0)
        out.extend((c * DX, y) for c in range(COLUMNS))
    return out


def _move_rooms(n: int, moves: int) -> list[int]:
    """Corners first, then the rooms beside them: spread over the floor."""
    last = n - 1
    order = [0, COLUMNS - 1, last - COLUMNS + 1, last, 1, COLUMNS - 2, last - COLUMNS + 2, last - 1]
    return order[:moves]


def problem_text(name: str, floor: Floor) -> str:
    rooms = _rooms(floor.rooms)
    rows = floor.rooms // COLUMNS
    corridor = (rows // 2) * DY - DY / 2 + 2.0  # between the middle rows
    robots = floor.movers + floor.cleaners
    lines = [
        f"// {name}: the hospital's floor grown to {floor.rooms} rooms (written by make.py).",
        f"// {floor.moves} joint moves, {floor.rooms - floor.moves} patients, "
        f"{floor.movers} movers and {floor.cleaners} cleaners.",
        "ProblemSpecification {",
        "WorldModel:",
    ]
    moves = set(_move_rooms(floor.rooms, floor.moves))
    for k, (x, y) in enumerate(rooms, start=1):
        what = "storage" if k - 1 in moves else "patient room"
        lines.append(f'    room{k} : (x {x:.1f} y {y:.1f} description "{what} {k}")')
    width = (COLUMNS - 1) * DX
    for k in range(1, robots + 1):
        x = width * (k - 0.5) / robots
        lines.append(f'    dock{k} : (x {x:.1f} y {corridor:.1f} description "start of r{k}")')
    lines += [
        "",
        "TasksModel:",
        '    move    : 2 robots needed (description: "move an object jointly")',
        '    floor   : 1 robots needed (description: "clean the floor")',
        '    sanitise: 1 robots needed (description: "sanitise surfaces")',
        '    notify  : 1 robots needed (description: "tell the patient")',
        "    clean   : subtasks [floor, sanitise] consecutive: true",
        "    patient : subtasks [notify, clean] ordered: true consecutive: false",
        "",
        "RobotsModel:",
        "  robots:",
    ]
    # movers and cleaners alternate along the corridor
    kinds = ["mover"] * floor.movers + ["cleaner"] * floor.cleaners
    spread = sorted(range(robots), key=lambda k: (k * floor.movers) % robots)
    placed = dict(zip(spread, kinds, strict=True))
    cleaner = 0
    for k in range(robots):
        name_k = f"r{k + 1}"
        lines.append(
            f"    {name_k}: at initial location dock{k + 1} has velocity "
            + ("1.0" if placed[k] == "mover" else ("2.0" if cleaner % 4 == 3 else "1.0"))
        )
        if placed[k] == "mover":
            lines += [
                "        can do (move   - time required: 10.0, success probability: 0.9,",
                "                notify - time required: 2.0, success probability: 0.98)",
            ]
            continue
        if cleaner % 4 == 3:  # fast, less reliable
            lines += [
                "        can do (floor    - time required: 2.0, success probability: 0.90,",
                "                sanitise - time required: 3.0, success probability: 0.90,",
                "                notify   - time required: 1.0, success probability: 0.95)",
            ]
        else:
            lines += [
                "        can do (floor    - time required: 5.0, success probability: 0.99,",
                "                sanitise - time required: 4.0, success probability: 0.99,",
                "                notify   - time required: 1.0, success probability: 0.99)",
            ]
        cleaner += 1
    lines += ["", "Mission:"]
    for k in range(1, floor.rooms + 1):
        if k - 1 in moves:
            lines.append(f'    m{k}: atomic task move at room{k} ("move the bed in room {k}")')
        else:
            lines.append(f"    m{k}: compound task patient at room{k}")
    lines += ["", f"    time available: {floor.time_available}", "}", ""]
    return "\n".join(lines)


def long_front(name: str, seconds: float, seeds: tuple[int, ...]) -> None:
    import time

    from kanoa.model.instances import expand_mission
    from kanoa.language.parser import parse_file
    from kanoa.search.nsga import Settings, search, sized_settings
    from kanoa.schedule.semantics import KANOA
    from kanoa.model.world import distances, needed_pairs

    path = HERE / f"{name}.mydsl"
    problem = parse_file(path)
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    population, generations = sized_settings(problem, mission)
    runs, points = _known(name)
    for seed in seeds:
        settings = Settings(
            population=2 * population,
            generations=100 * generations,
            stall=20,
            polishes=20,
            seed=seed,
            time_limit=seconds,
        )
        start = time.perf_counter()
        result = search(problem, mission, table, KANOA, settings)
        points += [c.vector for c in result.front if c.vector is not None]
        runs += 1
        print(
            f"{name} seed {seed}: {len(result.front)} points, {len(result.archive)} candidates, "
            f"{time.perf_counter() - start:.0f} s",
            flush=True,
        )
    _write(name, runs, points)


def _known(name: str) -> tuple[int, list[tuple[float, float, float]]]:
    """How many searches the front file merges, and its points."""
    import csv

    out = HERE / f"{name}-front.csv"
    if not out.exists():
        return 0, []
    lines = out.read_text().splitlines()
    runs = int(lines[0].split("merges ")[1].split(" ")[0])
    return runs, [tuple(map(float, row)) for row in csv.reader(lines[2:])]  # type: ignore[misc]


def _write(name: str, runs: int, points: list[tuple[float, float, float]]) -> None:
    from kanoa.pareto.indicators import non_dominated

    out = HERE / f"{name}-front.csv"
    front = sorted(non_dominated(points))
    text = [
        f"# best-known front of {name}: merges {runs} searches (make.py fronts: long "
        "searches; and other searches' fronts, make.py merge)",
        "failure_probability,idle,travel",
        *(f"{f!r},{i:g},{t:g}" for f, i, t in front),
    ]
    out.write_text("\n".join(text) + "\n")
    print(f"{out.name}: {len(front)} points from {runs} searches")


def exact(name: str, seconds: float | None) -> bool:
    """The certified front of a floor, written when proven complete."""
    from kanoa.exact.certified import certified_front
    from kanoa.model.instances import expand_mission
    from kanoa.language.parser import parse_file
    from kanoa.schedule.semantics import KANOA
    from kanoa.model.world import distances, needed_pairs

    problem = parse_file(HERE / f"{name}.mydsl")
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    front = certified_front(problem, mission, table, KANOA, time_limit=seconds)
    print(f"{name}: {len(front.points)} points, complete {front.complete}, {front.seconds:.0f} s")
    if not front.complete:
        return False
    write_exact(name, [p.vector for p in front.points])
    return True


def write_exact(name: str, points: list[tuple[float, float, float]]) -> None:
    out = HERE / f"{name}-front.csv"
    text = [
        f"# exact front of {name}: proven complete by the constraint model (make.py exact, "
        "kanoa solve --strategy exact)",
        "failure_probability,idle,travel",
        *(f"{f!r},{i:g},{t:g}" for f, i, t in sorted(points)),
    ]
    out.write_text("\n".join(text) + "\n")


def merge(name: str, files: list[str]) -> None:
    import csv

    runs, points = _known(name)
    for f in files:
        with open(f) as handle:
            rows = list(csv.DictReader(line for line in handle if not line.startswith("#")))
        points += [
            (float(r["failure_probability"]), float(r["idle"]), float(r["travel"])) for r in rows
        ]
        runs += 1
    _write(name, runs, points)


def main(argv: list[str]) -> int:
    if argv[:1] == ["merge"] and len(argv) >= 3:
        merge(argv[1], argv[2:])
        return 0
    if argv[:1] == ["exact"] and len(argv) >= 2:
        return 0 if exact(argv[1], float(argv[2]) if len(argv) > 2 else None) else 1
    if argv[:1] == ["fronts"]:
        seconds = float(argv[1]) if len(argv) > 1 else 600.0
        names = argv[2:] or list(FLOORS)
        for name in names:
            long_front(name, seconds, (101,))
        return 0
    for name, floor in FLOORS.items():
        (HERE / f"{name}.mydsl").write_text(problem_text(name, floor))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
