"""Paper 002 (Patel et al. 2019): camera + LiDAR fusion networks that keep driving when a sensor fails.

- :mod:`.models`: NetEmb, NetConEmb, NetGated, NetGatedDropout exactly as Tables 1-4 (and a measured compact
  variant beside them), the per-channel input normalisation and the checked weights loader.
- :mod:`.corrupt`: the registry of §6's data corruptions (``clean``, ``camera_off``, ``lidar_occluded``, ...),
  one seeded function for offline data and live sensor frames.
- :mod:`.data`: the corridor-loop demonstrations (PWM % labels) and their shards.
- :mod:`.train`: Huber (δ = 1) + Adagrad (lr 0.01) training, §5.2's two-stage retraining of NetGated.
- :mod:`.controller`: the ``fusion-*`` controllers.
"""
