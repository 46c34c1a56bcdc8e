"""The paper's domain (Section VI): its four configurations and their random instances.

The instances are exact Monitoring problems, drawn as the paper describes them.  On a
width x height 4-connected grid (6 x 6 in the paper) with q_minus = q_plus = q
and discount gamma:

* x0 uniform over the cells, P(Y_i = 1) ~ U[0, 1] independently (a factored
  prior, as the paper's "independence assumption between inference variables");
* Case 1 (``"1"``): r_i = identity and w_i with p01 ~ U[0, 0.2], p11 ~ U[0.8, 1];
* Case 2 (``"2-slow"``, ``"2-medium"``, ``"2-fast"``): r_i = w_i with
  (p01, p11) ~ U[0, 0.2] x U[0.8, 1], U[0.2, 0.4] x U[0.6, 0.8] and
  U[0.4, 0.6] x U[0.4, 0.6].

Every float is drawn from the given ``np.random.Generator`` and made exact by
``reference.exact.as_fraction`` (its shortest decimal repr), so both halves of
the project read the same instance.

The experiments' configurations are these four cases (:data:`CONFIGS`), and instance
i of configuration c is drawn from ``np.random.default_rng([seed, CONFIG_ID[c], i])``
(:func:`instance_rng`): ``mabsense reproduce``, ``certify --results`` and the search
for counterexamples at the paper's size (module ``theory.paper_size``) all read the
instances of a stored run through it.

    python -m mabsense.reference.paper CONFIG SEED OUT.json [--width W --height H]

writes one instance (of ``np.random.default_rng(SEED)``) as a problem file.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # numpy and the domain load where used: the constants load cheaply
    import numpy as np

    from mabsense.reference.domains import Monitoring

__all__ = ["CASES", "CONFIGS", "CONFIG_ID", "centre_cell", "instance_rng", "paper_instance"]

#: (p01 range, p11 range, unsensed) of each case of Section VI.
CASES: dict[str, tuple[tuple[float, float], tuple[float, float], str]] = {
    "1": ((0.0, 0.2), (0.8, 1.0), "stationary"),
    "2-slow": ((0.0, 0.2), (0.8, 1.0), "same"),
    "2-medium": ((0.2, 0.4), (0.6, 0.8), "same"),
    "2-fast": ((0.4, 0.6), (0.4, 0.6), "same"),
}


def paper_instance(
    rng: np.random.Generator,
    case: str,
    *,
    width: int = 6,
    height: int = 6,
    q: float = 0.05,
    gamma: float = 0.95,
) -> Monitoring:
    """One random instance of Section VI (module docstring), drawn from ``rng``.

    Draws, in order: x0, the prior, then p01 and p11 of every cell.
    """
    from mabsense.reference.domains import Monitoring, grid_graph

    if case not in CASES:
        raise ValueError(f"case: expected one of {sorted(CASES)}, got {case!r}")
    (lo01, hi01), (lo11, hi11), unsensed = CASES[case]
    m = width * height
    x0 = int(rng.integers(m))
    prior = rng.uniform(0.0, 1.0, m)
    p01 = rng.uniform(lo01, hi01, m)
    p11 = rng.uniform(lo11, hi11, m)
    return Monitoring.from_graph(
        grid_graph(width, height),
        x0=x0,
        prior=[float(v) for v in prior],
        sensed=[(float(a), float(b)) for a, b in zip(p01, p11, strict=True)],
        unsensed=unsensed,
        q_minus=q,
        q_plus=q,
        gamma=gamma,
        grid=(width, height),
    )


#: The experiments' configurations, in the order of their instance streams.
CONFIGS = ("1", "2-slow", "2-medium", "2-fast")
#: The id of each configuration in its instances' generator key.
CONFIG_ID = {c: i + 1 for i, c in enumerate(CONFIGS)}


def instance_rng(seed: int, config: str, instance: int) -> np.random.Generator:
    """The generator of instance ``instance`` of ``config`` (module docstring)."""
    import numpy as np

    return np.random.default_rng([seed, CONFIG_ID[config], instance])


def centre_cell(width: int = 6, height: int = 6) -> int:
    """The cell (row height // 2, column width // 2), row-major: 21 on the 6 x 6 grid."""
    return (height // 2) * width + width // 2


def main(argv: list[str] | None = None) -> int:
    """Write one instance as a problem file (module docstring)."""
    import argparse

    import numpy as np

    from mabsense.reference.problem_file import dump

    parser = argparse.ArgumentParser(prog="python -m mabsense.reference.paper")
    parser.add_argument("config", choices=sorted(CASES))
    parser.add_argument("seed", type=int)
    parser.add_argument("out")
    parser.add_argument("--width", type=int, default=6)
    parser.add_argument("--height", type=int, default=6)
    args = parser.parse_args(argv)
    spec = paper_instance(
        np.random.default_rng(args.seed), args.config, width=args.width, height=args.height
    )
    command = (
        f"python -m mabsense.reference.paper {args.config} {args.seed} "
        f"{Path(args.out).name} --width {args.width} --height {args.height}"
    )
    dump(spec, args.out, notes={"made_by": command})
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main())
