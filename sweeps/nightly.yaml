# The nightly performance sweep (`make nightly`, runner/nightly.py): a fixed, representative
# set of variants with fixed seeds, so that its figures (time, memory, model sizes, front
# quality) can be compared night after night. The history is kept per variant name: rename a
# variant whose meaning changes, or its old baseline will judge it. The longest variants come
# first so that the two workers finish together. 23 variants; measured: 150 s on 2 workers of
# an otherwise idle 2-core machine (290 s of CPU in all), so about 2.5 minutes (longer when the
# machine is shared).
name: nightly
problem: problems/hospital.mydsl
search: {strategy: direct, population: 40, generations: 100, semantics: kanoa}
seeds: [1]
limits: {time: 300, memory: 4096}
# Front quality (hv_ratio, igd_plus): v1 against its exact front, the rest against the
# best-known front of every run so far.
reference: best-known
variants:
  # Scaling: large missions (wings with stall 0: every generation runs, a fixed amount of
  # search on 24 instances and 8 robots).
  - name: load
    description: cleaners r3 and r4 with rooms 2 and 3 repeated eight times in place (48 instances)
    mission: [m3, m4]
    robots: [r3, r4]
    search: {population: 20, generations: 20}
    constraints: {time_available: 120}
    seeds: [1, 2]
    axes:
      tasks: {replicate: [8]}
  - name: wings
    description: rooms 2 and 3 with cleaners r3 and r4 in four wings (24 instances, 8 robots)
    mission: [m3, m4]
    robots: [r3, r4]
    search: {population: 24, generations: 20, stall: 0}
    seeds: [1, 2]
    axes:
      combine: zip
      tasks: {replicate: [4], at: generated}
      robots: {clone: [r3, r4], times: [4], at: generated}
  # The paper's variants and the full hospital mission, with its search settings.
  - name: v2
    description: "paper v2: two movers over all six rooms"
    problem: problems/hospital-moves.mydsl
    robots: [r1, r2]
    seeds: [1, 2]
  - name: hospital
    description: the paper's full mission, five robots, five seeds
    seeds: [1, 2, 3, 4, 5]
  - name: v4
    description: "paper v4: two cleaners over patient rooms 2-5"
    mission: [m3, m4, m5, m6]
    robots: [r3, r4]
    seeds: [1, 2, 3]
  - name: v5
    description: "paper v5: three cleaners over patient rooms 2-5"
    mission: [m3, m4, m5, m6]
    robots: [r3, r4, r5]
    seeds: [1, 2, 3]
  - name: v1
    description: "paper v1: two movers over rooms 1 and 6"
    mission: [m1, m2]
    robots: [r1, r2]
    reference: exact
  # Obstacles (roadmap distances) and the paper's pool strategy.
  - name: warehouse
    description: the whole warehouse, distances on the roadmap around the racks, pool strategy
    problem: problems/warehouse.mydsl
    search: {strategy: pool, population: 24, generations: 20, allocations: 30, orders: 10}
    seeds: [1, 2, 3]
  # Structure: ordered chains across the mission; many robots on a tight time available.
  - name: chains
    description: rooms 2 and 3, each patient job done four times in a row (ordered chains)
    mission: [m3, m4]
    robots: [r3, r4]
    search: {population: 20, generations: 20}
    constraints: {time_available: 120}
    axes:
      chain_depth: [4]
  - name: fleet
    description: the four patient rooms with eight copies of cleaner r3 and 40 time units
    mission: [m3, m4, m5, m6]
    robots: [r3]
    search: {population: 20, generations: 20}
    constraints: {time_available: 40}
    axes:
      robots: {clone: [r3], times: [8]}
