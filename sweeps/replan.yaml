# Replanning after events (spec §10), the paper's future work: each variant's front is found,
# then the events happen to the plan of its first front point (the least failure probability)
# and the rest of the mission is planned again; /replan records the events and the new front.
#   cleaner: cleaner r3 breaks at 15 (events/cleaner-breaks.yaml);
#   mover:   mover r1 breaks at 5: the joint moves have one mover left, so the rest is relaxed
#            (search.relax), the least critical moves dropped;
#   delays:  the movers' first move (12-22) ends 5 later, and r4's sanitising of room 4 (its
#            floor at 20-25) fails at 22.
name: replan
problem: problems/hospital.mydsl
search: {strategy: direct, semantics: kanoa}
seeds: [1, 2]
limits: {time: 300, memory: 4096}
reference: exact
variants:
  - name: cleaner
    description: cleaner r3 breaks at 15
    events: events/cleaner-breaks.yaml
  - name: mover
    description: mover r1 breaks at 5; the rest relaxed
    search: {relax: true}
    events: [{at: 5, robot: r1, event: broken}]
  - name: delays
    description: the first move 5 late, r4's floor in room 4 failed
    events:
      point: 0
      events:
        - {at: 20, robot: r1, instance: m1, event: delayed, by: 5}
        - {at: 20, robot: r2, instance: m1, event: delayed, by: 5}
        - {at: 22, robot: r4, instance: m5/1/0, event: failed}
