"""Basis functions Psi(x) that lift a state into the space where the local dynamics are fitted as linear.

A basis is a sum of named terms (``constant``, ``linear``, ``quadratic``, ``cubic``, ``trig``), so the same
spec string saved in a model file rebuilds the same lift: ``"constant+linear+quadratic:squares"``.
Lifting is vectorised over samples and equally cheap for one sample, since the node lifts at 500 Hz.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Term:
    """One family of lift functions; ``option`` narrows it (``squares`` drops cross products, ``k`` for trig)."""

    kind: str
    option: str = ""

    def spec(self) -> str:
        return f"{self.kind}:{self.option}" if self.option else self.kind


TERM_KINDS = ("constant", "linear", "quadratic", "cubic", "trig")
# The lift sees standardised states (a few units): sin(f x) beyond this frequency is noise, and far beyond it f x
# overflows to inf and sin to NaN (a config's `trig:1e308` ended training in scikit-learn's "Input X contains NaN").
MAX_TRIG_FREQUENCY = 1e3


def _term_size(term: Term, n_inputs: int) -> int:
    """Coordinates one term adds on ``n_inputs`` inputs, in closed form; ValueError for a term that is not one."""
    if term.kind == "constant":
        return 1
    if term.kind == "linear":
        return n_inputs
    if term.kind in ("quadratic", "cubic"):
        if term.option not in ("", "squares"):
            raise ValueError(f"basis term {term.spec()!r}: option must be empty or 'squares'")
        degree = 2 if term.kind == "quadratic" else 3
        return n_inputs if term.option == "squares" else math.comb(n_inputs + degree - 1, degree)
    if term.kind == "trig":
        try:
            frequency = float(term.option or 1.0)
        except ValueError:
            frequency = math.nan
        if not (math.isfinite(frequency) and abs(frequency) <= MAX_TRIG_FREQUENCY):
            raise ValueError(f"basis term {term.spec()!r}: the frequency must be a number within "
                             f"+-{MAX_TRIG_FREQUENCY:g}")
        return 2 * n_inputs
    raise ValueError(f"unknown basis term {term.kind!r}; known: {', '.join(TERM_KINDS)}")


def parse_terms(spec: str) -> tuple[Term, ...]:
    """The terms of ``"constant+linear+quadratic:squares+trig:2"``."""
    terms = []
    for part in spec.split("+"):
        kind, _, option = part.strip().partition(":")
        terms.append(Term(kind, option))
    if not terms or not terms[0].kind:
        raise ValueError(f"empty basis spec {spec!r}")
    return tuple(terms)


def feature_count(spec: str, n_inputs: int) -> int:
    """Lifted coordinates of ``spec`` on ``n_inputs`` inputs, computed without building the lift: a model file's
    shapes are checked with it before anything of that size is allocated. ValueError for an invalid spec."""
    return sum(_term_size(term, n_inputs) for term in parse_terms(spec))


def _monomials(n_inputs: int, degree: int, cross: bool) -> list[tuple[int, ...]]:
    if cross:
        return list(itertools.combinations_with_replacement(range(n_inputs), degree))
    return [(i,) * degree for i in range(n_inputs)]


@dataclass(frozen=True)
class Basis:
    """A lift Psi: R^n -> R^N built from terms; ``n_inputs`` fixes the monomial index tables."""

    terms: tuple[Term, ...]
    n_inputs: int
    _plan: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        plan: list[tuple[str, Any]] = []
        for term in self.terms:
            _term_size(term, self.n_inputs)  # validates the term
            if term.kind == "constant":
                plan.append(("constant", None))
            elif term.kind == "linear":
                plan.append(("linear", None))
            elif term.kind in ("quadratic", "cubic"):
                degree = 2 if term.kind == "quadratic" else 3
                index = np.array(_monomials(self.n_inputs, degree, cross=term.option != "squares"), dtype=np.intp)
                plan.append(("monomial", index))
            else:
                plan.append(("trig", float(term.option or 1.0)))
        object.__setattr__(self, "_plan", tuple(plan))

    @classmethod
    def from_spec(cls, spec: str, n_inputs: int) -> Basis:
        """Parse ``"constant+linear+quadratic:squares+trig:2"``."""
        return cls(parse_terms(spec), n_inputs)

    @property
    def spec(self) -> str:
        return "+".join(term.spec() for term in self.terms)

    @property
    def n_features(self) -> int:
        return sum(_term_size(term, self.n_inputs) for term in self.terms)

    def feature_names(self, input_names: list[str] | tuple[str, ...]) -> list[str]:
        """Readable names of the lifted coordinates, in column order (for `ncd info` and plots)."""
        names: list[str] = []
        for kind, data in self._plan:
            if kind == "constant":
                names.append("1")
            elif kind == "linear":
                names.extend(input_names)
            elif kind == "monomial":
                names.extend("*".join(input_names[i] for i in row) for row in data)
            else:
                names.extend(f"sin({data:g}*{n})" for n in input_names)
                names.extend(f"cos({data:g}*{n})" for n in input_names)
        return names

    def powers(self) -> list[tuple[int, int]] | None:
        """(input, exponent) of each lifted coordinate when every one is a power of a single input (the
        constant is (0, 0)), as in ``constant+linear+quadratic:squares``; None for cross products and trig.

        Such a lift of a rescaled input ``(x - m) / s`` is a polynomial in each raw input, so a linear map
        on it can be rewritten on raw powers of ``x`` (``model.PowerIndicator``).
        """
        powers: list[tuple[int, int]] = []
        for kind, data in self._plan:
            if kind == "constant":
                powers.append((0, 0))
            elif kind == "linear":
                powers.extend((i, 1) for i in range(self.n_inputs))
            elif kind == "monomial" and all(len(set(row)) == 1 for row in data.tolist()):
                powers.extend((row[0], len(row)) for row in data.tolist())
            else:
                return None
        return powers

    def transform(self, x: np.ndarray) -> np.ndarray:
        """Lift samples ``x`` of shape (T, n) or (n,) to (T, N) or (N,)."""
        if x.shape[-1] != self.n_inputs:
            raise ValueError(f"basis expects {self.n_inputs} inputs, got {x.shape[-1]}")
        blocks = []
        for kind, data in self._plan:
            if kind == "constant":
                blocks.append(np.ones((*x.shape[:-1], 1)))
            elif kind == "linear":
                blocks.append(x)
            elif kind == "monomial":
                blocks.append(np.prod(x[..., data], axis=-1))
            else:
                blocks.append(np.sin(data * x))
                blocks.append(np.cos(data * x))
        return np.concatenate(blocks, axis=-1)
