# Time windows (spec §7) on the hospital with lunch (problems/hospital-meals.mydsl): the movers
# serve lunch in rooms 2 and 4 in a window that opens at 40 and closes w later, and room 3 must
# be ready by 45. Narrow windows make the movers wait for the opening, or rule out the plans
# where a mover serves both rooms; wide ones leave the plain hospital's trade-offs. Each front
# is judged against the exact one (the enumeration takes a few seconds).
name: windows
problem: problems/hospital-meals.mydsl
search: {strategy: direct, semantics: kanoa}
seeds: [1, 2]
limits: {time: 120, memory: 4096}
reference: exact
variants:
  - name: lunch
    description: lunch windows [40, 40 + w] in rooms 2 and 4
    axes:
      window_width: {mission: [m7, m8], values: [4, 6, 10, 20, 60]}
