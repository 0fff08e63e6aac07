# The paper's efficiency variants (sweeps/paper.yaml) under two search strategies, side by side:
# `direct` (this project's default: NSGA-II over robot choices and priorities, with local
# search) and `pool` (the paper's: N allocations drawn, P orders each, one gene indexing the
# pairs). Both under the `kanoa` semantics and against each variant's exact front, so the
# report compares front quality and cost per variant: `kanoa report` puts the two
# configurations side by side (their runs solve the same problems) with the ratios of pool's
# medians to direct's.
name: compare
problem: problems/hospital.mydsl
search: {strategy: direct, population: 40, generations: 100, semantics: kanoa}
seeds: [1, 2, 3]
limits: {time: 600, memory: 4096}
reference: exact
variants:
  - name: v1-direct
    description: two movers over rooms 1 and 6
    mission: [m1, m2]
    robots: [r1, r2]
  - name: v1-pool
    description: two movers over rooms 1 and 6
    mission: [m1, m2]
    robots: [r1, r2]
    search: {strategy: pool, allocations: 30, orders: 10}
  - name: v2-direct
    description: two movers over all six rooms
    problem: problems/hospital-moves.mydsl
    robots: [r1, r2]
  - name: v2-pool
    description: two movers over all six rooms
    problem: problems/hospital-moves.mydsl
    robots: [r1, r2]
    search: {strategy: pool, allocations: 30, orders: 10}
  - name: v3-direct
    description: one cleaner over patient rooms 2-5
    mission: [m3, m4, m5, m6]
    robots: [r3]
  - name: v3-pool
    description: one cleaner over patient rooms 2-5
    mission: [m3, m4, m5, m6]
    robots: [r3]
    search: {strategy: pool, allocations: 30, orders: 10}
  - name: v4-direct
    description: two cleaners over patient rooms 2-5
    mission: [m3, m4, m5, m6]
    robots: [r3, r4]
  - name: v4-pool
    description: two cleaners over patient rooms 2-5
    mission: [m3, m4, m5, m6]
    robots: [r3, r4]
    search: {strategy: pool, allocations: 30, orders: 10}
  - name: v5-direct
    description: three cleaners over patient rooms 2-5
    mission: [m3, m4, m5, m6]
    robots: [r3, r4, r5]
  - name: v5-pool
    description: three cleaners over patient rooms 2-5
    mission: [m3, m4, m5, m6]
    robots: [r3, r4, r5]
    search: {strategy: pool, allocations: 30, orders: 10}
  - name: hospital-direct
    description: the full mission, five robots
  - name: hospital-pool
    description: the full mission, five robots
    search: {strategy: pool, allocations: 30, orders: 10}
