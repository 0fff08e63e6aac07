# Hospital: movers go to room1 first; r3 cleans rooms 2 and 3, r4 rooms 5 and 4, notify first.
r1: [m1, m2]
r2: [m1, m2]
r3: [m3/0, m3/1/0, m3/1/1, m4/0, m4/1/0, m4/1/1]
r4: [m6/0, m6/1/0, m6/1/1, m5/0, m5/1/0, m5/1/1]
