# Connected missions: the hospital's floor grown to 6, 12, 24, 36 and 48 rooms (sweeps/large/,
# written by make.py): 16, 28, 64, 96 and 128 task instances, 6 to 20 robots, joint moves and
# ordered patient jobs, every room within reach of every robot. The search runs at its default
# settings (population and generations sized from the mission), three seeds each, and is scored
# against the fronts committed beside the problems: floor6's exact front (make.py exact: proven
# complete by the constraint model), and best-known fronts elsewhere (make.py fronts: searches
# of up to 600 s, 10 to 30 times a default search's time, merged with the fronts of other
# searches and of the exact strategy's proven points).
name: large
# bound: after each search, its front's proven gaps (kanoa solve --bound 60; the report's
# trav gap and idle gap columns): spanning trees and CP-SAT's bounds, 20 s per objective
search: {strategy: direct, semantics: kanoa, bound: 60}
seeds: [1, 2, 3]
limits: {time: 900, memory: 4096}
variants:
  - name: floor6
    description: 6 rooms, 6 robots, 16 instances
    problem: large/floor6.mydsl
    reference: large/floor6-front.csv
  - name: floor12
    description: 12 rooms, 6 robots, 28 instances
    problem: large/floor12.mydsl
    reference: large/floor12-front.csv
  - name: floor24
    description: 24 rooms, 10 robots, 64 instances
    problem: large/floor24.mydsl
    reference: large/floor24-front.csv
  - name: floor36
    description: 36 rooms, 16 robots, 96 instances
    problem: large/floor36.mydsl
    reference: large/floor36-front.csv
  - name: floor48
    description: 48 rooms, 20 robots, 128 instances
    problem: large/floor48.mydsl
    reference: large/floor48-front.csv
