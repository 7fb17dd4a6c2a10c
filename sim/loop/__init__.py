"""The closed loop: the simulated world (truth, observers, noisy measurements), the feasibility model
of what can be observed, and the receding-horizon loop that composes planning and filtering."""
