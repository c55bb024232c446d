"""The part of the body a compiled step works on: the whole of it, or one shard's block.

The stepper and the frames (``stepper.py``, ``diagnostics.py``) are written once, for any
part.  A ``Domain`` says what differs: which displacements the bonds see (``extend``: a
shard adds the halo columns its neighbours send), which of the bond and node arrays it owns
(``own``), how its sums and maxima join those of the other parts (``total``, ``largest``),
and in which layout it returns node fields.  ``WholeDomain`` (here) is one device holding
the body; ``pdjax.parallel.domain.ShardDomain`` is one block of columns of a device mesh.
"""

from __future__ import annotations

import abc

import equinox as eqx
import jax.numpy as jnp


class Domain(eqx.Module):
    """The interface (module docstring).  Array arguments are the layout's arrays."""

    @abc.abstractmethod
    def extend(self, u):
        """The state array of this part's nodes as the bonds read it."""

    @abc.abstractmethod
    def own(self, x, axis: int = 1):
        """The part of an ``extend``-ed array (bond arrays: ``axis`` 1, node arrays: 0) that
        this part owns."""

    @abc.abstractmethod
    def total(self, x):
        """The whole body's sum of this part's sum ``x``."""

    @abc.abstractmethod
    def largest(self, x):
        """The whole body's maximum of this part's maximum ``x``."""

    @abc.abstractmethod
    def state_shape(self, bonds) -> tuple:
        """The shape of this part's state arrays."""

    @abc.abstractmethod
    def node_output(self, bonds, field):
        """A node array as a frame returns it."""

    @abc.abstractmethod
    def vector_output(self, bonds, s):
        """A state array as a frame returns it."""


class WholeDomain(Domain):
    """One device holds the whole body: nothing to exchange, nothing to reduce; node fields
    are returned per node, ``(N,)`` and ``(N, d)``."""

    def extend(self, u):
        return u

    def own(self, x, axis: int = 1):
        return x

    def total(self, x):
        return x

    def largest(self, x):
        return x

    def state_shape(self, bonds) -> tuple:
        return bonds.state_shape

    def node_output(self, bonds, field):
        return bonds.node_values(field)

    def vector_output(self, bonds, s):
        return bonds.from_state(s)


def node_sum(domain: Domain, x):
    """The whole body's sum of an own node or state array."""
    return domain.total(jnp.sum(x))
