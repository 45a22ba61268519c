# The balance study's envelope and what sets each edge: every translation cell's edge found again with the
# foot length, the postural COP cap, the sensorimotor delay and the strength each stepped either way
# (hexo_drake/studies/balance_envelope.py: sensitivity_table; written as sensitivity.csv / sensitivity.md).
# hexo reproduce balance --scenario experiments/balance_sensitivity.yaml --out results/balance_sensitivity
envelope: {kinds: [translation_backward], trials_dir: ''}
sensitivity: {factors: [foot_length, cop_cap, delay, strength], foot_length_fraction: 0.05, cop_cap_step: 0.05,
              delay_step_s: 0.01, strength_fraction: 0.05}
