# Tuned LQR / LQR+ff of the benchmark tasks (offshore_gym/envs/tasks.py, agents/suite.py).
#
# R = R_scale x env.R and Q = env.Q with the velocity weights (X', alpha') x Qv_scale; the
# design is the continuous LQR of agents/lqr.py on the task's nominal plant and sea.
# Protocol (agents/suite_tuning.py: tune_lqr, `python -m agents.suite_tuning TASK KIND`):
# the full product R_scale {0.3, 0.5, 1, 2, 3, 5, 7, 10, 15, 20, 30, 50} x Qv_scale
# {0.1, 0.3, 1, 3, 10, 30, 100, 300, 1000}, extended to Qv 3000-100000 where the best lay on
# that edge; each candidate scored on training seeds 0-127 (per plant) by the headline P on
# the worst plant (ties: CVaR0.95 of max|alpha|); the three best go to validation seeds
# 10000-10255, the best there is selected.  The suite reports on test seeds 100000+ that no
# scan saw.  Measured 2026-12-24; every candidate's score is in docs/lqr_scans/<task>_<kind>.json,
# the finalists are listed below (train_P / val_P: the headline P on those seeds).
#
# This replaces a one-dimensional protocol (R in {0.3..30} at Qv 1, then Qv {0.1, 10} at the
# best R only; Mismatch took LimitedTagline's gains untuned), which under-tuned the
# baselines badly: validation P 0.188 -> 0.027 on Irregular, 0.125 -> 0.012 on Swell,
# 0.363 -> 0.027 on Mismatch's worst plant (README, "the baselines re-tuned").
# Mismatch is now tuned on its plant set (worst plant), as its learners are trained and
# scored on it; the controllers are still designed on the nominal plant.
# Irregular: without a regular wave the feedforward gain is zero, LQR+ff = LQR.
OffshoreCraneCalm-v1:
  lqr:
    R_scale: 0.5
    Qv_scale: 10.0
    candidates: 108
    note: "P = 0 for most of the grid; the CVaR tie-break selects"
    finalists:  # the three best on training seeds, then validation
      - {R_scale: 0.5, Qv_scale: 10.0, train_P: 0.0, train_cvar: 0.0286, val_P: 0.0, val_cvar: 0.0259}
      - {R_scale: 5.0, Qv_scale: 100.0, train_P: 0.0, train_cvar: 0.0293, val_P: 0.0, val_cvar: 0.0272}
      - {R_scale: 2.0, Qv_scale: 30.0, train_P: 0.0, train_cvar: 0.0298, val_P: 0.0, val_cvar: 0.028}
  lqr_ff:
    R_scale: 0.3
    Qv_scale: 0.1
    candidates: 108
    note: "P = 0 on training and validation seeds for most of the grid; the CVaR tie-break (0.0231 at R x 0.3 for every Qv <= 1) picks an edge"
    finalists:  # the three best on training seeds, then validation
      - {R_scale: 0.3, Qv_scale: 0.1, train_P: 0.0, train_cvar: 0.0269, val_P: 0.0, val_cvar: 0.0231}
      - {R_scale: 0.3, Qv_scale: 0.3, train_P: 0.0, train_cvar: 0.0269, val_P: 0.0, val_cvar: 0.0231}
      - {R_scale: 0.3, Qv_scale: 1.0, train_P: 0.0, train_cvar: 0.0269, val_P: 0.0, val_cvar: 0.0231}
OffshoreCraneSwell-v1:
  lqr:
    R_scale: 50.0
    Qv_scale: 3000.0
    candidates: 156
    note: "every candidate P >= 0.96 (feedback alone cannot follow the regular wave); the CVaR tie-break picks an edge, not extended further"
    finalists:  # the three best on training seeds, then validation
      - {R_scale: 50.0, Qv_scale: 3000.0, train_P: 0.9609, train_cvar: 0.1692, val_P: 0.9492, val_cvar: 0.1585}
      - {R_scale: 2.0, Qv_scale: 100000.0, train_P: 0.9609, train_cvar: 0.1698, val_P: 0.9648, val_cvar: 0.1653}
      - {R_scale: 0.5, Qv_scale: 100000.0, train_P: 0.9609, train_cvar: 0.1704, val_P: 0.9688, val_cvar: 0.1593}
  lqr_ff:
    R_scale: 30.0
    Qv_scale: 30.0
    candidates: 108
    finalists:  # the three best on training seeds, then validation
      - {R_scale: 30.0, Qv_scale: 30.0, train_P: 0.0469, train_cvar: 0.1092, val_P: 0.0117, val_cvar: 0.0993}
      - {R_scale: 15.0, Qv_scale: 10.0, train_P: 0.0469, train_cvar: 0.111, val_P: 0.0156, val_cvar: 0.1008}
      - {R_scale: 20.0, Qv_scale: 10.0, train_P: 0.0469, train_cvar: 0.11, val_P: 0.0352, val_cvar: 0.1023}
