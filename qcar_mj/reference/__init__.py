"""The independent references (SciPy integrations of the equations) and the validation:
`quarter_car` (eq. (2) of the paper), `multibody` (the hand-derived half and full car),
`cases` (the fourteen trajectory cases and the three linearisation cases), `validate`
(MuJoCo against the references on them, with observed convergence orders) and `differences`
(MuJoCo − reference of one run, sample by sample, for the validation's recording)."""

__all__: list[str] = []
