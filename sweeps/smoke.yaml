# A quick sweep for tests and a first look: four small variants, small search settings, one
# seed; the whole sweep runs in a few seconds.
name: smoke
problem: problems/hospital.mydsl
search: {strategy: direct, population: 8, generations: 4, semantics: kanoa}
seeds: [1]
limits: {time: 60, memory: 2048}
variants:
  - name: movers
    description: the two movers over rooms 1 and 6
    mission: [m1, m2]
    robots: [r1, r2]
  - name: cleaner
    description: one cleaner over patient rooms 2 and 3
    mission: [m3, m4]
    robots: [r3]
  - name: wings
    description: one cleaner and one room, copied into a second wing with its own cleaner
    mission: [m3]
    robots: [r3]
    axes:
      combine: zip
      tasks: {replicate: [2], at: generated}
      robots: {clone: [r3], times: [2], at: generated}
  - name: warehouse
    description: unloading at the dock and one inventory count, distances around the racks
    problem: problems/warehouse.mydsl
    mission: [m1, m5]
    search: {strategy: pool, population: 8, generations: 3, allocations: 4, orders: 2}
