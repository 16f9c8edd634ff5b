"""What one run tells: `metrics` (a run's metrics, built on `criteria`, the criteria of one
signal over a window, and `iso2631`, the ISO 2631-1 weightings), `batch_metrics` (the same
metrics accumulated while a batch steps), `trajectory` (the run's arrays), `verdict` and
`result` (its one outcome), `lyapunov` (the audit of the sliding-mode controller),
`linearise` (MuJoCo's own linearisation of a model as it runs) and `modes` (modal analysis
of a state matrix: frequencies, damping, shapes, names)."""

__all__: list[str] = []
