"""Track the paper's circle with a 5-order RRNN at 1 kHz (twin of 01_track_circle.cpp)."""

import rrnn

scenario = rrnn.Scenario.preset("circle")          # §5.1: R = 0.15 m, 30 s, the paper's bounds
trace = rrnn.simulate(scenario, method="rrnn", orders=5)
m = trace.metrics
print(f"max tool-point error: {m['max_error_m'] * 1e3:.3f} mm")
for o in m["per_order"]:
    print(f"order {o['order']} ({o['name']}): max |θ^(k)|/bound = {o['states']['max_ratio']:.3f}")
