# A small robustness study of the 3RUS (a few dozen runs, well under a minute on 2 cores):
#   delta-core study examples/study_small.yaml --out out/study_small
name: small
robot: 3rus
duration: 2.0          # s per run, along the reference circle (period 1 s)
t_from: 1.0            # errors over t >= 1 s
rate: 1000             # Hz
seed: 1
samples: 6             # Monte Carlo draws per grid cell
torque_limit: 17.5     # N·m: the drive's usable torque (3.5 N·m × 10 gear × 0.5 safety)
diverge_error: 0.2     # m: a run whose platform error exceeds this diverged
design_model: 2
uncertainty:
  mass: 0.2            # each body's mass and inertia × U(0.8, 1.2)
  payload: [0.0, 0.2]  # kg on the platform
  viscous: [0.0, 0.05] # N·m·s/rad per joint
  coulomb: [0.0, 0.1]  # N·m per joint
  noise_q: 1.0e-5      # rad (std)
  noise_dq: 1.0e-3     # rad/s (std)
  disturbance: [0.0, 1.0]   # × the thesis's sin/cos disturbance
grid:
  controller: [pd, smc]
  gains: [text, tuned]
