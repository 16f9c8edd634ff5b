"""What drives a vehicle from outside: road profiles and the actuator delay.

`roads` (analytic profiles), `iso8608` (random roads), `measured` (CSV tables), `tracks`
(the road under each corner), `road_config` (the ``[road]`` table), all evaluated by the
compiled `road_kernel`; `delay` (delay profiles h(t), evaluated by `delay_kernel`), the
delayed-actuator queue `delay_queue` and the batch engine's ring buffers `delay_ring`;
`search` (bisection), `python_functions` (roads, delays and controllers written in
Python, called from compiled code), `files` (checked reads).
"""

__all__: list[str] = []
