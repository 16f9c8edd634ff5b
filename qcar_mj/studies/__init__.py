"""What many runs tell: the reproduction of the paper, its report and figures."""

__all__: list[str] = []
