"""The paper's reported numbers (Rajeswaran et al. 2017, Gym-v1 tasks, 3 seeds), keyed by our v5 ids."""

#: Table 1, final return: ``{env: {column: value}}``; ``stoc`` samples actions, ``mean`` takes the Gaussian's mean.
TABLE1: dict[str, dict[str, float]] = {
    "Swimmer-v5": {"linear_stoc": 362, "linear_mean": 366, "rff_stoc": 361, "rff_mean": 365, "trpo": 131},
    "Hopper-v5": {"linear_stoc": 3466, "linear_mean": 3651, "rff_stoc": 3590, "rff_mean": 3810, "trpo": 3668},
    "HalfCheetah-v5": {"linear_stoc": 3810, "linear_mean": 4149, "rff_stoc": 6477, "rff_mean": 6620, "trpo": 4800},
    "Walker2d-v5": {"linear_stoc": 4881, "linear_mean": 5234, "rff_stoc": 5631, "rff_mean": 5867, "trpo": 5594},
    "Ant-v5": {"linear_stoc": 3980, "linear_mean": 4607, "rff_stoc": 4297, "rff_mean": 4816, "trpo": 5007},
    "Humanoid-v5": {"linear_stoc": 5873, "linear_mean": 6440, "rff_stoc": 6237, "rff_mean": 6849, "trpo": 6482},
}

#: Table 2: the return threshold (90% of the linear policy's final stochastic return).
THRESHOLDS: dict[str, float] = {
    "Swimmer-v5": 325,
    "Hopper-v5": 3120,
    "HalfCheetah-v5": 3430,
    "Walker2d-v5": 4390,
    "Ant-v5": 3580,
    "Humanoid-v5": 5280,
}

#: Table 2: episodes until the return first reaches :data:`THRESHOLDS` (``None``: not reported).
TABLE2: dict[str, dict[str, float | None]] = {
    "Swimmer-v5": {"linear": 1450, "rff": 1550, "trpo": None},
    "Hopper-v5": {"linear": 13920, "rff": 8640, "trpo": 10000},
    "HalfCheetah-v5": {"linear": 11250, "rff": 6000, "trpo": 4250},
    "Walker2d-v5": {"linear": 36840, "rff": 25680, "trpo": 14250},
    "Ant-v5": {"linear": 39240, "rff": 30000, "trpo": 73500},
    "Humanoid-v5": {"linear": 79800, "rff": 96720, "trpo": 87000},
}
