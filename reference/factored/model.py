"""Factored MOMDPs: the internal dynamics of Section II and one independent arm per action.

A :class:`FactoredModel` is a MOMDP whose belief stays a product of per-arm
marginals for ever (Corollary 1, eqs. 9-10 as typeset, with general rest
kernels; reference/whittle.py note (i) has the proof):

* internal states X with allowed actions A(x) and deterministic x' = f_a(x);
* one arm per action a of A-hat (a block Y_a of inference variables): its
  kernel w_a when a is taken, its kernel r_a when another action is taken (the
  same r_a whichever), and its observation model p(z' | y'_a);
* a product belief p(y) = prod_a p(y_a).

Then tau(b, a, z') keeps the product: factor a becomes the Bayes posterior of
w_a p_a (eq. 1), every other factor c becomes r_c p_c, and
R(b, a) = I(Y'; Z' | a) = I(Y'_a; Z') (eq. 10) depends on p_a alone.  The arms
are ``reference.whittle.Arm`` (dense exact kernels of any block size and any
|Z|), so the Lagrangian bound and this mode share one description.

The monitoring domain (Section V) is factored in Case 1 (r_i = identity), in
Case 2 (r_i = w_i) and with its own r_i; :meth:`FactoredModel.from_monitoring`
builds it for any number of cells without the joint model.
:meth:`FactoredModel.from_momdp` accepts exactly the MOMDPs that
``whittle.arms_from_momdp`` verifies (declared blocks; when a MOMDP declares
none, the cell layout of fast/'s ``FactoredProblem.from_momdp`` -- action i
senses variable i -- or else the blocks inferred by
``theory.checks.infer_related``) and raises :class:`NotFactored` otherwise.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass
from fractions import Fraction
from functools import cached_property

from mabsense.core import check_horizon
from mabsense.reference.belief import Belief
from mabsense.reference.domains import Monitoring
from mabsense.reference.model import MOMDP
from mabsense.reference.relaxations import RELAXED_STATE
from mabsense.reference.whittle import (
    Arm,
    NotDecomposable,
    arms_from_momdp,
    arms_from_monitoring,
)

__all__ = ["FactoredBelief", "FactoredModel", "NotFactored", "joint_factors"]


class NotFactored(NotDecomposable):
    """A MOMDP or belief whose belief does not stay a product of per-arm marginals."""


@dataclass(frozen=True)
class FactoredBelief:
    """b = (x, p_1 x ... x p_n): the internal state and one distribution per arm.

    ``marginals[i]`` is the distribution of arm i's block (``model.arms[i]``),
    a tuple of Fractions over the block's values (for a binary cell,
    (P(Y_i = 0), P(Y_i = 1))).
    """

    x: Hashable
    marginals: tuple[tuple[Fraction, ...], ...]


@dataclass(frozen=True, eq=False)
class FactoredModel:
    """A factored MOMDP (module docstring).  Field order follows ``model.MOMDP``.

    Attributes:
        states: the internal states X.
        actions: A(x) for every x, non-empty, in ``action_order``.
        successor: f_a(x) for every x and a in A(x), keyed (x, a).
        arms: one ``whittle.Arm`` per action of A-hat, in tie-break order
            (``arm.name`` is the action; ``arm.belief`` the initial p(y_a)).
        discount: gamma in [0, 1].
        x0: the initial internal state.
    """

    states: tuple[Hashable, ...]
    actions: Mapping[Hashable, tuple[Hashable, ...]]
    successor: Mapping[tuple[Hashable, Hashable], Hashable]
    arms: tuple[Arm, ...]
    discount: Fraction
    x0: Hashable

    def __post_init__(self) -> None:
        if not self.arms:
            raise NotFactored("arms: there are no arms")
        names = [arm.name for arm in self.arms]
        if len(set(names)) != len(names):
            raise NotFactored("arms: two arms have the same action")
        widths = {arm.n_observations for arm in self.arms}
        if len(widths) != 1:
            raise NotFactored("arms: the arms have different observation sets")
        rank = {a: i for i, a in enumerate(names)}
        if self.x0 not in self.actions:
            raise NotFactored(f"x0: {self.x0!r} is not an internal state")
        for x in self.states:
            ax = self.actions.get(x)
            if not ax:
                raise NotFactored(f"actions[{x!r}]: A(x) is missing or empty")
            for a in ax:
                if a not in rank:
                    raise NotFactored(f"actions[{x!r}]: {a!r} has no arm")
                if self.successor.get((x, a)) not in self.actions:
                    raise NotFactored(f"successor[{x!r}, {a!r}]: f_a(x) is not a state")
            if list(ax) != sorted(ax, key=rank.__getitem__):
                raise NotFactored(f"actions[{x!r}]: A(x) must follow the arms' order")
        if not 0 <= self.discount <= 1:
            raise NotFactored(f"discount: gamma = {self.discount} is outside [0, 1]")

    # -- constructors --------------------------------------------------------
    @classmethod
    def from_monitoring(cls, spec: Monitoring) -> FactoredModel:
        """The monitoring instance's cells as arms (Section V, eqs. 11-12), any size."""
        cells = range(spec.cells)
        return cls(
            states=tuple(cells),
            actions={x: spec.actions(x) for x in cells},
            successor={(x, a): a for x in cells for a in spec.actions(x)},
            arms=arms_from_monitoring(spec),
            discount=spec.gamma,
            x0=spec.x0,
        )

    @classmethod
    def from_momdp(cls, problem: MOMDP, belief: Belief | None = None) -> FactoredModel:
        """The factored form of a joint MOMDP at ``belief`` (default b_0), checked exactly.

        Raises :class:`NotFactored` naming the first condition that fails
        (module docstring; ``whittle.arms_from_momdp``).
        """
        blocked = _with_blocks(problem)
        try:
            arms = arms_from_momdp(blocked, belief)
        except NotDecomposable as error:
            raise NotFactored(str(error)) from None
        x0 = problem.x0 if belief is None else belief.x
        return cls(
            states=problem.states,
            actions=dict(problem.actions),
            successor=dict(problem.successor),
            arms=arms,
            discount=problem.discount,
            x0=x0,
        )

    @classmethod
    def of(cls, problem: FactoredModel | Monitoring | MOMDP) -> FactoredModel:
        """A model from any of the three descriptions (a FactoredModel is returned as is)."""
        if isinstance(problem, FactoredModel):
            return problem
        if isinstance(problem, Monitoring):
            return cls.from_monitoring(problem)
        if isinstance(problem, MOMDP):
            return cls.from_momdp(problem)
        raise TypeError(f"expected a FactoredModel, Monitoring or MOMDP, got {type(problem)}")

    # -- views ---------------------------------------------------------------
    @cached_property
    def action_order(self) -> tuple[Hashable, ...]:
        """A-hat in tie-break order (the arms' order)."""
        return tuple(arm.name for arm in self.arms)

    @cached_property
    def arm_index(self) -> dict[Hashable, int]:
        """Position of each action's arm in ``arms``."""
        return {a: i for i, a in enumerate(self.action_order)}

    @property
    def n_observations(self) -> int:
        """|Z|."""
        return self.arms[0].n_observations

    @cached_property
    def stationary(self) -> bool:
        """Every rest kernel r_a is the identity (Property 2 in the relaxations; Case 1)."""
        return all(_is_identity(arm.rest) for arm in self.arms)

    def initial_belief(self) -> FactoredBelief:
        """b_0 = (x_0, the arms' initial marginals)."""
        return FactoredBelief(self.x0, tuple(arm.belief for arm in self.arms))

    def belief(
        self, x: Hashable | None = None, marginals: Sequence[object] | None = None
    ) -> FactoredBelief:
        """A belief (x, marginals) of this model, validated exactly.

        ``x`` defaults to x_0 and ``marginals`` to the arms' initial beliefs.
        Each marginal is a distribution over the arm's block values, or, for a
        binary block, the single probability P(Y_a = 1) (Fraction or int).
        """
        x = self.x0 if x is None else x
        if x not in self.actions:
            raise ValueError(f"belief: x = {x!r} is not an internal state")
        if marginals is None:
            return FactoredBelief(x, tuple(arm.belief for arm in self.arms))
        if len(marginals) != len(self.arms):
            raise ValueError(f"belief: expected {len(self.arms)} marginals, got {len(marginals)}")
        out = []
        for arm, p in zip(self.arms, marginals, strict=True):
            field = f"belief.marginals[{arm.name!r}]"
            if isinstance(p, Fraction | int) and not isinstance(p, bool) and arm.size == 2:
                p = (1 - Fraction(p), Fraction(p))
            if not isinstance(p, Sequence) or len(p) != arm.size:
                raise ValueError(f"{field}: expected {arm.size} probabilities")
            if any(isinstance(q, bool) or not isinstance(q, Fraction | int) for q in p):
                raise ValueError(f"{field}: probabilities must be exact (Fraction or int)")
            p = tuple(Fraction(q) for q in p)
            if any(q < 0 for q in p) or sum(p) != 1:
                raise ValueError(f"{field}: {p} is not a distribution")
            out.append(p)
        return FactoredBelief(x, tuple(out))

    # -- relaxations (Section IV) ----------------------------------------------
    def reachable(self, states: Sequence[Hashable], k: int) -> frozenset:
        """F^k(X_S): states reachable in exactly k steps (eqs. 4-5)."""
        current = frozenset(states)
        for _ in range(check_horizon(k, minimum=0)):
            current = frozenset(self.successor[(x, a)] for x in current for a in self.actions[x])
        return current

    def relaxed_actions(self, x: Hashable | None = None, k: int | None = None) -> tuple:
        """A-hat (``x`` None) or A-hat_k = union of A(i) over i in F^k({x})."""
        if x is None:
            return self.action_order
        wanted = {a for i in self.reachable([x], k or 0) for a in self.actions[i]}
        return tuple(a for a in self.action_order if a in wanted)

    def relaxation(self, actions: Sequence[Hashable]) -> FactoredModel:
        """The relaxed problem with the fixed action set ``actions`` (P_u or P_k).

        One internal state; only the arms of ``actions`` are kept (the others are
        never sensed, so their factors never touch a reward or an observation).
        """
        keep = set(actions)
        arms = tuple(arm for arm in self.arms if arm.name in keep)
        order = tuple(arm.name for arm in arms)
        s = RELAXED_STATE
        return FactoredModel(
            states=(s,),
            actions={s: order},
            successor={(s, a): s for a in order},
            arms=arms,
            discount=self.discount,
            x0=s,
        )

    def relaxed_belief(self, belief: FactoredBelief, relaxed: FactoredModel) -> FactoredBelief:
        """b = (x, p) as a belief of ``relaxed``: the single state and its arms' factors."""
        index = self.arm_index
        return FactoredBelief(
            relaxed.x0, tuple(belief.marginals[index[arm.name]] for arm in relaxed.arms)
        )


def _is_identity(kernel: Sequence[Sequence[Fraction]]) -> bool:
    return all(row[j] == (i == j) for i, row in enumerate(kernel) for j in range(len(row)))


def _with_blocks(problem: MOMDP) -> MOMDP:
    """``problem`` with its blocks Y_a declared (module docstring)."""
    if problem.related is not None:
        return problem
    if len(problem.domains) == len(problem.action_order):
        related = {a: frozenset({i}) for i, a in enumerate(problem.action_order)}
    else:
        from mabsense.reference.theory.checks import infer_related

        related = infer_related(problem)
    return dataclasses.replace(problem, related=related)


def joint_factors(problem: MOMDP, belief: Belief) -> FactoredBelief:
    """The factored belief of a joint ``belief`` of ``problem`` (checked exactly).

    Raises :class:`NotFactored` when p(y) is not the product of its block marginals.
    """
    try:
        arms = arms_from_momdp(_with_blocks(problem), belief)
    except NotDecomposable as error:
        raise NotFactored(str(error)) from None
    return FactoredBelief(belief.x, tuple(arm.belief for arm in arms))
