"""The vehicle: its parameters (`params`), its description and MjSpec builder
(`description`, `builder`), its MJCF model (`model`), its force laws compiled once
(`laws`, `disturbance`), the plant as MuJoCo callbacks (`plant`, over the C-ABI layer
`cabi`, installed by `callbacks`)."""

__all__: list[str] = []
