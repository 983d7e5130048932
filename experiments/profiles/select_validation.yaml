# best.pt chosen on validation traffic, the gate recipe's rule: 100 deterministic episodes (val
# reset seeds 0-49 and 200-249) every 10,000 simulation steps, the starting policy among the
# candidates. A profile, not a method: method files name it in `extends:`.
select:
  rule: validation
  every: 10000
  episodes: 50
  starts: [0, 200]
