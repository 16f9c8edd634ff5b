"""Stepping vehicles with MuJoCo: `simulate` (one run: `settings`, the compiled period
loop `periods`, the event-locating `stepping`) and the batch engine (`batch`: many runs
as replicas of one model, built by `replicas`)."""

__all__: list[str] = []
