# The efficiency variants of the KANOA paper (FMAS 2022) on its hospital mission, plus the full
# mission: v1 two movers over two rooms, v2 two movers over all six rooms, v3-v5 one, two and
# three cleaners over the patient rooms 2-5.
name: paper
problem: problems/hospital.mydsl
search: {strategy: direct, population: 40, generations: 100, semantics: kanoa}
seeds: [1, 2, 3]
limits: {time: 600, memory: 4096}
# Front quality: against the exact front of each variant, enumerated before its search
# (kanoa/exact/exhaustive.py: measured 0.0-0.2 s for v1-v4, 2.0-2.2 s for v5 and the whole hospital,
# whose 531,441 allocations the bound leaves one or two to examine).
reference: exact
variants:
  - name: v1
    description: two movers over rooms 1 and 6
    mission: [m1, m2]
    robots: [r1, r2]
  - name: v2
    description: two movers over all six rooms
    problem: problems/hospital-moves.mydsl
    robots: [r1, r2]
  - name: v3
    description: one cleaner over patient rooms 2-5
    mission: [m3, m4, m5, m6]
    robots: [r3]
  - name: v4
    description: two cleaners over patient rooms 2-5
    mission: [m3, m4, m5, m6]
    robots: [r3, r4]
  - name: v5
    description: three cleaners over patient rooms 2-5
    mission: [m3, m4, m5, m6]
    robots: [r3, r4, r5]
  - name: hospital
    description: the full mission, five robots
