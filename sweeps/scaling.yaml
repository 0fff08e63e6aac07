# The default sweep of `make sweep`: how the search scales with the number of task instances
# and robots, under a tighter and a looser time available. Four families on the hospital's
# cleaning job (patient = notify, then floor + sanitise back to back):
#   wings: rooms 2 and 3 with cleaners r3 and r4, copied into k wings, each wing with its own
#          two cleaners: 6 to 48 instances, 2 to 16 robots;
#   fleet: the four patient rooms (12 instances) with 2 to 12 copies of cleaner r3 at its dock;
#   load:  cleaners r3 and r4 with rooms 2 and 3 repeated k times in place: 6 to 48 instances;
#   chains: the same two rooms, each patient job done d times in a row (ordered chains of
#          depth d): 6 to 48 instances, ordering constraints across the whole chain.
# 32 variants. Search settings are modest: measured 466 s of search in all, one variant after
# the other (the largest 30-100 s), so about 4 minutes on 2 workers.
name: scaling
problem: problems/hospital.mydsl
search: {strategy: direct, population: 20, generations: 20, semantics: kanoa}
seeds: [1]
limits: {time: 300, memory: 4096}
# Front quality against the exact front where the enumeration is within its limit (the 6- and
# 12-instance members with two robots: 64 and 4,096 allocations, under 3 s), else against the
# best-known front of each problem (every run recorded so far, under results/best-known/).
reference: exact-or-best-known
variants:
  - name: wings
    mission: [m3, m4]
    robots: [r3, r4]
    axes:
      combine: [[tasks, robots], time_available]
      tasks: {replicate: [1, 2, 4, 8], at: generated}
      robots: {clone: [r3, r4], times: [1, 2, 4, 8], at: generated}
      time_available: [40, 100]
  - name: fleet
    mission: [m3, m4, m5, m6]
    robots: [r3]
    axes:
      robots: {clone: [r3], times: [2, 4, 8, 12]}
      time_available: [40, 100]
  - name: load
    mission: [m3, m4]
    robots: [r3, r4]
    axes:
      tasks: {replicate: [1, 2, 4, 8]}
      time_available: [120, 240]
  - name: chains
    mission: [m3, m4]
    robots: [r3, r4]
    axes:
      chain_depth: [1, 2, 4, 8]
      time_available: [120, 240]
