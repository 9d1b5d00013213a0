"""The search: pymoo problem, Table 1 operators, sampling and the generation loop."""
