"""TD3 local navigation (paper 003 §2.3, §3.2, §4): the paper's actor and twin critics as a Stable-Baselines3
policy (:mod:`.nets`), training on :class:`~lidarnav.sim.vecsim.VecSim` (:mod:`.train`), the ``td3`` controller
(:mod:`.controller`), evaluation (:mod:`.evaluate`) and IDLE exploration with a sensed map (:mod:`.explore`).

Only :mod:`.train` imports Stable-Baselines3; running a trained policy needs torch alone.
"""
