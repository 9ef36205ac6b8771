"""ifo-bench's reference agents (installed as the package ``ifo_bench_agents``).

=========  ===================================================================================
``gaifo``  Generative Adversarial Imitation from Observation (Torabi et al. 2019), Algorithm 1
``gail``   GAIL (Ho & Ermon 2016): the same with D(s, a); reads expert actions (upper reference)
``bco``    Behavioural Cloning from Observation (Torabi et al. 2018), with the BCO(alpha) variant
``tcn``    Time-Contrastive Networks (Sermanet et al. 2018) reward + RL
=========  ===================================================================================

GAIfO, GAIL and TCN share one policy-optimization core (:mod:`.policy_optimization`,
TRPO by default, PPO as an option); they differ only in the reward model they plug in.
Hyperparameters live in one TOML file per task under ``configs/``.
"""
