"""Campaigns: a grid of training runs from one yaml file, trained, evaluated and exported by one command.

A campaign file (experiments/campaigns/*.yaml, read by `spec`) lists methods x scenarios x seeds
with their env steps, config overrides, evaluation episodes and the resources one run needs.
`python -m dgmrl_sumo campaign run FILE` trains every run that is not finished (resuming an
interrupted one from its checkpoints/last.pt), evaluates every trained run that has no evaluation
of its checkpoint, and skips the rest (`runner`). Runs go to the local backend (worker processes
on this machine, `local`) or to a Ray cluster (`ray_backend`); each run is `worker.run_one` in its
own process. `campaign status` prints the table of every run (`status`); `campaign export` copies
finished runs into checkpoints/ in the small committed form.
"""
