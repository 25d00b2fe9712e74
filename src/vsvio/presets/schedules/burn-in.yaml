# The stages after the warm-up on 21-frame windows whose first 10 gaps only warm the LSTM
# state up (train.burn_in): the trained gaps see no fresh state and no free visual frame,
# as a stream never does (docs/policy.md P3). The recipes give it to every variant after
# one shared warm-up on 11-frame windows, so that all four are trained alike.
overrides:
  - data.window=21
  - train.burn_in=10
