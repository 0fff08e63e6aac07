# Recovery after failure (spec §8) and time windows (§7), the paper's future work, as one sweep:
#   retry: the hospital whose cleaners retry a failed floor or sanitising job up to n times
#          (0: today's rule, the instance fails and the robot goes on): success up, expected
#          idle and the models' states up;
#   lunch: the hospital with lunch (problems/hospital-meals.mydsl), its lunch windows
#          [40, 40 + w] narrow or wide, with the cleaners retrying or not.
# Each front is judged against the exact one where the enumeration applies (without recovery:
# it takes seconds), else against the best known.
name: recovery
problem: problems/hospital.mydsl
search: {strategy: direct, semantics: kanoa}
seeds: [1, 2]
limits: {time: 300, memory: 4096}
reference: exact-or-best-known
variants:
  - name: retry
    description: cleaners retry floor and sanitising jobs up to n times
    axes:
      retries: {tasks: [floor, sanitise], values: [0, 1, 2, 3]}
  - name: lunch
    description: lunch windows [40, 40 + w] in rooms 2 and 4, cleaners retrying n times
    problem: problems/hospital-meals.mydsl
    axes:
      window_width: {mission: [m7, m8], values: [4, 20]}
      retries: {tasks: [floor, sanitise], values: [0, 2]}
