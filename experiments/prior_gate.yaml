# A gate over the expert prior (docs/training.md, "A gate over the prior"; chosen in
# docs/notebook/2026-12-18-recipe-screening.md, rounds 9-17): every 0.5 s three double-DQN heads on
# the frozen prior's features choose between letting the prior drive and stopping, and the prior is
# overridden only where all three agree. 50,000 simulation steps; best.pt is chosen on 100
# validation episodes (val reset seeds 0-49 and 200-249) every 10,000 steps.
extends: select_validation
family: gate
total_steps: 50000
