"""The governor's prediction model: the controller parameter set it follows.

The governor predicts with the controller's parameters, read from a file at start-up and then
taken from the controller node's latched ``effective_parameters``.  A set received there is
followed only when it is the controller's own (one section named for the controller node, no
other publisher on the topic) and whole; values are merged into the set held, so a set
declared one parameter at a time is followed once it is consistent again.  Pure Python.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from hydro_press_control.parameters import CONTROLLER_SPECS, ControllerParameters


class RefusedParametersError(ValueError):
    """A parameter set that the prediction model does not follow (the message says why)."""


class PredictionModel:
    """The controller parameters the governor predicts with, following the controller node.

    Parameters
    ----------
    parameters : ControllerParameters
        The set at start-up (``controller_parameters_file``).
    controller_node : str
        The controller's fully qualified node name (``/pressure_controller``).

    Attributes
    ----------
    parameters : ControllerParameters
        The set in force.
    """

    def __init__(self, parameters: ControllerParameters, controller_node: str) -> None:
        self.parameters = parameters
        self.controller_node = controller_node
        self._values = parameters.to_dict()

    def check(
        self, topic: str, node: str, values: Mapping[str, Any], publishers: Iterable[str]
    ) -> None:
        """Raise :class:`RefusedParametersError` unless ``values`` are the controller's whole set.

        Parameters
        ----------
        topic : str
            Where the set came from (for the message).
        node : str
            The node name of the set's section (no namespace).
        values : mapping
            Its parameters.
        publishers : iterable of str
            Fully qualified names of the topic's publishers.
        """
        foreign = sorted({name for name in publishers if name != self.controller_node})
        if foreign:
            raise RefusedParametersError(
                f"{topic}: published by {', '.join(foreign)} too, "
                f"not only by {self.controller_node}"
            )
        if node != self.controller_node.rsplit("/", 1)[-1]:
            raise RefusedParametersError(
                f"{topic}: parameters of node {node!r}, not of the controller"
            )
        missing = [name for name in CONTROLLER_SPECS if name not in values]
        if missing:
            raise RefusedParametersError(
                f"{topic}: incomplete parameter set: missing {', '.join(missing)}"
            )

    def follow(self, values: Mapping[str, Any]) -> list[str]:
        """Take the controller parameters among ``values``; the names that changed.

        Raises
        ------
        ParameterError
            If the merged set is not valid (the set in force stays).
        """
        changes = {name: value for name, value in values.items() if name in CONTROLLER_SPECS}
        if not changes:
            return []
        self._values.update(changes)
        updated = ControllerParameters.from_dict(self._values)
        differing = [
            n for n in CONTROLLER_SPECS if getattr(updated, n) != getattr(self.parameters, n)
        ]
        self.parameters = updated
        return differing
