"""
Runtime changes, validated first and applied at the top of the next sample.

Every core object of the loop (plant runner, flux estimator, controller core, disturbance
generator) is ``Staged``: ``prepare(changes)`` validates a dict of parameter changes and
returns the prepared change or raises ``ParameterError`` with the reason (nothing changes);
``commit(prepared)`` queues it; the object applies queued changes at the top of its next
sample. A node maps its on-set-parameters callback to ``prepare`` and commits after the set
succeeded (the pre/on/post split of ros2/demos ``set_parameters_callback.py``); ``amb sim
--at`` does the same at a scripted rig time, so both behave alike.
"""

from .params import ParameterError


class Staged:
    """Mixin: validate changes now, apply them at the next sample."""

    def __init__(self):
        self.pending = []

    def prepare(self, changes):
        """
        Validate ``changes`` (parameter name -> value) against the running object.

        Returns
        -------
        object
            The prepared change, for ``commit``.

        Raises
        ------
        ParameterError
            With the reason; nothing changed.

        """
        try:
            return self._prepare(dict(changes))
        except ParameterError:
            raise
        except (TypeError, ValueError) as err:
            raise ParameterError(str(err)) from None

    def commit(self, prepared):
        """Queue a prepared change for the top of the next sample."""
        self.pending.append(prepared)

    def apply_pending(self):
        """Apply the queued changes in order (called at the top of a sample)."""
        while self.pending:
            self._apply(self.pending.pop(0))

    def _prepare(self, changes):
        raise NotImplementedError

    def _apply(self, prepared):
        raise NotImplementedError
