# Training plants for `delta-core tune` (and a study of their spread):
#   delta-core tune --robot 3rus --controller smc --design-model 2 --study examples/study_tune.yaml --out smc_tuned.yaml
name: tune
robot: 3rus
duration: 2.0
t_from: 1.0
rate: 1000
seed: 7
samples: 24            # training plants
torque_limit: 17.5     # N·m: the drive's usable torque; the tuned loop must stay within it after t_from
diverge_error: 0.2
controller: smc
design_model: 2
gains: tuned
uncertainty:
  mass: 0.2            # ±20 % on every body's mass and inertia
  noise_q: 1.0e-5      # rad
  noise_dq: 1.0e-3     # rad/s
  disturbance: [0.0, 1.0]
