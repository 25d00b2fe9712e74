# Issue 21's taught policy (docs/policy.md P5): the policy reads its two inputs standardised
# separately and both detached, learns each gap's measured gain of vision from a teacher that
# runs both branches (train.loss.policy_target=gain, at train.loss.target_usage), and
# decides by integrate-and-fire on p in training as at inference (`learned:fire`).
# λ's straight-through penalty is off under the teacher.
overrides:
  - model.policy_standardize=true
  - model.policy_detach_inertial=true
  - train.loss.policy_target=gain
  - train.loss.teacher_decisions=fire
