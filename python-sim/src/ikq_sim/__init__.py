"""ikq_sim: the simulation side of iKinQP-RL (robosuite task, policy, workers, tools).

`ikq_sim.SafetyWrapper` is the gymnasium wrapper that corrects every action
(`ikq_sim.safety_wrapper`); it is imported on first use, so `import ikq_sim` stays light.
"""


def __getattr__(name: str):
    if name == "SafetyWrapper":
        from ikq_sim.safety_wrapper import SafetyWrapper

        return SafetyWrapper
    raise AttributeError(f"module 'ikq_sim' has no attribute {name!r}")
