# A user study (app/study/config.py): the paper's protocol (SPEC 8). Copy this file, edit
# the copy, then:
#   gazeguide study plan  my_study.yaml              # the schedule: order and seeds
#   gazeguide study run   my_study.yaml --simulated --workers 2   # simulated operators
#   gazeguide study report runs/<name> --html        # statistics and figures
# With people, the supervisor runs the trials from the console (the study panel).
name: paper-protocol          # the study's folder: runs/<name>/ (study.sqlite + traces)
seed: 2024                    # the orders and each trial's scene seed come from it
participants: 6               # a count (P1..Pn) or a list of ids, e.g. [P01, P02, P07]
tasks: [cutting, grasping]
assistance: [none, guidance, boundary]
intent_adjustment: [true, false]   # each aid with and without intent adjustment
trials_per_condition: 2       # the paper ran 2-3
order:
  counterbalance: latin_square  # latin_square (Williams design) | random
  block_by_task: true           # one task's conditions, then the other's; alternating
simulated:                    # only with --simulated
  population_seed: 0          # participant i = simulated operator population member i
  max_sim_s: null             # null: the simulation's trial timeout + 1 s
system:                       # the system config the trials run with
  config: null                # a YAML file with sections or a folder (null: the shipped)
  set: []                     # e.g. [controller.threshold=0.5, sim.eye.rate_hz=60]
record_traces: true           # keep each trial's traces (runs/<name>/trials/<id>/)
