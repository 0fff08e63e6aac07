"""A lone robot with two jobs on given paths (a -> b -> c, the only plan shorter than 10), for
tests of rounding: distances with many decimals, and minimum successes near what plans reach."""

from __future__ import annotations

from kanoa.language import parse
from kanoa.model import Distances, Mission, Problem, distances, expand_mission, needed_pairs

LONE = """ProblemSpecification {
WorldModel:
    a : (x 0.0 y 0.0)
    b : (x 0.0 y 1.0)
    c : (x 0.0 y 2.0)
    a to b, distance DISTANCE
    b to c, distance DISTANCE
    a to c, distance 5.0
    c to b, distance 5.0
TasksModel:
    t : 1 robots needed
RobotsModel:
  robots:
    r1: at initial location a has velocity 1.0
        can do (t - time required: 1.0, success probability: 0.9)
Mission:
    m1: atomic task t at b
    m2: atomic task t at c
    time available: 50
    MINIMUM
}"""


def lone(distance: str = "3.0", minimum: str = "") -> Problem:
    text = LONE.replace("DISTANCE", distance).replace("MINIMUM", minimum)
    return parse(text, "lone.mydsl")


def lone_setup(problem: Problem) -> tuple[Mission, Distances]:
    mission = expand_mission(problem)
    return mission, distances(problem, needed_pairs(problem, mission.sites))
