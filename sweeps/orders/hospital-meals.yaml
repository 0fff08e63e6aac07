# The hospital with lunch (problems/hospital-meals.mydsl): each mover serves one room between
# its two joint moves; the cleaners as in hospital-best.yaml, r4 sanitising before the floor.
r1: [m1, m7, m2]
r2: [m1, m8, m2]
r3: [m3/0, m3/1/0, m3/1/1, m4/0, m4/1/0, m4/1/1]
r4: [m6/0, m6/1/1, m6/1/0, m5/0, m5/1/1, m5/1/0]
