# smc gains designed on model 2, tuned by `delta-core tune` (p95 platform error 1.764e-05 m on the training plants)
smc:
  k_pd:
  - 39.10771202013484
  - 39.10771202013484
  - 39.10771202013484
  k_s:
  - 29.643478151836703
  - 29.643478151836703
  - 29.643478151836703
  lam:
  - 911.7188686825978
  - 911.7188686825978
  - 911.7188686825978
  switching: arctan
