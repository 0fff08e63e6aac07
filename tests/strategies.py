"""Hypothesis strategies: random small, valid problems built directly as model objects."""

from __future__ import annotations

from hypothesis import strategies as st

from kanoa.language import validate
from kanoa.model import (
    Area,
    Assignment,
    AtomicTask,
    Capability,
    CompoundTask,
    Constraints,
    Location,
    MissionTask,
    Problem,
    ProblemError,
    Robot,
    TaskLimit,
)


@st.composite
def small_problems(
    draw: st.DrawFn,
    max_robots: int = 4,
    max_mission: int = 4,
    global_rules: bool = True,
    areas: bool = True,
    min_robots: int = 1,
) -> Problem:
    """A valid problem with min_robots..max_robots robots, joint, ordered and consecutive
    tasks."""
    n_loc = draw(st.integers(2, 4))
    locations = tuple(
        Location(f"l{i}", float(draw(st.integers(0, 9))), float(draw(st.integers(0, 9))))
        for i in range(n_loc)
    )
    n_robots = draw(st.integers(min_robots, max_robots))
    atomic = []
    for i in range(draw(st.integers(1, 3))):
        needed = draw(st.integers(1, min(2, n_robots)))
        atomic.append(AtomicTask(f"a{i}", needed, f"l{draw(st.integers(0, n_loc - 1))}"))
    names = [t.name for t in atomic]
    compound = []
    for i in range(draw(st.integers(0, 2))):
        subs = tuple(draw(st.lists(st.sampled_from(names), min_size=2, max_size=3)))
        ordered, consecutive = draw(st.booleans()), draw(st.booleans())
        compound.append(CompoundTask(f"c{i}", subs, ordered=ordered, consecutive=consecutive))
    if len(compound) == 2 and draw(st.booleans()):
        # nest the first compound task into the second
        c0, c1 = compound
        compound[1] = CompoundTask(
            "c1", (c0.name, *c1.subtasks[:2]), ordered=c1.ordered, consecutive=c1.consecutive
        )
    robots = []
    for r in range(n_robots):
        skills = draw(st.lists(st.sampled_from(names), min_size=1, unique=True))
        caps = tuple(
            Capability(t, float(draw(st.integers(0, 6))), draw(st.sampled_from([0.8, 0.9, 1.0])))
            for t in skills
        )
        robots.append(
            Robot(
                f"r{r}",
                f"l{draw(st.integers(0, n_loc - 1))}",
                draw(st.sampled_from([1.0, 2.0])),
                caps,
            )
        )
    # every type must be doable by enough robots: give missing skills to the first robots
    for t in atomic:
        capable = [r for r in robots if r.can_do(t.name)]
        for k in range(len(robots)):
            if len(capable) >= t.robots_needed:
                break
            rb = robots[k]
            if not rb.can_do(t.name):
                robots[k] = Robot(
                    rb.name, rb.start, rb.velocity, (*rb.capabilities, Capability(t.name, 2.0, 0.9))
                )
                capable.append(robots[k])
    mission = []
    for i in range(draw(st.integers(1, max_mission))):
        task = draw(st.sampled_from(names + [c.name for c in compound]))
        if task.startswith("c"):
            mission.append(
                MissionTask(
                    f"m{i}", task, "compound_at", location=f"l{draw(st.integers(0, n_loc - 1))}"
                )
            )
        else:
            mission.append(MissionTask(f"m{i}", task, "atomic"))
    constraints = Constraints(time_available=draw(st.integers(5, 60)))
    if global_rules:
        limits = ()
        if draw(st.booleans()):
            limits = (TaskLimit(f"r{draw(st.integers(0, n_robots - 1))}", draw(st.integers(1, 4))),)
        assignments = ()
        if draw(st.booleans()):
            m = draw(st.sampled_from(mission))
            assignments = (Assignment(m.name, f"r{draw(st.integers(0, n_robots - 1))}"),)
        constraints = Constraints(
            time_available=constraints.time_available,
            all_deployed=draw(st.booleans()),
            task_limits=limits,
            assignments=assignments,
            areas=(
                (
                    Area(
                        f"r{draw(st.integers(0, n_robots - 1))}",
                        "x",
                        high=float(draw(st.integers(0, 9))),
                    ),
                )
                if areas and draw(st.booleans())
                else ()
            ),
        )
    problem = Problem(
        "random",
        locations,
        (),
        (),
        (*atomic, *compound),
        tuple(robots),
        tuple(mission),
        constraints,
    )
    try:
        validate(problem)
    except ProblemError:  # e.g. an assignment to a robot that cannot do the task
        from hypothesis import reject

        reject()
    return problem