OffshoreCraneLimitedTagline-v1:
  lqr:
    R_scale: 3.0
    Qv_scale: 100000.0
    candidates: 156
    note: "every candidate P = 1; the CVaR tie-break picks an edge, not extended further"
    finalists:  # the three best on training seeds, then validation
      - {R_scale: 3.0, Qv_scale: 100000.0, train_P: 1.0, train_cvar: 0.2547, val_P: 1.0, val_cvar: 0.254}
      - {R_scale: 30.0, Qv_scale: 1000.0, train_P: 1.0, train_cvar: 0.2569, val_P: 1.0, val_cvar: 0.2582}
      - {R_scale: 50.0, Qv_scale: 1000.0, train_P: 1.0, train_cvar: 0.2562, val_P: 1.0, val_cvar: 0.2594}
  lqr_ff:
    R_scale: 5.0
    Qv_scale: 0.3
    candidates: 108
    finalists:  # the three best on training seeds, then validation
      - {R_scale: 5.0, Qv_scale: 0.3, train_P: 0.2266, train_cvar: 0.1388, val_P: 0.1953, val_cvar: 0.1466}
      - {R_scale: 5.0, Qv_scale: 1.0, train_P: 0.2266, train_cvar: 0.1403, val_P: 0.1953, val_cvar: 0.1478}
      - {R_scale: 5.0, Qv_scale: 0.1, train_P: 0.2266, train_cvar: 0.1384, val_P: 0.2031, val_cvar: 0.1462}
OffshoreCraneIrregular-v1:
  lqr:
    R_scale: 30.0
    Qv_scale: 3000.0
    candidates: 156
    finalists:  # the three best on training seeds, then validation
      - {R_scale: 30.0, Qv_scale: 3000.0, train_P: 0.0469, train_cvar: 0.1355, val_P: 0.0273, val_cvar: 0.1173}
      - {R_scale: 20.0, Qv_scale: 3000.0, train_P: 0.0469, train_cvar: 0.1362, val_P: 0.0273, val_cvar: 0.1174}
      - {R_scale: 10.0, Qv_scale: 1000.0, train_P: 0.0469, train_cvar: 0.1363, val_P: 0.0273, val_cvar: 0.1182}
  lqr_ff:
    R_scale: 30.0
    Qv_scale: 3000.0
    note: "identical to lqr (no regular wave: feedforward gain is zero)"
OffshoreCraneMismatch-v1:
  lqr:
    R_scale: 7.0
    Qv_scale: 100000.0
    candidates: 156
    note: "every candidate P = 1 on the worst plant; the CVaR tie-break picks an edge, not extended further"
    finalists:  # the three best on training seeds, then validation
      - {R_scale: 7.0, Qv_scale: 100000.0, train_P: 1.0, train_cvar: 0.2123, val_P: 1.0, val_cvar: 0.2127}
      - {R_scale: 10.0, Qv_scale: 100000.0, train_P: 1.0, train_cvar: 0.2123, val_P: 1.0, val_cvar: 0.2171}
      - {R_scale: 2.0, Qv_scale: 100000.0, train_P: 1.0, train_cvar: 0.2127, val_P: 1.0, val_cvar: 0.2172}
  lqr_ff:
    R_scale: 30.0
    Qv_scale: 100.0
    candidates: 108
    finalists:  # the three best on training seeds, then validation
      - {R_scale: 30.0, Qv_scale: 100.0, train_P: 0.0312, train_cvar: 0.1056, val_P: 0.0273, val_cvar: 0.1069}
      - {R_scale: 15.0, Qv_scale: 30.0, train_P: 0.0391, train_cvar: 0.1074, val_P: 0.0391, val_cvar: 0.1086}
      - {R_scale: 20.0, Qv_scale: 100.0, train_P: 0.0391, train_cvar: 0.1078, val_P: 0.0469, val_cvar: 0.1103}