@st.composite
def trade_off_problems(draw: st.DrawFn, max_robots: int = 3, max_mission: int = 5) -> Problem:
    """A valid problem whose front usually has several points: 2..max_robots robots that can
    all do every type, with their own successes, speeds and starts, over atomic, joint and
    ordered tasks at several locations."""
    n_loc = draw(st.integers(3, 5))
    locations = tuple(
        Location(f"l{i}", float(draw(st.integers(0, 20))), float(draw(st.integers(0, 20))))
        for i in range(n_loc)
    )
    n_robots = draw(st.integers(2, max_robots))
    atomic = [AtomicTask(f"a{i}", 1, None) for i in range(2)]
    atomic.append(AtomicTask("j", 2, None))
    compound = [CompoundTask("c", ("a0", "a1"), ordered=True, consecutive=draw(st.booleans()))]
    robots = tuple(
        Robot(
            f"r{r}",
            f"l{draw(st.integers(0, n_loc - 1))}",
            draw(st.sampled_from([1.0, 2.0])),
            tuple(
                Capability(
                    t.name,
                    float(draw(st.integers(1, 5))),
                    draw(st.sampled_from([0.7, 0.8, 0.9, 0.95, 1.0])),
                )
                for t in atomic
            ),
        )
        for r in range(n_robots)
    )
    mission = []
    for i in range(draw(st.integers(2, max_mission))):
        task = draw(st.sampled_from(["a0", "a1", "j", "c"]))
        at = f"l{draw(st.integers(0, n_loc - 1))}"
        if task == "c":
            mission.append(MissionTask(f"m{i}", task, "compound_at", location=at))
        else:
            mission.append(MissionTask(f"m{i}", task, "atomic_at", location=at))
    problem = Problem(
        "trade-off",
        locations,
        (),
        (),
        (*atomic, *compound),
        robots,
        tuple(mission),
        Constraints(time_available=draw(st.integers(30, 120))),
    )
    validate(problem)
    return problem


@st.composite
def routing_problems(draw: st.DrawFn, max_robots: int = 3, max_mission: int = 6) -> Problem:
    """Robots alike (the same skills, times and success), mission tasks at random places: what
    moves between routes cost or save is travel alone, as in vehicle routing."""
    n_loc = draw(st.integers(4, 7))
    locations = tuple(
        Location(f"l{i}", float(draw(st.integers(0, 20))), float(draw(st.integers(0, 20))))
        for i in range(n_loc)
    )
    atomic = (AtomicTask("a0", 1, "l0"), AtomicTask("a1", 1, "l0"))
    compound = (CompoundTask("c0", ("a0", "a1"), ordered=True, consecutive=draw(st.booleans())),)
    caps = (Capability("a0", 1.0, 0.9), Capability("a1", 2.0, 0.95))
    robots = tuple(
        Robot(f"r{r}", f"l{draw(st.integers(0, n_loc - 1))}", 1.0, caps)
        for r in range(draw(st.integers(2, max_robots)))
    )
    mission = []
    for i in range(draw(st.integers(3, max_mission))):
        task, at = draw(st.sampled_from(["a0", "c0"])), f"l{draw(st.integers(0, n_loc - 1))}"
        form = "atomic_at" if task == "a0" else "compound_at"
        mission.append(MissionTask(f"m{i}", task, form, location=at))
    problem = Problem(
        "routing",
        locations,
        (),
        (),
        (*atomic, *compound),
        robots,
        tuple(mission),
        Constraints(1000),
    )
    validate(problem)
    return problem
